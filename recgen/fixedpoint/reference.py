"""The exact model of the emitted C, over a batch of signals.

:func:`simulate` computes, sample for sample and bit for bit, what
``<prefix>_step`` returns (the arithmetic is specified in
:mod:`recgen.fixedpoint.formats`). The per-sample loops are in
:mod:`recgen.fixedpoint.kernels`, one compiled function per C runtime
helper, in the C's operation order: fixed point in int64 (every product is
below ``2**62`` and, because :func:`~recgen.fixedpoint.formats.choose_shift`
keeps ``sum |c| <= 2**32 - 2``, every partial sum plus the rounding constant
is below ``2**63`` for any int32 operands, so int64 cannot wrap), floats in
float32 / float64 with every product and sum rounded on its own (no fused
multiply-add). This module checks the arguments, lays out the coefficient
words for the kernels and names the node peaks; :func:`steady_state`
(``init_steady``, once per row) is plain numpy.

Throughput (benchmarks/results_reference.md): well above 20 M stage-samples
per CPU second in every shape, a single long signal included: each row runs
its own loop over time, with all sections per sample as the C does.
"""

from __future__ import annotations

from typing import Any, Literal, overload

import numpy as np
from numpy.typing import NDArray

from recgen.core.errors import InputError
from recgen.fixedpoint import kernels  # numba: compiled on first call, not at import
from recgen.fixedpoint.formats import Implementation, SectionImpl

__all__ = ["simulate", "steady_state", "zero_state", "state_dtype"]

_I32_MIN, _I32_MAX = -(2**31), 2**31 - 1


def state_dtype(impl: Implementation) -> type:
    """numpy dtype of the state words (int64 holding int32 values for fixed point)."""
    if impl.is_fixed:
        return np.int64
    return _io_dtype(impl)


def _io_dtype(impl: Implementation) -> type:
    return np.dtype(impl.number_format.dtype).type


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
    if impl.word_bits is not None:  # recgen_in_q15: x16 * 65536
        return x.astype(np.int64) * (1 << (32 - impl.word_bits))
    return x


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
            if impl.first_order(i):  # recgen_df2t_*_steady1: s2 = 0, no b2/a2 terms
                s2 = np.zeros_like(v)
                s1 = b1 * v - a1 * y
            else:
                s2 = b2 * v - a2 * y
                s1 = (b1 * v - a1 * y) + s2
            st[i, 0] = s1
            st[i, 1] = s2
        v = y
    return st


def _steady_wide(
    sec: SectionImpl, bx: NDArray[np.int64], y: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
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


@overload
def simulate(
    impl: Implementation,
    x: NDArray[Any],
    *,
    state: NDArray[Any] | None = None,
    steady: NDArray[Any] | float | int | None = None,
    trace: Literal[False] = False,
) -> NDArray[Any]: ...


@overload
def simulate(
    impl: Implementation,
    x: NDArray[Any],
    *,
    state: NDArray[Any] | None = None,
    steady: NDArray[Any] | float | int | None = None,
    trace: Literal[True],
) -> tuple[NDArray[Any], dict[str, NDArray[np.int64]]]: ...


def simulate(
    impl: Implementation,
    x: NDArray[Any],
    *,
    state: NDArray[Any] | None = None,
    steady: NDArray[Any] | float | int | None = None,
    trace: bool = False,
) -> NDArray[Any] | tuple[NDArray[Any], dict[str, NDArray[np.int64]]]:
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
    want = (len(impl.sections), len(impl.state_layout), batch)
    if state.shape != want or state.dtype != state_dtype(impl):
        raise InputError(
            f"simulate: state has shape {state.shape} and type {state.dtype}, expected {want} "
            f"{np.dtype(state_dtype(impl)).name}; make it with zero_state or steady_state"
        )
    work = np.ascontiguousarray(state)  # the kernels take C order; written back below
    xb = np.ascontiguousarray(xb)
    y = np.empty_like(xb)
    peaks: dict[str, NDArray[np.int64]] = {}
    if impl.is_fixed:
        peaks = _run_fixed(impl, xb, work, y, trace)
    else:
        _run_float(impl, xb, work, y)
    if work is not state:
        state[...] = work
    if single:
        y = y[0]
    return (y, peaks) if trace else y


#: id(impl) -> (impl, kernel arguments): the words laid out once per Implementation (a
#: loop that steps the model one sample per call pays this Python work only once). The
#: entry holds the impl, so its id cannot be reused while the entry exists.
_WORDS: dict[int, tuple[Implementation, tuple[NDArray[Any], ...]]] = {}


def _kernel_words(impl: Implementation) -> tuple[NDArray[Any], ...]:
    """(coef, shape, out_stage) for :func:`kernels.fixed_cascade`, or (coef, first) for floats."""
    hit = _WORDS.get(id(impl))
    if hit is not None and hit[0] is impl:
        return hit[1]
    secs = impl.sections
    words: tuple[NDArray[Any], ...]
    coef: NDArray[Any]
    if not impl.is_fixed:
        coef = np.array([tuple(s.b) + tuple(s.a) for s in secs], _io_dtype(impl)).reshape(-1, 5)
        words = (coef, np.array([impl.first_order(i) for i in range(len(secs))], np.bool_))
    else:
        coef = np.array([tuple(s.b) + tuple(s.a) for s in secs], dtype=np.int64).reshape(-1, 5)
        shape = np.array(
            [
                (s.q, int(s.feedback), secs[i - 1].q if s.input_residue else 0)
                for i, s in enumerate(secs)
            ],
            dtype=np.int64,
        ).reshape(-1, 3)
        top = 1 << (impl.fixed_word_bits - 1)
        out_stage = np.array(
            [
                impl.output_gain,
                impl.output_q,
                secs[-1].q if impl.output_residue else 0,
                -top,
                top - 1,
                -1 if impl.clamp_word is None else impl.clamp_word,
            ],
            dtype=np.int64,
        )
        words = (coef, shape, out_stage)
    if len(_WORDS) >= 64:
        _WORDS.clear()
    _WORDS[id(impl)] = (impl, words)
    return words


def _run_fixed(
    impl: Implementation,
    x: NDArray[Any],
    state: NDArray[np.int64],
    y: NDArray[Any],
    trace: bool,
) -> dict[str, NDArray[np.int64]]:
    """:func:`kernels.fixed_cascade` on rows ``x`` into ``y``; the node peaks (with ``trace``)."""
    secs = impl.sections
    coef, shape, out_stage = _kernel_words(impl)
    rows = x.shape[0]
    scale = 2 ** (32 - impl.fixed_word_bits)  # recgen_in_q15: x16 * 65536
    pk = np.zeros((rows, len(secs), len(kernels.SECTION_NODES)), np.int64)
    opk = np.zeros((rows, 1, len(kernels.OUTPUT_NODES)), np.int64)
    kernels.fixed_cascade(x, scale, coef, shape, state, out_stage, y, pk, opk, bool(trace))
    if not trace:
        return {}
    peaks: dict[str, NDArray[np.int64]] = {}
    for i, sec in enumerate(secs):
        for k, node in enumerate(kernels.SECTION_NODES):
            if node in ("ffr", "acc3r") and not sec.input_residue:
                continue
            if node in ("fb", "acc6") and not sec.feedback:
                continue
            peaks[f"s{i}.{node}"] = pk[:, i, k].copy()
    for k, node in enumerate(kernels.OUTPUT_NODES):
        if node in ("out.res", "out.prod2") and not impl.output_residue:
            continue
        peaks[node] = opk[:, 0, k].copy()
    return peaks


def _run_float(impl: Implementation, x: np.ndarray, state: np.ndarray, y: np.ndarray) -> None:
    """:func:`kernels.float_cascade` on rows ``x`` into ``y``, in the variant's float type."""
    t = x.dtype.type
    coef, first = _kernel_words(impl)
    clamp = t(-1.0 if impl.clamp_word is None else impl.clamp_word)
    kernels.float_cascade(x, coef, first, state, t(impl.output_gain), clamp, y)
