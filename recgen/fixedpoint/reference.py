"""The exact model of the emitted C, vectorised over a batch of signals.

:func:`simulate` computes, sample for sample and bit for bit, what
``<prefix>_step`` returns (the arithmetic is specified in
:mod:`recgen.fixedpoint.formats`). Fixed point runs in numpy int64: every
product is below ``2**62`` and, because
:func:`~recgen.fixedpoint.formats.choose_shift` keeps ``sum |c| <= 2**32 - 2``,
every partial sum plus the rounding constant is below ``2**63`` for any int32
operands, so int64 cannot wrap (integer addition is then exact and the
evaluation order does not matter: the feed-forward part is computed for all
samples at once). ``>>`` on numpy int64 is an arithmetic shift, i.e. the
floor that the C computes through an unsigned bias. Float variants repeat the
C's operations in the same order in float32 / float64 (no fused multiply-add).

Throughput: one Python loop over time, every operation over the batch; a
batch of a few thousand signals runs tens of millions of samples x sections
per second.
"""

from __future__ import annotations

import numpy as np

from recgen.errors import InputError
from recgen.fixedpoint.formats import Implementation

__all__ = ["simulate", "steady_state", "zero_state", "state_dtype"]

_I32_MIN, _I32_MAX = -(2**31), 2**31 - 1


def state_dtype(impl: Implementation) -> type:
    """numpy dtype of the state words (int64 holding int32 values for fixed point)."""
    if impl.is_fixed:
        return np.int64
    return np.float32 if impl.variant == "f32" else np.float64


def _io_dtype(impl: Implementation) -> type:
    return {"q15": np.int16, "q31": np.int32, "f32": np.float32, "f64": np.float64}[impl.variant]


def zero_state(impl: Implementation, batch: int) -> np.ndarray:
    """State after ``<prefix>_init``: shape (sections, words, batch), all zero."""
    words = len(impl.state_layout)
    return np.zeros((len(impl.sections), words, batch), dtype=state_dtype(impl))


def _as_batch(impl: Implementation, x: np.ndarray) -> tuple[np.ndarray, bool]:
    x = np.asarray(x)
    want = _io_dtype(impl)
    if impl.is_fixed:
        if not np.issubdtype(x.dtype, np.integer):
            raise InputError(
                f"simulate({impl.variant}): expected integer words ({np.dtype(want).name}), "
                f"got {x.dtype}; convert per-unit values with Implementation.to_word"
            )
        info = np.iinfo(want)
        if x.size and (x.min() < info.min or x.max() > info.max):
            raise InputError(f"simulate({impl.variant}): input words outside {info.dtype} range")
    single = x.ndim == 1
    x2 = np.atleast_2d(x)
    if x2.ndim != 2:
        raise InputError("simulate: x must have shape (n,) or (batch, n)")
    return x2.astype(want, copy=False), single


def _input_word(impl: Implementation, x: np.ndarray) -> np.ndarray:
    """Interface input -> internal word (int64 holding int32, or the float type)."""
    if impl.variant == "q15":
        return x.astype(np.int64) * 65536
    if impl.variant == "q31":
        return x.astype(np.int64)
    return x


def _output_stage(impl: Implementation, v: np.ndarray) -> np.ndarray:
    """Last section's output -> output word before saturation (fixed) or final float value."""
    if impl.is_fixed:
        q = impl.output_q
        return (v * np.int64(impl.output_gain) + np.int64(1 << (q - 1))) >> q
    return v * v.dtype.type(impl.output_gain)


def _output_word(impl: Implementation, v: np.ndarray) -> np.ndarray:
    """Saturation and clamp of the output stage's result (exactly as the runtime's helpers)."""
    if not impl.is_fixed:
        v = _output_stage(impl, v)
    if impl.is_fixed:
        top = 2 ** (impl.word_bits - 1)
        v = np.clip(v, -top, top - 1)
    if impl.clamp_word is not None:
        c = impl.clamp_word
        if impl.is_fixed:
            v = np.clip(v, -c, c)
        else:
            c = v.dtype.type(c)
            v = np.where(v > c, c, np.where(v < -c, -c, v))
    return v.astype(_io_dtype(impl))


def steady_state(impl: Implementation, x0: np.ndarray) -> np.ndarray:
    """State after ``<prefix>_init_steady(s, x0)`` for each batch row's constant input x0."""
    x0 = np.atleast_1d(np.asarray(x0))
    xw, _ = _as_batch(impl, x0[:, None])
    v = _input_word(impl, xw[:, 0])
    st = zero_state(impl, len(v))
    for i, sec in enumerate(impl.sections):
        if impl.is_fixed:
            big = np.int64(sum(sec.b))
            d = np.int64(2**sec.q + sum(sec.a))
            n = big * v
            if sec.input_residue:  # the previous section's constant residue, carried in
                p = impl.sections[i - 1].q
                r = st[i - 1, 4]
                n = n + ((big * r + np.int64(1 << (p - 1))) >> p)
                st[i, 6] = r
                st[i, 7] = r
            f = n // d
            r = n - f * d
            f = f + (r >= d - r)
            if sec.feedback:
                y, e = _steady_wide(sec, n, f)
                st[i, 4] = e
                st[i, 5] = e
            else:
                y = np.clip(f, _I32_MIN, _I32_MAX)
            st[i, 0] = v
            st[i, 1] = v
            st[i, 2] = y
            st[i, 3] = y
        else:
            t = v.dtype.type
            b0, b1, b2 = (t(c) for c in sec.b)
            a1, a2 = (t(c) for c in sec.a)
            y = t(sec.dc_gain) * v
            s2 = b2 * v - a2 * y
            s1 = (b1 * v - a1 * y) + s2
            st[i, 0] = s1
            st[i, 1] = s2
        v = y
    return st


def _steady_wide(sec, bx: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(y*, e*) of a feedback section for the constant input, ``bx = B x``; ``y`` = round(Bx/D).

    With an input residue ``r`` carried in, ``bx`` is ``B x + floor((B r + 2**(p-1)) / 2**p)``
    (the constant feed-forward sum); nothing else changes.

    The recursion runs on ``Y = y 2**q + e``; a constant Y solves
    ``Y + floor((s Y + 2**(q-1)) / 2**q) = B x`` (``s = a1 + a2``). Written
    as ``Y = y 2**q + e'`` with ``R = B x - D y`` this is
    ``e' + floor((s e' + 2**(q-1)) / 2**q) = R``, solved exactly for
    ``s <= 0`` by ``e' = R - floor((s R + 2**(q-1)) / D)``; then ``(y, e)``
    is renormalised so that ``-2**(q-1) <= e < 2**(q-1)``. For ``s > 0``
    (poles in the left half plane) e* = 0, like the plain kernel not exact.
    """
    q = sec.q
    sa = int(sec.a[0] + sec.a[1])
    d = np.int64(2**q + sa)
    half = np.int64(1 << (q - 1))
    if sa > 0:
        return np.clip(y, _I32_MIN, _I32_MAX), np.zeros_like(y)
    rem = bx - d * y
    e = rem - (np.int64(sa) * rem + half) // d
    carry = (e + half) >> q
    e = e - (carry << q)
    y = y + carry
    sat = (y < _I32_MIN) | (y > _I32_MAX)
    return np.clip(y, _I32_MIN, _I32_MAX), np.where(sat, 0, e)


def simulate(
    impl: Implementation,
    x: np.ndarray,
    *,
    state: np.ndarray | None = None,
    steady: np.ndarray | float | int | None = None,
    trace: bool = False,
):
    """Output of the emitted C for input words ``x`` (shape (n,) or (batch, n)).

    ``x`` is in the C type's units: int16 / int32 words for q15 / q31,
    float32 / float64 per unit for f32 / f64; the result has the same type
    and shape. The state starts at zero (``<prefix>_init``), at ``state``
    (from :func:`zero_state` / :func:`steady_state`, updated in place), or at
    ``init_steady(steady)``. With ``trace=True`` also returns a dict of the
    peak |value| per batch row of every node named as in
    :func:`~recgen.fixedpoint.bounds.analyse_bounds` (fixed point: the
    accumulator partial sums ``s{i}.acc1..5`` (``acc6`` after the residue
    feedback, ``s{i}.fb`` its sum ``a1 e1 + a2 e2``, feedback sections only;
    ``s{i}.ffr`` the carried-in residue sum ``b0 r + b1 r1 + b2 r2`` and
    ``s{i}.acc3r`` the accumulator after its rounded term, input-residue sections only),
    ``s{i}.y`` before saturation, ``out.prod`` the output-stage product
    ``y G`` (with the output residue also ``out.res`` = ``e G`` and
    ``out.prod2`` their sum) and ``out`` before saturation).
    """
    xb, single = _as_batch(impl, x)
    batch, n = xb.shape
    if state is None:
        if steady is None:
            state = zero_state(impl, batch)
        else:
            s0 = np.broadcast_to(np.asarray(steady), (batch,))
            state = steady_state(impl, s0)
    v = np.ascontiguousarray(_input_word(impl, xb).T)  # time-major: rows are contiguous
    peaks: dict[str, np.ndarray] = {}
    res = None
    for i, sec in enumerate(impl.sections):
        st = state[i]
        if impl.is_fixed:
            carried = (res, impl.sections[i - 1].q) if sec.input_residue else None
            v, res = _df1_section(sec, v, st, peaks if trace else None, f"s{i}", carried)
        else:
            v = _df2t_section(sec, v, st)
    if impl.is_fixed:
        zero = np.zeros(batch, np.int64)
        prod = v * np.int64(impl.output_gain)
        if trace:
            peaks["out.prod"] = np.max(np.abs(prod), axis=0) if n else zero
        if impl.output_residue:
            last = impl.sections[-1]
            rg = res * np.int64(impl.output_gain)
            if trace:
                peaks["out.res"] = np.max(np.abs(rg), axis=0) if n else zero
            prod = prod + ((rg + np.int64(1 << (last.q - 1))) >> last.q)
            if trace:
                peaks["out.prod2"] = np.max(np.abs(prod), axis=0) if n else zero
        q = impl.output_q
        v = (prod + np.int64(1 << (q - 1))) >> q
        if trace:
            peaks["out"] = np.max(np.abs(v), axis=0) if n else zero
    y = np.ascontiguousarray(_output_word(impl, v).T)
    if single:
        y = y[0]
    return (y, peaks) if trace else y


def _df1_section(sec, v: np.ndarray, st: np.ndarray, peaks, name: str, carried=None):
    """One DF1 int32 section over all samples (time-major (n, batch)); updates ``st``.

    Returns the section output and, for a feedback section, its residues
    ``e = acc - y 2**q`` per sample (None otherwise). ``carried`` is
    ``(r, p)``: the previous section's residues (time-major) and fraction
    bits, for an input-residue section; ``floor((b0 r + b1 r1 + b2 r2 +
    2**(p-1)) / 2**p)`` joins the feed-forward sum after ``b2 x2``.
    """
    n, batch = v.shape
    b0, b1, b2 = (np.int64(c) for c in sec.b)
    a1, a2 = (np.int64(c) for c in sec.a)
    q = sec.q
    half = np.int64(1 << (q - 1))
    fbk = sec.feedback
    # x history rows: [x2, x1, v0, v1, ...]
    xh = np.concatenate([st[1][None, :], st[0][None, :], v], axis=0)
    p1 = b0 * xh[2:]
    p2 = p1 + b1 * xh[1:-1]
    ff = p2 + b2 * xh[:-2]
    p3 = ff.copy() if peaks is not None else None
    fr = None
    if carried is not None:
        r, p = carried
        rh = np.concatenate([st[7][None, :], st[6][None, :], r], axis=0)
        fr = b0 * rh[2:] + b1 * rh[1:-1] + b2 * rh[:-2]
        ff += (fr + np.int64(1 << (p - 1))) >> p
    ff += half  # the rounding constant, added early: integer sums are exact
    out = np.empty((n, batch), dtype=np.int64)
    res = np.empty((n, batch), dtype=np.int64) if fbk else None
    y1 = st[2].copy()
    y2 = st[3].copy()
    e1 = st[4].copy() if fbk else None
    e2 = st[5].copy() if fbk else None
    acc = np.empty(batch, np.int64)
    tmp = np.empty(batch, np.int64)
    fb = np.empty(batch, np.int64)
    track = peaks is not None
    if track:
        m4, m5, m6, mf, my = (np.zeros(batch, np.int64) for _ in range(5))
    for t in range(n):
        np.multiply(a1, y1, out=tmp)
        np.subtract(ff[t], tmp, out=acc)
        if track:
            np.maximum(m4, np.abs(acc - half), out=m4)
        np.multiply(a2, y2, out=tmp)
        np.subtract(acc, tmp, out=acc)
        if track:
            np.maximum(m5, np.abs(acc - half), out=m5)
        if fbk:
            np.multiply(a1, e1, out=fb)
            np.multiply(a2, e2, out=tmp)
            fb += tmp
            if track:
                np.maximum(mf, np.abs(fb), out=mf)
            fb += half
            np.right_shift(fb, q, out=fb)
            acc -= fb
            if track:
                np.maximum(m6, np.abs(acc - half), out=m6)
            e2 = e1
            e1 = res[t]
            np.copyto(e1, acc)  # acc + half - y 2**q - half, after the shift below
        np.right_shift(acc, q, out=acc)
        if track:
            np.maximum(my, np.abs(acc), out=my)
        if fbk:
            np.subtract(e1, acc << q, out=e1)
            e1 -= half
        y2 = y1
        y1 = out[t]
        np.clip(acc, _I32_MIN, _I32_MAX, out=y1)
    if track:
        zero = np.zeros(batch, np.int64)
        peaks[f"{name}.acc1"] = np.max(np.abs(p1), axis=0) if n else zero
        peaks[f"{name}.acc2"] = np.max(np.abs(p2), axis=0) if n else zero
        peaks[f"{name}.acc3"] = np.max(np.abs(p3), axis=0) if n else zero
        if carried is not None:
            peaks[f"{name}.ffr"] = np.max(np.abs(fr), axis=0) if n else zero
            peaks[f"{name}.acc3r"] = np.max(np.abs(ff - half), axis=0) if n else zero
        peaks[f"{name}.acc4"] = m4
        peaks[f"{name}.acc5"] = m5
        if fbk:
            peaks[f"{name}.fb"] = mf
            peaks[f"{name}.acc6"] = m6
        peaks[f"{name}.y"] = my
    if n >= 2:
        st[0], st[1] = v[-1], v[-2]
    elif n == 1:
        st[1], st[0] = st[0].copy(), v[-1]
    st[2], st[3] = y1, y2
    if fbk:
        st[4], st[5] = e1, e2
    if carried is not None:
        r = carried[0]
        if n >= 2:
            st[6], st[7] = r[-1], r[-2]
        elif n == 1:
            st[7], st[6] = st[6].copy(), r[-1]
    return out, res


def _df2t_section(sec, v: np.ndarray, st: np.ndarray) -> np.ndarray:
    """One DF2T float section over all samples (time-major), in the variant's float type."""
    t = v.dtype.type
    b0, b1, b2 = (t(c) for c in sec.b)
    a1, a2 = (t(c) for c in sec.a)
    s1 = st[0].copy()
    s2 = st[1].copy()
    out = np.empty_like(v)
    tmp = np.empty_like(s1)
    for k in range(v.shape[0]):
        x = v[k]
        y = out[k]
        np.multiply(b0, x, out=y)
        y += s1  # y = b0*x + s1
        np.multiply(b1, x, out=s1)
        np.multiply(a1, y, out=tmp)
        s1 -= tmp
        s1 += s2  # s1 = (b1*x - a1*y) + s2
        np.multiply(b2, x, out=s2)
        np.multiply(a2, y, out=tmp)
        s2 -= tmp  # s2 = b2*x - a2*y
    st[0], st[1] = s1, s2
    return out
