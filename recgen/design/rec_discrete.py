"""Discrete-time REC (``[rec] design = "discrete"``): LQR / LQE / LTR on the plant as sampled.

The continuous design (:mod:`recgen.design.rec`) works on a Pade model and
reaches the firmware through a bilinear transform; this one designs for what
runs (domain brief "Delay budget and designing for what runs"):

1. The plant model of the sampled check (:func:`recgen.design.sampled.zoh_delay`):
   torque lag and two-inertia (rigid-body mode dropped, shaft-torque output)
   discretised exactly with a zero-order hold at ``rec.sample_time``, the
   delay as ``k`` whole samples (a shift register of past outputs) plus its
   fraction (the input matrix split into ``g_new`` and ``g_old``). No Pade.
2. LQR on that augmented state (``Q = q_r e_dw e_dw'``, ``R = 1``, scipy
   ``solve_discrete_are``), ``q_r`` found so the tracked resonant pair (its
   s-plane equivalent ``log(z)/T``) has ``rec.target_damping``.
3. LQE with loop transfer recovery, discrete: process noise through the input
   (``Qn = q^2 B B'``, ``Rn = 1``: the sampled form of the continuous noise
   model, held input noise and averaged sensor noise, so ``ltr_q`` keeps its
   meaning), ``q`` by the same ladder and recovery criterion as the
   continuous design, on ``z = e^{jwT}``.
4. The current-estimator compensator (the measurement of this sample is used
   in this sample's output, as the sampled check's timing allows):
   ``x_hat = x_bar + M (tau_s - C x_bar)``, output ``u = -k Km x_hat``,
   ``x_bar+ = F x_hat`` with ``F = A - B Km`` (compensator dynamics) or ``A``
   (estimator dynamics: the estimator does not see the REC's own output, as
   in the continuous ``A - Kf C``). Optional DC block by matched pole-zero:
   ``(1 + p)/2 (1 - z^-1)/(1 - p z^-1)``, ``p = e^{-w_hp T}`` (unity gain at
   Nyquist as ``s/(s + w_hp)`` at infinity).

The sections come from this zpk directly
(:attr:`recgen.core.filters.ContinuousFilter.designed_discrete`). For the
continuous vetting (loops, root loci, robustness, chapter 7, control chart)
the delivered :class:`~recgen.core.filters.ContinuousFilter` is the *continuous
view* of the discrete filter, its inverse plain bilinear transform: the same
kind of view the continuous design's figures take (a continuous filter whose
bilinear transform is what runs, the hold not modelled). Only the sampled
loops (:mod:`recgen.vetting`) see the hold exactly; they are the check that
counts, and the JSON and sheet say so (:data:`CONTINUOUS_VIEW`).

Poles in the result are s-plane equivalents ``log(z)/T`` (rad/s) so that they
compare with the continuous design's; deadbeat poles at ``z = 0`` (the delay
line) have no equivalent and are left out of those lists.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from recgen.core.drive import Drive, RecSpec
from recgen.core.errors import DesignError, InputError
from recgen.core.filters import ContinuousFilter, DiscreteZpk, FilterIO
from recgen.design.delay_budget import delay_budget
from recgen.design.ltr import Roots, recovery_error, recovery_indices
from recgen.design.rec import (
    _AUTO_CRITERION,
    LTR_FLOOR_FACTOR,
    LTR_LADDER,
    DiscreteModel,
    RecDesign,
    _check_spec,
    _cplx,
    _damping,
    _Ltr,
    _open_loop_resonant_pole,
    _sym,
    _warnings,
    design_rec,
    weight_for_damping,
)
from recgen.design.sampled import zoh_delay
from recgen.models import rec_design_plant

__all__ = [
    "DiscretePlant",
    "CONTINUOUS_VIEW",
    "design_rec_as_configured",
    "design_rec_discrete",
    "discrete_plant",
    "dlqr_gain",
    "dlqe_gain",
    "inverse_bilinear",
]

#: What the continuous loop figures of a discrete design are (JSON ``rec.continuous_view``).
CONTINUOUS_VIEW = (
    "the continuous loop figures (loops, loci, robustness, chapter 7, control chart) vet the "
    "inverse plain bilinear transform of the discrete REC (its bilinear transform is the "
    "discrete design), without the hold; the sampled loops model the hold and delay exactly "
    "and are the check that counts"
)
_NOISE_GAIN_DEFINITION = (
    "sqrt(sum h[k]^2) of the discrete design at rec.sample_time: RMS output per unit RMS "
    "white sensor noise sampled at 1/T"
)
#: Largest allowed relative difference between the reduced and the full filter.
REDUCTION_CHECK = 1e-6
#: |z| under which a root is the origin (rounding of an exact delay term).
ORIGIN_TOL = 1e-9


def _plant_delay(drive: Drive) -> float:
    """The plant delay the sampled check vets (the hold is modelled there, not in it)."""
    return delay_budget(drive).plant_delay_s


def _design_delay(drive: Drive) -> tuple[float, str]:
    """Delay of the discrete design model and where it comes from.

    The plant delay (the ZOH is modelled exactly, so nothing is added for the
    REC's latency), unless ``rec.design_delay`` is set: an engineer's
    deliberate over-estimate. That key counts the hold's half sample as the
    continuous design model does (it is at least the budget's total), so the
    discrete model takes it less the half sample: the same over-estimate over
    the plant.
    """
    budget = delay_budget(drive)
    if budget.design_delay_given:
        return budget.design_delay_s - budget.hold_s, "rec.design_delay less the hold (exact here)"
    src = "torque_regulator.delay"
    if drive.rec.computation_delay:
        src += " + rec.computation_delay"
    return budget.plant_delay_s, src


@dataclass(frozen=True, eq=False)
class DiscretePlant:
    """``x+ = a x + b u``, ``tau_s = c x``: the ZOH plant with its delay line, at ``t``."""

    a: NDArray[np.float64]
    b: NDArray[np.float64]  # (n, 1)
    c: NDArray[np.float64]  # (1, n)
    t: float
    delay: float
    whole_samples: int
    fraction: float
    velocity_state: int
    labels: tuple[str, ...]

    def response(
        self, w: NDArray[np.float64], row: NDArray[np.float64] | None = None
    ) -> NDArray[np.complex128]:
        """``row (zI - a)^-1 b`` at ``z = e^{jwT}`` (``row`` defaults to ``c``)."""
        return _dresponse(self.a, self.b, self.c if row is None else row, 0.0, w, self.t)


def discrete_plant(drive: Drive, delay: float | None = None) -> DiscretePlant:
    """The REC's plant (input ``tau_ref``, output ``tau_s``) as the sampled check sees it.

    States: the delay-free plant (``tau_a``, ``dw``, ``tau_k``), then the past
    outputs ``u[n-1] .. u[n-m]`` that the delay still has to deliver.
    """
    t = float(drive.rec.sample_time)
    dly = _design_delay(drive)[0] if delay is None else float(delay)
    base = rec_design_plant(drive, delay="none")
    a, b_col, c_row = base.matrices
    b, c = b_col[:, 0], c_row[0]
    phi, g_new, g_old, k, tau = zoh_delay(a, b, t, dly)
    n_p = a.shape[0]
    n_buf = k + (1 if tau > 0.0 else 0)
    n = n_p + n_buf
    ad = np.zeros((n, n))
    bd = np.zeros(n)
    ad[:n_p, :n_p] = phi
    if k == 0:
        bd[:n_p] = g_new
    else:
        ad[:n_p, n_p + k - 1] = g_new
    if tau > 0.0:
        ad[:n_p, n_p + k] = g_old
    if n_buf:
        bd[n_p] = 1.0
        for i in range(1, n_buf):
            ad[n_p + i, n_p + i - 1] = 1.0
    cd = np.concatenate([c, np.zeros(n_buf)])
    labels = (*base.system.state_labels, *(f"u[n-{i + 1}]" for i in range(n_buf)))
    return DiscretePlant(
        ad, bd.reshape(n, 1), cd.reshape(1, n), t, dly, k, tau, base.velocity_state, labels
    )


def _dresponse(
    a: NDArray[np.float64], b: ArrayLike, c: ArrayLike, d: float, w: ArrayLike, t: float
) -> NDArray[np.complex128]:
    """SISO ``c (zI - a)^-1 b + d`` at ``z = e^{jwT}``, by batched linear solves."""
    z = np.exp(1j * np.asarray(w, dtype=float) * t)
    n = a.shape[0]
    b_col = np.asarray(b, dtype=float).reshape(n, 1)
    c_row = np.asarray(c, dtype=float).reshape(1, n)
    m = z[:, None, None] * np.eye(n)[None] - a[None]
    x = np.linalg.solve(m, np.broadcast_to(b_col, (z.size, n, 1)))
    h: NDArray[np.complex128] = (c_row[None] @ x)[:, 0, 0] + float(d)
    return h


def dlqr_gain(
    a: NDArray[np.float64], b: NDArray[np.float64], weight: float, state: int
) -> NDArray[np.float64]:
    """Discrete LQR gain (1 x n) for ``Q = weight e_state e_state'``, ``R = 1``."""
    n = a.shape[0]
    q = np.zeros((n, n))
    q[state, state] = weight
    p = _sym(sla.solve_discrete_are(a, b, q, np.eye(1)))
    # float64 in, float64 out (the stubs say floating)
    return np.asarray(np.linalg.solve(np.eye(1) + b.T @ p @ b, b.T @ p @ a), dtype=np.float64)


def dlqe_gain(
    a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64], q: float
) -> NDArray[np.float64]:
    """Kalman filter gain M (n x 1), measurement update ``x_hat = x_bar + M (y - C x_bar)``.

    Process noise through the input (``Qn = q^2 B B'``), ``Rn = 1``; the
    Riccati equation solved directly on symmetrised matrices.
    """
    qn = _sym(q * q * (b @ b.T))
    p = _sym(sla.solve_discrete_are(a.T, c.T, qn, np.eye(1)))
    m: NDArray[np.float64] = p @ c.T / float((1.0 + c @ p @ c.T)[0, 0])
    return m


def _s_equiv(z: ArrayLike, t: float) -> NDArray[np.complex128]:
    zc = np.asarray(z, dtype=complex)
    zc = zc[np.abs(zc) > 1e-12]
    s: NDArray[np.complex128] = np.log(zc) / t
    return s


def _upper(plant: DiscretePlant, weight: float) -> NDArray[np.complex128]:
    km = dlqr_gain(plant.a, plant.b, weight, plant.velocity_state)
    s = _s_equiv(np.linalg.eigvals(plant.a - plant.b @ km), plant.t)
    return s[s.imag >= 0.0]


@dataclass(frozen=True, eq=False)
class _Compensator:
    """``x+ = a x + b tau_s``, ``u = c x + d tau_s`` (u added to the torque reference), k = 1."""

    a: NDArray[np.float64]
    b: NDArray[np.float64]
    c: NDArray[np.float64]
    d: float


def _compensator(
    plant: DiscretePlant, km: NDArray[np.float64], m: NDArray[np.float64], dynamics: str
) -> _Compensator:
    """The current-estimator compensator of the module docstring, output gain 1, no DC block."""
    n = plant.a.shape[0]
    f = plant.a - (plant.b @ km if dynamics == "compensator" else 0.0)
    imc = np.eye(n) - m @ plant.c
    return _Compensator(f @ imc, f @ m, -km @ imc, float(-(km @ m)[0, 0]))


def _grid(w0: float, t: float) -> NDArray[np.float64]:
    """w0/100 .. just below Nyquist, log spaced (the discrete responses are periodic)."""
    return np.geomspace(w0 / 100.0, 0.999 * math.pi / t, 1500)


def _error(
    plant: DiscretePlant,
    km: NDArray[np.float64],
    m: NDArray[np.float64],
    ideal: NDArray[np.complex128],
    g: NDArray[np.complex128],
    w: NDArray[np.float64],
) -> float:
    """Recovery error with compensator dynamics, k = 1, no DC block (the continuous criterion)."""
    comp = _compensator(plant, km, m, "compensator")
    rec = -_dresponse(comp.a, comp.b, comp.c, comp.d, w, plant.t) * g
    return float(np.max(recovery_error(ideal, rec)))


def _ltr(
    plant: DiscretePlant,
    km: NDArray[np.float64],
    w: NDArray[np.float64],
    q_given: float | None,
    dynamics: str,
) -> _Ltr:
    """The Kalman gain M and how its q was chosen: the continuous rule, in discrete time."""
    g = plant.response(w)
    ideal = plant.response(w, km)
    if q_given is not None:
        q = float(q_given)
        try:
            m = dlqe_gain(plant.a, plant.b, plant.c, q)
        except (np.linalg.LinAlgError, ValueError):
            raise DesignError(
                f"rec.ltr_q = {q:g}: the discrete LTR Riccati equation has no solution; "
                "try another value or 'auto'"
            ) from None
        return _Ltr(q, m, _error(plant, km, m, ideal, g, w), None, "given (rec.ltr_q)", "")
    rows: list[tuple[float, NDArray[np.float64], float, float]] = []
    for q in LTR_LADDER:
        try:
            m = dlqe_gain(plant.a, plant.b, plant.c, q)
        except (np.linalg.LinAlgError, ValueError):
            continue
        radius = float(np.max(np.abs(np.linalg.eigvals(_compensator(plant, km, m, dynamics).a))))
        rows.append((q, m, _error(plant, km, m, ideal, g, w), radius))
    if not rows:
        raise DesignError("the discrete LTR Riccati equation has no solution on the q ladder")
    best = min(r[2] for r in rows)
    feasible = [r for r in rows if r[3] < 1.0]
    if not feasible:
        raise DesignError(
            "no LTR gain on the ladder gives a stable discrete REC: give rec.ltr_q, or "
            'try rec.dynamics = "estimator"'
        )
    criterion = _AUTO_CRITERION.replace("filter poles below Nyquist", "filter stable")
    for q, m, e, _ in feasible:
        if e <= LTR_FLOOR_FACTOR * best:
            return _Ltr(q, m, e, best, criterion, "")
    q, m, e, _ = min(feasible, key=lambda r: r[2])
    note = (
        f"auto ltr_q: recovery criterion not met by a stable discrete REC; took q = {q:g} "
        f"(error {e:.3f}, best {best:.3f})"
    )
    return _Ltr(q, m, e, best, criterion, note)


def _psd_factor(w: NDArray[np.float64]) -> NDArray[np.float64]:
    """``L`` with ``L L' = w`` for a symmetric positive semi-definite Gramian (eigenvalues >= 0)."""
    lam, q = np.linalg.eigh(_sym(w))
    factor: NDArray[np.float64] = q * np.sqrt(np.maximum(lam, 0.0))[None, :]
    return factor


def _balanced(
    comp: _Compensator,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Square-root balanced realisation ``(a, b, c, hankel)`` of a stable discrete compensator.

    Gramians by discrete Lyapunov equations; states ordered by Hankel singular
    value, so truncating the tail keeps the states that matter most.
    """
    wc = sla.solve_discrete_lyapunov(comp.a, comp.b @ comp.b.T)
    wo = sla.solve_discrete_lyapunov(comp.a.T, comp.c.T @ comp.c)
    lc, lo = _psd_factor(wc), _psd_factor(wo)
    u, sv, vt = np.linalg.svd(lo.T @ lc)
    keep = sv > sv[0] * 1e-14
    u, sv, vt = u[:, keep], sv[keep], vt[keep]
    t = lc @ vt.T / np.sqrt(sv)[None, :]
    ti = (u / np.sqrt(sv)[None, :]).T @ lo.T
    return ti @ comp.a @ t, ti @ comp.b, comp.c @ t, sv


def _snap(roots: Roots) -> Roots:
    """Roots within rounding of the origin put on it (a pure delay term, exactly 0 in the C)."""
    snapped: Roots = np.where(np.abs(roots) < ORIGIN_TOL, 0.0, roots)
    return snapped


def _zpk(
    comp: _Compensator, k: float, dc_block: float | None, t: float, w: NDArray[np.float64]
) -> tuple[DiscreteZpk, float]:
    """Delivered ``H(z)`` as (zeros, poles, gain) in the z^-1 form, and its reduction error.

    The full compensator carries the delay line (one state per sample of
    delay), most of which the filter's transfer barely sees (with estimator
    dynamics: roots clustered at the origin). It is reduced by balanced
    truncation to the smallest order whose response stays within
    :data:`REDUCTION_CHECK` (relative) of the full one on ``w`` and at DC.
    """
    scale = max(1.0, float(np.max(np.abs(comp.c))) * float(np.max(np.abs(comp.b))))
    if abs(comp.d) <= 1e-12 * scale:
        raise DesignError(
            "the discrete REC has no direct feed-through (its output would lag a whole "
            "sample): check the plant delay and rec.sample_time"
        )
    if np.max(np.abs(np.linalg.eigvals(comp.a))) >= 1.0:
        raise DesignError(
            "the discrete REC is unstable (a pole on or outside the unit circle): it cannot be "
            'implemented; try rec.dynamics = "estimator" or another rec.ltr_q'
        )
    grid = np.concatenate([[0.0], w])
    full = k * _dresponse(comp.a, comp.b, comp.c, comp.d, grid, t)
    zinv = np.exp(-1j * grid * t)
    p_hp = math.exp(-dc_block * t) if dc_block is not None else None
    floor = 1e-12 * float(np.max(np.abs(full)))
    ab, bb, cb, _ = _balanced(comp)
    err = math.inf
    for r in range(1, ab.shape[0] + 1):
        ar, br, cr = ab[:r, :r], bb[:r], cb[:, :r]
        resp = k * _dresponse(ar, br, cr, comp.d, grid, t)
        err = float(np.max(np.abs(resp - full) / np.maximum(np.abs(full), floor)))
        if err <= REDUCTION_CHECK:
            break
    else:
        raise DesignError(
            f"the discrete REC could not be realised within {REDUCTION_CHECK:g} of its full "
            f"response (best {err:.2e}): this is a bug or a badly conditioned design, report it "
            "with the config"
        )
    poles = _snap(np.linalg.eigvals(ar))
    zeros = _snap(np.linalg.eigvals(ar - br @ cr / comp.d))
    gain = k * comp.d
    if p_hp is not None:
        zeros, poles = np.append(zeros, 1.0), np.append(poles, p_hp)
        gain *= (1.0 + p_hp) / 2.0
    zpk = DiscreteZpk(_cplx(zeros), _cplx(poles), float(gain))
    if p_hp is not None:
        full = full * (1.0 + p_hp) / 2.0 * (1.0 - zinv) / (1.0 - p_hp * zinv)
    final = _zpk_response(zpk, grid, t)
    err = float(np.max(np.abs(final - full) / np.maximum(np.abs(full), floor)))
    if err > 10.0 * REDUCTION_CHECK:  # the roots of the reduced realisation, as a check
        raise DesignError(
            f"the discrete REC's poles and zeros reproduce its response only to {err:.2e} "
            "(relative): a badly conditioned design; report it with the config"
        )
    return zpk, err


def _zpk_response(zpk: DiscreteZpk, w: NDArray[np.float64], t: float) -> NDArray[np.complex128]:
    zinv = np.exp(-1j * np.asarray(w, dtype=float) * t)
    h = np.full(zinv.shape, zpk.gain, dtype=complex)
    for z in zpk.zeros:
        h *= 1.0 - z * zinv
    for p in zpk.poles:
        h /= 1.0 - p * zinv
    return h


def inverse_bilinear(
    zpk: DiscreteZpk, t: float
) -> tuple[tuple[complex, ...], tuple[complex, ...], float]:
    """Continuous (zeros, poles, gain) whose plain bilinear transform at ``t`` is ``zpk``.

    ``s = K (z - 1)/(z + 1)``, ``K = 2/T``; a zero at ``z = -1`` is a zero at
    infinity. Raises DesignError for a pole at ``z = -1`` (no continuous view).
    """
    kk = 2.0 / t
    poles = np.asarray(zpk.poles, dtype=complex)
    if np.any(np.abs(poles + 1.0) < 1e-9):
        raise DesignError(
            "a discrete REC pole sits at z = -1 (the Nyquist frequency): it has no continuous "
            "view; change rec.ltr_q or rec.dynamics"
        )
    zeros = np.array([z for z in zpk.zeros if abs(z + 1.0) >= 1e-9], dtype=complex)
    pc = kk * (poles - 1.0) / (poles + 1.0)
    zc = kk * (zeros - 1.0) / (zeros + 1.0)
    gain = complex(zpk.gain) * np.prod(kk - pc) / np.prod(kk - zc)
    return _cplx(zc), _cplx(pc), float(gain.real)


def _closed_rec_loop(
    plant: DiscretePlant, comp: _Compensator, k: float, dc_block: float | None, t: float
) -> Roots:
    """Poles (z) of the REC loop on the design plant: ``u = H tau_s`` with the delivered ``H``."""
    ac, bc, cc, dc = comp.a, comp.b, k * comp.c, k * comp.d
    if dc_block is not None:  # cascade the matched DC block after the compensator
        p_hp = math.exp(-dc_block * t)
        g = (1.0 + p_hp) / 2.0
        # y = g (v - v[n-1]) + p y[n-1]: state s = g v[n-1] ... as x_b = p x_b + (p - 1) g v
        nc = ac.shape[0]
        ac = np.block([[ac, np.zeros((nc, 1))], [(p_hp - 1.0) * g * cc, np.array([[p_hp]])]])
        bc = np.vstack([bc, (p_hp - 1.0) * g * dc])
        cc = np.hstack([g * cc, np.array([[1.0]])])
        dc = g * dc
    a_cl = np.block([[plant.a + dc * (plant.b @ plant.c), plant.b @ cc], [bc @ plant.c, ac]])
    poles: Roots = np.linalg.eigvals(a_cl)
    return poles


def _h2(zpk: DiscreteZpk) -> float:
    """``sqrt(sum h[k]^2)`` of the delivered filter (its zpk through sections of order <= 2)."""
    # a state space of the zpk: the cascade realisation of ContinuousFilter works on any roots
    unit = FilterIO("rec", 1.0, 1.0, 1.0)
    ss = ContinuousFilter(zpk.zeros, zpk.poles, zpk.gain, unit).state_space()
    # the realisation is of gain prod(s - z)/prod(s - p); in z the same matrices are a
    # difference equation of gain prod(z - z_i)/prod(z - p_i) = H(z) (as many zeros as poles)
    p = sla.solve_discrete_lyapunov(ss.a, ss.b @ ss.b.T)
    return float(math.sqrt(float((ss.d @ ss.d.T + ss.c @ p @ ss.c.T)[0, 0])))


def _continuous_view(spec: RecSpec, zpk: DiscreteZpk, t: float) -> ContinuousFilter:
    """The REC as a ContinuousFilter (inverse bilinear) that carries the discrete zpk it runs."""
    zc, pc, gc = inverse_bilinear(zpk, t)
    io = FilterIO(
        role="rec",
        sample_time=t,
        input_full_scale=spec.input_full_scale,
        output_full_scale=spec.output_full_scale,
        output_clamp=spec.output_clamp,
    )
    return ContinuousFilter(zeros=zc, poles=pc, gain=gc, io=io, designed_discrete=zpk)


def _discrete_model(
    drive: Drive, t: float, delay: float, delay_source: str, plant: DiscretePlant, zpk: DiscreteZpk
) -> DiscreteModel:
    """``RecDesign.discrete_model``: the sample time, the delay split and the z-plane zpk."""
    return {
        "sample_time_s": t,
        "delay_s": delay,
        "delay_source": delay_source,
        "plant_delay_s": _plant_delay(drive),
        "whole_samples": plant.whole_samples,
        "fraction_s": plant.fraction,
        "poles_z": list(zpk.poles),
        "zeros_z": list(zpk.zeros),
        "gain_z": zpk.gain,
        "continuous_view": CONTINUOUS_VIEW,
    }


def design_rec_discrete(drive: Drive) -> RecDesign:
    """Design the REC of ``drive`` in discrete time (see the module docstring).

    Returns a :class:`~recgen.design.rec.RecDesign` whose ``filter`` is the
    continuous view carrying the discrete zpk (``designed_discrete``);
    ``design`` is ``"discrete"`` and ``discrete_model`` records the sample
    time and the delay split. DesignError when the target cannot be reached.
    """
    spec = drive.rec
    q_given = _check_spec(drive)
    w0 = drive.mechanics.resonance
    t = float(spec.sample_time)
    delay, delay_source = _design_delay(drive)
    plant = discrete_plant(drive, delay)
    base = rec_design_plant(drive, delay="none")
    pole0 = _open_loop_resonant_pole(drive, base.matrices[0])
    weight, res_pole = weight_for_damping(
        lambda w: _upper(plant, w), pole0, spec.target_damping, "discrete LQR"
    )
    km = dlqr_gain(plant.a, plant.b, weight, plant.velocity_state)
    w = _grid(w0, t)
    ltr = _ltr(plant, km, w, q_given, spec.dynamics)
    m = ltr.gain
    comp = _compensator(plant, km, m, spec.dynamics)
    zpk, red_err = _zpk(comp, spec.output_gain, spec.dc_block, t, w)
    filt = _continuous_view(spec, zpk, t)
    n = plant.a.shape[0]
    imc = np.eye(n) - m @ plant.c
    a_est = plant.a @ imc
    a_comp = (plant.a - plant.b @ km) @ imc
    h1 = _zpk_response(zpk, np.array([0.0]), t)[0].real
    feedback_dc = -float(comp.d + (comp.c @ np.linalg.solve(np.eye(n) - comp.a, comp.b))[0, 0])
    offset = abs(float(h1))
    one_minus_r2 = float(np.linalg.det(np.eye(n) - a_est) / np.linalg.det(np.eye(n) - a_comp))
    dr = spec.derate_inner
    derate = abs(one_minus_r2) if dr == "auto" else (1.0 if dr is None else float(dr))
    loop = _s_equiv(_closed_rec_loop(plant, comp, spec.output_gain, spec.dc_block, t), t)
    loop_damp = _damping(complex(loop[np.argmin(np.abs(loop - res_pole))]))
    g = plant.response(w)
    indices = recovery_indices(plant.response(w, km), -_zpk_response(zpk, w, t) * g, w)
    return RecDesign(
        filter=filt,
        dynamics=spec.dynamics,
        output_gain=spec.output_gain,
        dc_block=spec.dc_block,
        target_damping=spec.target_damping,
        lqr_weight=weight,
        achieved_damping=_damping(res_pole),
        ltr_q=ltr.q,
        ltr_q_auto=q_given is None,
        ltr_criterion=ltr.criterion,
        ltr_error=ltr.error,
        ltr_error_best=ltr.best,
        state_feedback_gain=tuple(float(x) for x in km.ravel()),
        estimator_gain=tuple(float(x) for x in m.ravel()),
        state_labels=plant.labels,
        state_feedback_poles=_cplx(_s_equiv(np.linalg.eigvals(plant.a - plant.b @ km), t)),
        estimator_poles=_cplx(_s_equiv(np.linalg.eigvals(a_est), t)),
        compensator_poles=_cplx(_s_equiv(np.linalg.eigvals(a_comp), t)),
        resonant_pole=res_pole,
        full_order=n + (1 if spec.dc_block is not None else 0),
        order=len(zpk.poles),
        reduction_error=red_err,
        dc_gain=float(h1),
        feedback_dc_gain=feedback_dc,
        load_offset=offset,
        noise_gain=_h2(zpk),
        noise_gain_definition=_NOISE_GAIN_DEFINITION,
        one_minus_r2_dc=one_minus_r2,
        derating_db=20.0 * math.log10(abs(one_minus_r2)),
        derate_inner=derate,
        rec_loop_poles=_cplx(loop),
        rec_loop_damping=loop_damp,
        recovery=indices,
        warnings=_warnings(spec, ltr, offset, indices, w0),
        design="discrete",
        discrete_model=_discrete_model(drive, t, delay, delay_source, plant, zpk),
    )


def design_rec_as_configured(drive: Drive) -> RecDesign:
    """The REC as ``[rec] design`` asks: continuous (the thesis') or discrete."""
    kind = getattr(drive.rec, "design", "continuous")
    if kind == "discrete":
        return design_rec_discrete(drive)
    if kind != "continuous":
        raise InputError(f"rec.design must be 'continuous' or 'discrete', got {kind!r}")
    return design_rec(drive)
