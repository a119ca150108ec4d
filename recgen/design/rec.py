"""Continuous-time resonance compensator (REC) by LQR / LQE with loop transfer recovery.

Procedure (thesis ch. 6-7, domain brief "REC design") on the design plant of
:func:`recgen.models.rec_design_plant` (Pade -> torque lag -> two-inertia,
input ``tau_ref``, output ``tau_s``, all per unit), its delay the design
delay of :func:`recgen.design.delay_budget.delay_budget` (the budget's
total, or ``rec.design_delay``):

1. LQR with ``Q = q_r e_dw e_dw'``, ``R = 1``; ``q_r`` is found by root
   finding so that the *resonant* pair (tracked by continuation from the
   open-loop resonance as ``q_r`` grows from ~0) has the target damping.
2. LQE with loop transfer recovery: process noise through the input
   (``G = B``, ``Qn = q^2``, ``Rn = 1``), by the Riccati equation solved
   directly on symmetrised matrices.
3. SISO filter ``x_hat' = Ao x_hat + Kf tau_s``, ``y = Km x_hat`` with
   ``Ao = A - Kf C - B Km`` (compensator dynamics) or ``A - Kf C``
   (estimator dynamics).

Sign convention: the thesis subtracts ``y`` from the torque reference. The
delivered :class:`~recgen.core.filters.ContinuousFilter` is the transfer from the
measured shaft torque (pu) to the correction **added** to the torque
reference, ``H(s) = -k Km (sI - Ao)^-1 Kf [s / (s + w_hp)]``, so the REC loop
is ``tau_ref_total = tau_ref + H tau_s`` (positive feedback through ``H``;
negative feedback through ``-H``, which is what the LQG loop is). The lab's
"DC gain about -0.51" is the thesis' ``y`` convention
(:attr:`RecDesign.feedback_dc_gain`); :attr:`RecDesign.dc_gain` is that of
``H``, so it has the opposite sign and includes ``k``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from typing import Any, TypedDict

import control
import numpy as np
import scipy.linalg as sla
import scipy.signal as sig
from numpy.typing import NDArray
from scipy.optimize import brentq, minimize_scalar

from recgen.core.advice import Fix
from recgen.core.drive import Drive, RecSpec
from recgen.core.errors import DesignError, InputError
from recgen.core.filters import ContinuousFilter, FilterIO
from recgen.design.delay_budget import delay_budget, design_regulator
from recgen.design.ltr import (
    RecoveryIndices,
    Roots,
    jw,
    recovery_error,
    recovery_indices,
    ss_response,
)
from recgen.models import RecDesignPlant, rec_design_plant

__all__ = [
    "RecDesign",
    "LqrResult",
    "design_rec",
    "lqr_gain",
    "lqe_gain",
    "lqr_weight_for_damping",
    "weight_for_damping",
    "track_pole",
    "resonant_locus",
    "auto_ltr_q",
    "noise_gain",
    "LTR_LADDER",
    "LTR_FLOOR_FACTOR",
]

#: Candidate LTR gains q for "auto": a 1-2-5 ladder from 1 to 1e6.
LTR_LADDER: tuple[float, ...] = tuple(
    m * 10.0**e for e in range(0, 7) for m in (1.0, 2.0, 5.0) if m * 10.0**e <= 1e6
)
#: "auto" takes the smallest q whose recovery error is within this factor of the best.
LTR_FLOOR_FACTOR = 1.25
#: Relative tolerance for the structural removal of the Pade states.
REDUCTION_TOL = 1e-9
#: Largest allowed relative difference between the reduced and the full filter.
REDUCTION_CHECK = 1e-7

_LQR_START = 1e-6  # q_r where the continuation starts (closed loop = open loop there)
_LQR_STOP = 1e12  # q_r beyond which the search gives up
_LQR_FLOOR = 1e-16  # smallest q_r tried for a target just above the plant's damping
_LQR_STEP = 10.0**0.2  # continuation ratio (refined when pole matching is ambiguous)

#: the closed-loop poles in the upper half plane at an LQR weight (a locus to track)
UpperPoles = Callable[[float], Roots]
#: continues a tracked pole: (pole at w_from, w_from or None, w_to) -> pole at w_to
_Track = Callable[[complex, float | None, float], complex]


def _damping(p: complex) -> float:
    return float(-p.real / abs(p)) if abs(p) > 0 else 1.0


def _sym(m: NDArray[np.float64]) -> NDArray[np.float64]:
    return 0.5 * (m + m.T)


def lqr_gain(
    a: NDArray[np.float64], b: NDArray[np.float64], weight: float, state: int
) -> NDArray[np.float64]:
    """LQR gain Km (1 x n) for ``Q = weight e_state e_state'``, ``R = 1``."""
    n = a.shape[0]
    q = np.zeros((n, n))
    q[state, state] = weight
    p: NDArray[np.float64] = sla.solve_continuous_are(a, b, q, np.eye(1))
    return b.T @ _sym(p)


def lqe_gain(
    a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64], q: float
) -> NDArray[np.float64]:
    """Kalman gain Kf (n x 1) for process noise through B (``Qn = q^2``), ``Rn = 1``.

    Solves the filter Riccati equation directly (python-control's ``lqe`` can
    falsely reject ``q^2 B B'`` as asymmetric for large q).
    """
    qn = _sym(q * q * (b @ b.T))
    p: NDArray[np.float64] = sla.solve_continuous_are(a.T, c.T, qn, np.eye(1))
    return _sym(p) @ c.T


@dataclass(frozen=True)
class LqrResult:
    """Outcome of the LQR weight search."""

    weight: float
    gain: NDArray[np.float64]
    resonant_pole: complex
    damping: float


def resonant_locus(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    state: int,
    start_pole: complex,
    weights: Iterable[float],
) -> list[complex]:
    """Follow the resonant closed-loop pole along increasing LQR weights by nearest match.

    Raises DesignError when two candidate poles are too close to tell apart
    even after refining the step.
    """
    out: list[complex] = []
    cur = start_pole
    prev_w: float | None = None
    for w in weights:
        cur = track_pole(lambda q: _upper_eigs(a, b, state, q), cur, prev_w, w)
        out.append(cur)
        prev_w = w
    return out


def _upper_eigs(a: NDArray[np.float64], b: NDArray[np.float64], state: int, weight: float) -> Roots:
    ev = np.linalg.eigvals(a - b @ lqr_gain(a, b, weight, state))
    upper: Roots = ev[ev.imag >= 0.0]
    return upper


def track_pole(
    upper: UpperPoles,
    cur: complex,
    w_from: float | None,
    w_to: float,
    locus: str = "LQR",
    depth: int = 0,
) -> complex:
    """Pole at ``w_to`` continuing ``cur`` (the pole at ``w_from``), refining if ambiguous.

    ``upper(w)``: the closed-loop poles in the upper half plane at LQR weight ``w`` (the
    continuous design's, or the discrete design's as s-plane equivalents); ``locus`` names
    it in the error.
    """
    ev = upper(w_to)
    dist = np.abs(ev - cur)
    order = np.argsort(dist)
    nearest = complex(ev[order[0]])
    if len(ev) == 1 or dist[order[0]] < 0.5 * dist[order[1]]:
        return nearest
    if w_from is None or depth > 12:
        raise DesignError(
            f"could not track the resonant pole along the {locus} locus (two poles coincide); "
            "check the mechanics and torque regulator data"
        )
    mid = math.sqrt(w_from * w_to)
    half = track_pole(upper, cur, w_from, mid, locus, depth + 1)
    return track_pole(upper, half, mid, w_to, locus, depth + 1)


def _open_loop_resonant_pole(drive: Drive, a: NDArray[np.float64]) -> complex:
    """The plant eigenvalue of the two-inertia mode (not the Pade pair)."""
    m = drive.mechanics
    inv = 1.0 / m.motor_inertia + 1.0 / m.load_inertia
    roots = np.roots([1.0, m.damping * inv, m.stiffness * inv])  # 2nd order: harmless
    upper = roots[np.argmax(roots.imag)]
    if upper.imag <= 0.0:
        raise InputError(
            "mechanics: the two-inertia mode is overdamped (no resonant pair); "
            "check [mechanics] damping"
        )
    ev = np.linalg.eigvals(a)
    return complex(ev[np.argmin(np.abs(ev - upper))])


def _require_above_own_damping(target: float, pole0: complex) -> None:
    """LQR only adds damping: a target at or below the plant's own cannot be searched for."""
    if _damping(pole0) >= target:
        raise DesignError(
            f"rec.target_damping {target} is not above the plant's own damping "
            f"{_damping(pole0):.4f}: raise rec.target_damping",
            fixes=(
                Fix(
                    "rec.target_damping",
                    "raise",
                    round(min(0.9, _damping(pole0) + 0.2), 2),
                    "above the plant's own damping",
                ),
            ),
        )


def _start_weight(track: _Track, pole0: complex, target: float, too_close: DesignError) -> float:
    """The first q_r of the search: one whose damping is still below the target.

    A target barely above the plant's damping is met at a tiny weight: start lower.
    """
    w = _LQR_START
    try:
        while _damping(track(pole0, None, w)) >= target:
            w /= 100.0
            if w < _LQR_FLOOR:
                raise too_close
    except np.linalg.LinAlgError:
        raise too_close from None
    return w


def _out_of_reach(
    track: _Track, target: float, history: list[tuple[float, complex]], locus: str
) -> DesignError:
    """The DesignError of an unreachable target, naming the best damping on the locus."""
    # Unreachable: refine the best damping seen on the locus.
    k = int(np.argmax([_damping(p) for _, p in history]))
    best_w, best = history[k][0], _damping(history[k][1])
    if 0 < k < len(history) - 1:
        lo, plo = history[k - 1]
        res = minimize_scalar(
            lambda lx: -_damping(track(plo, lo, math.exp(lx))),
            bounds=(math.log(lo), math.log(history[k + 1][0])),
            method="bounded",
            options={"xatol": 1e-6},
        )
        if -res.fun > best:
            best, best_w = float(-res.fun), float(math.exp(res.x))
    return DesignError(
        f"rec.target_damping {target} is out of reach: {locus} on the velocity difference "
        f"damps the resonant pair at most to {best:.4f} (q_r = {best_w:.4g}); "
        f"set rec.target_damping below {math.floor(best * 100) / 100:.2f}, or reduce the "
        "modelled delay / raise the torque regulator bandwidth",
        fixes=(
            Fix(
                "rec.target_damping",
                "lower",
                round(math.floor(best * 100) / 100 - 0.01, 2),
                f"within the damping the {locus} locus reaches",
            ),
        ),
    )


def weight_for_damping(
    upper: UpperPoles, pole0: complex, target: float, locus: str = "LQR"
) -> tuple[float, complex]:
    """q_r whose tracked resonant pair has damping ``target``, and that pole.

    The one search of the continuous and the discrete design: ``upper(w)`` gives the
    closed-loop poles in the upper half plane at weight ``w`` (see :func:`track_pole`).
    The bracket comes from a geometric expansion of q_r from 1e-6 (ratio 10^0.2) while
    the pole is followed by continuation; brentq then solves inside it. An unreachable
    target raises DesignError with the largest damping seen along the locus.
    """

    def track(cur: complex, w_from: float | None, w_to: float) -> complex:
        return track_pole(upper, cur, w_from, w_to, locus)

    _require_above_own_damping(target, pole0)
    own = _damping(pole0) if abs(_damping(pole0)) > 1e-12 else 0.0  # no "-0"
    too_close = DesignError(
        f"rec.target_damping {target} is too close to the plant's own damping "
        f"{own:.4g} for the {locus} weight search: raise rec.target_damping (e.g. 0.25)"
    )
    w_prev: float | None = None
    p_prev = pole0
    w = _start_weight(track, pole0, target, too_close)
    history: list[tuple[float, complex]] = []
    w0 = abs(pole0)
    while w <= _LQR_STOP:
        try:
            p = track(p_prev, w_prev, w)
        except (np.linalg.LinAlgError, ValueError):
            if w < _LQR_START:
                raise too_close from None  # the Riccati equation fails at such tiny weights
            if not history:
                raise DesignError(
                    f"the {locus} Riccati equation has no solution at q_r = {w:.3g}: check "
                    "the mechanics and torque regulator data"
                ) from None
            break  # numerically out of reach from here on: report the best seen
        history.append((w, p))
        if _damping(p) >= target and w_prev is not None:
            lo, plo = w_prev, p_prev

            def f(x: float, lo: float = lo, plo: complex = plo) -> float:
                return _damping(track(plo, lo, x)) - target

            weight = float(brentq(f, lo, w, xtol=1e-12 * w, rtol=1e-12))
            return weight, track(plo, lo, weight)
        if abs(p.imag) < 1e-9 * w0 or abs(p) > 1e3 * w0:
            break  # the pair has split onto the real axis, or left for infinity
        w_prev, p_prev = w, p
        w *= _LQR_STEP
    raise _out_of_reach(track, target, history, locus)


def lqr_weight_for_damping(drive: Drive, target: float) -> LqrResult:
    """Find q_r so the tracked resonant pair has damping ``target`` (to 1e-3 or better).

    :func:`weight_for_damping` on the continuous design plant's LQR locus.
    """
    plant = rec_design_plant(drive, reg=design_regulator(drive))
    a, b, _ = plant.matrices
    state = plant.velocity_state
    pole0 = _open_loop_resonant_pole(drive, a)
    weight, pole = weight_for_damping(lambda w: _upper_eigs(a, b, state, w), pole0, target)
    return LqrResult(weight, lqr_gain(a, b, weight, state), pole, _damping(pole))


def _grid(w0: float, sample_time: float) -> NDArray[np.float64]:
    """Frequency grid for loop comparisons: w0/100 .. max(100 w0, Nyquist), log spaced."""
    hi = max(100.0 * w0, math.pi / sample_time)
    return np.logspace(math.log10(w0 / 100.0), math.log10(hi), 1500)


def _design_error(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    c: NDArray[np.float64],
    km: NDArray[np.float64],
    kf: NDArray[np.float64],
    g: NDArray[np.complex128],
    ideal: NDArray[np.complex128],
    w: NDArray[np.float64],
) -> float:
    """Recovery error of the LTR design itself: compensator dynamics, k = 1, no DC block."""
    ao = a - kf @ c - b @ km
    rec = ss_response(ao, kf, km, 0.0, w) * g
    return float(np.max(recovery_error(ideal, rec)))


def auto_ltr_q(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    c: NDArray[np.float64],
    km: NDArray[np.float64],
    w: NDArray[np.float64],
    nyquist: float,
    dynamics: str,
) -> tuple[float, float, float, str]:
    """LTR gain chosen by the recovery criterion; returns ``(q, error, best, note)``.

    Criterion: with the recovery error ``e(q) = max_w |L_ideal - L_rec| /
    |1 + L_ideal|`` (L_rec with compensator dynamics, k = 1, no DC block),
    take the smallest q on :data:`LTR_LADDER` with ``e(q) <= 1.25 e_best``,
    where ``e_best`` is the smallest error on the ladder (the Pade zeros keep
    it from reaching 0). Only q whose filter poles (configured dynamics) stay
    below the Nyquist frequency qualify; if none meets the criterion, the
    feasible q with the smallest error is taken and a note says so.
    """
    g = ss_response(a, b, c, 0.0, w)
    ideal = ss_response(a, b, km, 0.0, w)
    rows: list[tuple[float, float, float]] = []  # (q, error, fastest filter pole)
    for q in LTR_LADDER:
        try:
            kf = lqe_gain(a, b, c, q)
        except (np.linalg.LinAlgError, ValueError):
            continue
        ao = a - kf @ c - (b @ km if dynamics == "compensator" else 0.0)
        fastest = float(np.max(np.abs(np.linalg.eigvals(ao))))
        rows.append((q, _design_error(a, b, c, km, kf, g, ideal, w), fastest))
    if not rows:
        raise DesignError("the LTR Riccati equation has no solution on the q ladder")
    best = min(e for _, e, _ in rows)
    feasible = [r for r in rows if r[2] < nyquist]
    if not feasible:
        raise DesignError(
            "no LTR gain keeps the REC poles below the Nyquist frequency of rec.sample_time; "
            "shorten rec.sample_time",
            fixes=(_faster_sampling(min(r[2] for r in rows)),),
        )
    for q, e, _ in feasible:
        if e <= LTR_FLOOR_FACTOR * best:
            return q, e, best, ""
    q, e, _ = min(feasible, key=lambda r: r[1])
    return (
        q,
        e,
        best,
        (
            f"auto ltr_q: recovery criterion not met below the Nyquist frequency "
            f"({nyquist:.0f} rad/s); took q = {q:g} (error {e:.3f}, best {best:.3f})"
        ),
    )


def noise_gain(f: ContinuousFilter) -> float:
    """RMS output per unit RMS white sensor noise at the filter's sample rate.

    Definition: ``sqrt(sum_k h[k]^2)`` of the bilinear-discretised filter
    (prewarped at ``f.prewarp`` if set, as implemented), i.e. its discrete
    H2 norm, by a discrete Lyapunov equation. A prewarped bilinear transform
    is the plain one at the sample time ``2 tan(w T/2) / w``.
    """
    t = f.sample_time
    if f.prewarp:
        t = 2.0 * math.tan(f.prewarp * f.sample_time / 2.0) / f.prewarp
    ad, bd, cd, dd, _ = sig.cont2discrete(f.state_space(), t, method="bilinear")
    p = sla.solve_discrete_lyapunov(ad, bd @ bd.T)
    return float(math.sqrt(float((dd @ dd.T + cd @ p @ cd.T)[0, 0])))


def _zpk_from_ss(
    a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64]
) -> tuple[Roots, Roots, float]:
    """Poles, zeros and zpk gain of a strictly proper SISO ``(A, B, C, 0)``.

    Zeros by Slycot's AB08ND (via python-control), the gain from the first
    non-zero Markov parameter ``C A^(r-1) B`` with r the relative degree. The
    realisation is balanced first by a diagonal power-of-two similarity of
    ``[[A, B], [C, 0]]`` (the transfer function is kept exactly): with Pade
    states the raw one spans 1e-20 .. 1e8 and AB08ND then loses zeros.
    """
    n = a.shape[0]
    m = np.block([[a, b], [c, np.zeros((1, 1))]])
    _, (scale, _) = sla.matrix_balance(m, permute=False, separate=True)
    m = m * scale[None, :] / scale[:, None]
    a, b, c = m[:n, :n], m[:n, n:], m[n:, :n]
    sys = control.ss(a, b, c, [[0.0]])
    poles = np.linalg.eigvals(a)
    all_zeros: Roots = sys.zeros()
    zeros = all_zeros[np.isfinite(all_zeros)]
    r = len(poles) - len(zeros)
    markov = c @ np.linalg.matrix_power(a, r - 1) @ b
    return poles, zeros, float(markov[0, 0])


def _cplx(values: Iterable[complex]) -> tuple[complex, ...]:
    """Sorted, conjugate-clean tuple of roots (real part, then imaginary part)."""
    out = []
    for v in values:
        v = complex(v)
        if abs(v.imag) <= 1e-9 * max(1.0, abs(v)):
            v = complex(v.real, 0.0)
        out.append(v)
    return tuple(sorted(out, key=lambda z: (round(z.real, 9), z.imag)))


class DiscreteModel(TypedDict):
    """``RecDesign.discrete_model``: a discrete design's sample time, delay split and z zpk."""

    sample_time_s: float
    delay_s: float
    delay_source: str
    plant_delay_s: float
    whole_samples: int
    fraction_s: float
    poles_z: list[complex]
    zeros_z: list[complex]
    gain_z: float
    continuous_view: str


@dataclass(frozen=True)
class RecDesign:
    """A designed REC: the filter to implement and everything that justifies it.

    Complex values are tuples of complex; :meth:`to_dict` makes them
    ``[re, im]``. Frequencies in rad/s, gains in pu/pu.
    """

    filter: ContinuousFilter
    dynamics: str
    output_gain: float
    dc_block: float | None
    target_damping: float
    lqr_weight: float
    achieved_damping: float
    ltr_q: float
    ltr_q_auto: bool
    ltr_criterion: str
    ltr_error: float  # recovery error of the design (compensator dynamics, k = 1)
    ltr_error_best: float | None  # best error on the auto ladder (None if q given)
    state_feedback_gain: tuple[float, ...]  # Km, plant state order
    estimator_gain: tuple[float, ...]  # Kf
    state_labels: tuple[str, ...]
    state_feedback_poles: tuple[complex, ...]
    estimator_poles: tuple[complex, ...]
    compensator_poles: tuple[complex, ...]
    resonant_pole: complex  # the tracked state-feedback resonant pole
    full_order: int
    order: int
    reduction_error: float  # max relative |H_reduced - H_full| / |H_full| on the grid
    dc_gain: float  # of the delivered filter H (correction added to tau_ref)
    feedback_dc_gain: float  # thesis sign: y = Km x_hat (subtracted), no k, no DC block
    load_offset: float  # |dc_gain| x 1 pu load (shaft) torque, pu
    noise_gain: float
    noise_gain_definition: str
    one_minus_r2_dc: float  # 1 - R2(0) = observer poly / compensator poly at s = 0
    derating_db: float  # 20 log10 |1 - R2(0)|
    derate_inner: float  # factor for the inner speed gain K3
    rec_loop_poles: tuple[complex, ...]  # REC loop closed on the Pade plant
    rec_loop_damping: float  # damping of the closed-loop pole nearest resonant_pole
    recovery: RecoveryIndices  # ideal loop vs the delivered filter's loop
    warnings: tuple[str, ...] = field(default_factory=tuple)
    design: str = "continuous"  # [rec] design: "continuous" or "discrete" (rec_discrete.py)
    #: the discrete design's model and z-plane roots (None for a continuous design)
    discrete_model: DiscreteModel | None = None

    @property
    def poles(self) -> tuple[complex, ...]:
        """Filter poles (rad/s)."""
        return self.filter.poles

    @property
    def zeros(self) -> tuple[complex, ...]:
        """Filter zeros (rad/s)."""
        return self.filter.zeros

    @property
    def gain(self) -> float:
        """Filter zpk gain."""
        return self.filter.gain

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict (complex -> [re, im]), with the issue's ``rec.*`` keys."""

        def conv(v: object) -> object:
            if isinstance(v, complex):
                return [v.real, v.imag]
            if isinstance(v, (list, tuple)):
                return [conv(x) for x in v]
            if isinstance(v, dict):
                return {k: conv(x) for k, x in v.items()}
            if isinstance(v, float) and not math.isfinite(v):
                return None
            return v

        d = {k: v for k, v in asdict(self).items() if k not in ("filter", "recovery")}
        d["recovery"] = self.recovery.to_dict()
        d["poles"] = list(self.poles)
        d["zeros"] = list(self.zeros)
        d["gain"] = self.gain
        d["sample_time"] = self.filter.sample_time
        d["prewarp_rad_s"] = self.filter.prewarp
        d["input_full_scale"] = self.filter.input_full_scale
        d["output_full_scale"] = self.filter.output_full_scale
        d["output_clamp"] = self.filter.output_clamp
        return {k: conv(v) for k, v in d.items()}


def _check_spec(drive: Drive) -> float | None:
    """Validate the [rec] section; returns its ``ltr_q`` (None: ``"auto"``)."""
    r = drive.rec
    if not (isinstance(r.target_damping, (int, float)) and 0.0 < r.target_damping < 1.0):
        raise InputError(
            f"rec.target_damping must be between 0 and 1, got {r.target_damping!r}: use e.g. 0.25"
        )
    if r.dynamics not in ("estimator", "compensator"):
        raise InputError(f"rec.dynamics must be 'estimator' or 'compensator', got {r.dynamics!r}")
    q = r.ltr_q
    if isinstance(q, str):
        if q != "auto":
            raise InputError(f"rec.ltr_q must be a positive number or 'auto', got {q!r}")
        q = None
    if q is not None and not (math.isfinite(q) and q > 0.0):
        raise InputError(f"rec.ltr_q must be positive (or 'auto'), got {q!r}")
    if not (math.isfinite(r.output_gain) and r.output_gain > 0.0):
        raise InputError(f"rec.output_gain must be positive, got {r.output_gain!r}: e.g. 1.0")
    if r.dc_block is not None and not (math.isfinite(r.dc_block) and r.dc_block > 0.0):
        raise InputError(f"rec.dc_block must be a positive corner in rad/s, got {r.dc_block!r}")
    if not (math.isfinite(r.sample_time) and r.sample_time > 0.0):
        raise InputError(f"rec.sample_time must be positive, got {r.sample_time!r}")
    if not (0.0 <= r.computation_delay <= r.sample_time * (1.0 + 1e-12)):
        raise InputError(
            f"rec.computation_delay must be between 0 and one rec.sample_time "
            f"({r.sample_time:g} s), got {r.computation_delay!r}"
        )
    budget = delay_budget(drive)
    if r.design_delay is not None and not r.design_delay >= budget.total_s * (1.0 - 1e-12):
        raise InputError(
            f"rec.design_delay {r.design_delay:g} s is under the delay budget's total "
            f"{budget.total_s:g} s: set it to at least {1e3 * budget.total_s:.6g} ms, or leave "
            "it out"
        )
    if r.prewarp not in ("resonance", "none"):
        raise InputError(f"rec.prewarp must be 'resonance' or 'none', got {r.prewarp!r}")
    dr = r.derate_inner
    if isinstance(dr, str) and dr != "auto":
        raise InputError(f"rec.derate_inner must be 'auto', a factor or absent, got {dr!r}")
    if isinstance(dr, (int, float)) and not (0.0 < dr <= 1.0):
        raise InputError(f"rec.derate_inner must be a factor in (0, 1] or 'auto', got {dr!r}")
    return q


@dataclass(frozen=True)
class _Ltr:
    """The LQE / LTR outcome: the estimator gain and how its q was chosen."""

    q: float
    gain: NDArray[np.float64]  # Kf (n x 1)
    error: float  # recovery error of the design (compensator dynamics, k = 1)
    best: float | None  # best error on the auto ladder (None if q given)
    criterion: str
    note: str  # a warning when the auto criterion was not met, else ""


_AUTO_CRITERION = (
    "smallest q on the 1-2-5 ladder 1..1e6 with max_w |L_ideal - L_rec|/|1 + L_ideal| "
    f"<= {LTR_FLOOR_FACTOR} x its smallest value on the ladder "
    "(L_rec: compensator dynamics, k = 1, no DC block; filter poles below Nyquist)"
)
_NOISE_GAIN_DEFINITION = (
    "sqrt(sum h[k]^2) of the bilinear-discretised filter (prewarp as implemented) "
    "at rec.sample_time: RMS output per unit RMS white sensor noise sampled at 1/T"
)


def _ltr(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    c: NDArray[np.float64],
    km: NDArray[np.float64],
    w: NDArray[np.float64],
    g: NDArray[np.complex128],
    ideal: NDArray[np.complex128],
    spec: RecSpec,
    q_given: float | None,
) -> _Ltr:
    """Estimator gain Kf by LQE with LTR (thesis 6.3-6.4), so the REC loop recovers the LQR one."""
    if q_given is None:
        nyquist = math.pi / spec.sample_time
        q, err, best, note = auto_ltr_q(a, b, c, km, w, nyquist, spec.dynamics)
        return _Ltr(q, lqe_gain(a, b, c, q), err, best, _AUTO_CRITERION, note)
    q = float(q_given)
    try:
        kf = lqe_gain(a, b, c, q)
    except (np.linalg.LinAlgError, ValueError):
        raise DesignError(
            f"rec.ltr_q = {q:g}: the LTR Riccati equation has no solution; "
            "try another value or 'auto'"
        ) from None
    err = _design_error(a, b, c, km, kf, g, ideal, w)
    return _Ltr(q, kf, err, None, "given (rec.ltr_q)", "")


def _filter_dynamics(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    c: NDArray[np.float64],
    km: NDArray[np.float64],
    kf: NDArray[np.float64],
    dynamics: str,
) -> NDArray[np.float64]:
    """Filter matrix Ao: ``A - Kf C - B Km`` (compensator) or ``A - Kf C`` (estimator, 6.5)."""
    ao: NDArray[np.float64] = a - kf @ c - (b @ km if dynamics == "compensator" else 0.0)
    return ao


def _kept_states(
    plant: RecDesignPlant, ao: NDArray[np.float64], kf: NDArray[np.float64], dynamics: str
) -> list[int]:
    """States of the delivered filter: Pade states tau_s cannot drive drop out exactly.

    With estimator dynamics and high LTR gain the Pade states get no
    estimator gain and no coupling from the others (thesis 7.1.3), so the
    filter's order falls by the Pade order without changing its transfer.
    """
    keep = list(range(ao.shape[0]))
    pade = list(plant.pade_states)
    if pade and dynamics == "estimator":
        others = [i for i in keep if i not in pade]
        scale_k = float(np.max(np.abs(kf)))
        scale_a = float(np.max(np.abs(ao)))
        if (
            np.max(np.abs(kf[pade])) <= REDUCTION_TOL * scale_k
            and np.max(np.abs(ao[np.ix_(pade, others)])) <= REDUCTION_TOL * scale_a
        ):
            keep = others
    return keep


def _reduction_error(
    filt: ContinuousFilter, full_resp: NDArray[np.complex128], w: NDArray[np.float64]
) -> float:
    """Relative error of the reduced filter against the full one; a large one means a bug."""
    floor = 1e-12 * float(np.max(np.abs(full_resp)))
    diff = np.abs(filt.frequency_response(w) - full_resp)
    red_err = float(np.max(diff / np.maximum(np.abs(full_resp), floor)))
    if red_err > REDUCTION_CHECK:
        raise DesignError(
            f"REC order reduction changed the filter response by {red_err:.2e} (relative); "
            "this is a bug or a badly conditioned design: report it with the config"
        )
    return red_err


def _faster_sampling(fastest: float) -> Fix:
    """``rec.sample_time`` that puts a pole of ``fastest`` rad/s at half the Nyquist frequency."""
    t = 0.5 * math.pi / fastest
    ms = float(f"{t * 1e3:.2g}")
    return Fix("rec.sample_time", "lower", f"{ms:g} ms", "the REC's fastest pole under Nyquist")


def _check_below_nyquist(poles: Roots, nyquist: float) -> None:
    """Refuse a filter pole the sampled implementation at rec.sample_time cannot represent."""
    fastest = float(np.max(np.abs(poles)))
    if fastest >= nyquist:
        raise DesignError(
            f"a REC pole at {fastest:.0f} rad/s is at or beyond the Nyquist "
            f"frequency {nyquist:.0f} rad/s of rec.sample_time: lower rec.ltr_q or "
            "shorten rec.sample_time",
            fixes=(_faster_sampling(fastest),),
        )


def _assemble_filter(
    plant: RecDesignPlant,
    ao: NDArray[np.float64],
    kf: NDArray[np.float64],
    km: NDArray[np.float64],
    w: NDArray[np.float64],
    spec: RecSpec,
    w0: float,
) -> tuple[ContinuousFilter, float]:
    """The delivered ``H = -k Km (sI - Ao)^-1 Kf [s/(s + w_hp)]`` as zpk, reduced and checked.

    Returns the filter and its reduction error against the full-order one.
    """
    # Full filter: y = Km x_hat (thesis), delivered H = -k y.
    k = spec.output_gain
    full_resp = ss_response(ao, kf, -k * km, 0.0, w)
    keep = _kept_states(plant, ao, kf, spec.dynamics)
    ar, br, cr = ao[np.ix_(keep, keep)], kf[keep], -k * km[:, keep]
    poles, zeros, gain = _zpk_from_ss(ar, br, cr)
    if spec.dc_block is not None:
        zeros = np.append(zeros, 0.0)
        poles = np.append(poles, -spec.dc_block)
        full_resp = full_resp * jw(w) / (jw(w) + spec.dc_block)
    io = FilterIO(
        role="rec",
        sample_time=spec.sample_time,
        input_full_scale=spec.input_full_scale,
        output_full_scale=spec.output_full_scale,
        output_clamp=spec.output_clamp,
        prewarp=w0 if spec.prewarp == "resonance" else None,
    )
    filt = ContinuousFilter(zeros=_cplx(zeros), poles=_cplx(poles), gain=gain, io=io)
    red_err = _reduction_error(filt, full_resp, w)
    _check_below_nyquist(poles, math.pi / spec.sample_time)
    return filt, red_err


def _dc_gains(
    filt: ContinuousFilter,
    ao: NDArray[np.float64],
    km: NDArray[np.float64],
    kf: NDArray[np.float64],
) -> tuple[float, float, float]:
    """DC gains of H and of the thesis' ``y = Km x_hat``, and the offset a 1 pu load causes."""
    dc = filt.dc_gain
    feedback_dc = float((km @ np.linalg.solve(-ao, kf))[0, 0])
    return dc, feedback_dc, abs(dc) * 1.0


def _derating(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    c: NDArray[np.float64],
    km: NDArray[np.float64],
    kf: NDArray[np.float64],
    setting: str | float | None,
) -> tuple[float, float, float]:
    """``1 - R2(0)`` (thesis 6.19), in dB, and the inner speed gain derating it implies.

    ``R2(s) = Km (sI - A + Kf C + B Km)^-1 B``. The SISO filter has no
    reference input, so it lacks the feed-forward ``1 - R2`` that would make
    it transparent to the outer loops: the inner speed gain may need derating
    by ``|1 - R2(0)|`` (``rec.derate_inner = "auto"``).
    """
    one_minus_r2 = float(1.0 + (km @ np.linalg.solve(a - kf @ c - b @ km, b))[0, 0])
    derating_db = 20.0 * math.log10(abs(one_minus_r2))
    derate = (
        abs(one_minus_r2) if setting == "auto" else (1.0 if setting is None else float(setting))
    )
    return one_minus_r2, derating_db, derate


def _rec_loop(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    c: NDArray[np.float64],
    filt: ContinuousFilter,
    resonant_pole: complex,
) -> tuple[Roots, float]:
    """Poles of the REC loop closed on the Pade plant, and the damping the resonance gets."""
    af, bf, cf, df = filt.state_space()
    d = float(df[0, 0])
    a_cl = np.block([[a + d * (b @ c), b @ cf], [bf @ c, af]])
    cl = np.linalg.eigvals(a_cl)
    return cl, _damping(complex(cl[np.argmin(np.abs(cl - resonant_pole))]))


def _warnings(
    spec: RecSpec, ltr: _Ltr, offset: float, indices: RecoveryIndices, w0: float
) -> tuple[str, ...]:
    """What the user should know about a design that is nonetheless delivered."""
    out = [ltr.note] if ltr.note else []
    if spec.output_clamp is not None and offset > spec.output_clamp:
        out.append(
            f"a 1 pu load torque offsets the REC output by {offset:.3f} pu, over the "
            f"{spec.output_clamp} pu clamp: add rec.dc_block (e.g. 100 rad/s)"
        )
    if indices.max_error >= 1.0:
        out.append(
            "REC loop recovery: the recovered loop differs from the ideal one by "
            f"{indices.max_error:.2f} x |1 + L| "
            f"at {indices.max_error_frequency_rad_s:.0f} rad/s: stability of the REC loop is "
            "not implied by the ideal loop's; check the loop vetting"
        )
    if spec.sensor_bandwidth is not None and spec.sensor_bandwidth < 3.0 * w0:
        out.append(
            f"torque sensor bandwidth {spec.sensor_bandwidth:.0f} rad/s is below 3 x the "
            f"resonance ({3 * w0:.0f} rad/s, thesis 7.3): model its lag or use a faster sensor"
        )
    return tuple(out)


def design_rec(drive: Drive) -> RecDesign:
    """Design the REC of ``drive`` (see the module docstring for procedure and signs).

    Parameters
    ----------
    drive : Drive
        The validated drive; ``drive.rec`` holds the design settings.

    Returns
    -------
    RecDesign
        The filter to implement and everything that justifies it.

    Raises
    ------
    DesignError
        When the damping target cannot be reached, or candidate poles are too
        close to tell apart.
    InputError
        When the two-inertia mode is overdamped (no resonant pair to damp).
    """
    spec = drive.rec
    w0 = drive.mechanics.resonance
    q_given = _check_spec(drive)
    # 6.1 the two-inertia REC model; 6.2 the LQR weight by root finding
    plant = rec_design_plant(drive, reg=design_regulator(drive))
    a, b, c = plant.matrices
    lqr = lqr_weight_for_damping(drive, spec.target_damping)
    km = lqr.gain
    w = _grid(w0, spec.sample_time)
    g = ss_response(a, b, c, 0.0, w)
    ideal = ss_response(a, b, km, 0.0, w)
    # 6.3-6.4 LQE with loop transfer recovery
    ltr = _ltr(a, b, c, km, w, g, ideal, spec, q_given)
    kf = ltr.gain
    # 6.5, 7.1.3 filter assembly and exact reduction
    ao = _filter_dynamics(a, b, c, km, kf, spec.dynamics)
    filt, red_err = _assemble_filter(plant, ao, kf, km, w, spec, w0)
    # output gain, load offset and derating (6.19)
    dc, feedback_dc, offset = _dc_gains(filt, ao, km, kf)
    one_minus_r2, derating_db, derate = _derating(a, b, c, km, kf, spec.derate_inner)
    # reporting: the REC loop on the Pade plant, recovery indices (7.1.2: L = -H G)
    loop_poles, loop_damp = _rec_loop(a, b, c, filt, lqr.resonant_pole)
    indices = recovery_indices(ideal, -filt.frequency_response(w) * g, w)
    return RecDesign(
        filter=filt,
        dynamics=spec.dynamics,
        output_gain=spec.output_gain,
        dc_block=spec.dc_block,
        target_damping=spec.target_damping,
        lqr_weight=lqr.weight,
        achieved_damping=lqr.damping,
        ltr_q=ltr.q,
        ltr_q_auto=q_given is None,
        ltr_criterion=ltr.criterion,
        ltr_error=ltr.error,
        ltr_error_best=ltr.best,
        state_feedback_gain=tuple(float(x) for x in km.ravel()),
        estimator_gain=tuple(float(x) for x in kf.ravel()),
        state_labels=tuple(plant.system.state_labels),
        state_feedback_poles=_cplx(np.linalg.eigvals(a - b @ km)),
        estimator_poles=_cplx(np.linalg.eigvals(a - kf @ c)),
        compensator_poles=_cplx(np.linalg.eigvals(a - b @ km - kf @ c)),
        resonant_pole=lqr.resonant_pole,
        full_order=a.shape[0] + (1 if spec.dc_block is not None else 0),
        order=filt.order,
        reduction_error=red_err,
        dc_gain=dc,
        feedback_dc_gain=feedback_dc,
        load_offset=offset,
        noise_gain=noise_gain(filt),
        noise_gain_definition=_NOISE_GAIN_DEFINITION,
        one_minus_r2_dc=one_minus_r2,
        derating_db=derating_db,
        derate_inner=derate,
        rec_loop_poles=_cplx(loop_poles),
        rec_loop_damping=loop_damp,
        recovery=indices,
        warnings=_warnings(spec, ltr, offset, indices, w0),
    )
