"""The physical range of every value of a drive file, so that hostile input ends at once.

The sign rules (``> 0``, ``[0, 1)``) live with the fields in
:mod:`recgen.config`; the ranges here bound each value from both sides. They
are generous (a small servo to the largest mill motor, microseconds to a
tenth of a second) and exist so that a typo or a fuzzed file (``1e300``,
``1e-300``, a 400-digit integer, ``"250 rpm*9**9"``) is refused with the
field's name before the design's numerical searches, whose size and time
grow with the spread of the numbers, ever see it.

Two checks: :func:`check_range` (run by pydantic on every field, after its
conversion to SI or per unit) and :func:`check_derived` (the per-unit
two-inertia model and the clamps, which depend on several keys). Both are
listed in docs/config.md, section "Physical ranges", which a test compares
with :data:`RANGES`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from decimal import Decimal
from typing import Any

from pydantic_core import PydanticCustomError

__all__ = [
    "Range",
    "RANGES",
    "SECTION_LABELS",
    "DERIVED",
    "MIN_CLAMP_SHARE",
    "check_range",
    "check_derived",
    "range_text",
    "doc_rows",
]


@dataclass(frozen=True)
class Range:
    """Accepted values ``low <= x <= high`` (and 0 itself when ``zero_ok``), in ``unit``."""

    low: float
    high: float
    unit: str  # SI unit the value is held in ("" per unit or dimensionless)
    why: str  # what the range covers, for the message and the docs
    zero_ok: bool = False

    def problem(self, value: float) -> str | None:
        """Why ``value`` is outside the range (None when inside)."""
        if self.zero_ok and value == 0.0:
            return None
        if self.low <= value <= self.high:
            return None
        zero = "0 or " if self.zero_ok else ""
        side = "at most" if value > self.high else "at least"
        bound = self.high if value > self.high else self.low
        return (
            f"expected {side} {_fmt(bound, self.unit)} (range {zero}{_num(self.low)} to "
            f"{_fmt(self.high, self.unit)}, {self.why}), got {_fmt(value, self.unit)}"
        )


def _num(value: float) -> str:
    """6 significant digits; an integer (a seed) in full while it has at most 20 digits."""
    if isinstance(value, int):
        return str(value) if abs(value) < 10**20 else f"{Decimal(value):.6g}"
    return f"{value:.6g}"


def _fmt(value: float, unit: str) -> str:
    return f"{_num(value)} {unit}".strip()


_TORQUE = Range(1e-3, 1e9, "N*m", "a small servo to the largest mill motor")
_SPEED = Range(1e-2, 1e5, "rad/s", "0.1 rpm to 955 000 rpm")
_INERTIA = Range(1e-9, 1e8, "kg*m^2", "a servo rotor to a mill flywheel")
_STIFFNESS = Range(1e-3, 1e13, "N*m/rad", "a spring coupling to a solid mill spindle")
_DAMPING = Range(0.0, 1e11, "N*m*s/rad", "no damping to far beyond any shaft")
_INERTIA_PU = Range(1e-5, 1e5, "s", "per-unit inertia (mechanical time constant)")
_STIFFNESS_PU = Range(1e-3, 1e10, "1/s", "per-unit stiffness")
_DAMPING_PU = Range(0.0, 1e6, "", "per-unit damping")
_MECH_RATE = Range(1e-1, 1e5, "rad/s", "0.016 Hz to 16 kHz")
_FILTER_RATE = Range(1e-2, 1e5, "rad/s", "0.0016 Hz to 16 kHz")
_GEAR = Range(1e-3, 1e3, "", "gear ratio")
_LOOP_RATE = Range(1e-3, 1e4, "rad/s", "speed-loop rates")
_SAMPLE = Range(1e-6, 0.1, "s", "1 us to 100 ms")
_PU_SCALE = Range(1e-3, 1e3, "", "per-unit torque")
_TWO_PI = 2.0 * math.pi
_SIM_RATE = Range(0.1 * _TWO_PI, 1e6 * _TWO_PI, "rad/s", "0.1 Hz to 1 MHz, at most the plant rate")
_EVENT_RATE = Range(0.0, 1e6, "1/s", "none to a million events per second")

#: Model class name -> key -> range (keys without an entry keep their sign rules only).
RANGES: dict[str, dict[str, Range]] = {
    "DriveSection": {"torque_base": _TORQUE, "speed_base": _SPEED},
    "PhysicalMechanics": {
        "motor_inertia": _INERTIA,
        "load_inertia": _INERTIA,
        "stiffness": _STIFFNESS,
        "damping": _DAMPING,
    },
    "PerUnitMechanics": {
        "motor_inertia_pu": _INERTIA_PU,
        "load_inertia_pu": _INERTIA_PU,
        "stiffness_pu": _STIFFNESS_PU,
        "damping_pu": _DAMPING_PU,
    },
    "StatisticsMechanics": {
        "resonance": _MECH_RATE,
        "antiresonance": _MECH_RATE,
        "inertia": _INERTIA_PU,
    },
    "InertiaEntry": {"inertia": _INERTIA, "inertia_pu": _INERTIA_PU, "gear_ratio": _GEAR},
    "SpringEntry": {
        "stiffness": _STIFFNESS,
        "stiffness_pu": _STIFFNESS_PU,
        "damping": _DAMPING,
        "damping_pu": _DAMPING_PU,
        "gear_ratio": _GEAR,
    },
    "TorqueRegulatorSection": {
        "bandwidth": Range(1.0, 1e5, "rad/s", "torque-regulator bandwidths"),
        "delay": Range(1e-6, 0.1, "s", "no delay, or 1 us to 100 ms", zero_ok=True),
    },
    "SpeedRegulatorSection": {
        "inner": _LOOP_RATE,
        "outer": _LOOP_RATE,
        "closed_loop": _LOOP_RATE,
        "feedforward": _LOOP_RATE,
        "other_rates": _LOOP_RATE,
        "sample_time": _SAMPLE,
    },
    "RecSection": {
        "sample_time": _SAMPLE,
        "ltr_q": Range(1e-6, 1e9, "", "LTR weights (the auto ladder spans 1 to 1e6)"),
        "output_gain": Range(1e-6, 1e3, "", "REC output gains (the lab: 0.55)"),
        "dc_block": Range(1e-3, 1e5, "rad/s", "high-pass corners"),
        "output_clamp": _PU_SCALE,
        "input_full_scale": _PU_SCALE,
        "output_full_scale": _PU_SCALE,
        "sensor_bandwidth": Range(1.0, 1e7, "rad/s", "torque-sensor bandwidths"),
        "computation_delay": Range(1e-7, 0.1, "s", "none, or 0.1 us to 100 ms", zero_ok=True),
        "design_delay": Range(1e-6, 0.1, "s", "design delays of 1 us to 100 ms"),
    },
    "NotchSection": {
        "frequency": _FILTER_RATE,
        "lag_frequency": _FILTER_RATE,
        "sample_time": _SAMPLE,
        "input_full_scale": _PU_SCALE,
        "output_full_scale": _PU_SCALE,
        "output_clamp": _PU_SCALE,
    },
    "SimulationSection": {
        "plant_rate": Range(_TWO_PI, 1e6 * _TWO_PI, "rad/s", "1 Hz to 1 MHz"),
        "speed_regulator_rate": _SIM_RATE,
        "log_rate": _SIM_RATE,
        "tach_rate": _SIM_RATE,
        "tach_pulses_per_rev": Range(1.0, 1e7, "", "one pulse to a 10-million-line encoder"),
        "torque_sensor_bandwidth": Range(1.0, 1e7, "rad/s", "torque-sensor bandwidths"),
        "adc_full_scale": _PU_SCALE,
        "adc_noise": Range(0.0, 10.0, "", "no noise to 10 pu rms"),
        "spike_rate": _EVENT_RATE,
        "spike_amplitude": Range(0.0, 100.0, "", "no spikes to 100 pu"),
        "dropout_rate": _EVENT_RATE,
        "seed": Range(0, 2**63 - 1, "", "a 63-bit seed"),
        "torque_limit": Range(1e-3, 1e9, "", "per-unit torque limits (a large one: none)"),
        "rate_limit": Range(1e-3, 1e9, "1/s", "torque rate-of-rise clamps in pu/s"),
    },
    "RippleEntry": {
        "harmonic": Range(1e-3, 1e3, "", "multiples of the electrical frequency"),
    },
    "ScenarioEntry": {
        "duration": Range(1e-3, 3600.0, "s", "1 ms to 1 hour of simulated time"),
        "inner": _LOOP_RATE,
    },
}

#: Model class name -> how docs/config.md names its table.
SECTION_LABELS = {
    "DriveSection": "[drive]",
    "PhysicalMechanics": "[mechanics] physical",
    "PerUnitMechanics": "[mechanics] per-unit",
    "StatisticsMechanics": "[mechanics] statistics",
    "InertiaEntry": "[[mechanics.inertia]]",
    "SpringEntry": "[[mechanics.spring]]",
    "TorqueRegulatorSection": "[torque_regulator]",
    "SpeedRegulatorSection": "[speed_regulator]",
    "RecSection": "[rec]",
    "NotchSection": "[notch]",
    "SimulationSection": "[simulation]",
    "RippleEntry": "[[simulation.ripple]]",
    "ScenarioEntry": "[[simulation.scenario]]",
}

#: A clamp below this share of its output full scale makes the fixed-point output 0 or a
#: few LSB (q15: 1e-3 of full scale is 33 LSB): no compensation, so it is refused.
MIN_CLAMP_SHARE = 1e-3

#: The per-unit two-inertia model, checked whichever form [mechanics] was written in.
DERIVED: dict[str, Range] = {
    "motor inertia J1": _INERTIA_PU,
    "load inertia J2": _INERTIA_PU,
    "stiffness K": _STIFFNESS_PU,
    "resonance w0": _MECH_RATE,
    "anti-resonance wz": _MECH_RATE,
}


def check_range(model: str, key: str, value: Any) -> Any:
    """Return ``value`` when inside the range of ``model``'s ``key``; else a pydantic error.

    ``value`` is a number (SI or per unit; ints such as the seed too) or, for
    ``other_rates``, a list of ``(inner, outer)`` pairs; other types and keys
    without a range pass.
    """
    bounds = RANGES.get(model, {}).get(key)
    if bounds is None:
        return value
    numbers = [x for pair in value for x in pair] if isinstance(value, list) else [value]
    for number in numbers:
        if isinstance(number, float) or (isinstance(number, int) and not isinstance(number, bool)):
            problem = bounds.problem(number)
            if problem is not None:
                raise PydanticCustomError("recgen", "{message}", {"message": problem})
    return value


def check_derived(add: Callable[[str, str], None], mechanics: Any, rec: Any, notch: Any) -> None:
    """Check what several keys make together; ``add(where, message)`` records a problem.

    ``mechanics`` is the per-unit :class:`recgen.core.drive.TwoInertia` (or None),
    ``rec`` and ``notch`` the specs (or None).
    """
    if mechanics is not None:
        values = {
            "motor inertia J1": mechanics.motor_inertia,
            "load inertia J2": mechanics.load_inertia,
            "stiffness K": mechanics.stiffness,
        }
        if all(math.isfinite(v) and v > 0.0 for v in values.values()):
            values["resonance w0"] = mechanics.resonance
            values["anti-resonance wz"] = mechanics.antiresonance
        for name, value in values.items():
            problem = DERIVED[name].problem(value)
            if problem is not None:
                add(
                    "[mechanics]",
                    f"the two-inertia model's {name} (per unit, from these values and the "
                    f"bases) is out of range: {problem}; check the mechanics values, their "
                    "units and the bases",
                )
                return
    for section, spec in (("rec", rec), ("notch", notch)):
        clamp = getattr(spec, "output_clamp", None)
        scale = getattr(spec, "output_full_scale", None)
        if clamp is not None and scale is not None and clamp < MIN_CLAMP_SHARE * scale:
            add(
                f"[{section}] output_clamp",
                f"expected at least {MIN_CLAMP_SHARE:g} x output_full_scale = "
                f"{MIN_CLAMP_SHARE * scale:.6g} pu, got {clamp:.6g} pu: the output would be "
                f"held at 0 or a few LSB; raise the clamp or lower output_full_scale",
            )


def range_text(bounds: Range) -> str:
    """A range as docs/config.md writes it: ``0.001 to 1e+09 N*m``."""
    zero = "0, or " if bounds.zero_ok else ""
    return f"{zero}{_num(bounds.low)} to {_num(bounds.high)} {bounds.unit}".strip()


def doc_rows() -> list[tuple[str, str, str]]:
    """``(field, range, covers)`` rows of the docs table, in :data:`RANGES` order."""
    rows = [
        (f"`{SECTION_LABELS[model]} {key}`", range_text(bounds), bounds.why)
        for model, keys in RANGES.items()
        for key, bounds in keys.items()
    ]
    rows += [
        (f"two-inertia model: {name}", range_text(bounds), bounds.why)
        for name, bounds in DERIVED.items()
    ]
    return rows
