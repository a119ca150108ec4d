"""The time simulation as part of ``recgen build``: default scenarios and the build's rule.

Rule (a build failure when broken): **on the load step, the REC must settle
the shaft-torque oscillation in fewer cycles than no compensation** (when the
uncompensated drive never settles within the run, the REC must settle
within it). Why this one: a load step excites the torsional mode through
the mechanics, not through the speed loop, so it is exactly the disturbance
a notch cannot damp and the REC exists to damp (thesis sec. 8.5, domain
brief: "a notch does not damp what disturbances see"); a REC that does not
beat no compensation there has failed its purpose whatever the linear
vetting said. The notch is simulated and reported but not held to a rule.
A compensated run that diverges is a failure too; an uncompensated one that
diverges is a finding (like an unstable uncompensated loop in ``recgen
design``).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from recgen.core.advice import Failure, Figure
from recgen.core.errors import DesignError
from recgen.core.scenarios import COMPENSATIONS, scenario_by_name, settings_of
from recgen.design import design_drive
from recgen.design.sensors import sensor_fixes
from recgen.pipeline import make_build
from recgen.simulate.meter import RunMeter, noise_band
from recgen.simulate.metrics import event_time
from recgen.simulate.runner import (
    DesignedFilters,
    check_session_time,
    frame_steps,
    prepare_plan,
    run_chunks,
    speed_period,
)
from recgen.simulate.scenario_loop import RunError, scenario_runs
from recgen.simulate.session import default_scenarios, sensor_clause, sensors_of

if TYPE_CHECKING:
    from recgen.core.advice import Fix
    from recgen.core.drive import Drive
    from recgen.core.record import Build
    from recgen.core.scenarios import Scenario, SimSettings
    from recgen.simulate.runner import DesignedFilters

__all__ = [
    "BuildSimulation",
    "RULE",
    "SETTLE_FIGURE",
    "BOUNDED_FIGURE",
    "simulate_for_build",
    "streamed_metrics",
    "settle_figure",
    "rec_run_figure",
    "run_figure",
]

#: The failing figure of the load-step rule: the REC's settle cycles (lower is better).
SETTLE_FIGURE = "REC load-step settle cycles"
#: The failing figure of a compensated run that diverges: seconds it stays bounded.
BOUNDED_FIGURE = "seconds the run stays bounded"

RULE = (
    "on the load step the REC must settle the shaft-torque oscillation (under 10 % of its "
    "first peak) in fewer cycles than no compensation"
)


@dataclass
class BuildSimulation:
    """Metrics of every default run (the JSON run objects without trace paths) and verdict."""

    runs: list[dict[str, Any]] = field(default_factory=list)
    findings: list[str] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)
    rule: str = RULE
    variant: str = "f64"
    #: The speed regulator's period in the runs (s) and where it comes from.
    speed_period_s: float | None = None
    speed_period_source: str = ""

    @property
    def passed(self) -> bool:
        return not self.failures


def simulate_for_build(build: Build, variant: str = "f64") -> BuildSimulation:
    """Run the default scenarios with off, notch and REC (``variant`` in the loop) and judge.

    ``build`` is the run's :class:`recgen.core.record.Build`: the runs use its
    Implementations, so nothing is designed or quantised again.
    """

    drive = build.drive
    settings = settings_of(drive)
    names = default_scenarios(settings)
    check_session_time(settings, [scenario_by_name(settings, n) for n in names], COMPENSATIONS)
    designed = DesignedFilters.of(build)
    out = BuildSimulation(variant=variant)
    hint = sensor_clause(drive, designed)  # a coarse sensor: name it with its fix
    fixes = sensor_fixes(sensors_of(drive, designed))  # the same fix as data
    out.speed_period_s, out.speed_period_source = speed_period(drive, settings)
    w0 = drive.mechanics.resonance

    def one(sc: Scenario, comp: str) -> dict[str, Any]:
        return streamed_metrics(drive, sc, comp, variant, settings, designed)

    for cell in scenario_runs(settings, names, COMPENSATIONS, one, policy="collect"):
        name, comp, result = cell.scenario.name, cell.compensation, cell.result
        if isinstance(result, RunError) and result.skipped_scenario:
            # a built-in scenario needs data this drive file need not give (the ramp's
            # ripple follows [drive] pole_pairs): the build goes on without that scenario
            out.findings.append(f"simulation {name}: not run ({result.error})")
        elif isinstance(result, RunError):
            line = f"simulation {name} [{comp}]: {result.error}{hint}"
            if comp == "off":
                out.findings.append(line)
            else:
                out.failures.append(
                    _diverged_failure(line, result.error, cell.scenario, comp, fixes)
                )
        else:
            out.runs.append({"scenario": name, "compensation": comp, "variant": variant, **result})
    failure = _settle_failure(out.runs, settings, w0, hint, fixes)
    if failure is not None:
        out.failures.append(failure)
    return out


def streamed_metrics(
    drive: Drive,
    sc: Scenario,
    comp: str,
    variant: str,
    settings: SimSettings,
    designed: DesignedFilters,
) -> dict[str, Any]:
    """:func:`~recgen.simulate.metrics.run_metrics` of one run simulated in chunks, so a long
    configured scenario never holds its trace (the figures are the whole trace's)."""

    plan, impl, source = prepare_plan(drive, settings, sc, comp, designed, variant)
    w0 = drive.mechanics.resonance
    meter = RunMeter(sc, plan.steps, plan.plant.step, frame_steps(plan), w0, noise_band(drive))
    try:
        for k0, cols in run_chunks(plan, impl, source, designed, variant):
            meter.feed(k0, cols)
        return meter.metrics()
    finally:
        meter.close()


def _settle_failure(
    runs: list[dict[str, Any]],
    settings: SimSettings,
    w0: float,
    hint: str,
    fixes: tuple[Fix, ...],
) -> Failure | None:
    """The load step's REC run must settle, and faster than no compensation (None: it does)."""

    by = {(r["scenario"], r["compensation"]): r for r in runs}
    off, rec = by.get(("load_step", "off")), by.get(("load_step", "rec"))
    if off is None or rec is None:
        return None
    sc = scenario_by_name(settings, "load_step")
    limit = settle_figure(off, sc, w0)
    subject = {"compensation": "rec", "scenario": "load_step"}
    if rec["settle_cycles"] is None:
        text = (
            "simulation load_step: the REC does not settle the shaft-torque oscillation "
            "within the run; lower rec.output_gain or the speed-loop rates, or check the "
            f"clamps of [simulation]{hint}"
        )
    elif off["settle_cycles"] is not None and rec["settle_cycles"] >= off["settle_cycles"]:
        text = (
            f"simulation load_step: the REC settles in {rec['settle_cycles']:.1f} cycles, "
            f"no faster than no compensation ({off['settle_cycles']:.1f}); raise "
            f"rec.target_damping or rec.output_gain{hint}"
        )
    else:
        return None
    figure = Figure(SETTLE_FIGURE, settle_figure(rec, sc, w0), limit, "lower")
    return Failure(text, kind="simulation", figure=figure, subject=subject, fixes=fixes)


def settle_figure(run: dict[str, Any], scenario: Scenario, resonance: float) -> float:
    """A run's settle cycles; when it does not settle, the cycles the run holds after the event.

    The second is a lower bound of the first (it settles later, if at all), so a fix that
    makes the oscillation settle within the run always scores better.
    """

    if run.get("settle_cycles") is not None:
        return float(run["settle_cycles"])
    cycles: float = (scenario.duration - event_time(scenario)) * resonance / (2.0 * math.pi)
    return cycles


def _diverged_at(exc: Exception) -> float:
    """The time a diverged run stopped (s), read from the simulator's sentence (0 if absent)."""
    m = re.search(r"diverged at t = ([-+0-9.eE]+) s", str(exc))
    return float(m.group(1)) if m else 0.0


def _diverged_failure(
    text: str, exc: Exception, scenario: Scenario, comp: str, fixes: tuple[Fix, ...]
) -> Failure:
    """A compensated run that diverged, its figure the time it stayed bounded."""
    return Failure(
        text,
        kind="simulation",
        figure=Figure(BOUNDED_FIGURE, _diverged_at(exc), scenario.duration, "higher"),
        subject={"compensation": comp, "scenario": scenario.name},
        fixes=fixes,
    )


def rec_run_figure(build: Build, failure: Failure) -> float | None:
    """``failure``'s figure (a simulation failure's) on ``build``: the run made again.

    The scenario and compensation the failure names, with the build's drive file (its
    ``[simulation]`` sensors and clamps) and filters, as :func:`simulate_for_build` runs it.
    """

    drive = build.drive
    settings = settings_of(drive)
    sc = scenario_by_name(settings, failure.subject.get("scenario", "load_step"))
    comp = failure.subject.get("compensation", "rec")
    w0 = drive.mechanics.resonance
    bounded = failure.figure is not None and failure.figure.name == BOUNDED_FIGURE
    try:
        metrics = streamed_metrics(drive, sc, comp, "f64", settings, DesignedFilters.of(build))
    except DesignError as exc:
        return _diverged_at(exc) if bounded else None
    if bounded:
        return sc.duration
    return settle_figure(metrics, sc, w0)


def run_figure(drive: Drive, failure: Failure) -> float | None:
    """``failure``'s figure on ``drive`` (a changed drive file): designed, then the run made again.

    What :func:`recgen.stages.advise.advise` is given for ``kind="simulation"`` (``figures``):
    the filters designed as the build designs them (no chart or robustness figure is
    needed), the f64 variant, the failing scenario and compensation run again.
    """

    quick = design_drive(drive, robustness_points=3, draws=3)
    return rec_run_figure(make_build(drive, ("f64",), design=quick, vet=False), failure)
