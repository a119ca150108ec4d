"""Stage progress of the long commands (``design``, ``verify``, ``build``) on stderr.

One line per finished stage with its wall time (``recgen design [2/3] ...
4.12 s``); on a terminal also an indeterminate bar while a stage runs longer
than a second. Timings go to stderr only, never into an output file, so that
output folders stay byte-identical from run to run. ``quiet`` silences it
(``--quiet`` on every command).
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TextIO

__all__ = ["Progress", "Counter", "add_quiet_argument"]


def add_quiet_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``-q``/``--quiet`` (no progress lines on stderr) to a sub-command."""
    parser.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        help="print no progress on stderr (errors and failed checks still go there)",
    )


class Progress:
    """One line per stage with its time on ``stream``; a bar while a slow stage runs.

    Parameters
    ----------
    stream
        Where to write (default ``sys.stderr``).
    total
        Number of stages, for the ``[k/total]`` tag (0: no total).
    command
        The sub-command named at the start of each line.
    quiet
        Write nothing (the stages still run and are timed).
    """

    def __init__(
        self,
        stream: TextIO | None = None,
        total: int = 0,
        command: str = "build",
        quiet: bool = False,
    ) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.total = total
        self.command = command
        self.quiet = quiet
        self.count = 0
        self.tty = not quiet and bool(getattr(self.stream, "isatty", lambda: False)())
        self.times: dict[str, float] = {}

    def _bar(self, name: str, start: float, done: threading.Event) -> None:
        """Redraw an indeterminate bar every 0.2 s after the first second."""
        if done.wait(1.0):
            return
        tick = 0
        while not done.wait(0.2):
            tick += 1
            pos = tick % 20
            bar = "".join("#" if (i - pos) % 20 < 5 else "-" for i in range(20))
            self.stream.write(f"\r  {name} [{bar}] {time.monotonic() - start:5.1f} s")
            self.stream.flush()
        self.stream.write("\r" + " " * (len(name) + 36) + "\r")

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        """Time the ``with`` body as one stage; print its line when it ends."""
        self.count += 1
        start = time.monotonic()
        done = threading.Event()
        ticker: threading.Thread | None = None
        if self.tty:
            ticker = threading.Thread(target=self._bar, args=(name, start, done), daemon=True)
            ticker.start()
        ok = False
        try:
            yield
            ok = True
        finally:
            done.set()
            if ticker is not None:
                ticker.join()
            took = time.monotonic() - start
            self.times[name] = took
            if not self.quiet:
                tag = f"[{self.count}/{self.total}]" if self.total else f"[{self.count}]"
                state = "" if ok else "  (failed)"
                self.stream.write(f"recgen {self.command} {tag} {name:<40s} {took:6.2f} s{state}\n")
                self.stream.flush()


class Counter:
    """Items done of a total on ``stream`` (``recgen sweep``'s draws), with their rate.

    On a terminal a bar redrawn per item; otherwise one line per tenth of the
    total (a log stays short). ``done`` counts what an earlier run finished
    (``--resume``); the rate counts only this run's items.
    """

    def __init__(
        self,
        total: int,
        done: int = 0,
        *,
        command: str = "sweep",
        unit: str = "items",
        quiet: bool = False,
        stream: TextIO | None = None,
    ) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.total, self.done, self.quiet = total, done, quiet
        self.command, self.unit = command, unit
        self.start = time.monotonic()
        self.first = done
        self.tty = not quiet and bool(getattr(self.stream, "isatty", lambda: False)())
        self.step_lines = max(total // 10, 1)
        self.next_line = done + self.step_lines

    def step(self) -> None:
        """One more item done: redraw the bar, or print a line at each tenth."""
        self.done += 1
        if self.quiet:
            return
        rate = (self.done - self.first) / max(time.monotonic() - self.start, 1e-9)
        text = f"{self.done}/{self.total} {self.unit}, {rate:.2f} {self.unit}/s"
        if self.tty:
            filled = int(30 * self.done / max(self.total, 1))
            bar = "#" * filled + "-" * (30 - filled)
            end = "\n" if self.done >= self.total else ""
            self.stream.write(f"\rrecgen {self.command} [{bar}] {text}{end}")
        elif self.done >= self.next_line or self.done >= self.total:
            self.next_line = self.done + self.step_lines
            self.stream.write(f"recgen {self.command}: {text}\n")
        self.stream.flush()
