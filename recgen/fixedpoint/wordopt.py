"""Integer coefficient words closest in response to the design (a closest-vector problem).

Rounding each coefficient on its own is not the best integer choice for poles
near ``z = 1``: there the response is very sensitive to ``a1``/``a2``, and the
rounding errors of all words add up. :func:`optimise_words` instead picks the
integer words whose cascade impulse response is closest (least squares, i.e.
the RMS output error for white input) to the unquantised design. To first
order the response error is ``r + J d`` (``r`` the error of plain rounding,
``J`` the response change per word step, ``d`` the integer steps), so the best
``d`` solves a closest-vector problem; the columns of ``J`` are nearly
collinear, so it is solved exactly by Schnorr-Euchner enumeration on an
LLL-reduced basis, with a small ridge term that keeps the steps to a few
hundred (the linear model stays exact to ~1e-12 there). The result is then
re-evaluated exactly and kept only if it beats plain rounding.

Structure that plain rounding preserves is kept: words that round to zero
stay zero, and numerator words that round to equal (or opposite) values stay
tied, so zeros on the unit circle (notch, ``z = -1`` from the bilinear
transform, a DC block) stay on it.

The float32 variant gets the same search (:func:`optimise_float32_words`):
the step of a word is its own float32 ulp (``nextafter``), so the lattice is
scaled per word, and the output gain stays 1 (it is folded into the last
numerator). f64 keeps nearest rounding (its coefficient error is ~1e-16).
"""

from __future__ import annotations

import math
from typing import cast

import numpy as np
from numpy.typing import NDArray
from scipy import signal

from recgen.discrete.sos import impulse_length

__all__ = ["optimise_words", "optimise_float32_words", "closest_vector", "response_error"]

#: Ridge: a step of RIDGE_STEPS words (integer words or float32 ulps) costs as much as the
#: whole rounding error / p.
RIDGE_STEPS = 1024.0
#: Impulse-response samples used for the least-squares fit (longer responses are truncated).
MAX_SAMPLES = 65536
_MAX_NODES = 200_000


def _r_factor(b: NDArray[np.float64]) -> NDArray[np.float64]:
    """The R of ``b``'s QR decomposition (numpy's stubs type ``mode="r"`` as the full result)."""
    return cast("NDArray[np.float64]", np.linalg.qr(b, mode="r"))


def _lll(
    basis: NDArray[np.float64], delta: float = 0.75
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """LLL-reduce the columns of ``basis``: (reduced, U) with reduced = basis @ U, U unimodular."""
    b = basis.copy()
    p = b.shape[1]
    u = np.eye(p, dtype=np.int64)
    k = 1
    for _ in range(20_000):
        if k >= p:
            break
        for j in range(k - 1, -1, -1):
            r = _r_factor(b)
            m = round(r[j, k] / r[j, j]) if r[j, j] != 0.0 else 0
            if m:
                b[:, k] -= m * b[:, j]
                u[:, k] -= m * u[:, j]
        r = _r_factor(b)
        if r[k, k] ** 2 + r[k - 1, k] ** 2 >= delta * r[k - 1, k - 1] ** 2:
            k += 1
        else:
            b[:, [k - 1, k]] = b[:, [k, k - 1]]
            u[:, [k - 1, k]] = u[:, [k, k - 1]]
            k = max(k - 1, 1)
    return b, u


def closest_vector(jac: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Integer ``d`` minimising ``||r + jac d||^2`` (never worse than ``d = 0``)."""
    p = jac.shape[1]
    if p == 0:
        return np.zeros(0, dtype=np.int64)
    q0, r0 = np.linalg.qr(jac)  # same lattice (Gram matrix) in p x p: LLL works on r0
    y0 = q0.T @ r
    red, u = _lll(r0)
    q, rr = np.linalg.qr(red)
    y = q.T @ y0
    # the best squared distance so far and its d (d = 0 is the starting radius)
    best_v: list[float] = [float(y @ y)]
    best_d: list[NDArray[np.float64]] = [np.zeros(p)]
    d = np.zeros(p)
    nodes = [0]

    def search(k: int, partial: float) -> None:
        c = -(y[k] + rr[k, k + 1 :] @ d[k + 1 :]) / rr[k, k]
        m = float(np.round(c))
        s = 1.0 if c >= m else -1.0
        n = 0
        while nodes[0] < _MAX_NODES:
            nodes[0] += 1
            # zigzag m, m+s, m-s, m+2s, ...: |cand - c| never decreases, so stop at the radius
            cand = m if n == 0 else (m + s * ((n + 1) // 2) if n % 2 else m - s * (n // 2))
            v = partial + (rr[k, k] * (cand - c)) ** 2
            if v >= best_v[0]:
                return
            d[k] = cand
            if k == 0:
                best_v[0], best_d[0] = v, d.copy()
            else:
                search(k - 1, v)
            n += 1

    search(p - 1, 0.0)
    return u @ np.round(best_d[0]).astype(np.int64)


def _rows(words: list[np.ndarray], shifts: list[int]) -> np.ndarray:
    out = []
    for w, s in zip(words, shifts, strict=True):
        c = w / 2.0 ** (31 - s)
        out.append([c[0], c[1], c[2], 1.0, c[3], c[4]])
    return np.array(out, dtype=float)


def response_error(
    words: list[np.ndarray], shifts: list[int], gw: float, sg: int, h_design: np.ndarray
) -> float:
    """||h_quantised - h_design||_2 of the whole cascade with its output gain word."""
    delta = np.zeros(len(h_design))
    delta[0] = 1.0
    h = signal.sosfilt(_rows(words, shifts), delta) * (gw / 2.0 ** (31 - sg))
    return float(np.linalg.norm(h - h_design))


def _ties(w: np.ndarray) -> tuple[list[int], dict[int, tuple[int, int]]]:
    """Free word indices and {tied index: (source, sign)} that keep rounding's structure.

    Words [b0 b1 b2 a1 a2] of equal magnitude stay tied: ``b2``/``b1`` to
    ``b0`` (zeros on the unit circle) and ``a1``/``a2`` to the numerator word
    of the same delay (a bilinear notch has ``b1 == a1``: constant input
    cancels in ``b1 x - a1 y`` exactly, so a float DF2T holds DC at rest).
    """
    tie: dict[int, tuple[int, int]] = {}
    for j, src in ((2, 0), (1, 0), (3, 1), (4, 2)):
        if w[j] != 0 and abs(w[j]) == abs(w[src]):
            root, sgn = tie.get(src, (src, 1))
            tie[j] = (root, sgn * (1 if w[j] == w[src] else -1))
    free = [j for j in range(5) if w[j] != 0 and j not in tie]
    return free, tie


def _design_response(rows: np.ndarray, gain: float, radius: float) -> np.ndarray:
    """Impulse response of the unquantised cascade, long enough to decay (at most MAX_SAMPLES)."""
    n = min(impulse_length(radius, 1e-12) * (len(rows) + 1), MAX_SAMPLES)
    delta = np.zeros(n)
    delta[0] = 1.0
    response: NDArray[np.float64] = signal.sosfilt(rows, delta) * gain  # scipy is untyped
    return response


def _closest_steps(
    rq: np.ndarray,
    g: float,
    steps: list[np.ndarray],
    structure: list[tuple[list[int], dict[int, tuple[int, int]]]],
    h_design: np.ndarray,
    gain_word: float | None,
    ridge_steps: float,
) -> list[tuple[int, int, int]]:
    """(section, word, integer steps) closest in response, to first order, for any word format.

    ``rq`` are the (N, 6) rows of the rounded words in real units, ``g`` the
    real output gain, ``steps[i][j]`` the real change of word ``j`` of
    section ``i`` per step and ``structure[i]`` its free words and ties
    (:func:`_ties`). With ``gain_word`` (the rounded gain word) the gain is
    one more integer unknown (section index -1). A Jacobian column is the
    response's derivative in a word times its step: exact for numerator
    words (the response is linear in them), ``-z^-k Y/A`` for ``a_k``.
    """
    delta = np.zeros(len(h_design))
    delta[0] = 1.0
    h0 = signal.sosfilt(rq, delta) * g
    res = h0 - h_design
    cols: list[np.ndarray] = []
    slots: list[tuple[int, int]] = []
    for i in range(len(rq)):
        others = np.delete(rq, i, axis=0)
        base = signal.sosfilt(others, delta) * g if len(others) else delta * g
        den = np.r_[1.0, rq[i, 4:]]
        y_i = signal.lfilter(rq[i, :3], den, base)
        free, tie = structure[i]
        for j in free:
            step = steps[i][j]
            num = np.zeros(3)
            if j < 3:
                num[j] = step
                pole = np.zeros(3)  # denominator words tied to this numerator word
                for jj, (src, sgn) in tie.items():
                    if src == j and jj < 3:
                        num[jj] = sgn * step
                    elif src == j:
                        pole[jj - 2] = -sgn * step
                col = signal.lfilter(num, den, base)
                cols.append(col + signal.lfilter(pole, den, y_i) if pole.any() else col)
            else:
                num[j - 2] = -step
                cols.append(signal.lfilter(num, den, y_i))
            slots.append((i, j))
    if gain_word is not None:
        cols.append(h0 / gain_word)
        slots.append((-1, -1))
    jac = np.array(cols).T
    p = jac.shape[1]
    if p == 0:
        return []
    ridge = np.sqrt(float(res @ res) / p) / ridge_steps
    d = closest_vector(np.vstack([jac, ridge * np.eye(p)]), np.r_[res, np.zeros(p)])
    return [(i, j, int(dd)) for (i, j), dd in zip(slots, d, strict=True)]


def optimise_words(
    rows: np.ndarray, gain: float, shifts: list[int], sg: int, radius: float
) -> tuple[list[np.ndarray], float]:
    """(section words [b0 b1 b2 a1 a2] per section, output gain word): least-squares closest.

    ``rows`` is the (N, 6) normalised design, ``gain`` its output gain,
    ``shifts``/``sg`` the chosen Q formats and ``radius`` the largest pole
    radius (for the response length). Plain rounding is returned when the
    optimised words do not respond closer to the design.
    """
    h_design = _design_response(rows, gain, radius)
    words = [
        np.round(np.r_[r[:3], r[4:]] * 2.0 ** (31 - s)) for r, s in zip(rows, shifts, strict=True)
    ]
    gw = float(np.round(gain * 2.0 ** (31 - sg)))
    steps = [np.full(5, 2.0 ** -(31 - s)) for s in shifts]
    structure = [_ties(w) for w in words]
    found = _closest_steps(
        _rows(words, shifts), gw / 2.0 ** (31 - sg), steps, structure, h_design, gw, RIDGE_STEPS
    )
    new = [w.copy() for w in words]
    new_g = gw
    for i, j, dd in found:
        if i < 0:
            new_g += float(dd)
            continue
        new[i][j] += dd
        for jj, (src, sgn) in structure[i][1].items():
            if src == j:
                new[i][jj] += sgn * dd
    if response_error(new, shifts, new_g, sg, h_design) < response_error(
        words, shifts, gw, sg, h_design
    ):
        return new, new_g
    return words, gw


def _ulp_steps(w: float, d: int) -> float:
    """``w`` (a nonzero float32) moved ``d`` float32 ulps away from zero (toward it when d < 0).

    Consecutive float32 magnitudes have consecutive bit patterns, so this is
    ``nextafter`` applied ``|d|`` times; NaN when the move would cross zero
    or leave the finite range.
    """
    bits = int(np.abs(np.float32(w)).view(np.int32)) + d
    if not 0 < bits < 0x7F800000:
        return math.nan
    return float(math.copysign(float(np.int32(bits).view(np.float32)), float(w)))


def optimise_float32_words(rows: np.ndarray, radius: float) -> list[np.ndarray]:
    """float32 words [b0 b1 b2 a1 a2] per section (as float64 values), closest in response.

    The float counterpart of :func:`optimise_words` for the DF2T variants,
    whose output gain is 1 (folded into the last numerator, so it stays 1):
    the unknowns are the float32 ulp steps of each stored word (a word's ulp
    is its own step, so the lattice is scaled per word), solved by the same
    closest-vector search, applied with ``nextafter``, re-evaluated in
    float64 of the float32 words and kept only when closer to the design
    than nearest rounding. Zero words and ties are kept as in
    :func:`optimise_words`.

    Parameters
    ----------
    rows : numpy.ndarray
        The (N, 6) per-unit design sections ``b0 b1 b2 1 a1 a2``.
    radius : float
        The largest designed pole radius (sets the response length).

    Returns
    -------
    list of numpy.ndarray
        Per section the five words, each value exactly a float32.
    """
    h_design = _design_response(rows, 1.0, radius)
    words = [np.r_[r[:3], r[4:]].astype(np.float32).astype(float) for r in rows]
    steps = [np.spacing(w.astype(np.float32)).astype(float) for w in words]
    structure = [_ties(w) for w in words]
    unit = [31] * len(words)  # shift 31: _rows and response_error take the words as they are
    found = _closest_steps(_rows(words, unit), 1.0, steps, structure, h_design, None, RIDGE_STEPS)
    new = [w.copy() for w in words]
    for i, j, dd in found:
        new[i][j] = _ulp_steps(words[i][j], dd)
        for jj, (src, sgn) in structure[i][1].items():
            if src == j:
                new[i][jj] = sgn * new[i][j]
    if not all(np.all(np.isfinite(w)) for w in new):
        return words
    closer = response_error(new, unit, 1.0, 31, h_design) < response_error(
        words, unit, 1.0, 31, h_design
    )
    return new if closer else words
