"""Compiled per-sample loops of the reference model, one function per C runtime helper.

Why compiled: the model's recursion is sequential in time, so numpy can
only vectorise it over the batch, paying one call per operation and sample
(1-5 M stage-samples/s in verify's shape of 20 rows). numba compiles these
loops to machine code once per machine (``cache=True``: the first call of a
fresh install compiles for a few seconds and writes the cache next to this
file, or to the user's cache directory when the install location is
read-only; every later process loads it).

Each helper below is the Python text of the ``c_runtime/recgen_runtime.h``
function it names, operation for operation (the C line is in the comment
beside it); :func:`fixed_cascade` and :func:`float_cascade` are
``<prefix>_sample`` over every sample of every row, as ``<prefix>_process``
runs it. The fixed-point one takes each section over a whole row in turn,
its state words in local variables: the same words (a section sees only its
own input), about twice as fast as passing every sample through all
sections.

Integers are int64 throughout, as in the C's accumulator: every product and
partial sum is exact (the generator's sum rule keeps ``|acc| + 2**(q-1)``
below ``2**63``), and ``>>`` on int64 is the arithmetic shift, i.e. the
floor that the C computes through an unsigned bias. Floats are float32 or
float64 as the variant's type, every product and sum rounded on its own:
numba is used without ``fastmath``, so LLVM does not contract ``a*b + c``
into a fused multiply-add (``tests/fixedpoint/test_kernels.py`` checks the
machine code and the bits).

``NUMBA_DISABLE_JIT=1`` runs the same functions as plain Python (slowly),
e.g. to step through them in a debugger.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Literal, TypeVar

import numpy as np
from numba import njit
from numpy.typing import NDArray

if TYPE_CHECKING:
    from numba.core.dispatcher import Dispatcher

# numba compiles from the values it is called with; the annotations are for the reader
# and the type checker (int64 words, the variant's float type for the DF2T loops)
_F = TypeVar("_F", bound=Callable[..., Any])
_I64 = NDArray[np.int64]
_Word = np.int64 | int
_Floats = NDArray[np.floating[Any]]

__all__ = ["fixed_cascade", "float_cascade", "SECTION_NODES", "OUTPUT_NODES"]

#: Node peaks kept per fixed-point section, in the order of the peaks array's axis.
SECTION_NODES = ("acc1", "acc2", "acc3", "ffr", "acc3r", "acc4", "acc5", "fb", "acc6", "y")
#: Node peaks of the fixed-point output stage.
OUTPUT_NODES = ("out.prod", "out.res", "out.prod2", "out")

_ACC1, _ACC2, _ACC3, _FFR, _ACC3R, _ACC4, _ACC5, _FB, _ACC6, _Y = range(10)
_PROD, _RES, _PROD2, _OUT = range(4)
# state words of a section, as in recgen_df1wr_i32_t
_X1, _X2, _Y1, _Y2, _E1, _E2, _R1, _R2 = range(8)
_I32_MIN, _I32_MAX = -(2**31), 2**31 - 1


def _compiled(inline: Literal["never", "always"] = "never") -> Callable[[_F], Dispatcher[_F]]:
    """numba's ``njit`` with the machine code cached on disk where numba finds a place.

    numba writes the cache beside this file, or in the user's cache
    directory (``NUMBA_CACHE_DIR``, else ``~/.cache/numba``) when the install
    location is read-only; when neither is writable it refuses to cache, and
    then the loops are compiled once per process instead (a few seconds).
    No ``fastmath``: IEEE rounding of every operation, no contraction into FMAs.
    """

    def decorate(func: _F) -> Dispatcher[_F]:
        try:
            return njit(cache=True, nogil=True, inline=inline)(func)
        except RuntimeError:  # "cannot cache function ...: no locator available"
            return njit(cache=False, nogil=True, inline=inline)(func)

    return decorate


_jit = _compiled()
# the helpers are inlined into the loops by numba itself: as calls they would pass their
# arrays with reference counting, which costs more than the arithmetic
_helper = _compiled(inline="always")


@_helper
def _round_shift(v: _Word, q: _Word) -> _Word:
    """``recgen_round_shift``: floor((v + 2**(q-1)) / 2**q), round half up."""
    return (v + (np.int64(1) << (q - 1))) >> q


@_helper
def _sat(v: _Word, lo: _Word, hi: _Word) -> _Word:
    """Saturation to the type's ``lo``, ``hi`` (the range test of ``recgen_round_sat_*``)."""
    if v > hi:
        return hi
    if v < lo:
        return lo
    return v


@_helper
def _peak(m: _I64, k: int, v: _Word, trace: bool) -> None:
    """Keeps ``max |v|`` of node ``k`` in ``m[k]`` (nothing without ``trace``)."""
    if trace:
        a = v if v >= 0 else -v  # abs(v), the same int64 arithmetic
        if a > m[k]:
            m[k] = a


@_helper
def _df1_row(
    coef: _I64,
    shape: _I64,
    i: int,
    state: _I64,
    j: int,
    v: _I64,
    res: _I64,
    pk: _I64,
    trace: bool,
) -> None:
    """``recgen_df1{,w,wr}_i32_step`` of section ``i`` over row ``j``, in place.

    ``coef[i]`` = (b0, b1, b2, a1, a2) int64 words, ``shape[i]`` = (q,
    feedback, p): fraction bits, residue feedback (0/1) and, for a section
    with ``input_residue``, the previous section's fraction bits ``p`` (0
    otherwise). ``v[t]`` is the section's input word, ``res[t]`` the previous
    section's residue; both are overwritten with this section's output
    ``y`` and residue ``e = acc - y 2**q`` (before saturation, as the C's
    ``recgen_round_sat_res_i32``). The state words ``state[i, :, j]`` are
    loaded before the row and stored after it (the C struct in registers,
    as in ``<prefix>_process``); ``pk[i]`` gets the node peaks.
    """
    b0, b1, b2, a1, a2 = coef[i, 0], coef[i, 1], coef[i, 2], coef[i, 3], coef[i, 4]
    q, feedback, p = shape[i, 0], shape[i, 1], shape[i, 2]
    x1, x2, y1, y2 = state[i, _X1, j], state[i, _X2, j], state[i, _Y1, j], state[i, _Y2, j]
    e1 = e2 = r1 = r2 = np.int64(0)
    if feedback:
        e1, e2 = state[i, _E1, j], state[i, _E2, j]
    if p:
        r1, r2 = state[i, _R1, j], state[i, _R2, j]
    m = np.zeros(10, np.int64)  # node peaks, in the order of SECTION_NODES
    for t in range(v.shape[0]):
        x, r = v[t], res[t]
        acc = b0 * x  # int64_t acc = (int64_t)c[0] * x;
        _peak(m, _ACC1, acc, trace)
        acc += b1 * x1  # acc += (int64_t)c[1] * s->x1;
        _peak(m, _ACC2, acc, trace)
        acc += b2 * x2  # acc += (int64_t)c[2] * s->x2;
        _peak(m, _ACC3, acc, trace)
        if p:  # fr = c[0] r + c[1] s->r1 + c[2] s->r2;  acc += recgen_round_i32(fr, p);
            fr = b0 * r + b1 * r1 + b2 * r2
            _peak(m, _FFR, fr, trace)
            acc += _round_shift(fr, p)
            _peak(m, _ACC3R, acc, trace)
        acc -= a1 * y1  # acc += -(int64_t)c[3] * s->y1;
        _peak(m, _ACC4, acc, trace)
        acc -= a2 * y2  # acc += -(int64_t)c[4] * s->y2;
        _peak(m, _ACC5, acc, trace)
        if feedback:  # fb = c[3] s->e1 + c[4] s->e2;  acc -= recgen_round_i32(fb, q);
            fb = a1 * e1 + a2 * e2
            _peak(m, _FB, fb, trace)
            acc -= _round_shift(fb, q)
            _peak(m, _ACC6, acc, trace)
        wide = _round_shift(acc, q)  # y = recgen_round_sat_res_i32(acc, q, &e): round,
        _peak(m, _Y, wide, trace)
        e = acc - wide * (np.int64(1) << q)
        y = _sat(wide, _I32_MIN, _I32_MAX)  # then saturate (never acts in a _nosat step)
        x2, x1, y2, y1 = x1, x, y1, y  # s->x2 = s->x1; s->x1 = x; s->y2 = s->y1; s->y1 = y;
        e2, e1 = e1, e  # s->e2 = s->e1; s->e1 = e;
        r2, r1 = r1, r  # s->r2 = s->r1; s->r1 = r;
        v[t], res[t] = y, e
    state[i, _X1, j], state[i, _X2, j], state[i, _Y1, j], state[i, _Y2, j] = x1, x2, y1, y2
    if feedback:
        state[i, _E1, j], state[i, _E2, j] = e1, e2
    if p:
        state[i, _R1, j], state[i, _R2, j] = r1, r2
    for k in range(10):
        pk[i, k] = m[k]


@_helper
def _out_fixed(
    y: _Word,
    e: _Word,
    gain: _Word,
    qo: _Word,
    res_q: _Word,
    lo: _Word,
    hi: _Word,
    opk: _I64,
    trace: bool,
) -> _Word:
    """``recgen_out_q31`` / ``recgen_out_q15`` (``res_q`` = 0) or ``recgen_out_res_*``.

    ``res_q`` > 0: the last section's residue ``e`` (``res_q`` its fraction
    bits) joins the product. Returns the saturated output word.
    """
    prod = y * gain  # (int64_t)y * c[0]
    _peak(opk, _PROD, prod, trace)
    if res_q:  # + recgen_round_i32((int64_t)e * c[0], q)
        rg = e * gain
        _peak(opk, _RES, rg, trace)
        prod += _round_shift(rg, res_q)
        _peak(opk, _PROD2, prod, trace)
    v = _round_shift(prod, qo)  # recgen_round_sat_i32 / _i16(prod, qo): round,
    _peak(opk, _OUT, v, trace)
    return _sat(v, lo, hi)  # then saturate


@_jit
def fixed_cascade(
    x: NDArray[np.signedinteger[Any]],
    scale: int,
    coef: _I64,
    shape: _I64,
    state: _I64,
    out_stage: _I64,
    out: NDArray[np.signedinteger[Any]],
    peaks: _I64,
    out_peaks: _I64,
    trace: bool,
) -> None:
    """``<prefix>_sample`` of a q31/q15 filter over every sample of every row.

    Parameters
    ----------
    x : (rows, n) int16 or int32
        Input words; ``scale`` (65536 for q15, 1 for q31) is ``recgen_in_*``.
    coef, shape : (sections, 5) int64, (sections, 3) int64
        Per section (b0, b1, b2, a1, a2) and (q, feedback, p), see :func:`_df1_row`.
    state : (sections, words, rows) int64
        The state words ``x1 x2 y1 y2 [e1 e2 [r1 r2]]`` per row, updated in place.
    out_stage : (6,) int64
        Gain word G, output shift qo, the last residue's fraction bits (0:
        no output residue), the output word's min and max, and the clamp
        word (-1: no clamp).
    out : (rows, n), the C output type
        Written with the output words.
    peaks, out_peaks : (rows, sections, 10), (rows, 1, 4) int64
        With ``trace``: ``max |node|`` per row over this call (zero before), in
        the order of :data:`SECTION_NODES` and :data:`OUTPUT_NODES`.
    """
    rows, n = x.shape
    sections = state.shape[0]
    gain, qo, res_q = out_stage[0], out_stage[1], out_stage[2]
    lo, hi, clamp = out_stage[3], out_stage[4], out_stage[5]
    v = np.empty(n, np.int64)  # one row's words between the sections
    res = np.empty(n, np.int64)  # and the residues
    for j in range(rows):
        for t in range(n):
            v[t] = np.int64(x[j, t]) * scale  # v = recgen_in_*(x);
            res[t] = 0
        for i in range(sections):  # v = recgen_df1*_step(&s->sI, &coeff[6 I], v[, r, p]);
            _df1_row(coef, shape, i, state, j, v, res, peaks[j], trace)
        opk = out_peaks[j, 0]
        for t in range(n):
            w = _out_fixed(v[t], res[t], gain, qo, res_q, lo, hi, opk, trace)
            if clamp >= 0:  # recgen_clamp_*(w, lim)
                w = clamp if w > clamp else (-clamp if w < -clamp else w)
            out[j, t] = w


@_helper
def _df2t_step(coef: _Floats, i: int, s: _Floats, x: np.floating[Any]) -> np.floating[Any]:
    """``recgen_df2t_f{32,64}_step`` of section ``i``: each product and sum rounded alone."""
    y: np.floating[Any] = coef[i, 0] * x + s[i, 0]  # y = c[0] * x + s->s1;
    s[i, 0] = coef[i, 1] * x - coef[i, 3] * y + s[i, 1]  # s->s1 = c[1] x - c[3] y + s->s2;
    s[i, 1] = coef[i, 2] * x - coef[i, 4] * y  # s->s2 = c[2] * x - c[4] * y;
    return y


@_helper
def _df2t_step1(coef: _Floats, i: int, s: _Floats, x: np.floating[Any]) -> np.floating[Any]:
    """``recgen_df2t_f{32,64}_step1``, a first-order section: no b2/a2 terms, s2 untouched."""
    y: np.floating[Any] = coef[i, 0] * x + s[i, 0]  # y = c[0] * x + s->s1;
    s[i, 0] = coef[i, 1] * x - coef[i, 3] * y  # s->s1 = c[1] * x - c[3] * y;
    return y


@_jit
def float_cascade(
    x: _Floats,
    coef: _Floats,
    first: NDArray[np.bool_],
    state: _Floats,
    gain: np.floating[Any],
    clamp: np.floating[Any],
    out: _Floats,
) -> None:
    """``<prefix>_sample`` of an f32/f64 filter over every sample of every row.

    ``x``, ``out``: (rows, n) of the variant's type; ``coef``: (sections, 5)
    b0 b1 b2 a1 a2 in that type; ``first``: (sections,) bool, True where the
    section runs the first-order form (``Implementation.first_order``);
    ``state``: (sections, 2, rows) ``s1 s2``, updated in place; ``gain``
    (``recgen_out_*``, 1 after folding) and ``clamp`` (negative: none) are
    scalars of the type.
    """
    rows, n = x.shape
    sections = state.shape[0]
    s = np.empty((sections, 2), x.dtype)
    for j in range(rows):
        for i in range(sections):
            s[i, 0] = state[i, 0, j]
            s[i, 1] = state[i, 1, j]
        for t in range(n):
            v = x[j, t]
            for i in range(sections):
                if first[i]:
                    v = _df2t_step1(coef, i, s, v)
                else:
                    v = _df2t_step(coef, i, s, v)
            v = v * gain  # recgen_out_*(v, c)
            if clamp >= 0:  # y > lim ? lim : (y < -lim ? -lim : y)
                v = clamp if v > clamp else (-clamp if v < -clamp else v)
            out[j, t] = v
        for i in range(sections):
            state[i, 0, j] = s[i, 0]
            state[i, 1, j] = s[i, 1]
