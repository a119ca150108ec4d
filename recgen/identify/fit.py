"""Fit the drive model to both FRFs at once: weighted frequency-domain least squares.

Model (per unit, s = jw, T the sample time)::

    G_torque = R e^{-s Td}       (J2/JT) (w0^2 + 2 z w0 s) / (s^2 + 2 z w0 s + w0^2)
    G_speed  = R e^{-s (Td+Ts)}  (w0/wz)^2 (s^2 + 2 z wz^2/w0 s + wz^2)
                                 / (JT s (s^2 + 2 z w0 s + w0^2))

with ``J2/JT = 1 - (wz/w0)^2``, R the torque regulator, ``Tr/(s+Tr)`` (order
1) or ``wr^2/(s^2 + 2 zr wr s + wr^2)`` (order 2), and Ts the speed sensor's
own lag (a pulse tach's count difference alone is half a sample), evaluated
as the log sees it (:mod:`recgen.identify.model`): the torque reference held
over each sample, the outputs sampled, the delay Td the drive's own (whole
samples and its fraction exact). The continuous ``H G(jw)`` with the hold
``H = (1 - e^{-sT}) / (sT)`` leaves out the images of a sampled response:
a few per cent of the motor speed near half Nyquist, a misfit of many
times a PRBS record's noise.

The residual of a bin is the complex log error ``log(G_model/G_meas)``
(log magnitude and wrapped phase), weighted by the inverse of its standard
deviation, so that
``scipy.optimize.least_squares`` minimises a chi-square and the parameter
standard errors follow from the Jacobian, ``cov = s^2 (J^T J)^-1`` with
``s^2`` the reduced chi-square when above 1 (the model misses the data by
more than their noise; below 1 the segments' own noise stands). The weight
of a bin is the FRF's own noise (:mod:`recgen.identify.frf`, ``noise_*``):
its absolute size over the model's ``|G|`` (a refit once the model is
known), not the measured one, which would favour bins that came out high.
``benchmarks/bench_identify_coverage.py`` checks the 95 % intervals hold
the truth 95 % of the time.

Further modes (a chain of inertias): the motor's mobility is the product of
one two-inertia factor per mode, the first shaft's torque ``1 - J1 s G_w``;
a mode is added where the normalised residuals are largest while it lowers
the chi-square clearly (:func:`identify`), and :func:`chain_from_modes`
turns the modes into the chain's inertias and springs (Cauer form).

The delay is found two ways. **Sequential** (thesis sec. 5.1.3): fit the
magnitudes with no delay (a delay has none), then add linear phase until
the phases match, channel by channel (both must give the same lag: the
thesis' sanity check). **Joint**: every parameter at once from the
sequential start. Both are reported; the joint one is the result.

Without a shaft torque (``frf.has_torque`` False) the speed response alone is
fitted: its resonance peak and anti-resonance dip give the mode, its
rigid-body slope ``1/(JT s)`` (the excitation in per-unit torque) the
inertia, its magnitude and phase roll-off the regulator and delay; the speed
sensor's own lag cannot be told from the drive's delay, so it is fixed at 0
and the delay holds both.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Protocol

import numpy as np
import scipy.optimize
from numpy.polynomial import polynomial as P
from numpy.typing import NDArray

from recgen.core.errors import DesignError
from recgen.identify.frf import Frf
from recgen.identify.model import Mode, Params, sampled_response
from recgen.identify.traces import prbs_amplitude, torque_hold

if TYPE_CHECKING:
    from recgen.identify.traces import Trace

__all__ = [
    "COHERENCE_FLOOR",
    "ORDER2_GAIN",
    "Fit",
    "Identification",
    "model_response",
    "fit_band",
    "fit_order",
    "identify",
]

#: Bins whose coherence (either channel) is below this are mostly noise and are left out
#: (with 4 averages, pure noise reaches 0.5 one time in eight).
COHERENCE_FLOOR = 0.5
#: The second-order regulator is chosen when its chi-square is below this share of the first's.
ORDER2_GAIN = 0.8
_DELAY_MAX = 0.05  # s: the delay scan's upper end
_MS = 1e-3

#: Search bounds in the fitted coordinates: log of the positive values, delays in ms.
_BOUNDS = {
    "resonance": (np.log(1.0), np.log(1e4)),
    "antiresonance": (np.log(1.0), np.log(1e4)),
    "inertia": (np.log(1e-3), np.log(1e3)),
    "damping_ratio": (np.log(1e-5), np.log(0.9)),
    "bandwidth": (np.log(5.0), np.log(1e5)),
    "regulator_damping": (np.log(0.3), np.log(2.0)),
    "delay": (0.0, 1e3 * _DELAY_MAX),
    "speed_delay": (-5.0, 1e3 * _DELAY_MAX),
}
_POSITIVE = ("resonance", "antiresonance", "inertia", "damping_ratio", "bandwidth")

#: The bins fitted per channel: torque, speed.
Band = tuple[NDArray[np.bool_], NDArray[np.bool_]]
_Response = tuple[NDArray[np.complex128], NDArray[np.complex128]]


class _LeastSquares(Protocol):
    """What is read of ``scipy.optimize.least_squares``' result (scipy ships no types)."""

    x: NDArray[np.float64]
    cost: float
    fun: NDArray[np.float64]
    jac: NDArray[np.float64]


def _names(order: int, modes: int = 1, speed_delay: bool = True) -> tuple[str, ...]:
    extra = ("regulator_damping",) if order == 2 else ()
    more = tuple(
        f"{key}_{k}"
        for k in range(2, modes + 1)
        for key in ("resonance", "antiresonance", "damping_ratio")
    )
    return (*_POSITIVE, *extra, *more, "delay", *(("speed_delay",) if speed_delay else ()))


def _bounds(name: str) -> tuple[float, float]:
    """Search bounds of a parameter; a further mode's take the first mode's."""
    return _BOUNDS[name.rsplit("_", 1)[0] if name[-1].isdigit() else name]


def mode_count(p: Mapping[str, float]) -> int:
    """Modes in a parameter set: 1 plus each ``resonance_k``."""
    return 1 + sum(1 for k in p if k.startswith("resonance_"))


def modes_of(p: Mapping[str, float]) -> list[Mode]:
    """(resonance, anti-resonance, damping ratio) of every mode, lowest resonance first."""
    out = [(p["resonance"], p["antiresonance"], p["damping_ratio"])]
    for k in range(2, mode_count(p) + 1):
        out.append((p[f"resonance_{k}"], p[f"antiresonance_{k}"], p[f"damping_ratio_{k}"]))
    return sorted(out)


def model_response(
    p: Mapping[str, float], w: NDArray[np.float64], sample_time: float, order: int
) -> _Response:
    """(G_torque, G_speed) of the model with parameters ``p`` at ``w`` (rad/s): the
    continuous drive sampled every ``sample_time``, its torque reference held
    (:mod:`recgen.identify.model`)."""
    return sampled_response(p, w, sample_time, order, modes_of(p))


def fit_band(frf: Frf) -> Band:
    """Bins fitted per channel (torque, speed): excited, below half Nyquist, coherence at
    least :data:`COHERENCE_FLOOR` in that channel (a speed dip at the anti-resonance loses
    the speed bins there, not the torque ones)."""
    nyq = np.pi / frf.sample_time
    common = frf.band & (frf.w <= 0.5 * nyq)
    return (
        common & (_smooth(frf.coherence_torque) >= COHERENCE_FLOOR),
        common & (_smooth(frf.coherence_speed) >= COHERENCE_FLOOR),
    )


def _smooth(coherence: NDArray[np.float64], bins: int = 7) -> NDArray[np.float64]:
    """Running mean over ``bins`` bins: with few averages a noise-only bin often shows a
    high coherence by chance, a run of them rarely does."""
    kernel = np.ones(bins) / bins
    padded = np.pad(coherence, bins // 2, mode="edge")
    smoothed: NDArray[np.float64] = np.convolve(padded, kernel, mode="valid")
    return smoothed


@dataclass(frozen=True)
class Fit:
    """One model order's fit: values, standard errors, goodness, the sequential delays."""

    order: int
    values: dict[str, float]
    stderr: dict[str, float]
    chi2: float
    dof: int
    rms_db: float
    rms_deg: float
    sequential_delay: float
    sequential_speed_delay: float
    torque_fit_percent: float
    speed_fit_percent: float
    #: the fitted parameters in the order of ``correlation``'s rows
    names: tuple[str, ...] = ()
    correlation: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 0)))
    #: parameters that ran to a search bound (their standard error means nothing)
    at_bound: tuple[str, ...] = ()
    #: normalised complex log errors per channel (torque, speed) on the fitted bins:
    #: real and imaginary parts each unit variance where the model is right
    residuals: _Response = (np.zeros(0, dtype=complex), np.zeros(0, dtype=complex))

    @property
    def reduced_chi2(self) -> float:
        return self.chi2 / max(self.dof, 1)


@dataclass(frozen=True)
class Identification:
    """Both orders' fits, the chosen one, and the data they came from."""

    frf: Frf
    band: Band  # fitted bins: torque channel, speed channel
    fits: dict[int, Fit]
    chosen: int
    coherence_min: float
    notes: tuple[str, ...] = field(default=())
    #: the chosen order's fit with every further mode the data show, when there is one
    multimode: Fit | None = None

    @property
    def fit(self) -> Fit:
        return self.multimode if self.multimode is not None else self.fits[self.chosen]

    @property
    def modes(self) -> int:
        return mode_count(self.fit.values)

    @property
    def fitted(self) -> NDArray[np.bool_]:
        """Bins fitted in either channel."""
        return self.band[0] | self.band[1]

    @property
    def fitted_bins(self) -> int:
        """Bins fitted, both channels counted."""
        return int(self.band[0].sum() + self.band[1].sum())


class _Problem:
    """The data of one fit: measured FRFs and weights on the band."""

    def __init__(self, frf: Frf, band: Band, order: int, modes: int = 1) -> None:
        bt, bs = band
        self.w = frf.w[bt | bs]  # the model is evaluated on the union, each channel on its bins
        self.kt = bt[bt | bs]
        self.ks = bs[bt | bs]
        self.wt_w = frf.w[bt]
        self.ws_w = frf.w[bs]
        self.t = frf.torque[bt]
        self.s = frf.speed[bs]
        self.inv_t = 1.0 / self.t
        self.inv_s = 1.0 / self.s
        # each of a bin's two real residuals (log magnitude, phase) has noise / sqrt(2);
        # the noise in absolute terms (|G| times it) is what the segments measured
        self.abs_t = frf.noise_torque[bt] * np.abs(self.t) / np.sqrt(2.0)
        self.abs_s = frf.noise_speed[bs] * np.abs(self.s) / np.sqrt(2.0)
        self.reweight(None)
        self.coh = np.concatenate([frf.coherence_torque[bt], frf.coherence_speed[bs]])
        self.dt = frf.sample_time
        self.order = order
        #: no torque bin (no shaft torque sensor): the speed sensor lag is not separable
        self.speed_only = not np.any(bt)
        self.names = _names(order, modes, speed_delay=not self.speed_only)

    def reweight(self, p: Mapping[str, float] | None) -> None:
        """Weights 1/sigma of the log error: the absolute noise over |G| of the model ``p``
        (None: of the measurement). Over the measured |G| a bin that came out high
        would weigh more and pull the fit up; over the model's it does not."""
        if p is None:
            gt, gs = np.abs(self.t), np.abs(self.s)
        else:
            gt, gs = (np.abs(g) for g in model_response(p, self.w, self.dt, self.order))
            gt, gs = gt[self.kt], gs[self.ks]
        self.wt = gt / np.maximum(self.abs_t, 1e-7 * gt)
        self.ws = gs / np.maximum(self.abs_s, 1e-7 * gs)

    def unpack(
        self, x: NDArray[np.float64], free: tuple[str, ...], fixed: Mapping[str, float]
    ) -> Params:
        p = dict(fixed)
        for name, v in zip(free, x, strict=True):
            p[name] = v * _MS if name in ("delay", "speed_delay") else float(np.exp(v))
        return p

    @staticmethod
    def pack(p: Mapping[str, float], free: tuple[str, ...]) -> NDArray[np.float64]:
        return np.array(
            [p[n] / _MS if n in ("delay", "speed_delay") else np.log(p[n]) for n in free]
        )

    def errors(self, p: Mapping[str, float]) -> _Response:
        gt, gs = model_response(p, self.w, self.dt, self.order)
        return np.log(gt[self.kt] * self.inv_t), np.log(gs[self.ks] * self.inv_s)

    def residual(self, p: Mapping[str, float], parts: str = "both") -> NDArray[np.float64]:
        et, es = self.errors(p)
        et, es = et * self.wt, es * self.ws
        if parts == "magnitude":
            return np.concatenate([et.real, es.real])
        return np.concatenate([et.real, et.imag, es.real, es.imag])


def _start_from_speed(prob: _Problem) -> Params:
    """Starting values from the speed response alone: ``w |G_w|`` peaks at the resonance
    and dips at the anti-resonance below it; the peak's height gives the damping,
    ``(w0^2 - wz^2) / (2 zeta wz^2 JT)``."""
    ws = np.abs(prob.s) * prob.ws_w
    k0 = int(np.argmax(ws))
    w0 = float(prob.ws_w[k0])
    below = prob.ws_w < w0
    if not np.any(below):
        raise DesignError(
            "the motor speed response peaks at the lowest fitted frequency: no resonance in "
            "the band; excite lower frequencies (longer PRBS period) or check the columns"
        )
    kz = int(np.argmin(np.where(below, ws, np.inf)))
    wz = float(prob.ws_w[kz])
    low = prob.ws_w < 0.7 * wz
    if not np.any(low):
        low = np.zeros_like(below)
        low[: min(3, low.size)] = True
    wl = prob.ws_w[low]
    shape = np.abs((w0 / wz) ** 2 * (wz * wz - wl * wl) / (w0 * w0 - wl * wl))
    jt = float(np.median(shape / (wl * np.abs(prob.s[low]))))
    zeta = float(np.clip((w0 * w0 - wz * wz) / (2.0 * wz * wz * jt * ws[k0]), 1e-4, 0.3))
    return dict(resonance=w0, antiresonance=wz, inertia=jt, damping_ratio=zeta)


def _start(prob: _Problem) -> Params:
    """Starting values read off the measured FRFs (peak, dip, low-frequency slope)."""
    if prob.speed_only:
        return _start_from_speed(prob)
    mag_t = np.abs(prob.t)
    k0 = int(np.argmax(mag_t))
    w0 = float(prob.wt_w[k0])
    below = prob.ws_w < w0
    if not np.any(below):
        raise DesignError(
            "the torque FRF peaks at the lowest fitted frequency: no resonance in the band; "
            "excite lower frequencies (longer PRBS period) or check the columns"
        )
    ws = np.abs(prob.s) * prob.ws_w
    kz = int(np.argmin(np.where(below, ws, np.inf)))
    wz = float(prob.ws_w[kz])
    ratio = (wz / w0) ** 2
    low = prob.ws_w < 0.7 * wz
    if not np.any(low):
        low = np.zeros_like(below)
        low[: min(3, low.size)] = True
    wl = prob.ws_w[low]
    shape = np.abs((w0 / wz) ** 2 * (wz * wz - wl * wl) / (w0 * w0 - wl * wl))
    jt = float(np.median(shape / (wl * np.abs(prob.s[low]))))
    zeta = float(np.clip((1.0 - ratio) / (2.0 * mag_t[k0]), 1e-4, 0.3))
    return dict(resonance=w0, antiresonance=wz, inertia=jt, damping_ratio=zeta)


def _solve(
    prob: _Problem, p0: Mapping[str, float], free: tuple[str, ...], parts: str, ftol: float = 1e-8
) -> tuple[Params, _LeastSquares]:
    fixed = {k: v for k, v in p0.items() if k not in free}
    fixed.setdefault("speed_delay", 0.0)  # not fitted without the torque channel

    def fun(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return prob.residual(prob.unpack(x, free, fixed), parts)

    lo = np.array([_bounds(n)[0] for n in free])
    hi = np.array([_bounds(n)[1] for n in free])
    x0 = np.clip(prob.pack(p0, free), lo + 1e-9, hi - 1e-9)
    res: _LeastSquares = scipy.optimize.least_squares(
        fun, x0, bounds=(lo, hi), x_scale="jac", ftol=ftol
    )
    return prob.unpack(res.x, free, fixed), res


def _scan_delay(prob: _Problem, p: Mapping[str, float], channel: str) -> float:
    """The linear phase (s) that best matches one channel's phase, other parameters fixed."""
    q = dict(p, delay=0.0, speed_delay=0.0)
    et, es = prob.errors(q)
    e, wgt = (et, prob.wt) if channel == "torque" else (es, prob.ws)
    grid = np.arange(0.0, _DELAY_MAX, 0.1 * _MS)

    def cost(td: float | NDArray[np.float64]) -> NDArray[np.float64]:
        w = prob.wt_w if channel == "torque" else prob.ws_w
        ph = np.angle(np.exp(1j * (e.imag[None, :] - np.outer(np.atleast_1d(td), w))))
        per_delay: NDArray[np.float64] = np.sum((ph * wgt) ** 2, axis=1)
        return per_delay

    k = int(np.argmin(cost(grid)))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    best = scipy.optimize.minimize_scalar(
        lambda td: float(cost(td)[0]), bounds=(lo, hi), method="bounded"
    )
    return float(best.x)


def _joint(prob: _Problem, p0: Mapping[str, float]) -> tuple[Params, _LeastSquares]:
    """Every parameter from ``p0``, then once more with the weights of that fit's model."""
    p, res = _solve(prob, p0, prob.names, "both")
    prob.reweight(p)
    p, res = _solve(prob, p, prob.names, "both")
    prob.reweight(None)
    return p, res


def _sequential(
    prob: _Problem, order: int, start: Mapping[str, float] | None
) -> tuple[list[Params], float, float]:
    """Start values of the joint fit: magnitudes, then linear phase (sec. 5.1.3), and
    ``start``; with the sequential delays of both channels."""
    base = _start(prob)
    shape_free = tuple(n for n in prob.names if n not in ("delay", "speed_delay"))
    tries = []
    for factor in (0.7, 2.5):
        p0 = dict(base, bandwidth=factor * base["resonance"], delay=0.0, speed_delay=0.0)
        if order == 2:
            p0["regulator_damping"] = 0.7
        tries.append(_solve(prob, p0, shape_free, "magnitude", ftol=1e-6))
    p_mag = min(tries, key=lambda tried: tried[1].cost)[0]  # the first on a tie
    td_speed = _scan_delay(prob, p_mag, "speed")
    td = td_speed if prob.speed_only else _scan_delay(prob, p_mag, "torque")
    p_seq = dict(p_mag, delay=td, speed_delay=td_speed - td)
    candidates = [p_seq]
    if start is not None:
        other = {k: v for k, v in start.items() if k in prob.names}
        other.setdefault("regulator_damping", 0.7)
        candidates.append({k: other[k] for k in prob.names})
    if prob.speed_only:
        for c in candidates:
            c.pop("speed_delay", None)
    return candidates, td, td_speed


def fit_order(
    frf: Frf,
    band: Band,
    order: int,
    start: Mapping[str, float] | None = None,
    modes: int = 1,
) -> Fit:
    """Sequential (sec. 5.1.3) then joint fit of one regulator order.

    ``start``: another fit's values (the other order's) to start a second joint fit from;
    the lower chi-square wins (a noisy FRF has local minima the sequential path falls in).
    ``modes`` > 1: the chain model of that many modes, from ``start`` alone (which holds
    every mode's values; the sequential delays are the start's).
    """
    prob = _Problem(frf, band, order, modes)
    if modes > 1:
        if start is None:
            raise ValueError("a chain of modes > 1 is fitted from start values (start=None)")
        p0 = dict(start)
        p0.setdefault("regulator_damping", 0.7)
        candidates = [{k: p0[k] for k in prob.names}]
        td = float(p0["delay"])
        td_speed = td + float(p0.get("speed_delay", 0.0))
    else:
        candidates, td, td_speed = _sequential(prob, order, start)
    # one joint fit per candidate, in order; the lowest cost wins (the first on a tie)
    p, res = min((_joint(prob, p0) for p0 in candidates), key=lambda fitted: fitted[1].cost)
    prob.reweight(p)
    jac = res.jac
    dof = res.fun.size - len(prob.names)
    chi2 = float(2.0 * res.cost)
    scale = max(chi2 / max(dof, 1), 1.0)  # never claim less noise than the segments showed
    sig, corr = _covariance(jac, prob.names, scale)
    stderr: dict[str, float] = {}
    for name, sx in zip(prob.names, sig, strict=True):
        stderr[name] = float(sx * _MS if name in ("delay", "speed_delay") else p[name] * sx)
    values = {k: float(p[k]) for k in prob.names}
    if "speed_delay" not in values:  # fixed: not separable from the delay (speed alone)
        values["speed_delay"], stderr["speed_delay"] = 0.0, 0.0
    x = prob.pack(p, prob.names)
    at_bound = tuple(
        n
        for n, xv in zip(prob.names, x, strict=True)
        if min(xv - _bounds(n)[0], _bounds(n)[1] - xv) <= 1e-6 * max(1.0, abs(xv))
    )
    et, es = prob.errors(p)
    db = 20.0 / np.log(10.0) * np.concatenate([et.real, es.real])
    deg = np.degrees(np.concatenate([et.imag, es.imag]))
    wgt = prob.coh
    gt, gs = model_response(p, prob.w, prob.dt, order)
    gt, gs = gt[prob.kt], gs[prob.ks]
    return Fit(
        order=order,
        values=values,
        stderr=stderr,
        chi2=chi2,
        dof=dof,
        rms_db=float(np.sqrt(np.sum(wgt * db * db) / np.sum(wgt))),
        rms_deg=float(np.sqrt(np.sum(wgt * deg * deg) / np.sum(wgt))),
        sequential_delay=td,
        sequential_speed_delay=td_speed - td,
        torque_fit_percent=_fit_percent(prob.t, gt, prob.wt) if prob.t.size else float("nan"),
        speed_fit_percent=_fit_percent(prob.s, gs, prob.ws),
        names=prob.names,
        correlation=corr,
        at_bound=at_bound,
        residuals=(et * prob.wt, es * prob.ws),
    )


#: Relative error bar of the torque regulator's bandwidth above which the band does not
#: see the regulator (see :func:`_covariance`).
UNSEEN_REGULATOR = 1.0
_REGULATOR = ("bandwidth", "regulator_damping")
_DELAYS = ("delay", "speed_delay")


def _covariance(
    jac: NDArray[np.float64], names: tuple[str, ...], scale: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(standard errors in the fitted coordinates, correlation) from the Jacobian.

    A regulator far faster than the log (``1/Tr`` a small part of a sample) is only
    ``Td + 1/Tr`` to the samples: the residual flattens as ``Tr`` grows, so its Jacobian
    column vanishes and the inverse spreads an unbounded variance over every value
    that column touches (the lab's anti-resonance +/- 1.2 % from the speed alone,
    though refits with ``Tr`` held anywhere from 1e4 to 1e5 rad/s move it by 0.007 %).
    When the bandwidth's error bar exceeds :data:`UNSEEN_REGULATOR` the modes' and the
    inertia's are those with the regulator held; the regulator's and the delays' stay
    unbounded, and the verdict refuses them as not supported.
    """
    n = len(names)
    try:
        cov = np.linalg.inv(jac.T @ jac) * scale
    except np.linalg.LinAlgError:
        return np.full(n, np.inf), np.ones((n, n))
    sig = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(divide="ignore", invalid="ignore"):
        corr = np.nan_to_num(cov / np.outer(sig, sig))
    if not sig[names.index("bandwidth")] > UNSEEN_REGULATOR:
        return sig, corr
    keep = [i for i, name in enumerate(names) if name not in _REGULATOR]
    try:
        held = np.linalg.inv(jac[:, keep].T @ jac[:, keep]) * scale
    except np.linalg.LinAlgError:
        return sig, corr
    held_sig = np.sqrt(np.clip(np.diag(held), 0.0, None))
    for j, i in enumerate(keep):
        if names[i] not in _DELAYS:
            sig[i] = held_sig[j]
    return sig, corr


def _fit_percent(
    meas: NDArray[np.complex128], model: NDArray[np.complex128], wgt: NDArray[np.float64]
) -> float:
    """MATLAB's compare-style fit on the relative error: 100 (1 - ||(G-M)/G|| / ||1||), weighted."""
    rel = np.abs((model - meas) / meas) * wgt
    return float(100.0 * (1.0 - np.linalg.norm(rel) / np.linalg.norm(wgt)))


def _given(frf: Frf, trace: Trace | None) -> str:
    """What the user recorded, in words: periods or seconds, and the excitation's level."""
    dt = frf.sample_time
    if trace is None:
        return f"{frf.averages} averages"

    level = prbs_amplitude(trace.excitation if trace.excitation is not None else trace.input)
    if frf.period_samples:
        periods = trace.time.size / frf.period_samples
        length = f"{periods:.3g} PRBS periods ({trace.duration:.3g} s)"
    else:
        length = f"{trace.duration:.3g} s"
    return f"{length} at {level:.3g} pu, logged every {dt * 1e3:.3g} ms"


def identify(frf: Frf, trace: Trace | None = None) -> Identification:
    """Fit both regulator orders; choose the second only when it fits clearly better.

    Parameters
    ----------
    frf : Frf
        The open-loop frequency response estimated from the traces.
    trace : Trace, optional
        The trace it came from: its record length and excitation level go into the
        message when too few bins are coherent.

    Returns
    -------
    Identification
        Both fits and the chosen one, with the two-inertia values and delay.

    Raises
    ------
    DesignError
        When too few points have enough coherence to fit.
    """
    band = fit_band(frf)
    notes: list[str] = []
    hold = None
    if trace is not None:
        hold = torque_hold(trace)
    if hold is not None:
        images = np.zeros(frf.w.size, dtype=bool)
        for f in hold.images_hz():
            w_image = 2.0 * np.pi * f
            images |= np.abs(frf.w - w_image) <= max(0.02 * w_image, 2.5 * frf.w[0])
        band = (band[0] & ~images, band[1] & ~images)
        notes.append(
            f"{hold.sentence()}; {int(images.sum())} bins about those images left out of the fit"
        )
    excited = int(np.count_nonzero(frf.band & (frf.w <= 0.5 * np.pi / frf.sample_time)))
    kind = "speed" if trace is None else trace.output_kind
    if not frf.has_torque:
        notes.append(
            "no shaft torque logged: the modes, inertia, torque regulator and delay are fitted "
            "from the motor speed response alone; the delay includes the speed sensor's lag "
            "(they cannot be told apart without the torque)"
        )
    if kind != "speed":
        notes.append(
            f"motor {kind} logged: its response "
            + ("divided by jw" if kind == "acceleration" else "multiplied by jw")
            + " into the speed's before the fit"
        )
    for name, b in zip(("shaft torque", f"motor {kind}"), band, strict=True):
        if name == "shaft torque" and not frf.has_torque:
            continue
        if np.count_nonzero(b) < 12:
            raise DesignError(
                f"only {np.count_nonzero(b)} of {excited} excited frequency bins of the {name} "
                f"response have coherence above {COHERENCE_FLOOR} (12 are needed): the {name} "
                f"signal is too noisy for {_given(frf, trace)}; raise the PRBS amplitude, "
                "record more periods, or check the column"
            )
    first = fit_order(frf, band, 1)
    second = fit_order(frf, band, 2, start=first.values)
    if second.chi2 < 0.5 * first.chi2:  # the first fell in a local minimum the second avoided
        first = fit_order(frf, band, 1, start=second.values)
    fits = {1: first, 2: second}
    chosen = 2 if second.chi2 < ORDER2_GAIN * first.chi2 and not second.at_bound else 1
    coh = np.concatenate([frf.coherence_torque[band[0]], frf.coherence_speed[band[1]]])
    multimode = _further_modes(frf, band, fits[chosen])
    return Identification(
        frf=frf,
        band=band,
        fits=fits,
        chosen=chosen,
        coherence_min=float(coh.min()),
        notes=tuple(notes),
        multimode=multimode,
    )


#: Most modes fitted (the first and two more).
MAX_MODES = 3
#: A further mode is tried when the fit misses the data by this chi-square per degree of
#: freedom, and kept when it takes the chi-square below MODE_GAIN of the fit without it.
MODE_TRIAL_CHI2 = 1.5
MODE_GAIN = 0.7


def _further_modes(frf: Frf, band: Band, fit: Fit) -> Fit | None:
    """The chain fit with every further mode the residuals show, or None when none helps.

    Each try starts a new pole/zero pair where the normalised residuals are largest
    (5 bins smoothed), the resonance there or just above; kept only when it lowers the
    chi-square clearly, no value of it is at a bound, and it is not the first mode again.
    """
    best: Fit | None = None
    current = fit
    while mode_count(current.values) < MAX_MODES and current.reduced_chi2 > MODE_TRIAL_CHI2:
        k = mode_count(current.values) + 1
        w_star = _worst_frequency(frf, band, current)
        candidates = []
        for w0, wz in ((w_star, 0.92 * w_star), (1.08 * w_star, w_star)):
            start = dict(current.values)
            start.update({f"resonance_{k}": w0, f"antiresonance_{k}": wz,
                          f"damping_ratio_{k}": 0.02})  # fmt: skip
            candidates.append(_relabel(fit_order(frf, band, current.order, start=start, modes=k)))
        trial = min(candidates, key=lambda candidate: candidate.chi2)  # the first on a tie
        pairs = modes_of(trial.values)
        distinct = all(b[0] > 1.05 * a[0] for a, b in zip(pairs, pairs[1:], strict=False))
        if trial.chi2 >= MODE_GAIN * current.chi2 or trial.at_bound or not distinct:
            break
        if not _a_chain(trial.values.get("inertia"), pairs):
            break  # the poles and zeros do not interlace: no chain of inertias shows them
        best = current = trial
    if best is None:
        return None

    return replace(  # the delay of sec. 5.1.3 is the single mode's (magnitudes first)
        best,
        sequential_delay=fit.sequential_delay,
        sequential_speed_delay=fit.sequential_speed_delay,
    )


def _a_chain(inertia: float | None, pairs: Sequence[Mode]) -> bool:
    """Whether the modes ``(w0, wz, zeta)`` are those of a chain of positive inertias and
    springs: anti-resonance under resonance, each mode's under the next one's
    anti-resonance (they interlace), and :func:`chain_from_modes` all positive."""
    if inertia is None or not inertia > 0.0:
        return False
    if any(not 0.0 < wz < w0 for w0, wz, _ in pairs):
        return False
    if any(b[1] <= a[0] for a, b in zip(pairs, pairs[1:], strict=False)):
        return False
    inertias, springs = chain_from_modes(float(inertia), list(pairs))
    return all(x > 0.0 and np.isfinite(x) for x in (*inertias, *springs))


def _worst_frequency(frf: Frf, band: Band, fit: Fit) -> float:
    """Where the normalised residuals are largest, 5 bins smoothed (rad/s)."""
    best, at = -1.0, float(frf.w[band[0] | band[1]][0])
    for res, b in zip(fit.residuals, band, strict=True):
        if res.size < 5:
            continue
        e = np.convolve(np.abs(res) ** 2, np.ones(5) / 5.0, mode="same")
        i = int(np.argmax(e))
        if e[i] > best:
            best, at = float(e[i]), float(frf.w[b][i])
    return at


def _relabel(fit: Fit) -> Fit:
    """The same fit with its modes renamed lowest resonance first (``resonance`` the
    first mode, the one the two-inertia drive file holds)."""
    count = mode_count(fit.values)
    keys = [("resonance", "antiresonance", "damping_ratio")]
    keys += [(f"resonance_{k}", f"antiresonance_{k}", f"damping_ratio_{k}")
             for k in range(2, count + 1)]  # fmt: skip
    order = sorted(range(count), key=lambda i: fit.values[keys[i][0]])
    rename: dict[str, str] = {}
    for new, old in enumerate(order):
        for a, b in zip(keys[old], keys[new], strict=True):
            rename[a] = b
    names = tuple(rename.get(n, n) for n in fit.names)
    return replace(
        fit,
        values={rename.get(k, k): v for k, v in fit.values.items()},
        stderr={rename.get(k, k): v for k, v in fit.stderr.items()},
        names=names,
        at_bound=tuple(rename.get(n, n) for n in fit.at_bound),
    )


def chain_from_modes(inertia: float, modes: Sequence[Mode]) -> tuple[list[float], list[float]]:
    """The chain of inertias and springs (per unit) whose motor sees these modes.

    Cauer's continued fraction of the motor's undamped impedance
    ``Z(s) = JT s prod (s^2 + w0^2) / prod ((w0/wz)^2 (s^2 + wz^2))`` about infinity:
    ``Z = J1 s + 1 / (s/K1 + 1 / (J2 s + ...))``, one inertia and one spring per step
    (the poles and zeros interlace for a chain, so every element comes out positive).
    Worked in ``s / w_ref`` (``w_ref`` the first resonance) to keep the coefficients in range.
    """
    w_ref = modes[0][0]
    num = np.array([0.0, inertia * w_ref])  # JT w_ref sigma
    den = np.array([1.0])
    for w0, wz, _ in modes:
        num = P.polymul(num, [(w0 / w_ref) ** 2, 0.0, 1.0])
        den = P.polymul(den, np.array([(wz / w_ref) ** 2, 0.0, 1.0]) * (w0 / wz) ** 2)
    inertias: list[float] = []
    springs: list[float] = []
    high, low = num, den  # Z = high / low; each step takes sigma * lead(high)/lead(low)
    for step in range(2 * len(modes) + 1):
        coef = high[-1] / low[-1]
        rest = P.polysub(high, P.polymul([0.0, coef], low))
        rest = rest[: len(high) - 1]  # the leading term cancels exactly
        if step % 2 == 0:
            inertias.append(coef / w_ref)
        else:
            springs.append(w_ref / coef)
        high, low = low, np.trim_zeros(rest, "b")
        if not low.size or np.all(low == 0.0):
            break
    return inertias, springs
