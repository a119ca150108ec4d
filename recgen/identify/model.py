"""The drive model as the log sees it: the continuous plant sampled, its input held.

A trace logs the torque reference ``u[k]``, held by the drive over each log
period, and the shaft torque and motor speed *sampled* at the log instants.
The frequency response from ``u[k]`` to those samples is the continuous
one's alias sum, not ``H(jw) G(jw) e^{-jw Td}`` (``H`` the hold): above the
resonance the motor speed falls as ``1/w^2`` (inertia and regulator lag),
so its first image (at ``w - 2 pi / T``) is a few per cent of it near half
Nyquist, and its sign flips with the half sample of a delay (the image's
``e^{-j 2 pi Td/T}``). A periodic PRBS measures the speed to 1e-3 and the
continuous model missed a 7.5 ms round trip by 9 times that noise.

So the model is discretised exactly, as :mod:`recgen.design.sampled` and
``recgen simulate`` do (:func:`recgen.design.sampled.zoh_delay`): the
delay-free path (regulator and mechanics) in state space with a
zero-order hold at the log period, the delay as whole samples plus its
fraction (the plant sees the older sample for the fraction of each
period), each channel with its own delay (the speed's holds the speed
sensor's lag beyond the torque's). The response is
``C (zI - Phi)^-1 (g_new + g_old / z) z^-k`` at ``z = e^{jwT}``.

The mechanics are the motor mobility ``1/(JT s)`` times one factor per
mode ``(w0/wz)^2 (s^2 + 2 z wz^2/w0 s + wz^2) / (s^2 + 2 z w0 s + w0^2)``
(a chain's poles and zeros interlace; one mode is the two-inertia drive),
and the first shaft carries the applied torque less what accelerates the
motor, ``tau_a - J1 dw/dt`` with ``J1 = JT prod (wz/w0)^2``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from recgen.design.sampled import zoh_delay

__all__ = ["Params", "Mode", "path_state_space", "sampled_response"]

#: A parameter set of the fitted model: ``resonance``, ``antiresonance``, ``inertia``,
#: ``damping_ratio``, ``bandwidth``, ``delay``, ``speed_delay``, ``regulator_damping``
#: (order 2) and ``resonance_k``, ... of every further mode ``k`` (per unit, rad/s, s).
Params = dict[str, float]
#: One mode of the chain: (resonance, anti-resonance, damping ratio).
Mode = tuple[float, float, float]
_Matrices = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]


def _regulator(p: Mapping[str, float], order: int) -> _Matrices:
    """(a, b, c) of the torque regulator: ``Tr/(s+Tr)`` or ``wr^2/(s^2+2 zr wr s+wr^2)``."""
    wr = p["bandwidth"]
    if order == 1:
        return np.array([[-wr]]), np.array([wr]), np.array([1.0])
    zr = p["regulator_damping"]
    # states tau_a and tau_a' / wr: entries of the size wr, well scaled
    a = np.array([[0.0, wr], [-wr, -2.0 * zr * wr]])
    return a, np.array([0.0, wr]), np.array([1.0, 0.0])


def _mechanics(
    p: Mapping[str, float], modes: Sequence[Mode]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float]:
    """(a, b, c, J1) of the motor mobility, applied torque -> motor speed.

    The rigid body ``1/(JT s)`` first, then each mode's biproper factor
    ``d + (c1 s + c0) / (s^2 + b1 s + b0)`` in states scaled by its ``w0``.
    """
    jt = p["inertia"]
    n = 1 + 2 * len(modes)
    a = np.zeros((n, n))
    b = np.zeros(n)
    b[0] = 1.0 / jt
    c = np.zeros(n)
    c[0] = 1.0  # the output so far: the rigid-body speed
    j1 = jt
    for m, (w0, wz, z) in enumerate(modes):
        d = (w0 / wz) ** 2
        b1, b0 = 2.0 * z * w0, w0 * w0
        c1, c0 = d * (2.0 * z * wz * wz / w0 - b1), d * (wz * wz - b0)
        i = 1 + 2 * m  # states eta1 = w0 xi, eta2 = xi' of this factor; v = the output so far
        a[i, i + 1] = w0
        a[i + 1, i] = -w0
        a[i + 1, i + 1] = -b1
        a[i + 1, :] += c  # v enters eta2' (c holds v's row over the states before)
        c = d * c
        c[i], c[i + 1] = c0 / w0, c1
        j1 *= (wz / w0) ** 2
    return a, b, c, j1


def path_state_space(
    p: Mapping[str, float], order: int, modes: Sequence[Mode]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(a, b, c_torque, c_speed) of the delay-free path: torque reference -> shaft torque
    of the first shaft and motor speed (``modes``: (w0, wz, zeta) of each mode)."""
    ar, br, cr = _regulator(p, order)
    am, bm, cm, j1 = _mechanics(p, modes)
    nr, nm = ar.shape[0], am.shape[0]
    a = np.zeros((nr + nm, nr + nm))
    a[:nr, :nr] = ar
    a[nr:, :nr] = np.outer(bm, cr)
    a[nr:, nr:] = am
    b = np.concatenate([br, np.zeros(nm)])
    c_speed = np.concatenate([np.zeros(nr), cm])
    # tau_shaft = tau_a - J1 dw/dt, dw/dt = cm (am x_m + bm tau_a); cm bm J1 = 1 exactly
    c_torque = np.concatenate([(1.0 - j1 * float(cm @ bm)) * cr, -j1 * (cm @ am)])
    return a, b, c_torque, c_speed


#: Largest condition number of the eigenvectors for the modal sum (else linear solves).
_MODAL_COND = 1e8


def sampled_response(
    p: Mapping[str, float],
    w: NDArray[np.float64],
    sample_time: float,
    order: int,
    modes: Sequence[Mode],
) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    """(G_torque, G_speed) at ``w`` (rad/s) from the held torque reference to the samples."""
    a, b, c_t, c_s = path_state_space(p, order, modes)
    z = np.exp(1j * np.asarray(w, dtype=float) * sample_time)
    delays = (p["delay"], p["delay"] + p.get("speed_delay", 0.0))
    lam, v = np.linalg.eig(a)
    if np.linalg.cond(v) < _MODAL_COND:
        inv_b = np.linalg.solve(v, b.astype(complex))
        resolvent = 1.0 / (z[:, None] - np.exp(lam * sample_time)[None, :])
        g_t, g_s = (
            _modal(lam, (c @ v) * inv_b, resolvent, z, sample_time, delay)
            for c, delay in zip((c_t, c_s), delays, strict=True)
        )
        return g_t, g_s
    # a repeated pole (a critically damped regulator): the exact matrices, solved per bin
    out: list[NDArray[np.complex128]] = []
    for c, delay in zip((c_t, c_s), delays, strict=True):
        phi, g_new, g_old, k, _ = zoh_delay(a, b, sample_time, delay)
        lhs = z[:, None, None] * np.eye(a.shape[0])[None, :, :] - phi[None, :, :]
        x = np.linalg.solve(lhs, (g_new[None, :] + g_old[None, :] / z[:, None])[..., None])
        out.append((x[..., 0] @ c) * z ** (-k))
    return out[0], out[1]


def _modal(
    lam: NDArray[np.complex128],
    weight: NDArray[np.complex128],
    resolvent: NDArray[np.complex128],
    z: NDArray[np.complex128],
    t: float,
    delay: float,
) -> NDArray[np.complex128]:
    """:func:`sampled_response` of one channel as a sum over the poles ``lam`` of ``a``
    (``resolvent`` ``1 / (z - e^{lam t})``, ``weight`` the channel's residues):
    ``Gamma(h) = (e^{lam h} - 1) / lam``, ``h`` at the rigid body's pole at 0."""
    k = int(np.floor(delay / t + 1e-9))
    tau = max(delay - k * t, 0.0)

    def gamma(h: float) -> NDArray[np.complex128]:
        small = np.abs(lam) * h < 1e-12
        return np.where(small, h, np.expm1(lam * h) / np.where(small, 1.0, lam))

    g_new = gamma(t - tau) * weight
    g_old = np.exp(lam * (t - tau)) * gamma(tau) * weight
    return (resolvent @ g_new + (resolvent @ g_old) / z) * z ** (-k)
