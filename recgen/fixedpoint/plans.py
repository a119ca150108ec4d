"""Precision plans of a fixed-point filter: residue handling per section, error predicted.

A plan gives each section one of three treatments of its output rounding:

``plain``
    rounded, the error recirculates through the section's ``1/A(z)``;
``feedback``
    residue feedback (the recursion runs on the 63-bit value), the error
    reaches the output once, without ``1/A``;
``carry``
    feedback, and the residue is also carried on into the next section
    (or the output stage after the last one), so the section's rounding does
    not reach the output at all. The taker of a carry has feedback itself
    (the C carries the residue into a residue-feedback helper).

:func:`predicted_rms_lsb` predicts the output RMS error of a plan in output
LSB from :func:`~recgen.fixedpoint.realise.noise_plan` (each rounding a
uniform error of variance 1/12 LSB^2, through the rest of the chain) plus the
output rounding's own 1/12; coefficient quantisation is not in it (it is the
same for every plan). :func:`all_plans` lists every realisable plan with its
Implementation; every plan has the same words, so the exact-arithmetic
contract and the overflow proof (:func:`~recgen.fixedpoint.bounds.analyse_bounds`)
hold for each, and the reference model simulates each one bit for bit.
recgen's default plan is the one :func:`~recgen.fixedpoint.realise.implement`
picks (treatments that save at least ``FEEDBACK_PAYOFF``).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray
from scipy import signal

from recgen.core.errors import DesignError
from recgen.fixedpoint.costfirst import cost_first
from recgen.fixedpoint.formats import FOLD, Implementation, is_folded
from recgen.fixedpoint.realise import _with_feedback, noise_plan  # the rule implement() applies
from recgen.fixedpoint.reference import simulate

__all__ = [
    "TREATMENTS",
    "all_plans",
    "bench_input",
    "default_plan",
    "dial_plans",
    "measured_rms_lsb",
    "plan_of",
    "predicted_rms_lsb",
    "rms_error",
    "with_plan",
    "BENCH_HEADROOM",
]

TREATMENTS = ("plain", "feedback", "carry")
#: the benchmark input's float64 output peak, as a fraction of the output limit
BENCH_HEADROOM = 0.9


def plan_of(impl: Implementation) -> tuple[str, ...]:
    """The treatment of each section of ``impl`` (``fold`` throughout: the cost-first plan)."""
    if is_folded(impl):
        return (FOLD,) * len(impl.sections)
    out = []
    for i, sec in enumerate(impl.sections):
        carried = (
            impl.sections[i + 1].input_residue
            if i + 1 < len(impl.sections)
            else impl.output_residue
        )
        out.append("carry" if carried else "feedback" if sec.feedback else "plain")
    return tuple(out)


def default_plan(impl: Implementation) -> tuple[str, ...]:
    """recgen's default plan for ``impl``'s words, whatever plan ``impl`` itself has."""
    return plan_of(_with_feedback(impl))


def with_plan(impl: Implementation, plan: tuple[str, ...]) -> Implementation:
    """``impl`` with the treatments of ``plan`` (same words); ValueError if not realisable."""
    if len(plan) != len(impl.sections) or any(t not in TREATMENTS for t in plan):
        raise ValueError(f"plan {plan!r}: one of {TREATMENTS} per section")
    secs = []
    for i, (sec, t) in enumerate(zip(impl.sections, plan, strict=True)):
        takes = i > 0 and plan[i - 1] == "carry"
        if takes and t == "plain":
            raise ValueError(f"plan {plan!r}: section {i} takes a residue, so needs feedback")
        secs.append(replace(sec, feedback=t != "plain" or takes, input_residue=takes))
    return replace(impl, sections=tuple(secs), output_residue=plan[-1] == "carry")


def predicted_rms_lsb(impl: Implementation, plan: tuple[str, ...] | None = None) -> float:
    """Predicted output RMS rounding error (output LSB) of ``impl`` under ``plan`` (its own)."""
    plan = plan_of(impl) if plan is None else plan
    var = 1.0 / 12.0
    for t, (plain, wide, gone) in zip(plan, noise_plan(impl), strict=True):
        var += {"plain": plain, "fold": plain, "feedback": wide, "carry": gone}[t]
    return math.sqrt(var)


def all_plans(impl: Implementation) -> list[tuple[tuple[str, ...], Implementation]]:
    """Every realisable plan of fixed-point ``impl`` with its Implementation, in a fixed order."""
    out = []
    for plan in itertools.product(TREATMENTS, repeat=len(impl.sections)):
        try:
            out.append((plan, with_plan(impl, plan)))
        except ValueError:
            continue
    return out


def dial_plans(impl: Implementation) -> list[tuple[tuple[str, ...], Implementation]]:
    """What the dial chooses from: :func:`all_plans` and the cost-first plan.

    The cost-first plan (:mod:`recgen.fixedpoint.costfirst`) has its own words
    (the output gain folded into the last section), so it is not one of the
    treatments of ``impl``'s words; it is left out where it cannot be made (a
    quantised pole that fails the margin rule) and for a filter already folded.
    """
    out = all_plans(impl)
    if impl.is_fixed and not is_folded(impl):
        try:
            out.append(((FOLD,) * len(impl.sections), cost_first(impl)))
        except DesignError:
            pass
    return out


def measured_rms_lsb(impl: Implementation, n: int = 12000, seed: int = 20010615) -> float:
    """RMS error (output LSB) of the exact model against float64 sosfilt of the design.

    Input: fixed-seed white noise scaled so the float64 output peaks at 90 %
    of the output limit (full scale, or the clamp where lower), the input of
    benchmarks/bench_cmsis.py, so the figures compare with CMSIS-DSP's there.
    """
    x = bench_input(impl, n, seed)
    return rms_error(impl, x, simulate(impl, x)) / impl.lsb_pu


def bench_input(impl: Implementation, n: int = 12000, seed: int = 20010615) -> np.ndarray:
    """Fixed-seed white noise in input words; the float64 output peaks at 90 % of its limit."""
    rng = np.random.default_rng(seed)
    u = rng.uniform(-1.0, 1.0, n) * impl.input_full_scale
    peak = np.max(np.abs(signal.sosfilt(impl.design_sos(), u)))
    clamp = impl.output_clamp
    limit = impl.output_full_scale if clamp is None else min(impl.output_full_scale, clamp)
    return impl.to_word(u * min(1.0, BENCH_HEADROOM * limit / peak))


def rms_error(
    impl: Implementation,
    x_words: np.ndarray,
    y_words: np.ndarray,
    sos: NDArray[np.float64] | None = None,
) -> float:
    """RMS (pu) of output words ``y_words`` against float64 sosfilt of the design on ``x_words``.

    ``sos``: sections to evaluate in float64 instead of taking ``y_words`` (e.g. the
    stored coefficients, for the coefficient-quantisation part alone).
    """
    x_pu = impl.input_from_word(x_words)
    ref = signal.sosfilt(impl.design_sos(), x_pu)
    y = signal.sosfilt(sos, x_pu) if sos is not None else impl.from_word(np.asarray(y_words))
    return float(np.sqrt(np.mean((y - ref) ** 2)))
