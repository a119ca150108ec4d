"""Command-line entry point: ``recgen <command> ...``.

Each command lives in :mod:`recgen.commands` as a module with ``register``
(adds its sub-parser) and ``run`` (does the work, returns an exit status).
User mistakes raise :class:`recgen.core.errors.InputError` (exit 2) and design
failures :class:`recgen.core.errors.DesignError` (exit 1); both print one clear
message and never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import NoReturn

from recgen import __version__
from recgen.core.errors import EXIT_INPUT, RecgenError, Terminated

# The design works on small dense matrices (5 to 40 states), where OpenBLAS's
# worker threads cost more in wake-ups than they save: one Riccati solve of the
# lab drive takes 21 ms with them and 1.7 ms without on this project's 2-core
# machine, the whole design stage half the CPU. The parallel work is coarser
# (compilers and processes). Set before numpy is first imported; a value the
# user exported wins.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

__all__ = ["main", "COMMANDS"]

#: Sub-commands in pipeline order; each is ``recgen.commands.<name>``.
COMMANDS = (
    "inspect",
    "design",
    "generate",
    "verify",
    "build",
    "simulate",
    "sweep",
    "check",
    "pdf",
    "fmu",
    "cmake-dir",
    "prbs",
    "identify",
)


class _Parser(argparse.ArgumentParser):
    """argparse that exits 2 with a one-line message (its default, kept explicit)."""

    def error(self, message: str) -> NoReturn:  # pragma: no cover - argparse path
        self.print_usage(sys.stderr)
        self.exit(EXIT_INPUT, f"recgen: error: {message}\n")


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="recgen",
        description="Design resonance compensators and notch filters for AC drives "
        "and emit verified C.",
    )
    parser.add_argument("--version", action="version", version=f"recgen {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"recgen.commands.{name.replace('-', '_')}")
        except ModuleNotFoundError as exc:
            if exc.name == f"recgen.commands.{name.replace('-', '_')}":
                continue  # command not built yet
            raise
        module.register(sub)
    return parser


def _raise_terminated(signum: int, frame: object) -> None:
    """Turn SIGTERM/SIGHUP into an exception, so every ``finally`` and rollback runs."""
    raise Terminated(signum)


@contextmanager
def _termination_unwinds() -> Iterator[None]:
    """A killed run (SIGTERM, a closed terminal) cleans up as Ctrl-C does.

    Only default handlers are replaced, only in the main thread, and they are
    put back afterwards (``main`` is also called in-process by tests).
    """
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, signal.SIGHUP):
            if signal.getsignal(sig) is signal.SIG_DFL:
                previous[sig] = signal.signal(sig, _raise_terminated)
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _value_options(parser: argparse.ArgumentParser, command: str) -> set[str]:
    """The option strings of ``command`` that take a value (so a NUL in the next word is it)."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    sub = subs[0].choices.get(command) if subs else None
    if sub is None:
        return set()
    return {o for a in sub._actions if a.option_strings and a.nargs != 0 for o in a.option_strings}


def _nul_argument(argv: list[str], takes_value: set[str]) -> str | None:
    """The sentence for the first argument holding a NUL byte, naming its option (None: none)."""
    for i, arg in enumerate(argv):
        if "\x00" not in arg:
            continue
        option = None
        if arg.startswith("--") and "=" in arg:  # --option=value
            option, arg = arg.split("=", 1)
        elif i > 0 and argv[i - 1] in takes_value:
            option = argv[i - 1]
        what = f"{option} {arg!r}" if option else f"argument {arg!r}"
        return f"{what} holds a NUL byte, which no path or value can: give it without"
    return None


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; return the exit status (0 ok, 1 design failure, 2 bad input).

    Ctrl-C exits 130; SIGTERM and SIGHUP exit 128 + the signal number, after
    the atomic writes in progress were rolled back (nothing half-written).
    """
    parser = _build_parser()
    args = parser.parse_args(argv)
    nul = _nul_argument(
        sys.argv[1:] if argv is None else argv, _value_options(parser, args.command)
    )
    if nul is not None:  # no file, folder or value holds one; the OS would refuse it mid-run
        print(f"recgen {args.command}: error: {nul}", file=sys.stderr)
        return EXIT_INPUT
    try:
        with _termination_unwinds():
            return int(args.func(args))
    except RecgenError as exc:
        print(f"recgen {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except Terminated as exc:
        print(f"recgen: terminated by signal {exc.signum}", file=sys.stderr)
        return 128 + exc.signum
    except KeyboardInterrupt:
        print("recgen: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
