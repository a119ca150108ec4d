"""The simulated drivetrain as exact zero-order-hold matrices, one set per backlash regime.

Continuous model (per unit, motor side)::

    torque path   the regulator of the delayed torque reference u_d: lag Tr/(s+Tr), its
                  square ([simulation] torque_regulator_order = 2), or the drive's
                  second-order wr^2/(s^2 + 2 zr wr s + wr^2) ([torque_regulator] order = 2)
    mechanics     twist' = D w ;  J w' = -D' tau_shaft + e0 (tau_a + ripple) - split load
    shaft torque  tau_j = c_j (K_j twist_j + L_j (D w)_j) + o_j
    motor angle   theta' = w_0                      (for the tach)
    sensor        y' = wt (tau_sensor - y)          (torque sensor bandwidth, optional)

Backlash on shaft j is the dead zone of thesis eq. 12.2 on its twist: in
contact (``|twist| > b/2``) the spring acts with the twist shifted by
``-/+ b/2``, which is the linear model plus a constant offset torque
``o_j = -/+ K_j b/2``; in the gap (``c_j = 0``) the shaft carries nothing.
Each regime is linear, so each gets its own exact ZOH matrices (computed
here with ``scipy.linalg.expm``); the regime is chosen from the twist at the
start of every plant step.

The pure delay ``Td = N h + tau`` (h the plant step, ``0 <= tau < h``) is
exact: the torque reference changes only at plant-step instants, so the
delayed input switches at ``tau`` into each step, and the step is split
there (``G_old = Phi(h - tau) Gamma(tau)``, ``G_new = Gamma(h - tau)``).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from recgen.core.drive import Drive
from recgen.core.errors import InputError
from recgen.design.delay_budget import delay_budget

__all__ = ["Mechanics", "mechanics_of", "Regime", "PlantModel", "build_plant", "steady_state"]

#: State indices of a plant: applied torque, first twist, first speed, motor angle, the
#: sensor lag (None without one), and the state count.
_Layout = tuple[int, int, int, int, int | None, int]


#: Most shafts with backlash (each adds a factor of 3 regimes).
MAX_BACKLASH_SHAFTS = 3


@dataclass(frozen=True)
class Mechanics:
    """Inertias and shafts in the generic tree form (a two-inertia drive is a tree of two)."""

    inertias: tuple[float, ...]
    springs: tuple[tuple[int, int, float, float], ...]  # (a, b, K, L)
    load_split: tuple[float, ...]
    sensor: int  # index of the shaft the torque sensor sits on
    load_inertia: int  # index of the inertia whose speed is reported as the load speed
    names: tuple[str, ...] = ()


def mechanics_of(drive: Drive, full: bool = True) -> Mechanics:
    """The drive's mechanics: the multi-mass tree when configured (``full``), else two-inertia."""
    mm = drive.multimass
    if full and mm is not None:
        split = tuple(float(s) for s in mm.load_split)
        return Mechanics(
            inertias=tuple(float(j) for j in mm.inertias),
            springs=tuple((s.a, s.b, float(s.stiffness), float(s.damping)) for s in mm.springs),
            load_split=split,
            sensor=int(mm.sensor_spring),
            load_inertia=int(np.argmax(split)),
        )
    m = drive.mechanics
    return Mechanics(
        inertias=(m.motor_inertia, m.load_inertia),
        springs=((0, 1, m.stiffness, m.damping),),
        load_split=(0.0, 1.0),
        sensor=0,
        load_inertia=1,
    )


@dataclass(frozen=True)
class Regime:
    """Exact ZOH matrices of one backlash regime: ``x+ = phi x + g_old u_old + g_new u_new
    + gam[:, 1] load + gam[:, 2] ripple + gam[:, 3 + j] o_j``; ``c_tau`` gives the
    sensor-shaft torque and ``c_shafts`` every shaft's torque (offsets added separately)."""

    contact: tuple[int, ...]  # per backlash shaft: -1, 0 (gap), +1
    phi: np.ndarray
    g_old: np.ndarray
    g_new: np.ndarray
    gam: np.ndarray
    c_tau: np.ndarray
    offsets: np.ndarray  # o_j per backlash shaft in this regime
    tau_offset: float  # offset in the sensor-shaft torque


@dataclass(frozen=True)
class PlantModel:
    """Everything the plant loop needs; state indices name where signals sit."""

    mech: Mechanics
    n: int
    i_tau_a: int  # applied torque (lag output)
    i_twist: int  # first twist
    i_speed: int  # first inertia speed (the motor)
    i_theta: int  # motor angle
    i_sensor: int | None  # torque-sensor lag state
    backlash_shafts: tuple[int, ...]
    half_gaps: tuple[float, ...]  # b/2 per backlash shaft (pu angle: rad / w_b)
    delay_steps: int  # N
    delay_fraction: float  # tau / h
    step: float
    regimes: dict[tuple[int, ...], Regime]
    state_names: tuple[str, ...]
    #: Steady value of each torque-path state per unit applied torque (the last is tau_a).
    lag_steady: tuple[float, ...] = (1.0,)
    #: The torque path as :func:`_continuous` takes it: (order, rate, damping or None).
    torque_path: tuple[int, float, float | None] = (1, 0.0, None)

    def regime_of(self, x: np.ndarray) -> Regime:
        """The regime at state ``x`` (contact when the twist is outside the gap)."""
        key = tuple(
            (1 if d > g else (-1 if d < -g else 0))
            for d, g in zip(
                (x[self.i_twist + j] for j in self.backlash_shafts), self.half_gaps, strict=True
            )
        )
        return self.regimes[key]


def _continuous(
    mech: Mechanics,
    contact: dict[int, int],
    half: dict[int, float],
    order: int,
    tr: float,
    sensor_bw: float | None,
    damping: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, _Layout, tuple[str, ...]]:
    """(A, B, c_tau, offsets, tau_offset, names) of one regime.

    ``order=2`` with ``damping`` None is the lag squared; with a damping zr it is
    the second-order regulator (wr = ``tr``) as :func:`recgen.models.torque_lag` realises it.
    """
    n_i, n_s = len(mech.inertias), len(mech.springs)
    nl = order
    i_tw = nl
    i_w = nl + n_s
    i_th = i_w + n_i
    i_se = i_th + 1 if sensor_bw else None
    n = i_th + 1 + (1 if sensor_bw else 0)
    nb = len(contact)
    a = np.zeros((n, n))
    b = np.zeros((n, 3 + nb))
    jinv = 1.0 / np.asarray(mech.inertias)
    # torque path
    if order == 2 and damping is not None:
        a[0, 0] = -2.0 * damping * tr
        a[0, 1] = -tr
        b[0, 0] = tr
        a[1, 0] = tr
    else:
        a[0, 0] = -tr
        b[0, 0] = tr
        if order == 2:
            a[1, 0] = tr
            a[1, 1] = -tr
    i_ta = nl - 1
    # shaft torque rows over the state, plus offset columns
    rows = np.zeros((n_s, n))
    off_cols = np.zeros((n_s, nb))
    offsets = np.zeros(nb)
    for s, (ia, ib, k, lv) in enumerate(mech.springs):
        c = 1.0
        if s in contact:
            j = list(contact).index(s)
            c = 0.0 if contact[s] == 0 else 1.0
            offsets[j] = -contact[s] * k * half[s]
            off_cols[s, j] = 1.0
        rows[s, i_tw + s] = c * k
        rows[s, i_w + ia] += c * lv
        rows[s, i_w + ib] -= c * lv
        a[i_tw + s, i_w + ia] = 1.0
        a[i_tw + s, i_w + ib] = -1.0
    for s, (ia, ib, _k, _l) in enumerate(mech.springs):
        a[i_w + ia] -= jinv[ia] * rows[s]
        a[i_w + ib] += jinv[ib] * rows[s]
        b[i_w + ia, 3:] -= jinv[ia] * off_cols[s]
        b[i_w + ib, 3:] += jinv[ib] * off_cols[s]
    a[i_w + 0, i_ta] += jinv[0]
    b[i_w + 0, 2] = jinv[0]
    b[i_w : i_w + n_i, 1] = -jinv * np.asarray(mech.load_split)
    a[i_th, i_w] = 1.0
    tau_off = float(off_cols[mech.sensor] @ offsets) if nb else 0.0
    c_tau = rows[mech.sensor].copy()
    if sensor_bw:
        a[i_se] += sensor_bw * c_tau
        a[i_se, i_se] -= sensor_bw
        b[i_se, 3:] += sensor_bw * off_cols[mech.sensor]
    names = (
        [f"torque_lag{i + 1}" for i in range(nl - 1)]
        + ["applied_torque"]
        + [f"twist{s}" for s in range(n_s)]
        + [f"speed{i}" for i in range(n_i)]
        + ["motor_angle"]
        + (["sensor"] if sensor_bw else [])
    )
    return a, b, c_tau, offsets, tau_off, (i_ta, i_tw, i_w, i_th, i_se, n), tuple(names)


def _zoh(a: np.ndarray, b: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """(Phi(t), Gamma(t)) = exact zero-order hold over t."""
    n, m = a.shape[0], b.shape[1]
    big = np.zeros((n + m, n + m))
    big[:n, :n] = a * t
    big[:n, n:] = b * t
    e = scipy.linalg.expm(big)
    return e[:n, :n], e[:n, n:]


def _check_backlash(
    drive: Drive, mech: Mechanics, backlash: tuple[float, ...], shafts: tuple[int, ...]
) -> None:
    """Refuse backlash the kernel cannot run: too many values or shafts, or no speed base."""
    if len(backlash) > len(mech.springs):
        raise InputError(
            f"[simulation] backlash: {len(backlash)} values for {len(mech.springs)} shafts; "
            "give one gap width per shaft (or one value for the sensor shaft)"
        )
    if len(shafts) > MAX_BACKLASH_SHAFTS:
        raise InputError(
            f"[simulation] backlash: at most {MAX_BACKLASH_SHAFTS} shafts may have backlash, "
            f"got {len(shafts)}; set the others to 0"
        )
    if shafts and drive.speed_base is None:
        raise InputError(
            "[simulation] backlash: an angle needs the speed base to become per unit: "
            'add [drive] speed_base (e.g. "150 rpm")'
        )


def _delayed_input(
    a: np.ndarray, b: np.ndarray, gam: np.ndarray, step: float, frac: float
) -> tuple[np.ndarray, np.ndarray]:
    """``(g_old, g_new)``: how the older and the newer held input enter one step.

    A fractional delay splits the step: the older sample acts for ``frac`` of it.
    """
    if frac == 0.0:
        g_old = np.zeros(a.shape[0])
        g_new = gam[:, 0].copy()
    else:
        p_rest, _ = _zoh(a, b, step * (1.0 - frac))
        _, g_tau = _zoh(a, b[:, :1], step * frac)
        g_old = p_rest @ g_tau[:, 0]
        g_new = _zoh(a, b[:, :1], step * (1.0 - frac))[1][:, 0]
    return g_old, g_new


def build_plant(
    drive: Drive,
    mech: Mechanics,
    step: float,
    *,
    order: int = 1,
    sensor_bandwidth: float | None = None,
    backlash: tuple[float, ...] = (),
) -> PlantModel:
    """ZOH matrices of every regime of ``mech`` at plant step ``step`` (backlash in rad).

    ``order=2`` squares a first-order drive's lag (the ``[simulation]`` what-if); a
    drive whose ``[torque_regulator]`` is of order 2 is simulated with its own regulator.
    """
    reg = drive.torque_regulator
    tr = reg.bandwidth
    # the plant delay: the torque path plus the REC's computation; the REC's hold is the
    # simulated controller's own (it runs at rec.sample_time), never added here
    td = delay_budget(drive).plant_delay_s
    damping = None
    if reg.order == 2:
        order, damping = 2, reg.damping
    lag_steady = (0.0, 1.0) if damping is not None else (1.0,) * order
    shafts = tuple(s for s, b in enumerate(backlash) if b > 0.0)
    _check_backlash(drive, mech, backlash, shafts)
    wb = drive.speed_base or 1.0
    half = {s: backlash[s] / 2.0 / wb for s in shafts}
    n_delay = int(math.floor(td / step + 1e-9))
    frac = td / step - n_delay
    if frac < 1e-9:
        frac = 0.0
    regimes: dict[tuple[int, ...], Regime] = {}
    layout: _Layout | None = None
    names: tuple[str, ...] = ()
    for key in itertools.product((-1, 0, 1), repeat=len(shafts)):
        contact = dict(zip(shafts, key, strict=True))
        a, b, c_tau, offs, t_off, layout, names = _continuous(
            mech, contact, half, order, tr, sensor_bandwidth, damping
        )
        phi, gam = _zoh(a, b, step)
        g_old, g_new = _delayed_input(a, b, gam, step, frac)
        regimes[key] = Regime(key, phi, g_old, g_new, gam, c_tau, offs, t_off)
    if layout is None:  # pragma: no cover - product() yields at least the empty key
        raise ValueError("the plant has no regime")
    i_ta, i_tw, i_w, i_th, i_se, n = layout
    return PlantModel(
        mech=mech,
        n=n,
        i_tau_a=i_ta,
        i_twist=i_tw,
        i_speed=i_w,
        i_theta=i_th,
        i_sensor=i_se,
        backlash_shafts=shafts,
        half_gaps=tuple(half[s] for s in shafts),
        delay_steps=n_delay,
        delay_fraction=frac,
        step=step,
        regimes=regimes,
        state_names=names,
        lag_steady=lag_steady,
        torque_path=(order, tr, damping),
    )


def steady_state(plant: PlantModel, speed: float, load: float) -> np.ndarray:
    """Plant state running steadily at ``speed`` pu against ``load`` pu (motor angle 0).

    Every inertia turns at ``speed``; the applied torque equals the load; the
    shaft torques carry the load shares (``D' T = e0 L - split L``, solved
    through the angles so that a meshed tree stays compatible); a shaft
    with backlash sits against the side its torque pushes (mid-gap at zero).
    """
    mech = plant.mech
    n_i, n_s = len(mech.inertias), len(mech.springs)
    x = np.zeros(plant.n)
    x[: plant.i_tau_a + 1] = np.asarray(plant.lag_steady) * load
    x[plant.i_speed : plant.i_speed + n_i] = speed
    d = np.zeros((n_s, n_i))
    for s, (ia, ib, _k, _l) in enumerate(mech.springs):
        d[s, ia], d[s, ib] = 1.0, -1.0
    kd = np.diag([s[2] for s in mech.springs])
    f = -np.asarray(mech.load_split) * load
    f[0] += load
    theta = np.linalg.lstsq(d.T @ kd @ d, f, rcond=None)[0]
    twist = d @ theta
    torques = kd @ twist
    for j, s in enumerate(plant.backlash_shafts):
        g = plant.half_gaps[j]
        if torques[s] > 0.0:
            twist[s] += g
        elif torques[s] < 0.0:
            twist[s] -= g
    x[plant.i_twist : plant.i_twist + n_s] = twist
    if plant.i_sensor is not None:
        x[plant.i_sensor] = torques[mech.sensor]
    return x
