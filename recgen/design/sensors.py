"""Sensors in loop terms: each sensor's count at the regulator output, and when it limit-cycles.

The drive file's ``[simulation]`` section describes the sensors the drive
runs with (:class:`recgen.core.scenarios.SimSettings`). A quantised sensor puts
its count into the loop as a torque step at the regulator output:

* **pulse tach** (``tach = "pulse"``, pulse count floored, not
  ``tach_fractional``): one count over the count window ``Tw`` (the tach
  period, ``1 / tach_rate``, default the speed regulator's) is
  ``2 pi / (pulses_per_rev Tw)`` rad/s at the motor, ``/ speed_base`` in pu;
  the speed regulator turns it into torque by its proportional gain from the
  measured speed, ``K3 (1 + K1 K2) = JT wi (1 + wo / wi)`` for the
  conventional regulator (the outer PI's proportional part acts on the
  measured speed too), ``K3 = 2 JT wc`` for the work-torque one (its lead is
  in the reference path). The inner gain is taken underated (the worst case:
  with ``rec.derate_inner`` the REC's loop sees that factor less).
* **torque A/D** (``adc_bits``): one count is ``adc_full_scale /
  2^(bits - 1)`` pu shaft torque; the REC turns it into torque by its gain,
  ``|R(0)|`` near DC and ``|R(j w0)|`` at the resonance (output gain
  included); the larger is the step.
  The simple tach, a fractional-pulse tach and an ideal A/D are not
  quantised (nothing to state but that).

**Criterion** (:data:`CLAMP_SHARE`, :data:`SHAFT_KICK_PU`). A loop cannot
correct an error smaller than one count, and the count of a speed or torque
that sits between two levels flips between them, so the torque reference
carries a dither of one count's step ``dT`` for as long as the drive runs;
the quantiser in the loop then settles into a cycle about that size rather
than to rest. It is called able to *sustain a limit cycle* (a warning naming
the sensor and the fix) when either

1. ``dT >= CLAMP_SHARE`` (10 %) of the clamp it works against (the torque
   limit for the tach, ``[simulation] torque_limit``, the speed regulator's
   clamp too; the REC's ``output_clamp`` for the A/D): a handful of counts
   then reach the clamp, and clamp plus quantiser hold the cycle; or
2. one count's step rings the shaft by ``dT J2 / JT >= SHAFT_KICK_PU``
   (0.05 pu): a torque step ``dT`` at the motor swings an undamped shaft by
   ``J2 / JT dT`` about its new level (the ripple gain), which the resonance
   keeps alive between counts.

The suggested fix scales the sensor until both hold: more pulses (the count
scales with ``1 / pulses``), a longer count window (``1 / Tw``; it adds about
``Tw / 2`` of lag), fractional pulse counting, or more A/D bits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from recgen.core.advice import Fix
from recgen.core.drive import Drive
from recgen.core.filters import ContinuousFilter
from recgen.core.scenarios import SimSettings
from recgen.models.speed_regulator import speed_gains

__all__ = [
    "CLAMP_SHARE",
    "SHAFT_KICK_PU",
    "SensorResolution",
    "sensor_resolutions",
    "sensor_warnings",
    "sensor_hint",
    "sensor_fixes",
]

#: A count's torque step at or above this share of its clamp can sustain a limit cycle.
CLAMP_SHARE = 0.1
#: A count's shaft-torque kick (step x J2/JT, pu) at or above this can sustain a limit cycle.
SHAFT_KICK_PU = 0.05
#: A longer tach count window is suggested only up to this many times the present one.
MAX_WINDOW_FACTOR = 4.0


@dataclass(frozen=True)
class SensorResolution:
    """One sensor's count, at the sensor and at the regulator output, and its verdict."""

    sensor: str  # "tach" or "torque_adc"
    description: str
    quantised: bool
    per_count: float | None = None  # pu speed (tach) or pu shaft torque (A/D) per count
    gain: float | None = None  # regulator gain from the sensor to the torque reference
    torque_per_count_pu: float | None = None  # the torque step of one count (the larger)
    torque_per_count_dc_pu: float | None = None  # A/D: through |R(0)|
    torque_per_count_resonance_pu: float | None = None  # A/D: through |R(j w0)|
    clamp_pu: float | None = None
    shaft_kick_pu: float | None = None  # torque step x J2/JT
    allowed_pu: float | None = None  # the largest step both criteria accept
    limit_cycle: bool = False
    fix: str = ""
    note: str = ""
    #: ``fix`` as drive-file changes (``[simulation]`` keys) that recgen.stages.advise can try
    fixes: tuple[Fix, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """Plain numbers for design.json and ``inspect --json`` (pu; null when not quantised)."""
        return {
            "sensor": self.sensor,
            "description": self.description,
            "quantised": self.quantised,
            "per_count": self.per_count,
            "gain": self.gain,
            "torque_per_count_pu": self.torque_per_count_pu,
            "torque_per_count_dc_pu": self.torque_per_count_dc_pu,
            "torque_per_count_resonance_pu": self.torque_per_count_resonance_pu,
            "clamp_pu": self.clamp_pu,
            "shaft_kick_pu": self.shaft_kick_pu,
            "allowed_pu": self.allowed_pu,
            "limit_cycle": self.limit_cycle,
            "fix": self.fix,
            "fixes": [f.to_dict() for f in self.fixes],
            "note": self.note,
        }

    def sentence(self) -> str:
        """The warning: what one count does, against which limit, and the fix."""
        step, clamp = self.torque_per_count_pu, self.clamp_pu
        if step is None or clamp is None:
            raise ValueError(f"{self.sensor}: not quantised, so no count to warn of")
        share = step / clamp if clamp else math.inf
        return (
            f"{self.description}: one count moves the torque reference by "
            f"{step:.3g} pu ({100 * share:.0f} % of the "
            f"{clamp:g} pu clamp; shaft kick {self.shaft_kick_pu:.3g} pu), above the "
            f"{self.allowed_pu:.3g} pu a count may move it: it can sustain a limit cycle; "
            f"{self.fix}"
        )


def _settings(drive: Drive) -> SimSettings:
    sim = drive.simulation
    return sim if isinstance(sim, SimSettings) else SimSettings()


def _allowed(clamp: float, ripple_gain: float) -> float:
    """The largest torque step per count both criteria accept (pu)."""
    return min(CLAMP_SHARE * clamp, SHAFT_KICK_PU / ripple_gain if ripple_gain > 0 else math.inf)


def speed_regulator_period(drive: Drive, settings: SimSettings) -> float:
    """The speed regulator's period as it runs (s): its own sample time if the drive has one.

    Else a Python caller's ``speed_regulator_rate_hz``, else the drive's one speed-loop
    period (:attr:`recgen.core.drive.Drive.speed_sample_time`), as the simulation runs it.
    """
    own = drive.speed_regulator.sample_time
    if own:
        return float(own)
    if settings.speed_regulator_rate_hz:
        return 1.0 / settings.speed_regulator_rate_hz
    return drive.speed_sample_time


def proportional_gain(drive: Drive) -> float:
    """Torque reference per pu measured speed of the speed regulator (underated)."""
    g = speed_gains(drive.speed_regulator, drive.mechanics.total_inertia)
    return g.k3 * (1.0 + g.k1 * g.k2) if g.kind == "conventional" else g.k3


def _tach(drive: Drive, settings: SimSettings) -> SensorResolution:
    if settings.tach != "pulse" or settings.tach_fractional:
        kind = "fractional-pulse" if settings.tach == "pulse" else settings.tach
        return SensorResolution(
            "tach",
            f"{kind} tach",
            False,
            note="not quantised in the model ([simulation] tach); no count to state",
        )
    ppr = settings.tach_pulses_per_rev
    window = (
        1.0 / settings.tach_rate_hz
        if settings.tach_rate_hz
        else speed_regulator_period(drive, settings)
    )
    desc = f"pulse tach ({ppr:g} pulses/rev counted over {1e3 * window:.4g} ms)"
    if drive.speed_base is None:
        return SensorResolution(
            "tach", desc, True, note="needs [drive] speed_base to turn counts into per unit"
        )
    per_count = 2.0 * math.pi / (ppr * window) / drive.speed_base
    gain = proportional_gain(drive)
    step = gain * per_count
    clamp = settings.torque_limit if settings.torque_limit is not None else math.inf
    ripple = drive.mechanics.ripple_gain
    allowed = _allowed(clamp, ripple)
    bad = step >= allowed
    fix = ""
    fixes: list[Fix] = []
    if bad:
        factor = step / allowed
        pulses = math.ceil(ppr * factor)
        fixes.append(Fix("simulation.tach_pulses_per_rev", "raise", pulses, "a finer tach count"))
        longer = ""
        if factor <= MAX_WINDOW_FACTOR:  # a longer window only while its lag stays modest
            rate = _floor_sig(1.0 / (window * factor))
            longer = (
                f", a longer count window ([simulation] tach_rate at most "
                f"{rate:g} Hz; adds about half the window of lag)"
            )
            fixes.append(
                Fix("simulation.tach_rate", "lower", f"{rate:g} Hz", "a longer count window")
            )
        fixes.append(Fix("simulation.tach_fractional", "set", True, "count fractional pulses"))
        fix = (
            f"give the tach more pulses ([simulation] tach_pulses_per_rev at least "
            f"{pulses:d}){longer}, or count fractional pulses "
            "(tach_fractional = true); a lower speed_regulator.inner lowers the gain"
        )
    return SensorResolution(
        "tach",
        desc,
        True,
        per_count=per_count,
        gain=gain,
        torque_per_count_pu=step,
        clamp_pu=clamp,
        shaft_kick_pu=step * ripple,
        allowed_pu=allowed,
        limit_cycle=bad,
        fix=fix,
        note=f"{per_count * drive.speed_base * 60.0 / (2.0 * math.pi):.3g} rpm per count",
        fixes=tuple(fixes),
    )


def _adc(drive: Drive, settings: SimSettings, rec: ContinuousFilter | None) -> SensorResolution:
    bits = settings.adc_bits
    if bits is None:
        return SensorResolution(
            "torque_adc",
            "shaft-torque A/D (ideal)",
            False,
            note="not quantised in the model ([simulation] adc_bits not given)",
        )
    fs = settings.adc_full_scale
    per_count = fs / float(1 << (bits - 1))
    desc = f"shaft-torque A/D ({bits} bits over +/- {fs:g} pu)"
    if rec is None:
        return SensorResolution(
            "torque_adc", desc, True, per_count=per_count, note="no REC designed: no gain to apply"
        )
    w0 = drive.mechanics.resonance
    dc, res = np.abs(rec.frequency_response(np.array([1e-9 * w0, w0])))
    step = per_count * float(max(dc, res))
    clamp = drive.rec.output_clamp
    if clamp is None:
        clamp = settings.torque_limit if settings.torque_limit is not None else math.inf
    ripple = drive.mechanics.ripple_gain
    allowed = _allowed(clamp, ripple)
    bad = step >= allowed
    fix = ""
    fixes: tuple[Fix, ...] = ()
    if bad:
        more = math.ceil(math.log2(step / allowed) + 1e-12)
        fix = (
            f"give the A/D more bits ([simulation] adc_bits at least {bits + max(more, 1)}) or a "
            "smaller full scale (adc_full_scale, keeping the peak shaft torque inside it)"
        )
        fixes = (Fix("simulation.adc_bits", "raise", bits + max(more, 1), "a finer A/D count"),)
    return SensorResolution(
        "torque_adc",
        desc,
        True,
        per_count=per_count,
        gain=float(max(dc, res)),
        torque_per_count_pu=step,
        torque_per_count_dc_pu=per_count * float(dc),
        torque_per_count_resonance_pu=per_count * float(res),
        clamp_pu=clamp,
        shaft_kick_pu=step * ripple,
        allowed_pu=allowed,
        limit_cycle=bad,
        fix=fix,
        fixes=fixes,
    )


def _floor_sig(x: float, digits: int = 3) -> float:
    """``x`` rounded down to ``digits`` significant figures (a rate "at most" ``x``)."""
    scale = 10.0 ** (digits - 1 - math.floor(math.log10(x)))
    return math.floor(x * scale * (1.0 + 1e-12)) / scale


def sensor_resolutions(
    drive: Drive, rec: ContinuousFilter | None = None
) -> tuple[SensorResolution, ...]:
    """The tach and the torque A/D of ``drive``'s ``[simulation]``, in loop terms.

    ``rec``: the designed REC (output gain included) whose gain carries an
    A/D count to the torque reference; None states the A/D at the sensor only.
    """
    settings = _settings(drive)
    return (_tach(drive, settings), _adc(drive, settings, rec))


def sensor_warnings(sensors: tuple[SensorResolution, ...]) -> list[str]:
    """The warning sentence of every sensor that can sustain a limit cycle."""
    return [s.sentence() for s in sensors if s.limit_cycle]


def sensor_hint(sensors: tuple[SensorResolution, ...]) -> str:
    """A clause for a failure's advice naming the coarse sensors ('' when none is)."""
    bad = [s for s in sensors if s.limit_cycle]
    if not bad:
        return ""
    parts = [
        f"the {s.description} moves the torque reference by {s.torque_per_count_pu:.3g} pu per "
        f"count and can sustain a limit cycle: {s.fix}"
        for s in bad
    ]
    return "; " + "; ".join(parts)


def sensor_fixes(sensors: tuple[SensorResolution, ...]) -> tuple[Fix, ...]:
    """The drive-file changes of every sensor that can sustain a limit cycle (data, untried)."""
    return tuple(f for s in sensors if s.limit_cycle for f in s.fixes)
