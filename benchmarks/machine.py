"""The machine a timing benchmark ran on, in one sentence beside its figures.

Wall times on a shared machine move with its other jobs, so every timing
table says how loaded the machine was: the load average (1, 5 and 15 min,
``os.getloadavg``) when the measurement started and when it ended, and the
number of CPUs the process may use (what ``nproc`` prints).
"""

from __future__ import annotations

import os
import platform


def cpus() -> int:
    """CPUs this process may run on (``nproc``)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def load() -> tuple[float, float, float]:
    """The 1, 5 and 15 minute load averages now."""
    return os.getloadavg()


def _fmt(avg: tuple[float, float, float]) -> str:
    return " / ".join(f"{v:.2f}" for v in avg)


def machine_line(start: tuple[float, float, float], end: tuple[float, float, float]) -> str:
    """``Machine: ... load average ... at the start, ... at the end`` for a table's header."""
    return (
        f"Machine: {platform.machine()}, {cpus()} CPUs (nproc), load average (1 / 5 / 15 min) "
        f"{_fmt(start)} at the start and {_fmt(end)} at the end of the measurement "
        "(a shared machine: wall times move with its other jobs)."
    )
