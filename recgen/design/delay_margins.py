"""Stability margins and right-half-plane roots with the exact delay (thesis 8.1).

A closure stage cut at the delay leaves a rational system ``M``
(:class:`recgen.design.loop_plant.DelayCut`); with the pure delay closed
round it the characteristic function is the quasi-polynomial
``f(s) = det(sI - A_M - exp(-s Td) B_M C_M)`` (retarded type, no poles). Its
right-half-plane roots are counted by the argument principle along the
imaginary axis, ``Z = n/2 - arg f |_0^inf / pi`` (:func:`rhp_roots_exact_delay`).
Gain, phase, delay and modulus margins of a loop come from its frequency
response with ``exp(-jw Td)`` on a dense grid with refined crossings
(:func:`loop_margins`), never from Pade.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.optimize
from numpy.typing import NDArray

from recgen.core.errors import DesignError

__all__ = ["Margins", "loop_margins", "MAX_PHASE_POINTS", "rhp_roots_exact_delay"]

#: a loop gain ``L(jw)`` evaluated on a grid of w (rad/s)
LoopGain = Callable[[NDArray[np.float64]], NDArray[np.complex128]]
#: a phase (rad) evaluated on a grid of w (rad/s)
_Phase = Callable[[NDArray[np.float64]], NDArray[np.float64]]


@dataclass(frozen=True)
class Margins:
    """Stability margins of one loop, with the exact delay.

    ``gain_margin_db``: the phase-crossover gain margin closest to 0 dB
    (positive: the gain may rise by that much; negative: it may fall).
    ``phase_margin_deg``: the smallest rotation (either way) that puts a gain
    crossover on -1. ``delay_margin_s``: the least extra delay that does.
    ``modulus_margin``: min over frequency of ``|1 + L(jw)|``.
    """

    gain_margin_db: float | None
    phase_crossover_rad_s: float | None
    phase_margin_deg: float | None
    gain_crossover_rad_s: float | None
    delay_margin_s: float | None
    modulus_margin: float
    modulus_frequency_rad_s: float

    def to_dict(self) -> dict[str, Any]:
        """Plain numbers for design.json."""
        return dataclasses.asdict(self)


def _grid(lo: float, hi: float, n: int = 3000) -> NDArray[np.float64]:
    return np.geomspace(lo, hi, n)


def loop_margins(loop: LoopGain, lo: float, hi: float, n: int = 3000) -> Margins:
    """Margins of a loop ``L(jw)`` (a vectorised callable of w) between lo and hi rad/s.

    Crossings found on a log grid are refined by Brent's method on the
    continuous functions ``log|L|`` and ``Im L``.
    """
    w = _grid(lo, hi, n)
    h = loop(w)
    mag = np.log(np.abs(h))

    def scalar(f: Callable[[np.complex128], float]) -> Callable[[float], float]:
        return lambda x: float(f(loop(np.array([x]))[0]))

    # gain crossovers
    gain_x: list[float] = []
    for i in np.nonzero(np.sign(mag[:-1]) != np.sign(mag[1:]))[0]:
        f = scalar(lambda v: np.log(abs(v)))
        gain_x.append(scipy.optimize.brentq(f, w[i], w[i + 1], rtol=1e-10))
    # phase crossovers: Im L changes sign with Re L < 0; only the few nearest 0 dB on
    # the grid are refined (the delay makes many far-off crossings at high frequency)
    phase_x: list[float] = []
    im = h.imag
    cand = [
        i
        for i in np.nonzero(np.sign(im[:-1]) != np.sign(im[1:]))[0]
        if h[i].real < 0.0 or h[i + 1].real < 0.0
    ]
    cand.sort(key=lambda i: min(abs(mag[i]), abs(mag[i + 1])))
    for i in cand[:4]:
        x = scipy.optimize.brentq(scalar(lambda v: v.imag), w[i], w[i + 1], rtol=1e-10)
        if loop(np.array([x]))[0].real < 0.0:
            phase_x.append(x)
    gm: float | None = None
    gm_w: float | None = None
    for x in phase_x:
        g = -20.0 * math.log10(abs(loop(np.array([x]))[0]))
        if gm is None or abs(g) < abs(gm):
            gm, gm_w = g, x
    pm: float | None = None
    pm_w: float | None = None
    dm: float | None = None
    for x in gain_x:
        ang = math.degrees(np.angle(loop(np.array([x]))[0]))  # (-180, 180]
        lag_to_minus_one = (ang + 180.0) % 360.0  # extra lag that reaches -1
        rot = min(lag_to_minus_one, 360.0 - lag_to_minus_one)
        if pm is None or rot < pm:
            pm, pm_w = rot, x
        d = math.radians(lag_to_minus_one) / x
        if dm is None or d < dm:
            dm = d
    dist = np.abs(1.0 + h)
    k = int(np.argmin(dist))
    lo_k, hi_k = w[max(k - 1, 0)], w[min(k + 1, w.size - 1)]
    res = scipy.optimize.minimize_scalar(
        lambda x: abs(1.0 + loop(np.array([x]))[0]), bounds=(lo_k, hi_k), method="bounded"
    )
    mm, mm_w = (float(res.fun), float(res.x)) if res.fun < dist[k] else (float(dist[k]), w[k])
    return Margins(
        gain_margin_db=None if gm is None else float(gm),
        phase_crossover_rad_s=None if gm_w is None else float(gm_w),
        phase_margin_deg=None if pm is None else float(pm),
        gain_crossover_rad_s=None if pm_w is None else float(pm_w),
        delay_margin_s=None if dm is None else float(dm),
        modulus_margin=mm,
        modulus_frequency_rad_s=float(mm_w),
    )


#: Most frequencies :func:`rhp_roots_exact_delay` evaluates (the lab's loops need ~3000).
MAX_PHASE_POINTS = 200_000
_PHASE_CHUNK = 8192


def _slogdet_phase(a: NDArray[np.float64], bc: NDArray[np.float64], delay: float) -> _Phase:
    """``w -> arg det(jw I - a - exp(-jw delay) bc)`` by batched LU (any ``a``)."""
    n = a.shape[0]

    def phase(w: NDArray[np.float64]) -> NDArray[np.float64]:
        out = np.empty(w.size)
        for i in range(0, w.size, _PHASE_CHUNK):  # bounded memory: n x n per point
            s = 1j * w[i : i + _PHASE_CHUNK]
            mats = (
                s[:, None, None] * np.eye(n)[None]
                - a[None]
                - np.exp(-s * delay)[:, None, None] * bc[None]
            )
            sign, _ = np.linalg.slogdet(mats)
            out[i : i + _PHASE_CHUNK] = np.angle(sign)
        return out

    return phase


def _modal_phase(
    a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64], delay: float
) -> _Phase | None:
    """The same phase in O(n) per frequency from the modes of ``a``, or None.

    ``bc`` has rank one, so ``det(sI - a - e bc) = det(sI - a) (1 - e c (sI - a)^-1 b)``
    with ``det(sI - a) = prod(s - lam_i)`` and ``c (sI - a)^-1 b = sum r_i / (s - lam_i)``:
    the phase is the sum of the factors' angles (no determinant per point, and
    no overflow of the product). None when the eigenvectors are badly
    conditioned; a frequency that hits a mode exactly (``s = lam_i``, e.g. the
    integrators' s = 0) is left to :func:`_slogdet_phase`.
    """
    n = a.shape[0]
    if n == 0:
        return None
    lam, v = np.linalg.eig(a)
    if np.linalg.cond(v) > 1e6:
        return None
    res = (c @ v) * np.linalg.solve(v, b.astype(complex))
    exact = _slogdet_phase(a, np.outer(b, c), delay)

    def phase(w: NDArray[np.float64]) -> NDArray[np.float64]:
        out = np.empty(w.size)
        for i in range(0, w.size, _PHASE_CHUNK):
            s = 1j * w[i : i + _PHASE_CHUNK]
            diff = s[:, None] - lam[None, :]
            hit = np.any(diff == 0.0, axis=1)
            diff[hit] = 1.0  # those points are done by the determinant below
            loop = np.exp(-s * delay) * np.sum(res[None, :] / diff, axis=1)
            total = np.sum(np.angle(diff), axis=1) + np.angle(1.0 - loop)
            part = np.angle(np.exp(1j * total))
            if np.any(hit):
                part[hit] = exact(w[i : i + _PHASE_CHUNK][hit])
            out[i : i + _PHASE_CHUNK] = part
        return out

    return phase


def _finite_phase(
    phase: _Phase, a: NDArray[np.float64], bc: NDArray[np.float64], delay: float
) -> _Phase:
    """``phase`` with its non-finite points redone: a mode of vanishing damping (a damping
    ratio of 1e-300 puts an eigenvalue within rounding of the axis) makes ``1 / (s - lam)``
    overflow there; the determinant's phase is taken instead, and at a frequency a hair
    off the grid point when even that is not finite (the phase is continuous there)."""
    exact = _slogdet_phase(a, bc, delay)

    def out(w: NDArray[np.float64]) -> NDArray[np.float64]:
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            ph = np.asarray(phase(w), dtype=float)
        bad = ~np.isfinite(ph)
        if np.any(bad):
            with np.errstate(all="ignore"):
                ph[bad] = exact(w[bad])
            bad = ~np.isfinite(ph)
            for k in range(1, 4):
                if not np.any(bad):
                    break
                with np.errstate(all="ignore"):
                    ph[bad] = exact(w[bad] * (1.0 + 1e-9 * k))
                bad = ~np.isfinite(ph)
            if np.any(bad):
                raise DesignError(
                    "the closed loop's phase cannot be evaluated with the exact delay (a mode "
                    "sits on the imaginary axis within rounding): give [mechanics] a damping "
                    "ratio of at least 1e-9, or 0 for none"
                )
        return ph

    return out


def rhp_roots_exact_delay(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    c: NDArray[np.float64],
    delay: float,
    origin_roots: int = 0,
) -> int:
    """Right-half-plane roots of ``det(sI - a - exp(-s delay) b c)`` (argument principle).

    The function is entire and of retarded type (principal term ``s^n``), so
    along the imaginary axis ``arg f(j inf) - arg f(0) = pi (n/2 - Z)``.
    ``origin_roots`` roots known to sit at s = 0 (a free rigid-body mode) are
    stepped round on the right: the phase is taken from ``0+`` and
    ``Z = (n - m)/2 - arg f |_0+^inf / pi``. The phase is sampled on a log
    grid and refined by bisection wherever it jumps by more than 0.3 rad.

    The search is bounded: more than :data:`MAX_PHASE_POINTS` frequencies
    (a loop gain many decades above ``1 / delay``: the phase winds faster
    than any grid follows) raise :class:`DesignError` instead of running for
    minutes and filling the memory.
    """
    n = a.shape[0]
    bc = np.outer(b, c)
    if delay == 0.0:
        ev = np.linalg.eigvals(a + bc)
        ev = np.sort_complex(ev[np.argsort(np.abs(ev))][origin_roots:])
        return int(np.sum(ev.real > 0.0))
    # spectral radius of a + e bc over unit-modulus e: one batched eigvals call
    turns = np.exp(1j * np.arange(8))[:, None, None]
    rho = max(float(np.max(np.abs(np.linalg.eigvals(a[None] + turns * bc[None])))), 1.0 / delay)
    w_max = 2e3 * rho * max(n, 1)
    w_min = 1e-6 * rho
    phase = _finite_phase(
        _modal_phase(a, b, c, delay) or _slogdet_phase(a, bc, delay), a, bc, delay
    )

    start = [0.0] if origin_roots == 0 else []
    w = np.concatenate([start, np.geomspace(w_min, w_max, 1500)])
    ph = phase(w)
    for _ in range(25):
        jump = np.abs(np.angle(np.exp(1j * (ph[1:] - ph[:-1]))))
        bad = np.nonzero(jump > 0.3)[0]
        bad = bad[(w[bad + 1] - w[bad]) > 1e-9 * w[bad + 1]]
        if bad.size == 0:
            break
        if w.size + bad.size > MAX_PHASE_POINTS:
            raise DesignError(
                f"the closed loop with the exact {delay:.3g} s delay cannot be checked: its "
                f"gain (up to {rho:.3g} rad/s) is so far above 1 / delay that the phase "
                f"winds faster than {MAX_PHASE_POINTS} frequencies follow; such a loop is "
                "not realisable: lower rec.output_gain or the speed-loop rates, or check "
                "the inertias and the bases"
            )
        mid = 0.5 * (w[bad] + w[bad + 1])
        w = np.insert(w, bad + 1, mid)
        ph = np.insert(ph, bad + 1, phase(mid))
    total = float(np.sum(np.angle(np.exp(1j * np.diff(ph)))))
    z = (n - origin_roots) / 2.0 - total / math.pi
    zi = round(z)
    if abs(z - zi) > 0.25:  # a root on (or extremely near) the axis
        return max(int(math.ceil(z)), 0)
    return int(zi)
