"""The uncertain quantities of a sweep and each draw's values.

Default (no ``[[sweep.parameter]]``): the control chart's five (thesis ch. 17,
:mod:`recgen.design.control_chart`): torque-regulator bandwidth ``Tr``, delay
``Td`` (``[torque_regulator] delay``), stiffness ``K``, motor and load
inertias ``J1``, ``J2``, each times ``1 + e``, ``e`` normal with variance
``[sweep] variance`` (0.01, sigma 10 %), floored at 1e-3 as the chart does;
plus the backlash gap and the torque sensor's A/D noise, the same way, when
``[simulation]`` configures them (a quantity the drive does not have cannot be
uncertain). A ``[[sweep.parameter]]`` table replaces one quantity's default
(or adds the shaft damping, which the thesis keeps fixed).

Draw ``i`` takes its numbers from child ``i`` of
``numpy.random.SeedSequence(seed).spawn``: its parameter generator, and the
seed of its sensor-noise sequence, from two grandchildren. Every quantity
takes one normal and one uniform number per draw, in the fixed order of
:data:`recgen.core.scenarios.SWEEP_QUANTITIES`, whether swept or not, so adding a
quantity never changes another's values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from recgen.core.scenarios import SWEEP_QUANTITIES, SimSettings, SweepQuantity, SweepSettings
from recgen.simulate.plant import mechanics_of

if TYPE_CHECKING:
    from recgen.core.drive import Drive

__all__ = ["Draw", "quantities_of", "make_draws", "nominal_values", "FLOOR"]

#: Smallest factor a normal draw may give (the control chart's floor).
FLOOR = 1e-3


@dataclass(frozen=True)
class Draw:
    """One draw: its index, every swept quantity's factor, and its sensor-noise seed."""

    index: int
    factors: tuple[tuple[str, float], ...]
    noise_seed: int

    def factor(self, name: str) -> float:
        return dict(self.factors).get(name, 1.0)


def _configured(settings: SimSettings) -> dict[str, bool]:
    """Which optional quantities the drive's [simulation] has (backlash, sensor noise)."""
    has_backlash = bool(settings.backlash) and any(b > 0.0 for b in settings.backlash)
    return {"backlash": has_backlash, "adc_noise": settings.adc_noise > 0.0}


def quantities_of(sweep: SweepSettings, settings: SimSettings) -> tuple[SweepQuantity, ...]:
    """The swept quantities, in :data:`SWEEP_QUANTITIES` order (fixed ones left out)."""
    sigma = math.sqrt(sweep.variance)
    present = _configured(settings)
    chosen = {
        name: SweepQuantity(name, "normal", sigma)
        for name in SWEEP_QUANTITIES
        if name not in ("damping", "backlash", "adc_noise") or present.get(name, False)
    }
    for q in sweep.quantities:
        chosen[q.name] = q
    return tuple(
        chosen[n]
        for n in SWEEP_QUANTITIES
        if n in chosen and chosen[n].distribution != "fixed" and chosen[n].spread > 0.0
    )


def _factor(q: SweepQuantity, z: float, u: float) -> float:
    if q.distribution == "normal":
        return max(1.0 + q.spread * z, FLOOR)
    if q.distribution == "uniform":
        return 1.0 + q.spread * (2.0 * u - 1.0)
    if q.distribution == "lognormal":
        return math.exp(q.spread * z)
    return 1.0


def make_draws(seed: int, count: int, quantities: tuple[SweepQuantity, ...]) -> list[Draw]:
    """Draws 0 .. count-1 of ``seed`` (draw i the same for every ``count`` > i)."""
    by_name = {q.name: q for q in quantities}
    out: list[Draw] = []
    for i, child in enumerate(np.random.SeedSequence(seed).spawn(count)):
        params, noise = child.spawn(2)
        rng = np.random.default_rng(params)
        z = rng.standard_normal(len(SWEEP_QUANTITIES))
        u = rng.random(len(SWEEP_QUANTITIES))
        factors = tuple(
            (name, _factor(by_name[name], float(z[k]), float(u[k])))
            for k, name in enumerate(SWEEP_QUANTITIES)
            if name in by_name
        )
        out.append(Draw(i, factors, int(noise.generate_state(1, dtype=np.uint32)[0])))
    return out


def nominal_values(drive: Drive, settings: SimSettings) -> dict[str, float]:
    """Each quantity's nominal value (per unit; s for the delay, rad for the gap)."""
    mech = drive.mechanics
    sensor = mechanics_of(drive).sensor
    gaps = settings.backlash
    gap = gaps[0] if len(gaps) == 1 else (gaps[sensor] if len(gaps) > sensor else 0.0)
    return {
        "torque_bandwidth": drive.torque_regulator.bandwidth,
        "delay": drive.torque_regulator.delay,
        "stiffness": mech.stiffness,
        "motor_inertia": mech.motor_inertia,
        "load_inertia": mech.load_inertia,
        "damping": mech.damping,
        "backlash": gap,
        "adc_noise": settings.adc_noise,
    }
