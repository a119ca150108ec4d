"""REC robustness (thesis ch. 7): the compensator fixed, the plant perturbed.

Four sweeps, each around the design point: the plant's delay (nominal
-2 .. +2 ms, thesis 7.2), an unmodelled first-order lag ``a/(s+a)`` on the
shaft-torque measurement (the torque sensor's bandwidth, thesis 7.3), the
torque regulator bandwidth (0.5 .. 2 x, thesis 7.4) and the shaft stiffness
(0.5 .. 2 x, i.e. the resonance mis-estimated by 0.71 .. 1.41 x, thesis 7.5).
At each point: the least damping of the resonant pairs (Pade model) with the
REC loop alone closed (the thesis' "inner-inner" loop) and with the speed
loops closed too, exact-delay stability, and the REC loop's exact-delay
margins. For each sweep, the contiguous parameter range around nominal over
which the damping stays at or above ``drive.rec.damping_floor``, its edges
refined by bisection.

Reading the ratios: a stiffness ratio below 1 means the real resonance is
lower than designed for (the design *over*-estimated it); a bandwidth ratio
below 1 means the design over-estimated the torque regulator.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from recgen.core.drive import Drive
from recgen.core.filters import ContinuousFilter
from recgen.design.delay_budget import loop_regulator
from recgen.design.delay_margins import Margins
from recgen.design.loop_plant import Plant, Realisation, plant_model, stage_matrices, stage_poles
from recgen.design.loop_vetting import vet_loop
from recgen.design.ltr import Roots
from recgen.models.speed_regulator import SpeedGains, speed_gains

__all__ = [
    "SweepPoint", "Sweep", "Robustness", "bisect_edge", "sweep_robustness", "with_sensor_lag",
]  # fmt: skip


@dataclass(frozen=True)
class SweepPoint:
    """One perturbed plant: the parameter's value and what the loops do there."""

    value: float
    #: value / nominal; for the sensor lag, bandwidth / open-loop resonance; None for a
    #: zero nominal (the delay sweep of a drive without delay)
    ratio: float | None
    rec_loop_damping: float | None
    rec_loop_stable: bool
    rec_loop_stable_exact_delay: bool
    rec_loop_margins: Margins
    speed_loops_damping: float | None
    speed_loops_stable: bool
    speed_loops_stable_exact_delay: bool

    def to_dict(self) -> dict[str, Any]:
        """Plain numbers for design.json."""
        out = dataclasses.asdict(self)
        out["rec_loop_margins"] = self.rec_loop_margins.to_dict()
        return out


@dataclass(frozen=True)
class Sweep:
    """One parameter swept with the REC fixed."""

    parameter: str  # "delay" | "sensor_lag" | "torque_bandwidth" | "stiffness"
    unit: str
    nominal: float | None  # None for the sensor lag (the design has none)
    points: tuple[SweepPoint, ...]
    damping_floor: float
    #: contiguous range (value units) around nominal with damping >= floor; None if none.
    #: For the sensor lag the upper end is None (no lag at all).
    rec_loop_range: tuple[float, float | None] | None
    speed_loops_range: tuple[float, float | None] | None

    def to_dict(self) -> dict[str, Any]:
        """Plain numbers for design.json."""
        return {
            "parameter": self.parameter,
            "unit": self.unit,
            "nominal": self.nominal,
            "damping_floor": self.damping_floor,
            "rec_loop_range": None if self.rec_loop_range is None else list(self.rec_loop_range),
            "speed_loops_range": (
                None if self.speed_loops_range is None else list(self.speed_loops_range)
            ),
            "points": [p.to_dict() for p in self.points],
        }


@dataclass(frozen=True)
class Robustness:
    """All sweeps of one REC on one drive."""

    damping_floor: float
    sweeps: tuple[Sweep, ...]

    def sweep(self, parameter: str) -> Sweep:
        """The sweep of ``parameter``."""
        for s in self.sweeps:
            if s.parameter == parameter:
                return s
        raise KeyError(parameter)

    def to_dict(self) -> dict[str, Any]:
        """Plain numbers for design.json."""
        return {"damping_floor": self.damping_floor, "sweeps": [s.to_dict() for s in self.sweeps]}


def with_sensor_lag(plant: Plant, bandwidth: float) -> Plant:
    """The plant with an unmodelled lag ``a/(s+a)`` on the shaft-torque measurement."""
    n = plant.a.shape[0]
    a = np.zeros((n + 1, n + 1))
    a[:n, :n] = plant.a
    a[n, :n] = bandwidth * plant.c_tau
    a[n, n] = -bandwidth
    c_tau = np.zeros(n + 1)
    c_tau[n] = 1.0
    return dataclasses.replace(
        plant,
        a=a,
        b=np.append(plant.b, 0.0),
        c_tau=c_tau,
        c_w=np.append(plant.c_w, 0.0),
        label=f"{plant.label} + sensor lag {bandwidth:g} rad/s",
    )


def least_resonant_damping(poles: Roots, band: tuple[float, float]) -> float | None:
    """Least damping of the complex poles (upper half) whose |p| lies in ``band``."""
    mags = np.abs(poles)
    sel = (poles.imag > 1e-9 * np.maximum(mags, 1.0)) & (mags >= band[0]) & (mags <= band[1])
    if not np.any(sel):
        return None
    return float(np.min(-poles.real[sel] / mags[sel]))


def _ratio(value: float, nominal: float) -> float | None:
    """value / nominal, or None when the nominal is zero."""
    return value / nominal if nominal != 0.0 else None


def _above(damping: float | None, floor: float) -> bool:
    """No resonant pair left in the band counts as well damped."""
    return damping is None or damping >= floor


def sweep_robustness(
    drive: Drive,
    rec: ContinuousFilter,
    derate: float = 1.0,
    points: int = 9,
) -> Robustness:
    """Sweep delay, sensor lag, torque bandwidth and stiffness with ``rec`` fixed."""
    fixed = _FixedRec.of(drive, rec, derate)
    sweeps = (
        _delay_sweep(fixed, points),
        _sensor_lag_sweep(fixed, points),
        _torque_bandwidth_sweep(fixed, points),
        _stiffness_sweep(fixed, points),
    )
    return Robustness(damping_floor=fixed.floor, sweeps=sweeps)


def _delay_sweep(fixed: _FixedRec, points: int) -> Sweep:
    """The loops' delay, nominal -2 .. +2 ms (thesis 7.2): estimated in the lab, used at site.

    The nominal is the continuous loops' delay of :mod:`recgen.design.delay_budget`
    (the plant delay plus the hold's half sample), the REC fixed at its design.
    """
    mech, tr = fixed.drive.mechanics, loop_regulator(fixed.drive)
    values = np.linspace(max(tr.delay - 2e-3, 0.0), tr.delay + 2e-3, points)

    def make(value: float) -> Plant:
        return plant_model(mech, dataclasses.replace(tr, delay=value))

    return _sweep(fixed, "delay", "s", tr.delay, values, make, log=False)


def _sensor_lag_sweep(fixed: _FixedRec, points: int) -> Sweep:
    """An unmodelled torque-sensor lag, 30 .. 1 x the resonance (thesis 7.3): never designed for."""
    mech, tr = fixed.drive.mechanics, loop_regulator(fixed.drive)
    values = mech.resonance * np.geomspace(30.0, 1.0, points)

    def make(value: float) -> Plant:
        return with_sensor_lag(plant_model(mech, tr), value)

    return _sweep(fixed, "sensor_lag", "rad/s", None, values, make, log=True)


def _torque_bandwidth_sweep(fixed: _FixedRec, points: int) -> Sweep:
    """The torque regulator bandwidth, 0.5 .. 2 x (thesis 7.4): measured in the lab, may differ."""
    mech, tr = fixed.drive.mechanics, loop_regulator(fixed.drive)
    values = tr.bandwidth * np.geomspace(0.5, 2, points)

    def make(value: float) -> Plant:
        return plant_model(mech, dataclasses.replace(tr, bandwidth=value))

    return _sweep(fixed, "torque_bandwidth", "rad/s", tr.bandwidth, values, make, log=True)


def _stiffness_sweep(fixed: _FixedRec, points: int) -> Sweep:
    """The shaft stiffness, 0.5 .. 2 x (thesis 7.5): the resonance mis-estimated by 0.71 .. 1.41."""
    mech, tr = fixed.drive.mechanics, loop_regulator(fixed.drive)
    values = mech.stiffness * np.geomspace(0.5, 2.0, points)

    def make(value: float) -> Plant:
        return plant_model(dataclasses.replace(mech, stiffness=value), tr)

    return _sweep(fixed, "stiffness", "1/s", mech.stiffness, values, make, log=True)


#: makes the perturbed plant from the swept parameter's value
_Make = Callable[[float], Plant]


@dataclass(frozen=True, eq=False)
class _FixedRec:
    """The REC and speed loops held fixed while a plant parameter moves: the point evaluator."""

    drive: Drive
    rec: ContinuousFilter
    derate: float
    rec_ss: Realisation  # the REC's realisation, made once for every bisection step
    gains: SpeedGains
    band: tuple[float, float]

    @classmethod
    def of(cls, drive: Drive, rec: ContinuousFilter, derate: float) -> _FixedRec:
        """Realise the REC and the speed-loop gains once for all sweeps."""
        reg = drive.speed_regulator
        mech = drive.mechanics
        band = (2.0 * reg.outer, 3.0 * mech.resonance)
        gains = speed_gains(reg, mech.total_inertia, derate)
        return cls(drive, rec, derate, rec.state_space(), gains, band)

    @property
    def floor(self) -> float:
        """The least resonant damping a swept plant must keep (``rec.damping_floor``)."""
        return self.drive.rec.damping_floor

    def point(self, plant: Plant, value: float, nominal: float) -> SweepPoint:
        """Vet one perturbed plant: the REC loop alone (with margins), then all loops closed."""
        mech = self.drive.mechanics
        res = vet_loop(
            plant,
            self.drive.speed_regulator,
            mech.total_inertia,
            mech.resonance,
            "rec",
            self.rec,
            self.derate,
            margin_stages=("rec",),
            responses=False,
        )
        rec_stage = res.stages[0]
        # margin_stages=("rec",): the REC stage has them
        assert rec_stage.margins is not None
        return SweepPoint(
            value=value,
            ratio=_ratio(value, nominal),
            rec_loop_damping=least_resonant_damping(
                np.array(rec_stage.closed_loop_poles), self.band
            ),
            rec_loop_stable=rec_stage.stable,
            rec_loop_stable_exact_delay=rec_stage.stable_exact_delay,
            rec_loop_margins=rec_stage.margins,
            speed_loops_damping=res.min_resonant_damping,
            speed_loops_stable=res.stable,
            speed_loops_stable_exact_delay=res.stable_exact_delay,
        )

    def damping(self, plant: Plant, stage: str) -> float:
        """Least resonant damping, -1 when unstable in the Pade model (for bisection)."""
        m = stage_matrices(plant, self.rec_ss, None, self.gains, stage)
        p, _ = stage_poles(m, plant, stage)
        if np.any(p.real >= 0.0):
            return -1.0
        z = least_resonant_damping(p, self.band)
        return 1.0 if z is None else z

    def edge(self, make: _Make, log: bool, stage: str, inside: float, outside: float) -> float:
        """Bisection (on log scale unless ``log`` is False) for where damping crosses the floor."""

        def ok(value: float) -> bool:
            return self.damping(make(value), stage) >= self.floor

        return bisect_edge(ok, inside, outside, log=log, steps=12)


def bisect_edge(
    ok: Callable[[float], bool], inside: float, outside: float, log: bool = True, steps: int = 14
) -> float:
    """The last point found with ``ok`` between ``inside`` (ok) and ``outside`` (not ok).

    ``steps`` halvings of the bracket, on a log scale unless ``log`` is False; the
    robustness sweeps and chapter 7's safe ranges share it.
    """
    a, b = (math.log(inside), math.log(outside)) if log else (inside, outside)
    for _ in range(steps):
        mid = 0.5 * (a + b)
        if ok(math.exp(mid) if log else mid):
            a = mid
        else:
            b = mid
    return math.exp(a) if log else a


def _sweep(
    fixed: _FixedRec,
    parameter: str,
    unit: str,
    nominal: float | None,
    values: NDArray[np.float64],
    make: _Make,
    log: bool,
) -> Sweep:
    """Evaluate every grid point, then the damping-floor range of each closure (REC, speed)."""
    base = fixed.drive.mechanics.resonance if nominal is None else nominal
    pts = tuple(fixed.point(make(float(v)), float(v), base) for v in values)
    floor = fixed.floor
    ok_rec = [p.rec_loop_stable and _above(p.rec_loop_damping, floor) for p in pts]
    ok_out = [p.speed_loops_stable and _above(p.speed_loops_damping, floor) for p in pts]
    ranges: list[tuple[float, float | None] | None] = []
    for stage, ok in (("rec", ok_rec), ("outer", ok_out)):
        edge = functools.partial(fixed.edge, make, log, stage)
        if nominal is None:
            ranges.append(_range_from_first(ok, values, edge))
        else:
            ranges.append(_range_around(ok, values, nominal, edge))
    return Sweep(
        parameter=parameter,
        unit=unit,
        nominal=None if nominal is None else float(nominal),
        points=pts,
        damping_floor=floor,
        rec_loop_range=ranges[0],
        speed_loops_range=ranges[1],
    )


def _range_around(
    ok: list[bool],
    values: NDArray[np.float64],
    nominal: float,
    edge: Callable[[float, float], float],
) -> tuple[float, float] | None:
    """The acceptable run of grid points around nominal, its inner ends refined by ``edge``."""
    i0 = int(np.argmin(np.abs(values - nominal)))
    if not ok[i0]:
        return None
    lo = i0
    while lo > 0 and ok[lo - 1]:
        lo -= 1
    hi = i0
    while hi < len(values) - 1 and ok[hi + 1]:
        hi += 1
    low = values[lo] if lo == 0 else edge(values[lo], values[lo - 1])
    high = values[hi] if hi == len(values) - 1 else edge(values[hi], values[hi + 1])
    return (float(low), float(high))


def _range_from_first(
    ok: list[bool], values: NDArray[np.float64], edge: Callable[[float, float], float]
) -> tuple[float, None] | None:
    """No nominal inside the grid (the sensor lag): [lowest acceptable bandwidth, no lag)."""
    if not ok[0]:
        return None
    k = 0
    while k < len(values) - 1 and ok[k + 1]:
        k += 1
    low = values[k] if k == len(values) - 1 else edge(values[k], values[k + 1])
    return (float(low), None)
