"""The one loop over scenario x compensation, with its error policy.

``recgen simulate`` (:mod:`recgen.simulate.session`) and the build's
simulation (:mod:`recgen.simulate.verdict`) run the same matrix of runs; they
differ only in what a run that fails means, which is the policy:

``"raise"``
    ``recgen simulate``: the user asked for these runs, so the first one that
    fails ends the command with its reason (a diverged run exits 1, a
    scenario the drive cannot run exits 2).
``"collect"``
    ``recgen build``: every run is tried. A run that diverges
    (:class:`~recgen.core.errors.DesignError`) is handed back as a
    :class:`RunError` and the matrix goes on; a built-in scenario that needs
    data this drive file need not give (:class:`~recgen.core.errors.InputError`)
    is handed back once and its other compensations are skipped; a scenario
    the file itself configures and cannot run is the file's mistake and raises.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Generic, Literal, TypeVar

from recgen.core.errors import DesignError, InputError
from recgen.core.scenarios import BUILTIN_SCENARIOS, Scenario, SimSettings, scenario_by_name

__all__ = ["ErrorPolicy", "RunError", "Run", "scenario_runs"]

#: What a failing run means: end the command, or report it and go on.
ErrorPolicy = Literal["raise", "collect"]

T = TypeVar("T")


@dataclass(frozen=True)
class RunError:
    """Why one run has no result under the ``"collect"`` policy."""

    error: DesignError | InputError

    @property
    def skipped_scenario(self) -> bool:
        """An InputError of a built-in scenario: its remaining compensations were not run."""
        return isinstance(self.error, InputError)


@dataclass(frozen=True)
class Run(Generic[T]):
    """One cell of the matrix: its scenario, compensation and result (or why none)."""

    scenario: Scenario
    compensation: str
    result: T | RunError


def scenario_runs(
    settings: SimSettings,
    names: tuple[str, ...],
    compensations: tuple[str, ...],
    run: Callable[[Scenario, str], T],
    policy: ErrorPolicy = "raise",
) -> Iterator[Run[T]]:
    """Every ``run(scenario, compensation)`` of ``names`` x ``compensations``, in that order."""
    builtin = {s.name for s in BUILTIN_SCENARIOS}
    for name in names:
        sc = scenario_by_name(settings, name)
        for comp in compensations:
            if policy == "raise":
                yield Run(sc, comp, run(sc, comp))
                continue
            try:
                result: T | RunError = run(sc, comp)
            except DesignError as exc:
                result = RunError(exc)
            except InputError as exc:
                if name not in builtin:
                    raise  # the file's own scenario asks for what the drive lacks
                yield Run(sc, comp, RunError(exc))
                break
            yield Run(sc, comp, result)
