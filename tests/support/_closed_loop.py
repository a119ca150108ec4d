"""Closed speed loop of a two-inertia drive written out by hand (thesis 3.1, 4.2, 6.3).

Independent of recgen.design.loop_plant and loop_vetting: the Pade delay comes from python-control
(``control.pade``), the compensator from scipy (``zpk2ss`` of its zeros,
poles and gain), the regulator gains from the thesis formulas (K3 = J_pu wi,
K1 = wo, K2 = 1/wi) and the state matrix is assembled here row by row.
"""

from __future__ import annotations

import dataclasses

import control
import numpy as np
from scipy import signal

__all__ = [
    "closed_loop_poles",
    "closed_loop_responses",
    "damped_pairs",
    "resonant_peak",
    "loop_regulator_by_hand",
]


def loop_regulator_by_hand(drive):
    """The torque regulator at the continuous loops' delay, added up here (issue 20).

    ``[torque_regulator] delay`` is the path outside the compensator; the loop sees it
    plus the REC's computation delay plus half a sample for its hold.
    """
    tr, rec = drive.torque_regulator, drive.rec
    return dataclasses.replace(tr, delay=tr.delay + rec.computation_delay + 0.5 * rec.sample_time)


def closed_loop_poles(mech, torque_regulator, inner, outer, compensation="none", filt=None,
                      derate=1.0):  # fmt: skip
    """Eigenvalues of Pade -> lag -> two-inertia, PI outer, P inner, notch or REC, w_ref = 0.

    States: Pade (n), applied torque, twist, w1, w2, speed-error integral, filter (m).
    Notch: ``tau_ref = N(tau_spd)``. REC: ``tau_ref = tau_spd + H(tau_s)`` (the
    delivered filter already carries the minus sign and the output gain).
    """
    j1, j2, k, ell = mech.motor_inertia, mech.load_inertia, mech.stiffness, mech.damping
    tr, td, order = torque_regulator.bandwidth, torque_regulator.delay, torque_regulator.pade_order
    k3, k1, k2 = (j1 + j2) * inner * derate, outer, 1.0 / inner
    if td > 0:
        ap, bp, cp, dp = signal.tf2ss(*control.pade(td, order))
    else:
        ap, bp, cp, dp = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1))
    if filt is not None:
        af, bf, cf, df = signal.zpk2ss(list(filt.zeros), list(filt.poles), filt.gain)
        af, bf, cf, df = (np.real_if_close(np.asarray(x, complex)).real for x in (af, bf, cf, df))
    else:
        af, bf, cf, df = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.zeros((1, 1))
    n_p, n_f = ap.shape[0], af.shape[0]
    n = n_p + 5 + n_f
    ip = slice(0, n_p)
    ta, th, w1, w2, xi = range(n_p, n_p + 5)
    iff = slice(n_p + 5, n)

    def row():
        return np.zeros(n)

    tau_s = row()
    tau_s[th], tau_s[w1], tau_s[w2] = k, ell, -ell
    tau_spd = row()
    tau_spd[xi], tau_spd[w1] = k3 * k1, -k3 * (k1 * k2 + 1.0)
    if compensation == "notch":
        filt_in = tau_spd
        tau_ref = df[0, 0] * tau_spd
        tau_ref[iff] += cf[0]
    elif compensation == "rec":
        filt_in = tau_s
        tau_ref = tau_spd + df[0, 0] * tau_s
        tau_ref[iff] += cf[0]
    else:
        filt_in, tau_ref = row(), tau_spd
    pade_out = dp[0, 0] * tau_ref
    pade_out[ip] += cp[0]
    a = np.zeros((n, n))
    a[ip] = np.outer(bp[:, 0], tau_ref)
    a[ip, ip] += ap
    a[ta] = tr * pade_out
    a[ta, ta] -= tr
    a[th, w1], a[th, w2] = 1.0, -1.0
    a[w1] = -tau_s / j1
    a[w1, ta] += 1.0 / j1
    a[w2] = tau_s / j2
    a[xi, w1] = -1.0
    a[iff] = np.outer(bf[:, 0], filt_in)
    a[iff, iff] += af
    return np.linalg.eigvals(a)


def damped_pairs(poles, w_min=10.0):
    """(natural frequency, damping) of the complex poles above ``w_min``, by frequency."""
    pairs = [(abs(p), -p.real / abs(p)) for p in poles if p.imag > 1e-9 and abs(p) > w_min]
    return sorted(pairs)


def closed_loop_responses(mech, torque_regulator, inner, outer, w, compensation="none",
                          filt=None, derate=1.0, exact=False):  # fmt: skip
    """(torque at the plant input -> shaft torque, speed reference -> motor speed) at ``w``.

    Frequency-domain block algebra from the two-inertia transfer functions (thesis 3.1.2):
    ``u = d + H tau_s - N K3 ((1 + C_o) w1 - C_o w_ref)``, ``C_o = K1 (1/s + K2)``; the delay
    is ``exp(-s Td)`` (``exact``) or python-control's Pade of the configured order.
    """
    s = 1j * np.asarray(w, float)
    j1, j2, k, ell = mech.motor_inertia, mech.load_inertia, mech.stiffness, mech.damping
    tr, td, order = torque_regulator.bandwidth, torque_regulator.delay, torque_regulator.pade_order
    if exact or td == 0:
        delay = np.exp(-s * td)
    else:
        num, den = control.pade(td, order)
        delay = np.polyval(num, s) / np.polyval(den, s)
    lag = delay * tr / (s + tr)
    d2 = j1 * j2 * s**2 + ell * (j1 + j2) * s + k * (j1 + j2)
    p_tau = lag * j2 * (ell * s + k) / d2
    p_w = lag * (j2 * s**2 + ell * s + k) / (s * d2)
    k3, k1, k2 = (j1 + j2) * inner * derate, outer, 1.0 / inner
    c_o = k1 * (1.0 / s + k2)
    one = np.ones_like(s)
    f = one
    if filt is not None:
        f = filt.gain * np.prod([s - z for z in filt.zeros], axis=0) * one
        f = f / np.prod([s - p for p in filt.poles], axis=0)
    n = f if compensation == "notch" else one
    h = f if compensation == "rec" else 0.0 * one
    delta = 1.0 + n * k3 * (1.0 + c_o) * p_w - h * p_tau
    return p_tau / delta, p_w * n * k3 * c_o / delta


def resonant_peak(w, h):
    """(frequency, dB) of the largest interior local maximum of |h| (the edge if none)."""
    mag = np.abs(h)
    inner = np.nonzero((mag[1:-1] > mag[:-2]) & (mag[1:-1] >= mag[2:]))[0] + 1
    i = int(inner[np.argmax(mag[inner])]) if inner.size else int(np.argmax(mag))
    return float(w[i]), float(20.0 * np.log10(mag[i]))
