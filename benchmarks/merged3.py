"""The merged third-order REC section with residue feedback: exact-integer model and its C.

Issue 25 asks to try it: the lab REC's two sections (first-order high-pass
and resonant pair) multiplied out into one third-order direct form I with
residue feedback and the output residue, 12 multiplies and 4 roundings per
sample instead of the default plan's 16 and 7::

    acc = b0 x + b1 x1 + b2 x2 + b3 x3 - a1 y1 - a2 y2 - a3 y3
          - floor((a1 e1 + a2 e2 + a3 e3 + 2^(q-1)) / 2^q)
    y   = sat32(floor((acc + 2^(q-1)) / 2^q)),   e = acc - y 2^q
    out = clamp(sat32(floor((y G + floor((e G + 2^(q-1)) / 2^q) + 2^(qo-1)) / 2^qo)))

The section is L1-scaled like recgen's (norm ``1 - 2^-8`` from the input to
``y``, the rest of the gain in ``G``), its words nearest-rounded with the
shift of :func:`~recgen.fixedpoint.formats.choose_shift` (the sum rule keeps
the accumulator from wrapping). :func:`simulate` is the model in Python
integers; :func:`c_source` the same arithmetic in portable C (strict flags),
which benchmarks/bench_costfirst.py runs on the emulated Cortex-M4F and checks
word for word against the model. Not a recgen plan: it is measured here and
reported (benchmarks/results_costfirst.md), not emitted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from recgen.fixedpoint.formats import choose_shift

__all__ = ["Merged", "c_source", "merge", "simulate"]

_I32 = (-(2**31), 2**31 - 1)


@dataclass(frozen=True)
class Merged:
    """The words of the merged section and its output stage."""

    b: tuple[int, int, int, int]
    a: tuple[int, int, int]
    q: int
    gain: int
    qo: int
    clamp: int | None


def merge(impl) -> Merged:
    """The merged third-order section of two-section q31 ``impl``'s design (nearest words)."""
    s0, s1 = impl.sections
    b = np.convolve(s0.design_b, s1.design_b)[:4]
    a = np.convolve([1.0, *s0.design_a], [1.0, *s1.design_a])[:4]
    delta = np.zeros(4096)
    delta[0] = 1.0
    k = (1.0 - 2.0**-8) / float(np.sum(np.abs(signal.lfilter(b, a, delta))))
    b = b * k
    g = impl.design_output_gain / k
    s = choose_shift(np.r_[b, a[1:]])
    q = 31 - s
    sg = choose_shift(np.array([g]))
    return Merged(
        tuple(int(v) for v in np.round(b * 2.0**q)),
        tuple(int(v) for v in np.round(a[1:] * 2.0**q)),
        q,
        int(np.round(g * 2.0 ** (31 - sg))),
        31 - sg,
        impl.clamp_word,
    )


def _sat(v: int) -> int:
    return min(max(v, _I32[0]), _I32[1])


def simulate(m: Merged, x: np.ndarray) -> np.ndarray:
    """Output words of the merged section for q31 input words ``x`` (zero initial state)."""
    q, half = m.q, 1 << (m.q - 1)
    b0, b1, b2, b3 = m.b
    a1, a2, a3 = m.a
    xs = [0, 0, 0]
    ys = [0, 0, 0]
    es = [0, 0, 0]
    out = np.empty(len(x), dtype=np.int32)
    for n, xv in enumerate(int(v) for v in x):
        fb = (a1 * es[0] + a2 * es[1] + a3 * es[2] + half) >> q
        acc = b0 * xv + b1 * xs[0] + b2 * xs[1] + b3 * xs[2]
        acc -= a1 * ys[0] + a2 * ys[1] + a3 * ys[2] + fb
        y = (acc + half) >> q
        e = acc - (y << q)
        if not _I32[0] <= y <= _I32[1]:
            y, e = _sat(y), 0
        r = (e * m.gain + half) >> q
        o = _sat((y * m.gain + r + (1 << (m.qo - 1))) >> m.qo)
        if m.clamp is not None:
            o = min(max(o, -m.clamp), m.clamp)
        out[n] = o
        xs = [xv, *xs[:2]]
        ys = [y, *ys[:2]]
        es = [e, *es[:2]]
    return out


def c_source(m: Merged, prefix: str) -> str:
    """Portable C of the merged section: ``<prefix>_init``, ``_step`` and ``_process``."""
    clamp = (
        f"    if (o > {m.clamp}) o = {m.clamp};\n    if (o < -{m.clamp}) o = -{m.clamp};\n"
        if m.clamp is not None
        else ""
    )
    words = ", ".join(str(v) for v in (*m.b, *m.a, m.gain))
    return f"""#include <stddef.h>
#include <stdint.h>

typedef struct {{ int32_t x1, x2, x3, y1, y2, y3, e1, e2, e3; }} {prefix}_state_t;
static const int32_t {prefix}_c[8] = {{ {words} }};

static int64_t {prefix}_floor_shift(int64_t v, unsigned q)
{{
    /* floor(v / 2^q) without shifting a negative value: bias to unsigned, shift, unbias */
    uint64_t u = (uint64_t)v + 0x8000000000000000u;
    return (int64_t)(u >> q) - (int64_t)(0x8000000000000000u >> q);
}}

static int32_t {prefix}_sat(int64_t v)
{{
    return v > INT32_MAX ? INT32_MAX : (v < INT32_MIN ? INT32_MIN : (int32_t)v);
}}

void {prefix}_init({prefix}_state_t *s)
{{
    s->x1 = s->x2 = s->x3 = s->y1 = s->y2 = s->y3 = s->e1 = s->e2 = s->e3 = 0;
}}

static inline __attribute__((always_inline)) int32_t {prefix}_sample({prefix}_state_t *s, int32_t x)
{{
    const int32_t *c = {prefix}_c;
    const int64_t half = (int64_t)1 << {m.q - 1};
    int64_t fb = {prefix}_floor_shift((int64_t)c[4] * s->e1 + (int64_t)c[5] * s->e2
                                    + (int64_t)c[6] * s->e3 + half, {m.q}u);
    int64_t acc = (int64_t)c[0] * x + (int64_t)c[1] * s->x1 + (int64_t)c[2] * s->x2
                + (int64_t)c[3] * s->x3;
    acc -= (int64_t)c[4] * s->y1 + (int64_t)c[5] * s->y2 + (int64_t)c[6] * s->y3 + fb;
    int64_t yw = {prefix}_floor_shift(acc + half, {m.q}u);
    int32_t y = {prefix}_sat(yw);
    int32_t e = (yw == (int64_t)y) ? (int32_t)(acc - yw * ((int64_t)1 << {m.q})) : 0;
    int64_t r = {prefix}_floor_shift((int64_t)e * c[7] + half, {m.q}u);
    int32_t o = {prefix}_sat({prefix}_floor_shift((int64_t)y * c[7] + r
                                              + ((int64_t)1 << {m.qo - 1}), {m.qo}u));
{clamp}    s->x3 = s->x2; s->x2 = s->x1; s->x1 = x;
    s->y3 = s->y2; s->y2 = s->y1; s->y1 = y;
    s->e3 = s->e2; s->e2 = s->e1; s->e1 = e;
    return o;
}}

int32_t {prefix}_step({prefix}_state_t *s, int32_t x)
{{
    return {prefix}_sample(s, x);
}}

void {prefix}_process({prefix}_state_t *s, const int32_t *x, int32_t *y, size_t n)
{{
    {prefix}_state_t w = *s;
    size_t i;
    for (i = 0u; i < n; ++i) {{
        y[i] = {prefix}_sample(&w, x[i]);
    }}
    *s = w;
}}
"""
