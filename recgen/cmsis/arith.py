"""CMSIS-DSP's scalar biquad kernels, modelled word for word (Cortex-M0 to M7).

The three kernels recgen's ``cmsis_*`` variants feed, as CMSIS-DSP 1.10's C
computes them on every core without Helium (its DSP-extension path on the
M4/M7 and its plain C path on the M0/M3 give the same words; so does the
x86-64 build inside the PyPI ``cmsisdsp`` wheel):

``arm_biquad_cascade_df1_q31``
    ``acc = b0*x + b1*x1 + b2*x2 + a1*y1 + a2*y2`` in int64 (exact, wraps
    modulo 2**64 only beyond the proof), then ``y = (int32)(acc >> (31 -
    postShift))``: an arithmetic shift (floor, i.e. truncation toward minus
    infinity) and the low 32 bits kept, so an output beyond int32 *wraps*.
``arm_biquad_cascade_df1_q15``
    coefficients ``{b0, 0, b1, b2, a1, a2}``; the same sum of 16x16 products
    in int64, ``y = SSAT16((int32)(acc >> (15 - postShift)))``: floor, the
    low 32 bits, then saturation to int16.
``arm_biquad_cascade_df1_f32``
    ``acc = (((b0*x + b1*x1) + b2*x2) + a1*y1) + a2*y2``, every product and
    sum rounded to float32, left to right (built without FMA contraction:
    ``-ffp-contract=off``, no ``-ffast-math``).

In all three ``a1``, ``a2`` are CMSIS's: the negated denominator
coefficients, *added* in the recursion. The Helium kernels of the M55/M85
(``ARM_MATH_MVEI``/``MVEF``) accumulate with ``vrmlaldavh`` (rounding, 8 low
bits dropped) and give other words; they are not modelled here.
"""

from __future__ import annotations

import numpy as np

__all__ = ["run_q31", "run_q15", "run_f32", "run"]

_M64 = (1 << 64) - 1


def _wrap(value: int, bits: int) -> int:
    """Two's-complement wrap of ``value`` to ``bits`` bits (what the C's truncation keeps)."""
    value &= (1 << bits) - 1
    return value - (1 << bits) if value >> (bits - 1) else value


def _stages(coeffs: np.ndarray, per_stage: int) -> list[list[int]]:
    flat = [int(c) for c in np.asarray(coeffs).ravel()]
    return [flat[i : i + per_stage] for i in range(0, len(flat), per_stage)]


def run_q31(coeffs: np.ndarray, post_shift: int, x: np.ndarray) -> np.ndarray:
    """Output words of ``arm_biquad_cascade_df1_q31`` from zero state on int32 input ``x``."""
    shift = 31 - post_shift
    data = [int(v) for v in np.asarray(x, dtype=np.int32)]
    for b0, b1, b2, a1, a2 in _stages(coeffs, 5):
        x1 = x2 = y1 = y2 = 0
        out = []
        for xn in data:
            acc = _wrap(b0 * xn + b1 * x1 + b2 * x2 + a1 * y1 + a2 * y2, 64)
            y = _wrap(acc >> shift, 32)
            x2, x1, y2, y1 = x1, xn, y1, y
            out.append(y)
        data = out
    return np.array(data, dtype=np.int32)


def run_q15(coeffs: np.ndarray, post_shift: int, x: np.ndarray) -> np.ndarray:
    """Output words of ``arm_biquad_cascade_df1_q15`` from zero state on int16 input ``x``."""
    shift = 15 - post_shift
    data = [int(v) for v in np.asarray(x, dtype=np.int16)]
    for b0, _zero, b1, b2, a1, a2 in _stages(coeffs, 6):
        x1 = x2 = y1 = y2 = 0
        out = []
        for xn in data:
            acc = _wrap(b0 * xn + b1 * x1 + b2 * x2 + a1 * y1 + a2 * y2, 64)
            y = min(32767, max(-32768, _wrap(acc >> shift, 32)))
            x2, x1, y2, y1 = x1, xn, y1, y
            out.append(y)
        data = out
    return np.array(data, dtype=np.int16)


def run_f32(coeffs: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Output of ``arm_biquad_cascade_df1_f32`` from zero state on float32 input ``x``."""
    f = np.float32
    data = [f(v) for v in np.asarray(x, dtype=np.float32)]
    stages = np.asarray(coeffs, dtype=np.float32).reshape(-1, 5)
    with np.errstate(over="ignore", invalid="ignore"):
        for b0, b1, b2, a1, a2 in stages:
            x1 = x2 = y1 = y2 = f(0.0)
            out = []
            for xn in data:
                acc = b0 * xn + b1 * x1 + b2 * x2 + a1 * y1 + a2 * y2  # float32, left to right
                x2, x1, y2, y1 = x1, xn, y1, acc
                out.append(acc)
            data = out
    return np.array(data, dtype=np.float32)


def run(kernel: str, coeffs: np.ndarray, post_shift: int, x: np.ndarray) -> np.ndarray:
    """Output of CMSIS kernel ``kernel`` (its C name) on ``x`` from zero state."""
    if kernel == "arm_biquad_cascade_df1_q31":
        return run_q31(coeffs, post_shift, x)
    if kernel == "arm_biquad_cascade_df1_q15":
        return run_q15(coeffs, post_shift, x)
    if kernel == "arm_biquad_cascade_df1_f32":
        return run_f32(coeffs, x)
    raise ValueError(f"no model of CMSIS kernel {kernel!r}")
