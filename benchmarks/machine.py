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


def blas_threads() -> str:
    """The BLAS thread setting of this process's environment, as a phrase.

    OpenBLAS starts one thread per CPU unless told otherwise; on a loaded machine
    those threads wait for each other on every small matrix product, which can
    cost more than the product (the control chart's stability check), so a
    timing table says which setting it ran with.
    """
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
        if os.environ.get(name):
            return f"{name}={os.environ[name]}"
    return "BLAS threads at their default (one per CPU)"


def machine_line(start: tuple[float, float, float], end: tuple[float, float, float]) -> str:
    """``Machine: ... load average ... at the start, ... at the end`` for a table's header."""
    return (
        f"Machine: {platform.machine()}, {cpus()} CPUs (nproc), {blas_threads()}, load average "
        f"(1 / 5 / 15 min) {_fmt(start)} at the start and {_fmt(end)} at the end of the "
        "measurement (a shared machine: wall times move with its other jobs)."
    )
