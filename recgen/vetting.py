"""Vet what runs: every design-plant loop closed around each variant's stored filter.

A stage of its own after quantisation (it needs each variant's stored
coefficients, so it sits above :mod:`recgen.fixedpoint` and under
:mod:`recgen.pipeline`, which calls it, not inside the continuous design);
:func:`vet_what_runs` adds its results to a :class:`recgen.design.Design`.

For each entry of ``Design.loops`` (compensation x speed-loop rates) this
closes the sampled loop of :mod:`recgen.design.sampled` once per variant
(``f64``, ``f32``, ``q31``, ``q15``), the filter's stored coefficients coming
from the pipeline's own stages (:func:`recgen.pipeline.make_build` passes
its Implementations in), so what is vetted is what is emitted. A multi-mass
drive's loops are sampled on its full chain (the plant it has and ``recgen
simulate`` runs), not on the two-inertia equivalent its REC is designed on;
the continuous reference is then the chain's continuous loop
(:attr:`SampledSet.continuous`).
Beside them, two references at the same break point: the continuous loop
(Pade poles of the continuous vetting, exact-delay margins) and the
unquantised discrete design.

The build fails (a ``Design.failures`` sentence) when a configured REC or
notch loop passes in continuous time (stable with the exact delay, least
resonant damping at or above ``rec.damping_floor``) but a variant's sampled
loop is unstable or misses the floor.

A control chart left unchecked by the design (``chart_stability="sampled"``)
is checked here, each draw's loop sampled with the f64 sections as stored
(:func:`recgen.design.control_chart.check_stability`); its failures and
findings join the design's.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from recgen.core.advice import Failure, Figure
from recgen.core.drive import Drive
from recgen.core.errors import DesignError
from recgen.core.filters import ContinuousFilter
from recgen.core.names import VARIANTS
from recgen.design import Design
from recgen.design.control_chart import (
    ChartSampling,
    ControlChart,
    chart_problems,
    check_stability,
    speed_loop_period,
)
from recgen.design.delay_budget import delay_budget, loop_regulator, plant_regulator
from recgen.design.loop_plant import Plant, plant_model
from recgen.design.loop_vetting import LoopResult, regulator_rates, vet_loop
from recgen.design.sampled import SampledLoop, continuous_margins, sampled_loop
from recgen.models.multimass import modal_analysis
from recgen.models.speed_regulator import speed_gains

if TYPE_CHECKING:
    from recgen.core.drive import MultiMass, SpeedRegulator
    from recgen.fixedpoint.formats import Implementation

#: Sections in pu -> pu (one row per section), as a variant stores them.
Sections = npt.NDArray[np.float64]
#: {(role, variant): the pipeline's Implementation, or why it could not realise it}.
Implementations = Mapping[tuple[str, str], "Implementation | str | None"]
#: (role, variant or None for the unquantised design) -> stored sections, or why none.
StoredSections = Callable[[str, str | None], "Sections | str"]

__all__ = [
    "SampledSet",
    "vet_sampled",
    "sampled_failures",
    "sampled_warnings",
    "sampled_figure",
    "chart_sampling",
]


@dataclass(frozen=True)
class SampledSet:
    """One loop of ``Design.loops`` as sampled: per variant, the design, the continuous."""

    compensation: str
    inner_rad_s: float
    outer_rad_s: float
    configured: bool
    variants: dict[str, SampledLoop]
    discrete: SampledLoop  # the unquantised discrete design (bilinear sections)
    continuous_gain_margin_db: float | None
    continuous_phase_margin_deg: float | None
    errors: dict[str, str]  # variant -> why it could not be implemented
    #: the plant the loop is sampled on: the design plant, or the full multi-mass chain
    plant: str = "two-inertia"
    #: the continuous loop on that same plant (None: ``loop`` of Design.loops itself)
    continuous: LoopResult | None = None
    #: what the sampled plant is, for the reader ("8 inertias; ..."; "" for the design plant)
    plant_note: str = ""

    def continuous_loop(self, loop: LoopResult) -> LoopResult:
        """The continuous loop this sampled loop is compared with (the same plant)."""
        return loop if self.continuous is None else self.continuous

    def reference_dict(self, loop: LoopResult) -> dict[str, Any]:
        """``loops[].sampled_reference``: the continuous loop and the unquantised discrete.

        Both on the plant the loop is sampled on (``plant``): for a multi-mass drive the
        full chain, not ``loop``'s two-inertia equivalent.
        """
        loop = self.continuous_loop(loop)
        return {
            "plant": self.plant,
            "continuous": {
                "stable": bool(loop.stable and loop.stable_exact_delay),
                "closed_loop_poles": [[p.real, p.imag] for p in loop.closed_loop_poles],
                "min_resonant_damping": loop.min_resonant_damping,
                "gain_margin_db": self.continuous_gain_margin_db,
                "phase_margin_deg": self.continuous_phase_margin_deg,
            },
            "discrete": self.discrete.to_dict(),
            "errors": dict(self.errors),
        }

    def to_dict(self) -> dict[str, Any]:
        """``loops[].sampled``: keyed by variant."""
        return {v: s.to_dict() for v, s in self.variants.items()}


def _stored_sos(variant: str | None, impl: Implementation | str | None) -> Sections:
    """pu -> pu sections as stored by ``variant`` (None: the unquantised design).

    ``impl``: the pipeline's own Implementation of ``variant`` (f64 for None),
    so the vetting samples the very coefficients the build emits; a string is
    why the pipeline could not realise it.
    """
    if isinstance(impl, str):
        raise DesignError(impl)
    if impl is None:
        raise DesignError(f"variant {variant or 'f64'} was not implemented in this build")
    return impl.design_sos() if variant is None else impl.quantised_sos()


@dataclass(frozen=True)
class _Sampling:
    """What every loop of one drive is sampled with: the plants, the rates, the filters."""

    drive: Drive
    plant: Plant  # the sampled plant: torque path + computation delay, the hold exact
    continuous_plant: Plant  # the continuous reference's plant, at the same break point
    note: str
    jt: float
    w0: float
    t_speed: float  # the one speed-loop rate simulate runs too
    t_notch: float  # the notch's own, on the regulator's held output
    t_rec: float
    regs: dict[tuple[float, float], SpeedRegulator]
    filters: dict[str, ContinuousFilter]
    sos: StoredSections


def _stored_sections(implementations: Implementations) -> StoredSections:
    """(role, variant) -> stored sections, each realised once; a string is why there are none."""
    sos_cache: dict[tuple[str, str | None], Sections | str] = {}

    def sos(role: str, variant: str | None) -> Sections | str:
        key = (role, variant)
        if key not in sos_cache:
            try:
                sos_cache[key] = _stored_sos(variant, implementations[(role, variant or "f64")])
            except DesignError as exc:
                sos_cache[key] = str(exc)
        return sos_cache[key]

    return sos


def _variant_loops(
    run: Callable[[str, Sections | None], SampledLoop],
    sos: StoredSections,
    comp: str,
    variants: tuple[str, ...],
) -> tuple[dict[str, SampledLoop], dict[str, str], SampledLoop]:
    """Per variant its sampled loop, why a variant has none, and the unquantised design's.

    Variants that store the same words share one sampled loop.
    """
    per: dict[str, SampledLoop] = {}
    errors: dict[str, str] = {}
    if comp == "none":
        bare = run("none", None)
        return {v: bare for v in variants}, errors, bare
    design_sos = sos(comp, None)
    if isinstance(design_sos, str):  # the unquantised design's sections could not be made
        raise DesignError(design_sos)
    design = run("design", design_sos)
    seen: dict[bytes, SampledLoop] = {}
    for v in variants:
        stored = sos(comp, v)
        if isinstance(stored, str):
            errors[v] = stored
            continue
        key = np.ascontiguousarray(stored).tobytes()
        if key not in seen:  # e.g. q15 keeps q31's coefficient words
            seen[key] = run(v, stored)
        per[v] = dataclasses.replace(seen[key], variant=v)
    return per, errors, design


def _sampled_set(s: _Sampling, loop: LoopResult, variants: tuple[str, ...]) -> SampledSet:
    """One entry of ``Design.loops`` sampled per variant, beside its continuous references."""
    reg = s.regs[(loop.inner_rad_s, loop.outer_rad_s)]
    gains = speed_gains(reg, s.jt, loop.inner_derate)
    band = (2.0 * reg.outer, 3.0 * s.w0)
    comp = loop.compensation

    def run(variant: str, stored: Sections | None) -> SampledLoop:
        return sampled_loop(
            variant,
            s.plant,
            gains,
            s.t_speed,
            band,
            rec_sos=stored if comp == "rec" else None,
            rec_period=s.t_rec,
            notch_sos=stored if comp == "notch" else None,
            notch_period=s.t_notch,
        )

    per, errors, design = _variant_loops(run, s.sos, comp, variants)
    filt = s.filters.get(comp)
    continuous = None
    if s.drive.multimass is not None:  # the continuous loop on the chain, for comparison
        continuous = vet_loop(
            s.continuous_plant,
            reg,
            s.jt,
            s.w0,
            comp,
            filt,
            loop.inner_derate,
            configured=loop.configured,
            responses=False,
        )
    gm, pm = continuous_margins(
        s.continuous_plant,
        gains,
        rec=filt if comp == "rec" else None,
        notch=filt if comp == "notch" else None,
    )
    return SampledSet(
        compensation=comp,
        inner_rad_s=loop.inner_rad_s,
        outer_rad_s=loop.outer_rad_s,
        configured=loop.configured,
        variants=per,
        discrete=design,
        continuous_gain_margin_db=gm,
        continuous_phase_margin_deg=pm,
        errors=errors,
        plant=s.plant.label,
        continuous=continuous,
        plant_note=s.note,
    )


def vet_sampled(
    drive: Drive,
    loops: tuple[LoopResult, ...],
    rec: ContinuousFilter,
    notch: ContinuousFilter,
    variants: tuple[str, ...] = VARIANTS,
    *,
    implementations: Implementations,
) -> tuple[SampledSet, ...]:
    """The sampled loops of every entry of ``loops`` (the design plant, vet_drive's order).

    ``implementations``: {(role, variant): Implementation or why not} from
    :func:`recgen.pipeline.make_build`, for every role and variant: what is
    vetted is what is emitted, never a second implementation.
    """
    # the plant delay (torque path + computation), the hold exact in the sampled loop; the
    # continuous reference at the same break point closes through the continuous loops' delay.
    # A multi-mass drive is sampled on its full chain (what it has, and what simulate runs),
    # not on the two-inertia equivalent the REC is designed on.
    mechanics = drive.mechanics if drive.multimass is None else drive.multimass
    note = "" if drive.multimass is None else _chain_note(drive.multimass)
    setup = _Sampling(
        drive=drive,
        plant=plant_model(mechanics, plant_regulator(drive)),
        continuous_plant=plant_model(mechanics, loop_regulator(drive)),
        note=note,
        jt=drive.mechanics.total_inertia,
        w0=drive.mechanics.resonance,
        t_speed=drive.speed_sample_time,
        t_notch=drive.notch.sample_time,
        t_rec=drive.rec.sample_time,
        regs={(r.inner, r.outer): r for r, _ in regulator_rates(drive.speed_regulator)},
        filters={"rec": rec, "notch": notch},
        sos=_stored_sections(implementations),
    )
    return tuple(_sampled_set(setup, loop, variants) for loop in loops)


def _chain_note(mm: MultiMass) -> str:
    """ "8 inertias; motor-visible modes beyond the first: 61.2, 145.0 Hz" of a chain."""
    modes = modal_analysis(mm)
    # the first visible mode is the one the equivalent two-inertia model matches
    others = [f"{modes.frequencies_hz[i]:.1f}" for i in modes.visible_modes][1:]
    return (
        f"{len(mm.inertias)} inertias; motor-visible modes beyond the first: "
        f"{', '.join(others) or 'none'} Hz"
    )


def _on_plant(s: SampledSet) -> str:
    """`` on the multi-mass plant`` when the loop is sampled on another plant than the design's."""
    return "" if s.continuous is None else f" on the {s.plant} plant"


def _passes(stable: bool, damping: float | None, floor: float) -> bool:
    return stable and (damping is None or damping >= floor)


def _delay_advice_text(loop: LoopResult) -> str:
    """The delay part of a sampled REC failure's fix: over-estimate the design delay.

    Which value helps is tried on the drive file by :mod:`recgen.stages.advise` (its
    ``rec.design_delay`` candidate), not guessed here; raising ``torque_regulator.delay``
    instead would raise the vetted plant's delay too.
    """
    return (
        ", design for more delay than the budget (rec.design_delay; the vetted plant stays "
        'as it is), or design on the sampled plant (rec.design = "discrete")'
    )


#: The figure a sampled failure is judged by (stable: least resonant damping; else negative).
SAMPLED_FIGURE = "least sampled resonant damping"


def sampled_figure(r: SampledLoop) -> float:
    """A sampled loop's damping figure: its least resonant damping when stable, else below 0.

    Unstable: the least damping of its s-plane poles (negative), or ``-log`` of the spectral
    radius when no pole is reported, so a fix that moves it toward stability scores better.
    """
    if r.stable and r.min_resonant_damping is not None:
        return r.min_resonant_damping
    z = [-p.real / abs(p) for p in r.closed_loop_poles if abs(p) > 0.0]
    if r.stable:
        return min(z) if z else 1.0
    return min(z) if z else -math.log(max(r.spectral_radius, 1.0 + 1e-12))


def _failure(text: str, loop: LoopResult, s: SampledSet, names: list[str], floor: float) -> Failure:
    """A sampled miss as a :class:`Failure`: its figure the worst of the variants named."""
    worst = min(sampled_figure(s.variants[v]) for v in names)
    return Failure(
        text,
        kind="sampled",
        figure=Figure(SAMPLED_FIGURE, worst, floor),
        subject={"compensation": loop.compensation, "variants": list(names)},
    )


def _sampled_misses(s: SampledSet, floor: float) -> dict[tuple[str, float, bool], list[str]]:
    """Variants whose sampled loop is unstable or under the floor, grouped by what they show.

    Keys: (the sentence's verb phrase, frame period, unstable).
    """
    bad: dict[tuple[str, float, bool], list[str]] = {}
    for v, r in s.variants.items():
        if _passes(r.stable, r.min_resonant_damping, floor):
            continue
        how = (
            f"is unstable (spectral radius {r.spectral_radius:.4f})"
            if not r.stable
            else f"has least resonant damping {r.min_resonant_damping:.3f}, under "
            f"rec.damping_floor {floor:g}"
        )
        bad.setdefault((how, r.frame_period_s, not r.stable), []).append(v)
    return bad


def _sampled_sentences(
    loops: tuple[LoopResult, ...],
    sampled: tuple[SampledSet, ...],
    floor: float,
    drive: Drive | None,
    continuous_passes: bool,
) -> list[str]:
    """Sampled misses of configured REC/notch loops whose continuous loop passes or not.

    ``continuous_passes`` True: every miss (failures); False: the continuous loop is
    stable but already under the floor, and only the sampled damping misses are told
    (warnings; an unstable sampled loop is a failure either way).
    """
    out = []
    for loop, s in zip(loops, sampled, strict=True):
        if loop.compensation == "none" or not loop.configured:
            continue
        same = s.continuous_loop(loop)  # the continuous loop on the sampled plant
        z_c = same.min_resonant_damping
        stable_c = same.stable and same.stable_exact_delay
        if not stable_c:
            continue  # a failure of the continuous vetting already
        if _passes(stable_c, z_c, floor) != continuous_passes:
            continue
        bad = _sampled_misses(s, floor)
        if not continuous_passes:
            bad = {k: v for k, v in bad.items() if not k[2]}
        cont = "no resonant pair" if z_c is None else f"least damping {z_c:.3f}"
        delay_fix = _delay_advice_text(loop) if bad and loop.compensation == "rec" else ""
        for (how, frame, _), names in bad.items():
            which = names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]
            side = (
                f"although the continuous loop passes ({cont})"
                if continuous_passes
                else f"as the continuous loop does ({cont})"
            )
            text = (
                f"{loop.compensation} loop at {loop.inner_rad_s:g}/{loop.outer_rad_s:g} rad/s"
                f"{_on_plant(s)} sampled with the {which} coefficients as stored (frame "
                f"{frame:g} s) "
                f"{how}, {side}: shorten the sample time or lower the speed-loop "
                f"rates{delay_fix}"
            )
            out.append(_failure(text, loop, s, names, floor) if continuous_passes else text)
    return out


def sampled_failures(
    loops: tuple[LoopResult, ...],
    sampled: tuple[SampledSet, ...],
    floor: float,
    drive: Drive | None = None,
) -> list[str]:
    """Sentences for configured REC/notch loops that pass continuous but not as sampled.

    Also a sampled loop that is unstable where the continuous one is stable but under
    the floor. Each is a :class:`recgen.core.advice.Failure` (its figure the worst variant's
    sampled damping) whose fixes :mod:`recgen.stages.advise` tries on the drive file.
    """
    out = _sampled_sentences(loops, sampled, floor, drive, continuous_passes=True)
    for loop, s in zip(loops, sampled, strict=True):  # unstable as it runs: never a warning
        if loop.compensation == "none" or not loop.configured:
            continue
        same = s.continuous_loop(loop)
        stable_c = same.stable and same.stable_exact_delay
        if stable_c and not _passes(stable_c, same.min_resonant_damping, floor):
            for (how, frame, unstable), names in _sampled_misses(s, floor).items():
                if unstable:
                    text = (
                        f"{loop.compensation} loop at {loop.inner_rad_s:g}/"
                        f"{loop.outer_rad_s:g} rad/s{_on_plant(s)} sampled with the "
                        f"{', '.join(names)} "
                        f"coefficients as stored (frame {frame:g} s) {how}, although the "
                        "continuous loop is stable: shorten the sample time or lower the "
                        "speed-loop rates"
                    )
                    out.append(_failure(text, loop, s, names, floor))
    return out


def sampled_warnings(
    loops: tuple[LoopResult, ...],
    sampled: tuple[SampledSet, ...],
    floor: float,
    drive: Drive | None = None,
) -> list[str]:
    """Configured loops under the floor in continuous time that are under it as sampled too.

    The figure that runs (the sampled one) is told beside the continuous one, with the
    delay fix for a REC loop.
    """
    return _sampled_sentences(loops, sampled, floor, drive, continuous_passes=False)


def _below_floor(
    loops: tuple[LoopResult, ...], sampled: tuple[SampledSet, ...], floor: float
) -> frozenset[str]:
    """Compensations whose configured loop misses the floor at nominal (continuous or sampled).

    Their chart instability is a finding, not a second failure (:func:`chart_problems`).
    """
    out = set()
    for loop, s in zip(loops, sampled, strict=True):
        if loop.compensation == "none" or not loop.configured:
            continue
        z = loop.min_resonant_damping
        z_same = s.continuous_loop(loop).min_resonant_damping
        if any(x is not None and x < floor for x in (z, z_same)) or _sampled_misses(s, floor):
            out.add(loop.compensation)
    return frozenset(out)


def vet_what_runs(design: Design, implementations: Implementations) -> Design:
    """``design`` with its loops sampled per variant and any sampled failure added.

    A configured loop that passes in continuous time but whose sampled,
    quantised loop is unstable or under ``rec.damping_floor`` for some variant
    becomes a failure sentence (exit 1); a variant that could not be sampled
    becomes a warning. ``implementations``: the pipeline's own (see
    :func:`vet_sampled`).
    """
    drive = design.drive
    sampled = vet_sampled(
        drive, design.loops, design.rec.filter, design.notch.filter, implementations=implementations
    )
    floor = drive.rec.damping_floor
    failures = design.failures + tuple(sampled_failures(design.loops, sampled, floor, drive=drive))
    warnings = design.warnings + tuple(sampled_warnings(design.loops, sampled, floor, drive))
    warnings += tuple(
        f"{s.compensation} loop, {v}: not sampled ({why})"
        for s in sampled
        for v, why in s.errors.items()
    )
    chart = design.control_chart
    if chart is not None and chart.stability is None:
        chart, note = _checked_chart(drive, chart, implementations)
        chart_failures, chart_warnings = chart_problems(
            chart, _below_floor(design.loops, sampled, drive.rec.damping_floor)
        )
        failures += tuple(chart_failures)
        warnings += tuple(chart_warnings) + ((note,) if note else ())
    return dataclasses.replace(
        design, sampled=sampled, failures=failures, warnings=warnings, control_chart=chart
    )


def _checked_chart(
    drive: Drive, chart: ControlChart, implementations: Implementations
) -> tuple[ControlChart, str | None]:
    """The chart with each draw sampled with the f64 sections as stored (and a note if not)."""
    rec, notch = (implementations.get((role, "f64")) for role in ("rec", "notch"))
    if isinstance(rec, str) or rec is None or isinstance(notch, str) or notch is None:
        why = "; ".join(str(v) for v in (rec, notch) if v is None or isinstance(v, str))
        note = (
            "control chart: checked on the continuous loops with the exact delay, not sampled "
            f"(the f64 sections could not be realised: {why})"
        )
        return check_stability(chart), note
    return check_stability(chart, chart_sampling(drive, rec, notch)), None


def chart_sampling(drive: Drive, rec: Implementation, notch: Implementation) -> ChartSampling:
    """How the build samples each control-chart draw: the REC's and the notch's f64 sections
    as stored, each at its own rate, the speed loop at its rate, the REC's hold taken out of
    the continuous loops' delay (the draws carry it)."""
    return ChartSampling(
        rec_sos=rec.quantised_sos(),
        notch_sos=notch.quantised_sos(),
        rec_period=drive.rec.sample_time,
        speed_period=speed_loop_period(drive),
        notch_period=drive.notch.sample_time,
        hold_s=delay_budget(drive).hold_s,
    )
