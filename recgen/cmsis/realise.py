"""recgen's sections as CMSIS-DSP coefficients, with the overflow proof of CMSIS's arithmetic.

:func:`realise` takes a filter's L1-scaled cascade (the sections recgen's own
variants start from) and makes a :class:`CmsisFilter`: the coefficient array
in CMSIS's order and sign (``b0 b1 b2 a1 a2`` per stage, ``a`` negated
because CMSIS adds its feedback terms; q15 padded to ``b0 0 b1 b2 a1 a2``),
one ``postShift`` for every stage (CMSIS has one per instance), the input and
output scales, and the proof that CMSIS's own arithmetic
(:mod:`recgen.cmsis.arith`: floor truncation, int64 accumulator, an int32
output that wraps in q31 and saturates in q15) cannot overflow for any input
word: every stage's output bound, with the truncation of every stage before
it, stays inside the word, and the accumulator inside int64.

CMSIS has no output stage, so recgen's output gain is folded into the last
stage's numerator; when that would let the last stage exceed the word, the
folded gain is halved until the proof holds, and ``output_scale`` (pu of a
full-scale output) doubles each time: the caller shifts the output back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TypedDict

import numpy as np
from scipy import signal

from recgen.core.errors import DesignError
from recgen.core.formats import CMSIS_FORMATS, CmsisKernel
from recgen.discrete.sos import SosCascade, impulse_length

__all__ = ["KERNELS", "CmsisFilter", "StageProof", "realise"]

#: variant -> its CMSIS-DSP kernel, in the registry's order (:mod:`recgen.core.formats`).
KERNELS: dict[str, CmsisKernel] = {f.name: f.cmsis for f in CMSIS_FORMATS if f.cmsis is not None}
#: Largest factor the output gain is divided by before the proof is given up.
_MAX_OUTPUT_SHIFT = 16


class StageProof(TypedDict):
    """One stage's overflow proof: its output and accumulator bounds against their limits."""

    stage: int
    output_bound: float
    output_limit: float
    output_headroom_bits: float
    acc_bound: float
    acc_headroom_bits: float


@dataclass(frozen=True)
class CmsisFilter:
    """One filter realised for one CMSIS kernel (everything the C and manifest.json carry).

    ``coefficients`` are the words in CMSIS's layout (ints, or float32 values as
    floats); ``input_scale`` / ``output_scale`` are the pu of a sample value 1.0
    as CMSIS reads it (q31: word 2**31, q15: word 2**15, f32: 1.0f);
    ``output_shift`` is how often the folded output gain was halved;
    ``proof`` holds per stage the output bound and the accumulator bound in words.
    """

    prefix: str
    role: str
    variant: str
    kernel: CmsisKernel
    num_stages: int
    post_shift: int
    coefficients: tuple[int | float, ...]
    input_scale: float
    output_scale: float
    output_full_scale: float  # recgen's own OFS, for comparison
    output_clamp: float | None
    output_shift: int
    sample_time: float
    proof: tuple[StageProof, ...]

    @property
    def headroom_bits(self) -> float | None:
        """Smallest headroom (bits) of any stage output or accumulator; None for float32."""
        if not self.proof:
            return None
        return float(
            min(min(p["output_headroom_bits"], p["acc_headroom_bits"]) for p in self.proof)
        )

    def real_sos(self) -> np.ndarray:
        """(N, 6) scipy sos of the stored words as values, CMSIS input to CMSIS output."""
        words = np.asarray(self.coefficients).reshape(self.num_stages, -1)
        return _real_sos(words, self.kernel, self.post_shift)


def _rows(cascade: SosCascade, kernel: CmsisKernel) -> tuple[np.ndarray, float]:
    """Sections ``[b0 b1 b2 1 a1 a2]`` from the CMSIS input to the last node; the output gain."""
    rows = cascade.rows()
    g = cascade.output_gain()
    if kernel.bits == 0:  # float32: pu in, pu out, like recgen's f32
        rows[0, :3] /= cascade.input_full_scale
        g *= cascade.output_full_scale
    return rows, float(g)


def _words(rows: np.ndarray, kernel: CmsisKernel) -> tuple[np.ndarray, int]:
    """CMSIS-ordered coefficient words (b0 b1 b2 -a1 -a2 per stage) and the common postShift."""
    c = np.hstack([rows[:, :3], -rows[:, 4:]])
    if kernel.bits == 0:
        return c.astype(np.float32), 0
    frac = kernel.bits - 1
    top = 2**frac - 1
    shift = 0
    while np.max(np.abs(np.round(c * 2.0 ** (frac - shift)))) > top:
        shift += 1
    w = np.round(c * 2.0 ** (frac - shift)).astype(np.int64)
    if kernel.stage_words == 6:
        w = np.column_stack([w[:, 0], np.zeros(len(w), np.int64), w[:, 1:]])
    return w, shift


def _impulse(sos: np.ndarray, n: int) -> np.ndarray:
    x = np.zeros(n)
    x[0] = 1.0
    return signal.sosfilt(sos, x) if len(sos) else x


class _TooLong(Exception):
    """The impulse response did not decay within the longest sum (poles at the circle)."""


def _l1(sos: np.ndarray, n: int, radius: float) -> float:
    """L1 norm of ``sos``'s impulse response over ``n`` samples plus a bound of the rest.

    The rest is bounded by the last 64 samples' peak decaying at ``radius``, with a
    factor 64 for the polynomial growth of repeated poles; a rest above 1e-9 of
    the sum (``n`` capped by :func:`impulse_length`) gives no proof.
    """
    h = np.abs(_impulse(sos, n))
    total = float(np.sum(h))
    rest = float(np.max(h[-64:])) * 64.0 / (1.0 - radius) if radius > 0 else 0.0
    if rest > 1e-9 * total:
        raise _TooLong
    return total + rest


def _proof(
    sos: np.ndarray, words: np.ndarray, kernel: CmsisKernel, post_shift: int
) -> list[StageProof]:
    """Per stage: the bound of its output word and of its accumulator, against their limits.

    A stage's output is ``v - e`` with ``v`` the exact sum and ``0 <= e < 1`` the
    floor's truncation (in output words), so stage k's output is the input
    through stages 0..k plus each earlier truncation through its own
    ``1/A_j`` and the stages after it: bound ``||h_k||_1 X + sum_j ||g_jk||_1``,
    ``X = 2**(W-1)`` the largest input magnitude.
    """
    radius = max(_radius(r) for r in sos)
    n = impulse_length(radius, 1e-15)
    x_max = 2.0 ** (kernel.bits - 1)
    limit = 2.0 ** (kernel.bits - 1) - 1.0
    ab = np.abs(np.delete(words, 1, axis=1) if kernel.stage_words == 6 else words).astype(float)
    out: list[StageProof] = []
    prev = x_max
    for k in range(len(sos)):
        signal_l1 = _l1(sos[: k + 1], n, radius)
        noise = 0.0
        for j in range(k + 1):
            one_over_a = np.array([[1.0, 0.0, 0.0, *sos[j][3:]]])
            noise += _l1(np.vstack([one_over_a, sos[j + 1 : k + 1]]), n, radius)
        bound = (signal_l1 * x_max + noise) * (1.0 + 1e-9)  # the float sum's own error
        acc = float(np.sum(ab[k, :3]) * prev + np.sum(ab[k, 3:]) * bound)
        out.append(
            {
                "stage": k,
                "output_bound": bound,
                "output_limit": limit,
                "output_headroom_bits": math.log2(limit / bound) if bound > 0 else math.inf,
                "acc_bound": acc,
                "acc_headroom_bits": math.log2(2.0**63 / acc) if acc > 0 else math.inf,
            }
        )
        prev = bound
    return out


def _radius(row: np.ndarray) -> float:
    a = row[3:]
    r = np.roots(a) if a[2] else np.roots(a[:2])
    return float(np.max(np.abs(r))) if r.size else 0.0


def _real_sos(words: np.ndarray, kernel: CmsisKernel, post_shift: int) -> np.ndarray:
    c = np.asarray(words, dtype=float)
    if kernel.stage_words == 6:
        c = np.delete(c, 1, axis=1)
    if kernel.bits:
        c = c * 2.0 ** (post_shift - (kernel.bits - 1))
    return np.column_stack([c[:, :3], np.ones(len(c)), -c[:, 3:]])


def realise(cascade: SosCascade, variant: str, prefix: str) -> CmsisFilter:
    """``cascade`` as CMSIS kernel ``variant`` (cmsis_q31, cmsis_q15, cmsis_f32), proved.

    Raises DesignError when a stored pole leaves the unit circle or no folded
    output gain gives a proof (the sentence names the filter and the way out).
    """
    kernel = KERNELS[variant]
    rows, g = _rows(cascade, kernel)
    for k in range(_MAX_OUTPUT_SHIFT + 1):
        folded = rows.copy()
        folded[-1, :3] *= g / 2.0**k
        words, shift = _words(folded, kernel)
        sos = _real_sos(words, kernel, shift)
        radius = max(_radius(r) for r in sos)
        if radius >= 1.0:
            raise DesignError(
                f"{prefix} [{variant}]: rounded to {kernel.function}'s coefficient words, a "
                f"pole lands at radius {radius:.9g} (on or outside the unit circle): use "
                "recgen's own variant of the same width, or a wider CMSIS variant"
            )
        try:
            proof = _proof(sos, words, kernel, shift) if kernel.bits else []
        except _TooLong:
            raise DesignError(
                f"{prefix} [{variant}]: no overflow proof for {kernel.function}: a stored pole "
                f"at radius {radius:.9g} is too close to the unit circle for its impulse "
                "response to be summed: use recgen's own variant of the same width"
            ) from None
        failed = [p for p in proof if p["output_headroom_bits"] < 0 or p["acc_headroom_bits"] < 0]
        if not failed:
            break
        if failed[0]["stage"] != len(sos) - 1:
            raise _unproved(prefix, variant, kernel, failed[0])
    else:
        raise _unproved(prefix, variant, kernel, failed[0])
    fixed = kernel.bits > 0
    return CmsisFilter(
        prefix=prefix,
        role=cascade.role,
        variant=variant,
        kernel=kernel,
        num_stages=len(sos),
        post_shift=shift,
        coefficients=tuple(int(v) if fixed else float(v) for v in np.asarray(words).ravel()),
        input_scale=cascade.input_full_scale if fixed else 1.0,
        output_scale=cascade.output_full_scale * 2.0**k if fixed else 1.0,
        output_full_scale=cascade.output_full_scale,
        output_clamp=cascade.output_clamp,
        output_shift=k,
        sample_time=cascade.sample_time,
        proof=tuple(proof),
    )


def _unproved(prefix: str, variant: str, kernel: CmsisKernel, p: StageProof) -> DesignError:
    return DesignError(
        f"{prefix} [{variant}]: no overflow proof for {kernel.function}: stage {p['stage']}'s "
        f"output can reach {p['output_bound']:.6g} words against {p['output_limit']:.0f} (the "
        "kernel wraps or saturates there): use recgen's own variant of the same width"
    )
