"""Continuous-time design: the REC, the notch, and their vetting on the closed loops.

:func:`design_drive` runs the whole stage for one :class:`recgen.core.drive.Drive`:
REC (:mod:`recgen.design.rec`), notch (:mod:`recgen.design.notch`), loop
vetting by successive closure (:mod:`recgen.design.loop_vetting`) for "none", "rec"
and "notch" at every configured speed-loop rate, vetting on fuller plants
(the full multi-mass model, the load inertia /1.5 .. x1.5) and the
robustness sweeps (:mod:`recgen.design.robustness`), and the root loci and
closed-loop torque responses the sheet draws (:mod:`recgen.design.curves`);
then what runs is vetted too: every design-plant loop sampled with each
variant's stored filter (:mod:`recgen.vetting`, a later stage that adds
its results to the Design), the chapter 7
margins (:mod:`recgen.design.margins_ch7`) and the Monte Carlo control chart
(:mod:`recgen.design.control_chart`). The result is one frozen
:class:`Design`; its :meth:`Design.to_dict` is design.json (the curves are
not part of it).

Every analysis takes its delay from one budget (:mod:`recgen.design.delay_budget`,
``Design.delay_budget``): the REC is designed for the design delay, the continuous
loops close through the plant delay plus the hold's half sample, and the sampled
check through the plant delay with the hold exact.

The package re-exports each module's main entry points and result types
(``from recgen.design import design_rec, vet_loop, stage_matrices, ...``).

The design fails its own checks (``Design.failures``, exit status 1) when a
filter pole is at or beyond Nyquist at its sample time, a compensated loop
at the configured rates is unstable (Pade model or exact delay) on the design
plant or the full multi-mass model, or more of a compensated loop's control
chart draws are unstable than ``[chart] max_unstable`` allows. An unstable
uncompensated loop is a finding; trouble at the other rates or load inertias
is a warning.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from recgen.core.advice import Failure, Figure, advice_dicts
from recgen.core.drive import Drive, drive_sha256
from recgen.core.filters import ContinuousFilter
from recgen.design.control_chart import (
    ControlChart,
    chart_problems,
    control_chart,
)
from recgen.design.curves import RootLoci, TorqueResponses, design_curves
from recgen.design.delay_budget import DelayBudget, DelayTerm
from recgen.design.delay_budget import delay_budget as _delay_budget
from recgen.design.delay_margins import Margins, rhp_roots_exact_delay
from recgen.design.loop_plant import (
    DelayCut,
    Plant,
    pade_closed,
    plant_model,
    stage_matrices,
    stage_poles,
)
from recgen.design.loop_vetting import LoopResult, vet_drive, vet_loop, vet_multimass
from recgen.design.ltr import RecoveryIndices, recovery_indices, ss_response
from recgen.design.margins_ch7 import Chapter7, chapter7_margins
from recgen.design.notch import NotchDesign, departure_angle, design_notch
from recgen.design.rec import RecDesign, design_rec
from recgen.design.rec_discrete import design_rec_as_configured, design_rec_discrete
from recgen.design.report import format_design
from recgen.design.robustness import Robustness, Sweep, SweepPoint, sweep_robustness
from recgen.design.sensors import SensorResolution, sensor_resolutions, sensor_warnings

if TYPE_CHECKING:
    from recgen.vetting import SampledSet

__all__ = [
    "Design",
    "design_drive",
    "nyquist_problems",
    "format_design",
    # the delay budget: what each analysis counts (delay_budget.delay_budget)
    "DelayBudget",
    "DelayTerm",
    # REC (rec.py) and its loop transfer recovery indices (ltr.py)
    "RecDesign",
    "design_rec",
    "design_rec_discrete",
    "design_rec_as_configured",
    "RecoveryIndices",
    "recovery_indices",
    "ss_response",
    # notch (notch.py)
    "NotchDesign",
    "design_notch",
    "departure_angle",
    # loop vetting by successive closure (loop_plant.py, loop_vetting.py)
    "Plant",
    "plant_model",
    "DelayCut",
    "stage_matrices",
    "pade_closed",
    "stage_poles",
    "rhp_roots_exact_delay",
    "Margins",
    "LoopResult",
    "vet_loop",
    "vet_drive",
    "vet_multimass",
    # the curves the sheet draws (curves.py)
    "RootLoci",
    "TorqueResponses",
    "design_curves",
    # robustness sweeps (robustness.py)
    "Robustness",
    "Sweep",
    "SweepPoint",
    "sweep_robustness",
    # what runs: sampled loops per variant, chapter 7 margins, control chart
    "Chapter7",
    "chapter7_margins",
    "ControlChart",
    "control_chart",
    # sensors in loop terms
    "SensorResolution",
    "sensor_resolutions",
]


@dataclass(frozen=True)
class Design:
    """Everything the continuous design stage decided and checked for one drive."""

    drive: Drive
    rec: RecDesign
    notch: NotchDesign
    loops: tuple[LoopResult, ...]  # design plant: configured rates first, then other_rates
    vetting: tuple[LoopResult, ...]  # full multi-mass model, load inertia range
    #: None only in recgen.stages.advise's trial designs, which skip the sweeps and print nothing
    robustness: Robustness | None
    warnings: tuple[str, ...]
    failures: tuple[str, ...]
    #: what the sheet draws (recgen.design.curves): root loci none/rec/notch, torque responses
    loci: tuple[RootLoci, ...] = ()
    torque: TorqueResponses | None = None
    #: recgen.vetting.SampledSet per entry of ``loops``, added by recgen.vetting.vet_what_runs
    sampled: tuple[SampledSet, ...] = ()
    chapter7: Chapter7 | None = None
    control_chart: ControlChart | None = None
    #: continuous against discrete REC design (recgen.stages.compare.compare_designs), when asked
    compare: dict[str, Any] | None = None
    #: recgen.design.sensors: the tach and torque A/D counts at the regulator output
    sensors: tuple[SensorResolution, ...] = ()
    #: the delays the design, the continuous vetting and the sampled check used
    delay_budget: DelayBudget | None = None

    @property
    def ok(self) -> bool:
        """True when the design passes its own checks."""
        return not self.failures

    def loop(self, compensation: str, inner: float | None = None) -> LoopResult:
        """The design-plant loop of ``compensation`` at ``inner`` (default: configured rate)."""
        for r in self.loops:
            if r.compensation != compensation:
                continue
            if (inner is None and r.configured) or (inner is not None and r.inner_rad_s == inner):
                return r
        raise KeyError((compensation, inner))

    def to_dict(self) -> dict[str, Any]:
        """design.json: sorted keys when dumped, complex as [re, im], rad/s."""
        out: dict[str, Any] = {
            "drive": self.drive.name,
            "input_sha256": drive_sha256(self.drive),
            "ok": self.ok,
            "failures": list(self.failures),
            "advice": advice_dicts(self.failures),
            "warnings": list(self.warnings),
            "rec": self.rec.to_dict(),
            "notch": self.notch.to_dict(),
            "loops": [self._loop_dict(i) for i in range(len(self.loops))],
            "vetting": [r.to_dict() for r in self.vetting],
            "robustness": None if self.robustness is None else self.robustness.to_dict(),
            "chapter7": None if self.chapter7 is None else self.chapter7.to_dict(),
            "control_chart": None if self.control_chart is None else self.control_chart.to_dict(),
            "sensors": [s.to_dict() for s in self.sensors],
            "delay_budget": (
                _delay_budget(self.drive) if self.delay_budget is None else self.delay_budget
            ).to_dict(),
        }
        if self.compare is not None:
            out["compare"] = self.compare
        return out

    def _loop_dict(self, i: int) -> dict[str, Any]:
        """``loops[i]`` with its sampled analysis (``sampled``, ``sampled_reference``)."""
        out = self.loops[i].to_dict()
        if i < len(self.sampled):
            out["sampled"] = self.sampled[i].to_dict()
            out["sampled_reference"] = self.sampled[i].reference_dict(self.loops[i])
        return out

    def to_json(self) -> str:
        """Deterministic JSON text (sorted keys, no NaN), newline-terminated."""
        return json.dumps(_clean(self.to_dict()), sort_keys=True, indent=2, allow_nan=False) + "\n"


def _clean(value: object) -> object:
    """Non-finite floats become None (JSON has no inf); tuples become lists."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, complex):
        return [_clean(value.real), _clean(value.imag)]
    return value


def nyquist_problems(filt: ContinuousFilter, what: str) -> list[str]:
    """Messages for filter poles at or beyond pi / sample_time (cannot be discretised).

    None for a filter designed in discrete time: its view's fast poles are
    z-plane roots near the origin or the negative real axis, not a fold.
    """
    if filt.designed_discrete is not None:
        return []
    nyq = math.pi / filt.sample_time
    bad = [p for p in filt.poles if abs(p) >= nyq]
    if not bad:
        return []
    worst = max(abs(p) for p in bad)
    return [
        Failure(
            f"{what}: pole of {worst:.1f} rad/s is at or beyond the Nyquist frequency "
            f"{nyq:.1f} rad/s of its sample time {filt.sample_time:g} s: shorten the sample "
            "time, or make the filter slower (lower rec.ltr_q, lower rec.target_damping)",
            kind="nyquist",
            figure=Figure("fastest pole over the Nyquist frequency", worst / nyq, 1.0, "lower"),
            subject={"role": "rec" if what == "REC" else "notch"},
        )
    ]


def _loop_problem(r: LoopResult) -> str | None:
    if r.stable and r.stable_exact_delay:
        return None
    how = "unstable" if not r.stable else "unstable with the exact delay (stable only with Pade)"
    return (
        f"{r.compensation} loop on the {r.plant} model at {r.inner_rad_s:g}/{r.outer_rad_s:g} "
        f"rad/s is {how}"
    )


_HINT = {
    "rec": "lower rec.output_gain or the speed-loop rates, raise rec.target_damping, try "
    "another rec.ltr_q (or 'auto'), or add rec.dc_block",
    "notch": "lower notch.frequency (under-estimate the resonance), raise "
    "notch.denominator_damping, or lower the speed-loop rates",
}


def design_drive(
    drive: Drive,
    robustness_points: int = 9,
    draws: int | None = None,
    seed: int | None = None,
    variance: float | None = None,
    measured: tuple[tuple[str, float, float], ...] = (),
    chart_stability: str = "continuous",
) -> Design:
    """Design the REC and notch of ``drive`` and vet them; see the module docstring.

    Parameters
    ----------
    drive : Drive
        The validated drive.
    robustness_points : int, optional
        Grid points per parameter of the robustness sweep.
    draws : int, optional
        Monte-Carlo draws of the control chart (None: ``[chart] draws``, else 500).
    seed : int, optional
        Seed of the control chart's draws (the same seed gives the same chart).
    variance : float, optional
        Relative variance of the drawn parameters.
    measured : tuple of (str, float, float), optional
        Measured points to plot on the control chart.
    chart_stability : str, optional
        How the chart's draws are checked for stability: "continuous" (here,
        exact delay) or "sampled" (left to :func:`recgen.vetting.vet_what_runs`,
        which samples each draw's loop with the stored sections; the pipeline's
        way).

    Returns
    -------
    Design
        Both filters, the vetted loops, robustness, warnings and ``failures``
        (empty when the design passes its own checks).

    Raises
    ------
    DesignError
        When the REC or the notch cannot be designed at all (e.g. an
        unreachable damping target); checks that fail are in ``failures``.
    """
    rec = design_rec_as_configured(drive)
    notch = design_notch(drive)
    loops = vet_drive(drive, rec.filter, rec.derate_inner, notch.filter)
    vetting = vet_multimass(drive, rec.filter, rec.derate_inner, notch.filter)
    failures, warnings = _own_checks(drive, rec, notch, loops, vetting)
    sensors = sensor_resolutions(drive, rec.filter)
    warnings = (*warnings, *sensor_warnings(sensors))
    robust = sweep_robustness(drive, rec.filter, rec.derate_inner, points=robustness_points)
    loci, torque = design_curves(drive, rec.filter, rec.derate_inner, notch.filter, loops)
    ch7 = chapter7_margins(drive, rec.filter)
    chart = _chart(drive, rec, notch, draws, seed, variance, measured, chart_stability)
    chart_failures, chart_warnings = chart_problems(chart)
    failures += tuple(chart_failures)
    warnings += tuple(chart_warnings)
    return Design(
        drive=drive,
        rec=rec,
        notch=notch,
        loops=loops,
        vetting=vetting,
        robustness=robust,
        warnings=warnings,
        failures=failures,
        loci=loci,
        torque=torque,
        chapter7=ch7,
        control_chart=chart,
        sensors=sensors,
        delay_budget=_delay_budget(drive),
    )


def _chart(
    drive: Drive,
    rec: RecDesign,
    notch: NotchDesign,
    draws: int | None,
    seed: int | None,
    variance: float | None,
    measured: tuple[tuple[str, float, float], ...],
    chart_stability: str,
) -> ControlChart:
    """The control chart; its draws checked here only when ``chart_stability`` says so."""
    if chart_stability not in ("continuous", "sampled"):
        raise ValueError(f"chart_stability must be continuous or sampled, not {chart_stability!r}")
    return control_chart(
        drive,
        rec.filter,
        notch.filter,
        rec.derate_inner,
        draws,
        seed,
        variance,
        measured=measured,
        check=chart_stability == "continuous",
    )


def _own_checks(
    drive: Drive,
    rec: RecDesign,
    notch: NotchDesign,
    loops: tuple[LoopResult, ...],
    vetting: tuple[LoopResult, ...],
) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The design's own checks as (failures, warnings), in the order the summary shows them."""
    bare = _bare_failures((*loops, *vetting))
    design_failures, design_warnings = _design_plant_problems(loops, bare)
    fuller_failures, fuller_warnings = _fuller_plant_problems(vetting, bare)
    failures = (
        *nyquist_problems(rec.filter, "REC"),
        *nyquist_problems(notch.filter, "notch"),
        *design_failures,
        *fuller_failures,
    )
    warnings = (
        *rec.warnings,
        *notch.warnings,
        *design_warnings,
        *fuller_warnings,
        *_damping_warnings(loops, drive.rec.damping_floor),
    )
    return failures, warnings


_LoopKey = tuple[str, float, float]  # plant, inner and outer rate


def _bare_failures(results: tuple[LoopResult, ...]) -> set[_LoopKey]:
    """Where the uncompensated loop fails too: the filter there did not make it worse."""
    return {
        (r.plant, r.inner_rad_s, r.outer_rad_s)
        for r in results
        if r.compensation == "none" and _loop_problem(r) is not None
    }


def _compensated_problem(r: LoopResult, bare: set[_LoopKey]) -> str | None:
    """The problem of a compensated loop (None for none: a finding), noting a failing bare loop."""
    problem = _loop_problem(r)
    if problem is None or r.compensation == "none":
        return None
    if (r.plant, r.inner_rad_s, r.outer_rad_s) in bare:
        problem += " (so is the uncompensated loop)"
    return problem


def _design_plant_problems(
    loops: tuple[LoopResult, ...], bare: set[_LoopKey]
) -> tuple[list[str], list[str]]:
    """Design plant: failures at the configured rates (with a hint), warnings at the others."""
    failures: list[str] = []
    warnings: list[str] = []
    for r in loops:
        problem = _compensated_problem(r, bare)
        if problem is None:
            continue
        if r.configured:
            failures.append(_loop_failure(f"{problem}: {_HINT[r.compensation]}", r))
        else:
            warnings.append(problem)
    return failures, warnings


def _fuller_plant_problems(
    vetting: tuple[LoopResult, ...], bare: set[_LoopKey]
) -> tuple[list[str], list[str]]:
    """Fuller plants: a higher mode made unstable fails; a load inertia off nominal warns."""
    failures: list[str] = []
    warnings: list[str] = []
    for r in vetting:
        problem = _compensated_problem(r, bare)
        if problem is None:
            continue
        if r.plant == "multi-mass":
            failures.append(_loop_failure(f"{problem} (a higher mode): {_HINT[r.compensation]}", r))
        else:
            warnings.append(problem)
    return failures, warnings


def least_damping(poles: Iterable[complex]) -> float | None:
    """Smallest damping ratio ``-Re p / |p|`` over ``poles`` (negative: unstable), None if none."""
    z = [-p.real / abs(p) for p in poles if abs(p) > 0.0]
    return min(z) if z else None


def _loop_failure(text: str, r: LoopResult) -> Failure:
    """A failing loop's sentence with its figure (least damping of its poles) and subject."""
    z = least_damping(r.closed_loop_poles)
    return Failure(
        text,
        kind="loop",
        figure=None if z is None else Figure("least damping of the closed-loop poles", z, 0.0),
        subject={"compensation": r.compensation, "plant": r.plant},
    )


def _damping_warnings(loops: tuple[LoopResult, ...], floor: float) -> list[str]:
    """Compensated loops at the configured rates whose least resonant damping is under floor."""
    out = []
    for r in loops:
        z = r.min_resonant_damping
        if r.compensation != "none" and r.configured and z is not None:
            if 0.0 < z < floor:
                out.append(
                    f"{r.compensation} loop at {r.inner_rad_s:g}/{r.outer_rad_s:g} rad/s: "
                    f"least resonant damping {z:.3f} is under rec.damping_floor {floor:g}"
                )
    return out
