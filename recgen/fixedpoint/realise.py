"""Realise a cascade in a number format: :func:`implement` -> :class:`Implementation`.

:mod:`recgen.fixedpoint.formats` says what the formats are (the frozen
Implementation, the Q-format rules); this module makes one: per-unit scaling,
Q formats per section, response-optimised integer and float32 words
(:mod:`recgen.fixedpoint.wordopt`), residue feedback where it pays
(:func:`noise_plan`), and the quantised-pole check
(:mod:`recgen.fixedpoint.quantize`). Kept apart from the formats so that the
checks can read an Implementation without importing what builds it.
"""

from __future__ import annotations

import math
from dataclasses import replace
from types import EllipsisType

import numpy as np
from scipy import signal

from recgen.core.errors import DesignError, InputError
from recgen.core.formats import format_of
from recgen.core.names import VARIANTS
from recgen.discrete.sos import SosCascade, impulse_length
from recgen.fixedpoint.formats import (
    _INT32_MAX,
    _SUM_LIMIT,
    FEEDBACK_PAYOFF,
    Implementation,
    SectionImpl,
    choose_shift,
    design_parts,
    fit_numerator,
)
from recgen.fixedpoint.quantize import check_quantised, pole_margins_ok
from recgen.fixedpoint.wordopt import optimise_float32_words, optimise_words

__all__ = ["implement", "noise_plan"]


def _float_dc_gain(b: np.ndarray, a: np.ndarray) -> float:
    den = 1.0 + a[0] + a[1]
    if den == 0.0:  # a pole at z = 1 has no steady state; the pole check refuses it
        return math.inf
    return float((b[0] + b[1] + b[2]) / den)


def _pole_at_one(cascade: SosCascade, variant: str, index: int) -> DesignError:
    """A section whose stored denominator sums to zero: a pole rounded onto z = 1.

    Its poles sit closer to z = 1 than the words resolve (w T of a few 1e-6 at 32
    bits), so the stored filter is an integrator, not the design.
    """
    t = cascade.sample_time
    role = cascade.role
    return DesignError(
        f"{role} [{variant}] section {index}: its poles round onto z = 1 in the stored "
        f"words (the section's frequency times {role}.sample_time {t:g} s is too small for "
        f"the coefficient words to resolve): lengthen {role}.sample_time, raise the filter's "
        "frequency, or use f64",
    )


def implement(
    cascade: SosCascade,
    variant: str,
    input_full_scale: float | None = None,
    output_full_scale: float | None = None,
    output_clamp: float | None | EllipsisType = ...,
) -> Implementation:
    """Quantise ``cascade`` for ``variant`` (f64, f32, q31, q15) and check the poles.

    Parameters
    ----------
    cascade : SosCascade
        The scaled second-order sections.
    variant : str
        ``"f64"``, ``"f32"``, ``"q31"`` or ``"q15"``.
    input_full_scale, output_full_scale : float, optional
        Per-unit values of a full-scale word; default the cascade's.
    output_clamp : float or None, optional
        Output limit in pu; default the cascade's, None for no clamp.

    Returns
    -------
    Implementation
        The stored words, their formats and shifts, and the arithmetic plan.

    Raises
    ------
    DesignError
        When a quantised pole would not stay inside the unit circle with
        margin (see :mod:`recgen.fixedpoint.quantize`).
    """
    if variant not in VARIANTS:
        raise InputError(f"variant = {variant!r}: expected one of {', '.join(VARIANTS)}")
    ifs = cascade.input_full_scale if input_full_scale is None else float(input_full_scale)
    ofs = cascade.output_full_scale if output_full_scale is None else float(output_full_scale)
    clamp = cascade.output_clamp if output_clamp is ... else output_clamp
    for name, v in (("input_full_scale", ifs), ("output_full_scale", ofs)):
        if not (math.isfinite(v) and v > 0.0):
            raise InputError(f"{name} = {v!r}: expected a positive number of pu")
    if clamp is not None and not (math.isfinite(clamp) and clamp > 0.0):
        raise InputError(f"output_clamp = {clamp!r}: expected a positive number of pu or none")
    fixed = format_of(variant).is_fixed
    rows = cascade.rows()
    g_out = cascade.output_gain(ifs, ofs)
    if not fixed:
        rows[0, :3] /= ifs  # per-unit input
        # per-unit output; floats need no scaling, so the gain joins the last numerator
        # (one coefficient and one product rounding fewer; the output stage multiplies by 1)
        rows[-1, :3] *= g_out * ofs
        g_out = 1.0
    gw: int | float
    if fixed:
        sections, g_out, sg, gw = _fixed_sections(cascade, variant, rows, g_out)
    else:
        sections, sg, gw = _float_sections(variant, rows, g_out)
    clamp_word = _clamp_word(clamp, variant, ofs)
    io = cascade.io
    if (ifs, ofs, clamp) != (io.input_full_scale, io.output_full_scale, io.output_clamp):
        io = replace(io, input_full_scale=ifs, output_full_scale=ofs, output_clamp=clamp)
    impl = Implementation(
        io=io,
        variant=variant,
        structure="df1" if fixed else "df2t",
        clamp_word=clamp_word,
        norm=cascade.norm,
        sections=tuple(sections),
        output_gain=gw,
        output_shift=sg,
        design_output_gain=float(g_out),
    )
    if fixed:
        impl = _with_feedback(impl)
    check_quantised(impl)
    return impl


def _fixed_sections(
    cascade: SosCascade, variant: str, rows: np.ndarray, g_out: float
) -> tuple[list[SectionImpl], float, int, int]:
    """(sections, output gain, its shift, its word): each numerator fitted to its word, the
    section's gain moved into the output stage; a pole stored at z = 1 is refused."""
    sections: list[SectionImpl] = []
    shifts = []
    for row in rows:
        k, sh = fit_numerator(row)
        row[:3] *= k  # the section's gain, moved into the output stage
        g_out /= k
        shifts.append(sh)
    sg = choose_shift(np.array([g_out]))
    words, gw = _fixed_words(rows, g_out, shifts, sg)
    for row, w, s in zip(rows, words, shifts, strict=True):
        scale = 2.0 ** (31 - s)
        bw = tuple(int(v) for v in w[:3])
        aw = tuple(int(v) for v in w[3:])
        if scale + sum(aw) == 0:
            raise _pole_at_one(cascade, variant, len(sections))
        dc = sum(bw) / (scale + sum(aw))  # DC gain of the stored section
        sections.append(SectionImpl(bw, aw, s, dc, *design_parts(row)))
    return sections, g_out, sg, gw


def _float_sections(
    variant: str, rows: np.ndarray, g_out: float
) -> tuple[list[SectionImpl], int, float]:
    """(sections, output shift 0, output gain word) of a float variant, in its own type."""
    sections: list[SectionImpl] = []
    t = np.dtype(format_of(variant).dtype).type
    single = t is np.float32
    stored = _float32_words(rows) if single else [np.r_[r[:3], r[4:]] for r in rows]
    for row, w in zip(rows, stored, strict=True):
        bw = tuple(float(v) for v in w[:3])
        aw = tuple(float(v) for v in w[3:])
        dc = float(t(_float_dc_gain(np.array(bw), np.array(aw))))  # of the stored words
        sections.append(SectionImpl(bw, aw, 0, dc, *design_parts(row)))
    sg = 0
    gw = float(t(g_out))
    return sections, sg, gw


def _clamp_word(clamp: float | None, variant: str, ofs: float) -> int | float | None:
    """The output limit as the variant stores it (a fixed word never beyond full scale)."""
    if clamp is None:
        return None
    fmt = format_of(variant)
    if fmt.word_bits is not None:
        return int(min(fmt.word_range[1], math.floor(clamp / ofs * fmt.code_scale)))
    return float(np.dtype(fmt.dtype).type(clamp))


def _pole_radius(a1: float, a2: float) -> float:
    """Largest |pole| of 1 + a1 z^-1 + a2 z^-2 (first order when a2 == 0)."""
    r = np.roots([1.0, a1, a2]) if a2 else np.roots([1.0, a1])
    return float(np.max(np.abs(r))) if r.size else 0.0


def _words_ok(w: np.ndarray) -> bool:
    """Every word in int32 and within the accumulator's sum limit."""
    return bool(np.max(np.abs(w)) <= _INT32_MAX and np.sum(np.abs(w)) <= _SUM_LIMIT)


def _fixed_words(
    rows: np.ndarray, g_out: float, shifts: list[int], sg: int
) -> tuple[list[np.ndarray], int]:
    """Integer words per section and the output gain word: response-optimised, else rounded."""
    rounded = [
        np.round(np.r_[r[:3], r[4:]] * 2.0 ** (31 - s)) for r, s in zip(rows, shifts, strict=True)
    ]
    g_rounded = int(np.round(g_out * 2.0 ** (31 - sg)))
    radius = max(_pole_radius(r[4], r[5]) for r in rows)
    if radius >= 1.0:
        return rounded, g_rounded
    words, gw = optimise_words(rows, g_out, shifts, sg, radius)
    if gw and abs(gw) <= _INT32_MAX and all(_words_ok(w) for w in words):
        if pole_margins_ok(rows, words, shifts):
            return words, int(gw)
    return rounded, g_rounded


def _float32_words(rows: np.ndarray) -> list[np.ndarray]:
    """float32 words per section: response-optimised (:mod:`.wordopt`), else nearest rounding.

    f64 keeps nearest rounding: its coefficient error (~1e-16 relative) is far
    below anything the optimisation could be worth.
    """
    rounded = [np.r_[r[:3], r[4:]].astype(np.float32).astype(float) for r in rows]
    radius = max(_pole_radius(r[4], r[5]) for r in rows)
    if radius >= 1.0:
        return rounded
    words = optimise_float32_words(rows, radius)
    if pole_margins_ok(rows, words, [31] * len(rows)):  # shift 31: the words are the values
        return words
    return rounded


def noise_plan(impl: Implementation) -> list[tuple[float, float, float]]:
    """Per section: output noise variance (output LSB^2) of its rounding: plain, feedback, carried.

    Round-off of a section passes through ``1/A(z)`` of that section (plain)
    or not at all (feedback), then every later section and the output gain;
    uniform rounding noise has variance 1/12 of an internal LSB squared. The
    third entry is what remains when the section's residue is carried on
    (into the next section's feed-forward terms, or the output stage after
    the last section): the carried value is the 63-bit recursion value, so
    only the carrier's own rounding of ``b r / 2**p`` (2**-q of an LSB)
    is left, counted here as zero.
    """
    g = impl.output_gain / 2.0 ** (31 - impl.output_shift) * 2.0 ** (impl.fixed_word_bits - 32)
    rows = [[*s.real_b(), 1.0, *s.real_a()] for s in impl.sections]
    radius = max(_pole_radius(*s.real_a()) for s in impl.sections)
    n = min(impulse_length(radius, 1e-12) * (len(rows) + 1), 2**18)
    delta = np.zeros(n)
    delta[0] = 1.0
    out = []
    for i, sec in enumerate(impl.sections):
        later = rows[i + 1 :]
        rest = (signal.sosfilt(later, delta) if later else delta) * g
        plain = signal.lfilter([1.0], [1.0, *sec.real_a()], rest)
        out.append((float(plain @ plain) / 12.0, float(rest @ rest) / 12.0, 0.0))
    return out


def _with_feedback(impl: Implementation) -> Implementation:
    """Switch on residue feedback and residue carrying per section where they pay.

    A section's residue is carried on (to the next section's ``input_residue``
    or the ``output_residue``) when its rounding costs at least
    :data:`FEEDBACK_PAYOFF` both plain and with feedback alone; carrying needs
    feedback in the section and in the one that takes the residue. Otherwise
    feedback alone is used where it saves at least the payoff.
    """
    plan = noise_plan(impl)
    carry = [
        plain >= FEEDBACK_PAYOFF and wide >= FEEDBACK_PAYOFF and plain - gone >= FEEDBACK_PAYOFF
        for plain, wide, gone in plan
    ]
    secs = []
    for i, (sec, (plain, wide, _)) in enumerate(zip(impl.sections, plan, strict=True)):
        takes = i > 0 and carry[i - 1]
        fbk = carry[i] or takes or plain - wide >= FEEDBACK_PAYOFF
        secs.append(replace(sec, feedback=bool(fbk), input_residue=bool(takes)))
    return replace(impl, sections=tuple(secs), output_residue=bool(carry[-1]))
