"""``--ideal``: the continuous linear closed loop that ``recgen design`` vets, in time.

Every nonlinearity and sensor effect off: the design plant (torque lag, the
drivetrain, no backlash, ideal sensors), the continuous REC / notch
(:meth:`recgen.core.filters.ContinuousFilter.state_space`), the continuous speed
regulator (thesis 3.1.4: outer PI or work-torque integrator, inner
proportional, feedforward ``s J / (1 + s/Tm)``) and the *exact* delay. The
topology is :func:`recgen.design.loop_plant.stage_matrices`' (the REC adds its
correction to the torque reference, the notch sits at the inner regulator
output), with the speed reference and the load torque as inputs::

    x' = A x + b_ud v(t - Td) + b_ref w_ref + b_load load,   v = c_v x + d_ref w_ref

The delay is integrated exactly up to the interpolation of ``v``: each plant
step is an exact first-order-hold step of the delayed ``v`` (linear between
its samples; split where a sample instant falls inside the step), the
references are held (exact for the steps of the scenarios, which fall on the
grid).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from recgen.simulate.loop import EXTRA_COLUMNS, TRACE_COLUMNS, Traces
from recgen.simulate.plant import _continuous

if TYPE_CHECKING:
    from recgen.simulate.loop import LoopInputs, SpeedLoop

FloatArray = NDArray[np.float64]
#: A continuous filter's state space ``(a, b, c, d)``.
StateSpace = tuple[ArrayLike, ArrayLike, ArrayLike, ArrayLike]

__all__ = ["IdealLoop", "Signal", "ideal_loop", "run_ideal"]


@dataclass(frozen=True)
class IdealLoop:
    """Continuous closed loop cut at the delay, with the reference and load inputs."""

    a: np.ndarray
    b_ud: np.ndarray
    b_ref: np.ndarray
    b_load: np.ndarray
    c_v: np.ndarray
    d_ref: float
    rows: dict[str, Signal]  # signal name -> its row over x and coefficient on w_ref
    x0: np.ndarray
    delay: float


@dataclass
class Signal:
    """A signal of the loop: ``row @ x + ref * w_ref``."""

    row: FloatArray
    ref: float


def _signal(n: int, row: FloatArray | None = None, ref: float = 0.0) -> Signal:
    """A signal of the loop over ``n`` states (``row`` the first states' coefficients)."""
    r = np.zeros(n)
    if row is not None:
        r[: len(row)] = row
    return Signal(r, ref)


def _outer_output(
    a: FloatArray, b_ref: FloatArray, sp: SpeedLoop, w_m: Signal, i_o: int, n: int
) -> Signal:
    """The outer regulator's output; its integrator's rows go into ``a`` and ``b_ref``.

    Without an outer regulator the speed reference passes straight through.
    """
    if not sp.outer:
        return _signal(n, ref=1.0)
    a[i_o] -= w_m.row
    b_ref[i_o] = 1.0
    u_o = _signal(n)
    u_o.row[i_o] = sp.k1
    if sp.kind == "conventional":
        u_o.row -= sp.k1 * sp.k2 * w_m.row
        u_o.ref = sp.k1 * sp.k2
    else:
        u_o.ref = sp.k2
    return u_o


def _filter_output(
    a: FloatArray,
    b_ref: FloatArray,
    filt_ss: StateSpace | None,
    role: str | None,
    tau_s: Signal,
    e_in: Signal,
    i_f: int,
    n_f: int,
    n: int,
) -> tuple[Signal, Signal]:
    """The torque reference ``v`` and the REC's correction, the filter's rows put in ``a``.

    The REC filters shaft torque and adds to the inner regulator's output; the
    notch filters that output.
    """
    rec_out = Signal(np.zeros(n), 0.0)
    if filt_ss is None:
        return Signal(e_in.row.copy(), e_in.ref), rec_out
    af, bf, cf, d = (np.asarray(m, dtype=float) for m in filt_ss)
    bf, cf, df = bf.reshape(-1), cf.reshape(-1), float(d.reshape(-1)[0])
    src = tau_s if role == "rec" else e_in
    a[i_f : i_f + n_f, i_f : i_f + n_f] = af
    a[i_f : i_f + n_f] += np.outer(bf, src.row)
    b_ref[i_f : i_f + n_f] += bf * src.ref
    y = Signal(df * src.row, df * src.ref)
    y.row[i_f : i_f + n_f] += cf
    if role == "rec":
        return Signal(y.row + e_in.row, y.ref + e_in.ref), y
    return y, rec_out


def ideal_loop(
    inp: LoopInputs, filt_ss: StateSpace | None = None, role: str | None = None
) -> IdealLoop:
    """Assemble the loop of one run's :class:`~recgen.simulate.loop.LoopInputs` (linear plant).

    ``filt_ss`` is the continuous filter's ``(a, b, c, d)`` for ``role``
    ("rec" or "notch"); the steady state starts from ``inp`` (same start as
    the discrete run).
    """

    p = inp.plant
    order, rate, damping = p.torque_path
    a_p, b_p, c_tau, _offs, _t, _lay, _names = _continuous(
        p.mech, {}, {}, order, rate, None, damping
    )
    n_p = a_p.shape[0]
    sp = inp.speed
    fr = np.zeros((0, 0)) if filt_ss is None else np.asarray(filt_ss[0], dtype=float)
    n_f = fr.shape[0]
    n_o = 1 if sp.outer else 0
    n_ff = 1 if sp.ff_gain else 0
    n = n_p + n_f + n_o + n_ff
    i_f, i_o, i_ff = n_p, n_p + n_f, n_p + n_f + n_o
    a = np.zeros((n, n))
    a[:n_p, :n_p] = a_p
    b_ud = np.zeros(n)
    b_ud[:n_p] = b_p[:, 0]
    b_load = np.zeros(n)
    b_load[:n_p] = b_p[:, 1]
    b_ref = np.zeros(n)
    tau_s = _signal(n, c_tau)
    w_m = _signal(n)
    w_m.row[p.i_speed] = 1.0
    u_o = _outer_output(a, b_ref, sp, w_m, i_o, n)
    e_in = Signal(sp.k3 * (u_o.row - w_m.row), sp.k3 * u_o.ref)
    v, rec_out = _filter_output(a, b_ref, filt_ss, role, tau_s, e_in, i_f, n_f, n)
    if sp.ff_gain:
        a[i_ff, i_ff] = -sp.ff_rate
        b_ref[i_ff] = 1.0
        v.row[i_ff] += -sp.ff_gain * sp.ff_rate
        v.ref += sp.ff_gain
    # steady start: plant as the discrete run, filter and regulator states solved
    x0 = np.zeros(n)
    xp = np.asarray(inp.x0, dtype=float)
    x0[:n_p] = xp[:n_p]
    w0 = float(inp.speed_ref[0])
    x0 = _joint_steady(a, b_ref, b_load, b_ud, v.row, v.ref, x0, n_p, w0, float(inp.load[0]))
    rows = {"tau_s": tau_s, "w_m": w_m, "rec_out": rec_out}
    delay = (p.delay_steps + p.delay_fraction) * p.step
    return IdealLoop(a, b_ud, b_ref, b_load, v.row, float(v.ref), rows, x0, delay)


def _joint_steady(
    a: FloatArray,
    b_ref: FloatArray,
    b_load: FloatArray,
    b_ud: FloatArray,
    c_v: FloatArray,
    d_ref: float,
    x0: FloatArray,
    n_p: int,
    w0: float,
    load: float,
) -> FloatArray:
    """Controller states in equilibrium with the given plant states (least squares)."""
    n = a.shape[0]
    free = np.arange(n_p, n)
    # 0 = A x + b_ud v + b_ref w0 + b_load load with v = c_v x + d_ref w0, over the free states
    m = a + np.outer(b_ud, c_v)
    rhs = -(m[:, :n_p] @ x0[:n_p] + (b_ud * d_ref + b_ref) * w0 + b_load * load)
    sol = np.linalg.lstsq(m[:, free], rhs, rcond=None)[0]
    out = x0.copy()
    out[free] = sol
    return out


def _foh(a: FloatArray, b: FloatArray, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(Phi, G0, G1): x(t) = Phi x0 + G0 u0 + G1 u1 for u linear from u0 to u1 over t."""
    n, m = a.shape[0], b.shape[1]
    big = np.zeros((n + 2 * m, n + 2 * m))
    big[:n, :n] = a * t
    big[:n, n : n + m] = b * t
    big[n : n + m, n + m :] = np.eye(m)
    e = scipy.linalg.expm(big)
    phi, g1, g2 = e[:n, :n], e[:n, n : n + m], e[:n, n + m :]
    return phi, g1 - g2, g2


def run_ideal(
    inp: LoopInputs, filt_ss: StateSpace | None = None, role: str | None = None
) -> Traces:
    """Integrate the ideal loop over the run's grid; traces like the discrete run's."""
    loop = ideal_loop(inp, filt_ss, role)
    p = inp.plant
    h = p.step
    n_del, f = p.delay_steps, p.delay_fraction
    a = loop.a
    ext = np.column_stack([loop.b_ref, loop.b_load])
    bu = loop.b_ud.reshape(-1, 1)
    if f == 0.0:
        phi, g0, g1 = _foh(a, bu, h)
        _, ge, _ = _foh(a, ext, h)
        ge = ge + _foh(a, ext, h)[2]  # held: G0 + G1
        subs = None
    else:  # the delayed sample instant falls at f h into each step: two FOH pieces
        pa, a0, a1 = _foh(a, bu, f * h)
        pb, b0, b1 = _foh(a, bu, (1.0 - f) * h)
        _, ea0, ea1 = _foh(a, ext, h)
        ge = ea0 + ea1
        subs = (pa, a0, a1, pb, b0, b1)
    steps = inp.steps
    x = loop.x0.copy()
    w_ref = inp.speed_ref
    load = inp.load
    hist = np.full(steps + n_del + 3, inp.v0)  # v at grid k stored at k + n_del + 2
    off = n_del + 2
    out = {c: np.zeros(steps) for c in TRACE_COLUMNS + EXTRA_COLUMNS}
    r_tau, r_rec = loop.rows["tau_s"], loop.rows["rec_out"]
    il = p.i_speed + p.mech.load_inertia
    for k in range(steps):
        v = float(loop.c_v @ x + loop.d_ref * w_ref[k] + inp.injection[k])
        hist[k + off] = v
        out["time_s"][k] = k * h
        out["speed_reference_pu"][k] = w_ref[k]
        out["motor_speed_pu"][k] = x[p.i_speed]
        out["measured_speed_pu"][k] = x[p.i_speed]
        out["load_speed_pu"][k] = x[il]
        out["shaft_torque_pu"][k] = float(r_tau.row @ x)
        out["measured_torque_pu"][k] = out["shaft_torque_pu"][k]
        out["sensed_torque_pu"][k] = out["shaft_torque_pu"][k]
        out["injection_pu"][k] = inp.injection[k]
        out["rec_output_pu"][k] = float(r_rec.row @ x + r_rec.ref * w_ref[k])
        out["torque_reference_pu"][k] = v
        out["applied_torque_pu"][k] = x[p.i_tau_a]
        out["load_torque_pu"][k] = load[k]
        e = ge @ np.array([w_ref[k], load[k]])
        if subs is None:
            # u_d over the step: v at grid k - n_del .. k + 1 - n_del (known: n_del >= 1)
            u0 = hist[k - n_del + off]
            u1 = hist[k + 1 - n_del + off] if n_del >= 1 else v
            x = phi @ x + g0[:, 0] * u0 + g1[:, 0] * u1 + e
        else:
            pa, a0, a1, pb, b0, b1 = subs
            vm1 = hist[k - n_del - 1 + off]
            v0 = hist[k - n_del + off]
            v1 = hist[k - n_del + 1 + off] if n_del >= 1 else v
            ua = vm1 + (1.0 - f) * (v0 - vm1)  # v at (k - n_del - f) h
            ub = v0 + (1.0 - f) * (v1 - v0)  # v at (k + 1 - n_del - f) h
            xm = pa @ x + a0[:, 0] * ua + a1[:, 0] * v0
            x = pb @ xm + b0[:, 0] * v0 + b1[:, 0] * ub + e
    return Traces(out, h)
