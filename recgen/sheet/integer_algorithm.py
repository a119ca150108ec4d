"""The exact integer algorithm a fixed-point variant's C runs, written out for the sheet.

The coefficient table alone does not say what the C computes: q31 sections
may run the residue-feedback kernel, carry the previous section's residue
into their feed-forward terms, and the output stage may take the last
section's residue (docs/arithmetic.md). An engineer coding the filter from
the sheet needs each section's kernel with its own numbers, so this module
writes, per section as it applies: the kernel and its fraction bits ``q``,
the carried residue and its ``p``, the rounding (floor of ``+ 2^(k-1)``, i.e.
round half up), the saturation, the output stage with ``qo`` and the clamp.

Each section starts with a key line (``s1: q = 30; kernel = residue
feedback; carried residue from s0, p = 31``) followed by its formulas; the
output stage with ``out: qo = 58; W = 32; ...``. tests/sheet/test_integer_algorithm.py
implements the filter from these lines and the integer table alone.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from recgen.fixedpoint.formats import Implementation

__all__ = ["integer_algorithm"]


def _round_shift(v: str, k: int) -> str:
    """``floor((v + 2^(k-1)) / 2^k)`` as text (round half up)."""
    return f"floor(({v} + 2^{k - 1}) / 2^{k})"


def integer_algorithm(impl: Implementation, prefix: str) -> list[str]:
    """Lines of the integer algorithm of one fixed-point Implementation (empty for floats)."""
    if not impl.is_fixed:
        return []
    w = impl.word_bits
    lines = [
        f"Integer algorithm of {prefix} [{impl.variant}], exactly what the C computes per sample.",
        "Words are int32, sums exact in int64; floor(v / 2^k) is the floor of the exact",
        "quotient (the C takes it from the biased unsigned value: no shift of a negative",
        "number); sat32/sat16 clamp to the int32/int16 range; the words b0..a2, G are the",
        "Integer column. Histories x1 x2 y1 y2 e1 e2 r1 r2 of each section start at 0",
        "(_init; _init_steady sets the constant-input steady state) and shift after the",
        "section's sample (x2 = x1, x1 = x; y2 = y1, y1 = y; e2 = e1, e1 = e; r2 = r1, r1 = r).",
    ]
    if impl.word_bits == 16:
        lines.append("input: x = x16 * 65536 (the A/D word into the int32 input word)")
    else:
        lines.append("input: x = x32 (the A/D word)")
    for i, sec in enumerate(impl.sections):
        q = sec.q
        kernel = "residue feedback" if sec.feedback else "plain"
        key = f"s{i}: q = {q}; kernel = {kernel}"
        if sec.input_residue:  # never in s0: Implementation refuses it
            key += f"; carried residue from s{i - 1}, p = {impl.sections[i - 1].q}"
        lines.append(key)
        ff = "b0 x + b1 x1 + b2 x2"
        if sec.input_residue:
            ff += " + " + _round_shift("b0 r + b1 r1 + b2 r2", impl.sections[i - 1].q)
            lines.append(f"  r = e of s{i - 1} this sample (r1, r2 its previous two)")
        acc = f"  acc = {ff} - a1 y1 - a2 y2"
        if sec.feedback:
            acc += " - " + _round_shift("a1 e1 + a2 e2", q)
        lines.append(acc)
        if sec.feedback:
            lines.append(f"  Y = {_round_shift('acc', q)};  y = sat32(Y);  e = acc - Y 2^{q}")
        else:
            lines.append(f"  y = sat32({_round_shift('acc', q)})")
        lines.append(f"  x of s{i + 1} = y" if i + 1 < len(impl.sections) else "  last section")
    qo = impl.output_q
    last = len(impl.sections) - 1
    key = f"out: qo = {qo}; W = {w}"
    prod = "y G"
    if impl.output_residue:
        key += f"; output residue from s{last}"
        prod += " + " + _round_shift("e G", impl.sections[last].q)
    lines.append(key)
    lines.append(f"  out = sat{w if w == 16 else 32}({_round_shift(prod, qo)})")
    if impl.clamp_word is not None:
        lines.append(f"clamp: C = {int(impl.clamp_word)}; out = min(max(out, -C), C)")
    else:
        lines.append("clamp: none")
    lines.append(
        "The numerator words carry each section's scale for the word format; G carries the "
        "rest of the gain (its inverse), so nothing else multiplies."
    )
    return lines
