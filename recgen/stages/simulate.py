"""The simulate stage: the default scenarios in closed loop, judged; a :class:`SimulationReport`."""

from __future__ import annotations

import dataclasses
from contextlib import AbstractContextManager, nullcontext
from typing import TYPE_CHECKING

from recgen.simulate.verdict import run_figure, simulate_for_build
from recgen.stages.advise import advise
from recgen.stages.reports import SimulationReport

if TYPE_CHECKING:
    from recgen.core.record import Build
    from recgen.io.progress import Progress

__all__ = ["simulate_stage"]


def simulate_stage(build: Build, *, progress: Progress | None = None) -> Build:
    """The build with the time simulation of its default scenarios added.

    Each failure carries its fixes as data, tried on the drive file
    (:func:`recgen.stages.advise.advise`).

    Parameters
    ----------
    build : Build
        The run's record; the runs use its Implementations, so nothing is
        designed or quantised again.
    progress : Progress, optional
        Times the simulation and, when something failed, the trying of fixes.

    Returns
    -------
    Build
        ``build`` with :attr:`~recgen.core.record.Build.simulation` set.
    """
    with _stage(progress, "time simulation (default scenarios)"):
        simulation = simulate_for_build(build)
    if simulation.failures:
        if progress is not None:
            progress.total += 1
        with _stage(progress, "try the fixes of each simulation failure on the drive file"):
            tried = advise(build.drive, simulation.failures, figures={"simulation": run_figure})
        simulation = dataclasses.replace(simulation, failures=list(tried))
    return build.with_simulation(SimulationReport(simulation))


def _stage(progress: Progress | None, label: str) -> AbstractContextManager[object]:
    """``progress.stage(label)``, or nothing without a progress line."""
    return nullcontext() if progress is None else progress.stage(label)
