"""The cost-first plan: the output gain folded into the last section, every section plain.

recgen's default plans keep a memoryless output stage (the gain ``G`` after
the L1-scaled sections) and buy accuracy with residue feedback. The
cost-first plan spends nothing on accuracy beyond what CMSIS-DSP's
``arm_biquad_cascade_df1_q31`` does and does it in fewer instructions:

* the output gain is folded into the last section's numerator (its words
  re-chosen for the whole cascade's response, the gain word held at exactly
  1: ``G = 2**30`` in Q1.30), so the last section's output *is* the output
  word (q31) or is rounded once more to 16 bits (q15), and only that
  section saturates (the earlier ones keep their overflow proof);
* every section is ``plain`` (no residue feedback, nothing carried);
* the block loop ``_process`` runs section by section over the block (the
  CMSIS-DSP stage loop): on a core with the DSP extension each section's
  loop is Thumb-2 assembly (:mod:`recgen.codegen.fastasm`) with its state
  and coefficients in registers; elsewhere the portable C of every other
  plan. Both compute exactly the words of the ordinary DF1 arithmetic of
  docs/arithmetic.md with these words, so the reference model and the
  overflow proof are those of any plan.

A plan is a tuple of per-section treatments; this one is ``("fold",) * n``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from recgen.core.errors import DesignError
from recgen.fixedpoint.formats import (
    _INT32_MAX,
    _SUM_LIMIT,
    MAX_HEADROOM,
    UNIT_GAIN,
    Implementation,
    SectionImpl,
    choose_shift,
    design_parts,
)
from recgen.fixedpoint.inrange import saturation_proof
from recgen.fixedpoint.quantize import check_quantised, pole_margins_ok
from recgen.fixedpoint.realise import _pole_radius
from recgen.fixedpoint.wordopt import (
    RIDGE_STEPS,
    _closest_steps,
    _design_response,
    _rows,
    _ties,
    response_error,
)

__all__ = ["cost_first", "fold_output_gain"]


def cost_first(impl: Implementation) -> Implementation:
    """The cost-first plan of fixed-point ``impl`` (see module).

    q31 folds the gain as it is (``k = 0``: the last section's word is the
    output word, its rounding one output LSB). q15 takes the smallest
    headroom ``k`` with which the overflow proof covers every section, so no
    section keeps a saturation test (16 guard bits make the ``2**k`` coarser
    last section cost nothing measurable); without such a ``k``, ``k = 0``.
    """
    if impl.word_bits == 32:  # the output word is the int32 word: no headroom to take
        return fold_output_gain(impl, 0)
    for k in range(MAX_HEADROOM + 1):
        try:
            out = fold_output_gain(impl, k)
        except DesignError:
            continue
        if all(saturation_proof(out).sections):
            return out
    return fold_output_gain(impl, 0)


def _words_ok(w: np.ndarray) -> bool:
    return bool(np.max(np.abs(w)) <= _INT32_MAX and np.sum(np.abs(w)) <= _SUM_LIMIT)


def _folded_words(rows: np.ndarray, shifts: list[int], headroom_bits: int) -> list[np.ndarray]:
    """Words of ``rows`` (gain folded in): response-optimised with the gain fixed, else rounded."""
    rounded = [
        np.round(np.r_[r[:3], r[4:]] * 2.0 ** (31 - s)) for r, s in zip(rows, shifts, strict=True)
    ]
    radius = max(_pole_radius(r[4], r[5]) for r in rows)
    if radius >= 1.0:
        return rounded
    h_design = _design_response(rows, 2.0**headroom_bits, radius)
    steps = [np.full(5, 2.0 ** -(31 - s)) for s in shifts]
    structure = [_ties(w) for w in rounded]
    found = _closest_steps(
        _rows(rounded, shifts), 2.0**headroom_bits, steps, structure, h_design, None, RIDGE_STEPS
    )
    new = [w.copy() for w in rounded]
    for i, j, dd in found:
        new[i][j] += dd
        for jj, (src, sgn) in structure[i][1].items():
            if src == j:
                new[i][jj] += sgn * dd
    gw, sg = UNIT_GAIN[0], UNIT_GAIN[1] + headroom_bits
    better = response_error(new, shifts, gw, sg, h_design) < response_error(
        rounded, shifts, gw, sg, h_design
    )
    if better and all(_words_ok(w) for w in new) and pole_margins_ok(rows, new, shifts):
        return new
    return rounded


def fold_output_gain(impl: Implementation, headroom_bits: int = 0) -> Implementation:
    """The cost-first plan of fixed-point ``impl``: same design, gain folded, every section plain.

    The earlier sections keep their design and Q formats; the last section's
    design numerator is multiplied by the design output gain over ``2**headroom_bits``,
    its shift chosen again (:func:`~recgen.fixedpoint.formats.choose_shift`), and
    the words of the whole cascade chosen jointly for the closest response with
    the gain held at exactly ``2**headroom_bits``.
    """
    if not impl.is_fixed:
        raise ValueError(f"fold_output_gain: {impl.variant} is not a fixed-point variant")
    rows = np.array([[*s.design_b, 1.0, *s.design_a] for s in impl.sections], dtype=float)
    rows[-1, :3] *= impl.design_output_gain / 2.0**headroom_bits
    shifts = [s.shift for s in impl.sections[:-1]]
    shifts.append(choose_shift(np.r_[rows[-1, :3], rows[-1, 4:]]))
    words = _folded_words(rows, shifts, headroom_bits)
    secs = []
    for row, w, s in zip(rows, words, shifts, strict=True):
        bw = tuple(int(v) for v in w[:3])
        aw = tuple(int(v) for v in w[3:])
        dc = sum(bw) / (2.0 ** (31 - s) + sum(aw))
        secs.append(SectionImpl(bw, aw, s, dc, *design_parts(row)))
    gw, sg = UNIT_GAIN[0], UNIT_GAIN[1] + headroom_bits
    out = replace(
        impl,
        sections=tuple(secs),
        output_gain=gw,
        output_shift=sg,
        design_output_gain=2.0**headroom_bits,
        output_residue=False,
    )

    check_quantised(out)
    return out
