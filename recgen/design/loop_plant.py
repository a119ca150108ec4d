"""The loop plant and the successive closure's delay cuts (thesis 8.1, fig. 8-1).

The delay-free plant (torque lag into the mechanics, delayed torque reference
in; :class:`Plant`, :func:`plant_model`) and, for each closure stage, the
rational system ``M`` left when the loop is cut at the delay
(:class:`DelayCut`, :func:`stage_matrices`), closed through the Pade delay
for the root loci and the Pade-model poles (:func:`pade_closed`,
:func:`stage_poles`). The exact-delay analysis of the same cuts is
:mod:`recgen.design.delay_margins`; the vetting built on both is
:mod:`recgen.design.loop_vetting`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import control
import numpy as np
from numpy.typing import ArrayLike, NDArray

from recgen.core.drive import MultiMass, TorqueRegulator, TwoInertia
from recgen.design.ltr import Roots, ss_response
from recgen.models import multimass
from recgen.models.pade import pade_delay
from recgen.models.plant import cascade, drive_plant
from recgen.models.speed_regulator import SpeedGains
from recgen.models.torque_regulator import regulator_lag

__all__ = [
    "Plant",
    "plant_model",
    "DelayCut",
    "stage_matrices",
    "pade_closed",
    "stage_poles",
]


@dataclass(frozen=True, eq=False)
class Plant:
    """Delay-free plant (torque lag into mechanics), delayed torque reference in.

    ``x' = a x + b u_d``, ``tau_s = c_tau x``, ``w_m = c_w x``; the delay
    and its Pade order come from the torque regulator.
    """

    a: NDArray[np.float64]
    b: NDArray[np.float64]
    c_tau: NDArray[np.float64]
    c_w: NDArray[np.float64]
    delay: float
    pade_order: int
    label: str = "two-inertia"

    @functools.cached_property
    def _modal(
        self,
    ) -> tuple[Roots, NDArray[np.complex128], NDArray[np.complex128]] | None:
        """Eigenvalues and residues of both outputs, or None if badly conditioned."""
        lam, v = np.linalg.eig(self.a)
        if np.linalg.cond(v) > 1e8:
            return None
        u_b = np.linalg.solve(v, self.b.astype(complex))
        return lam, (self.c_tau @ v) * u_b, (self.c_w @ v) * u_b

    def response(self, w: ArrayLike) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
        """(tau_s, w_m) per unit delayed torque reference at jw (modal sums, else solves)."""
        w_ = np.atleast_1d(np.asarray(w, dtype=float))
        modal = self._modal
        if modal is not None:
            lam, r_tau, r_w = modal
            inv = 1.0 / (1j * w_[:, None] - lam[None, :])
            return inv @ r_tau, inv @ r_w
        n = self.a.shape[0]
        mats = 1j * w_[:, None, None] * np.eye(n)[None] - self.a[None]
        x = np.linalg.solve(mats, np.broadcast_to(self.b, (w_.size, n))[..., None])[..., 0]
        x = np.asarray(x, dtype=complex)  # complex already (jw I - a is); numpy's stubs say float
        return x @ self.c_tau, x @ self.c_w


def plant_model(
    mechanics: TwoInertia | MultiMass, reg: TorqueRegulator, label: str | None = None
) -> Plant:
    """The delay-free plant of a two-inertia or multi-mass drivetrain."""
    if isinstance(mechanics, MultiMass):
        mm = multimass.state_space(mechanics)
        sys = cascade(regulator_lag(reg), mm)
        rows = [mechanics.sensor_spring, list(sys.output_labels).index("motor_speed")]
        sys = control.ss(sys.A, sys.B[:, :1], sys.C[rows], np.zeros((2, 1)))
        # modes the motor neither drives nor sees (e.g. the anti-symmetric mode of two
        # identical roll branches) cannot be moved by any feedback: remove them, and keep
        # the reduction only if the responses agree
        small = control.minreal(sys, tol=1e-9, verbose=False)
        if small.nstates < sys.nstates:
            w = np.geomspace(1.0, 1e4, 200)
            full, red = (
                np.stack([ss_response(m.A, m.B, row, 0.0, w) for row in np.asarray(m.C)])
                for m in (sys, small)
            )
            if np.max(np.abs(full - red)) <= 1e-6 * np.max(np.abs(full)):
                sys = small
        c = np.asarray(sys.C)
        c_tau, c_w = c[0], c[1]
        name = "multi-mass"
    else:
        sys = drive_plant(mechanics, reg, delay="none")
        c = np.asarray(sys.C)
        c_tau, c_w = c[0], c[1]
        name = "two-inertia"
    return Plant(
        a=np.asarray(sys.A, dtype=float),
        b=np.asarray(sys.B, dtype=float)[:, 0],
        c_tau=np.asarray(c_tau, dtype=float),
        c_w=np.asarray(c_w, dtype=float),
        delay=float(reg.delay),
        pade_order=int(reg.pade_order),
        label=label or name,
    )


@dataclass(frozen=True, eq=False)
class DelayCut:
    """One closure stage cut open at the delay: the rational system M, u_d in, v out.

    ``x' = a x + b_ud u_d``, ``v = c_v x`` (no direct term: the plant is
    strictly proper). Closing ``u_d = delay(v)`` gives the stage's loop.
    """

    a: NDArray[np.float64]
    b_ud: NDArray[np.float64]  # delayed torque reference input
    c_v: NDArray[np.float64]  # torque reference output


#: a SISO realisation ``(a, b, c, d)`` in any array shapes
#: (e.g. :class:`recgen.core.filters.StateSpace`)
Realisation = tuple[ArrayLike, ArrayLike, ArrayLike, ArrayLike]
#: the same as (n, n), (n,), (n,) arrays and a float
_Siso = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float]


def _siso(ss: Realisation) -> _Siso:
    """A SISO realisation ``(a, b, c, d)`` of any array shapes as (n, n), (n,), (n,), float."""
    a_any, b, c, d = ss
    a = np.asarray(a_any, dtype=float)
    n = a.shape[0] if a.size else 0
    return (
        a.reshape(n, n),
        np.asarray(b, dtype=float).reshape(n),
        np.asarray(c, dtype=float).reshape(n),
        float(np.asarray(d, dtype=float).reshape(-1)[0]),
    )


def stage_matrices(
    plant: Plant,
    rec_ss: Realisation | None,
    notch_ss: Realisation | None,
    gains: SpeedGains,
    stage: str,
) -> DelayCut:
    """Assemble the delay cut M of stage "rec" (speed loops open), "inner" or "outer".

    ``rec`` and ``notch`` are realisations ``(a, b, c, d)`` (e.g.
    :meth:`ContinuousFilter.state_space`) or None: the REC from shaft torque to
    the correction added to the torque reference, the notch at the inner speed
    regulator output. ``gains`` are the speed-loop gains (K3 already derated).
    """
    if stage not in ("rec", "inner", "outer"):
        raise ValueError(f"stage must be rec, inner or outer, not {stage!r}")
    rec = None if rec_ss is None else _siso(rec_ss)
    notch = None if notch_ss is None else _siso(notch_ss)
    n_p = plant.a.shape[0]
    n_r = 0 if rec is None else rec[0].shape[0]
    speed = stage in ("inner", "outer")
    n_n = 0 if (notch is None or not speed) else notch[0].shape[0]
    n_o = 1 if stage == "outer" else 0
    n = n_p + n_r + n_n + n_o
    ip, ir, inn, io = 0, n_p, n_p + n_r, n_p + n_r + n_n
    # signals as rows over the state vector
    tau_s = np.zeros(n)
    tau_s[ip : ip + n_p] = plant.c_tau
    w_m = np.zeros(n)
    w_m[ip : ip + n_p] = plant.c_w
    a = np.zeros((n, n))
    b_ud = np.zeros(n)
    a[ip : ip + n_p, ip : ip + n_p] = plant.a
    b_ud[ip : ip + n_p] = plant.b
    v = np.zeros(n)
    if rec is not None:
        ar, br, cr, dr = rec
        a[ir : ir + n_r, ir : ir + n_r] = ar
        a[ir : ir + n_r, :] += np.outer(br, tau_s)
        v += dr * tau_s
        v[ir : ir + n_r] += cr
    if speed:
        u_o = np.zeros(n)
        if stage == "outer":
            # outer: x_o' = w_ref - w_m ; u_o = k1 x_o + d_w w_m
            a[io, :] -= w_m
            u_o[io] = gains.k1
            d_w = -gains.k1 * gains.k2 if gains.kind == "conventional" else 0.0
            u_o += d_w * w_m
        e_in = gains.k3 * (u_o - w_m)
        if notch is not None and n_n:
            an, bn, cn, dn = notch
            a[inn : inn + n_n, inn : inn + n_n] = an
            a[inn : inn + n_n, :] += np.outer(bn, e_in)
            v += dn * e_in
            v[inn : inn + n_n] += cn
        else:
            v += e_in
    return DelayCut(a=a, b_ud=b_ud, c_v=v)


def pade_closed(cut: DelayCut, delay: float, order: int) -> NDArray[np.float64]:
    """Closed-loop state matrix of a delay cut through the Pade delay (``u_d = Pade(v)``)."""
    if delay == 0.0:
        return cut.a + np.outer(cut.b_ud, cut.c_v)
    ad, bd, cd, dd = _siso(_pade(delay, order))
    closed: NDArray[np.float64] = np.block(
        [
            [cut.a + dd * np.outer(cut.b_ud, cut.c_v), np.outer(cut.b_ud, cd)],
            [np.outer(bd, cut.c_v), ad],
        ]
    )
    return closed


def stage_poles(cut: DelayCut, plant: Plant, stage: str) -> tuple[Roots, int]:
    """Pade-model closed-loop poles of a stage, and how many free poles at 0 were removed.

    The rigid-body mode is unobservable from shaft torque: with the speed
    loops open (stage "rec") it stays at s = 0 and is left out.
    """
    ev = np.linalg.eigvals(pade_closed(cut, plant.delay, plant.pade_order))
    if stage != "rec":
        return ev, 0
    i = int(np.argmin(np.abs(ev)))
    if abs(ev[i]) < 1e-6 * max(float(np.max(np.abs(ev))), 1.0):
        return np.delete(ev, i), 1
    return ev, 0


@functools.lru_cache(maxsize=64)
def _pade(
    delay: float, order: int
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The Pade delay's ``(A, B, C, D)`` (cached: sweeps ask for the same few many times)."""
    pd = pade_delay(delay, order)
    a, b, c, d = (np.array(m, dtype=float) for m in (pd.A, pd.B, pd.C, pd.D))
    for m in (a, b, c, d):
        m.flags.writeable = False  # shared by every caller
    return a, b, c, d


def _pade_response(w: NDArray[np.float64], delay: float, order: int) -> NDArray[np.complex128]:
    """Frequency response of the Pade delay (1 for no delay)."""
    if delay == 0.0:
        return np.ones_like(w, dtype=complex)
    return ss_response(*_pade(delay, order), w)


def _sort_poles(p: Roots) -> tuple[complex, ...]:
    """Deterministic order: by magnitude, then imaginary part; tiny imaginary parts zeroed."""
    p = np.where(np.abs(p.imag) < 1e-9 * np.maximum(np.abs(p), 1.0), p.real + 0j, p)
    order = np.lexsort((p.imag, np.round(np.abs(p), 9)))
    return tuple(complex(x) for x in p[order])
