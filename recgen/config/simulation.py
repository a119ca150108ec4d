"""The drive file's ``[simulation]`` section and ``[[simulation.scenario]]`` tables.

Validated like every other section (unknown keys refused with a "did you
mean", units required where a quantity is meant); :func:`parse_simulation`
is the hook :func:`recgen.config.parse_config` calls;
:func:`recgen.core.scenarios.settings_of` is what the simulator reads from a
loaded drive.
"""

from __future__ import annotations

import math
import re
from typing import TYPE_CHECKING, Annotated, Any, Literal

from pydantic import BeforeValidator, Field, StrictBool, StrictInt, StrictStr

from recgen.config.fields import N, Q, _fail, _present, _Section
from recgen.core.scenarios import (
    MAX_DURATION_S,
    PRBS_MAX_BITS,
    PRBS_MIN_BITS,
    Ripple,
    Scenario,
    SimSettings,
    prbs_duration,
)

if TYPE_CHECKING:
    from recgen.config.problems import _Problems  # problems reads the sections, this among them

__all__ = ["SimulationSection", "ScenarioEntry", "RippleEntry", "parse_simulation"]


def _angle(value: Any) -> float:
    """``"0.004 rad"``, ``"0.23 deg"`` or a plain number (rad) -> rad, in [0, pi]."""
    if isinstance(value, bool):
        raise _fail('expected an angle, e.g. "0.004 rad" or "0.2 deg"')
    if isinstance(value, (int, float)):
        rad = float(value)
    elif isinstance(value, str):
        m = re.fullmatch(r"\s*([-+0-9.eE]+)\s*(rad|deg|°)?\s*", value)
        if not m:
            raise _fail(f'expected an angle in rad or deg, e.g. "0.004 rad", got "{value}"')
        try:
            num = float(m.group(1))
        except ValueError:
            raise _fail(
                f'expected an angle in rad or deg, e.g. "0.004 rad", got "{value}"'
            ) from None
        rad = math.radians(num) if m.group(2) in ("deg", "°") else num
    else:
        raise _fail('expected an angle, e.g. "0.004 rad" or "0.2 deg"')
    if not (math.isfinite(rad) and 0.0 <= rad <= math.pi):
        raise _fail(
            f"expected a backlash gap between 0 and pi rad, got {rad:.6g} rad: give the full "
            'gap width at the shaft (e.g. "0.004 rad")'
        )
    return rad


def _angles(value: Any) -> tuple[float, ...]:
    if isinstance(value, list):
        return tuple(_angle(v) for v in value)
    return (_angle(value),)


Angle = Annotated[float | None, BeforeValidator(_angle), Field(default=None)]


class RippleEntry(_Section):
    """One torque ripple harmonic: ``harmonic`` x electrical frequency, ``amplitude`` pu."""

    harmonic: Annotated[float | None, *N("a multiple of the electrical frequency, e.g. 6", gt=0.0)]
    amplitude: Annotated[float | None, *N("per-unit torque amplitude, e.g. 0.02", ge=0.0, le=2.0)]


class ScenarioEntry(_Section):
    """One ``[[simulation.scenario]]`` table (see :class:`recgen.core.scenarios.Scenario`)."""

    name: Annotated[StrictStr, Field(pattern=r"^[A-Za-z_][A-Za-z0-9_]{0,39}$")]
    description: StrictStr | None = None
    duration: Annotated[float | None, *Q("time", 'a time, e.g. "2 s"', gt=0.0, le=MAX_DURATION_S)]
    speed: Annotated[float | None, *N("per-unit speed, e.g. 0.5", ge=-3.0, le=3.0)]
    speed_step: Annotated[float | None, *N("per-unit speed step, e.g. 0.025", ge=-3.0, le=3.0)]
    speed_step_time: Annotated[
        float | None, *Q("time", 'a time, e.g. "0.5 s"', ge=0.0, le=MAX_DURATION_S)
    ]
    ramp_to: Annotated[float | None, *N("per-unit speed, e.g. 2.0", ge=-3.0, le=3.0)]
    ramp_start: Annotated[
        float | None, *Q("time", 'a time, e.g. "0.5 s"', ge=0.0, le=MAX_DURATION_S)
    ]
    ramp_duration: Annotated[
        float | None, *Q("time", 'a time, e.g. "9 s"', gt=0.0, le=MAX_DURATION_S)
    ]
    load: Annotated[float | None, *N("per-unit load torque, e.g. 0.02", ge=-3.0, le=3.0)]
    load_step: Annotated[float | None, *N("per-unit load step, e.g. 0.5", ge=-3.0, le=3.0)]
    load_step_time: Annotated[
        float | None, *Q("time", 'a time, e.g. "0.5 s"', ge=0.0, le=MAX_DURATION_S)
    ]
    load_rise_time: Annotated[
        float | None, *Q("time", 'a time, e.g. "20 ms" (roll bite)', ge=0.0, le=MAX_DURATION_S)
    ]
    load_drop_time: Annotated[
        float | None, *Q("time", 'a time, e.g. "1.2 s" (tail-out)', ge=0.0, le=MAX_DURATION_S)
    ]
    ripple: StrictBool | None = None
    outer_loop: StrictBool | None = None
    rate_limit: StrictBool | None = None
    inner: Annotated[float | None, *Q("rate", 'a rate, e.g. "10 rad/s"', gt=0.0)]
    backlash: Angle
    excitation: Literal["prbs"] | None = None
    prbs_bits: Annotated[StrictInt | None, Field(default=None, ge=PRBS_MIN_BITS, le=PRBS_MAX_BITS)]
    prbs_divider: Annotated[StrictInt | None, Field(default=None, ge=1, le=65535)]
    prbs_amplitude: Annotated[
        float | None, *N("per-unit torque amplitude, e.g. 0.04", gt=0.0, le=1.0)
    ]
    prbs_periods: Annotated[StrictInt | None, Field(default=None, ge=1, le=100000)]


class SimulationSection(_Section):
    """The ``[simulation]`` section."""

    plant_rate: Annotated[float | None, *Q("rate", 'a rate, e.g. "18 kHz"', gt=0.0)]
    speed_regulator_rate: Annotated[
        float | None, *Q("rate", "deprecated: write [speed_regulator] sample_time", gt=0.0)
    ]
    log_rate: Annotated[float | None, *Q("rate", 'a rate, e.g. "1 kHz"', gt=0.0)]
    tach: Literal["ideal", "simple", "pulse"] | None = None
    tach_rate: Annotated[float | None, *Q("rate", 'a rate, e.g. "360 Hz"', gt=0.0)]
    tach_pulses_per_rev: Annotated[float | None, *N("pulses per revolution, e.g. 1024", gt=0.0)]
    tach_fractional: StrictBool | None = None
    torque_sensor_bandwidth: Annotated[
        float | None, *Q("rate", 'a rate, e.g. "2000 rad/s"', gt=0.0)
    ]
    adc_bits: Annotated[StrictInt | None, Field(default=None, ge=2, le=32)]
    adc_full_scale: Annotated[
        float | None, *N("per-unit torque at the A/D full scale, e.g. 2.0", gt=0.0)
    ]
    adc_noise: Annotated[float | None, *N("per-unit rms noise, e.g. 0.001", ge=0.0)]
    spike_rate: Annotated[float | None, *N("noise spikes per second, e.g. 2", ge=0.0)]
    spike_amplitude: Annotated[float | None, *N("per-unit spike height, e.g. 0.5", ge=0.0)]
    dropout_rate: Annotated[float | None, *N("dropouts per second, e.g. 1", ge=0.0)]
    seed: Annotated[StrictInt | None, Field(default=None, ge=0)]
    torque_limit: Annotated[float | None, *N("per-unit torque limit > 0, e.g. 2.0", gt=0.0)]
    rate_limit: Annotated[
        float | None, *N("torque rate-of-rise limit in pu/s > 0, e.g. 80", gt=0.0)
    ]
    rate_limit_mode: Literal["in_loop", "reference"] | None = None
    torque_regulator_order: Annotated[StrictInt | None, Field(default=None, ge=1, le=2)]
    backlash: Annotated[tuple[float, ...] | None, BeforeValidator(_angles), Field(default=None)]
    ripple: list[RippleEntry] | None = None
    scenario: list[ScenarioEntry] | None = None


_HZ = 1.0 / (2.0 * math.pi)


def _settings(sec: SimulationSection) -> SimSettings:
    values: dict[str, Any] = {}
    given = sec.model_fields_set
    for key in (
        "tach",
        "tach_pulses_per_rev",
        "tach_fractional",
        "torque_sensor_bandwidth",
        "adc_bits",
        "adc_full_scale",
        "adc_noise",
        "spike_rate",
        "spike_amplitude",
        "dropout_rate",
        "seed",
        "torque_limit",
        "rate_limit",
        "rate_limit_mode",
        "torque_regulator_order",
        "backlash",
    ):
        if key in given and getattr(sec, key) is not None:
            values[key] = getattr(sec, key)
    for key in ("plant_rate", "speed_regulator_rate", "log_rate", "tach_rate"):
        if key in given and getattr(sec, key) is not None:
            values[f"{key}_hz"] = getattr(sec, key) * _HZ
    if sec.ripple:
        values["ripple"] = tuple(Ripple(*_present(r.harmonic, r.amplitude)) for r in sec.ripple)
    scenarios = []
    log_rate = values.get("log_rate_hz", SimSettings.log_rate_hz)
    for entry in sec.scenario or ():
        kw = {
            k: getattr(entry, k)
            for k in entry.model_fields_set
            if getattr(entry, k) is not None and k != "description"
        }
        if entry.description:
            kw["description"] = entry.description
        if kw.get("excitation") == "prbs":
            sc = Scenario(**kw)
            kw["duration"] = prbs_duration(sc.prbs_bits, sc.prbs_divider, sc.prbs_periods, log_rate)
        scenarios.append(Scenario(**kw))
    values["scenarios"] = tuple(scenarios)
    return SimSettings(**values)


_PRBS_KEYS = ("prbs_bits", "prbs_divider", "prbs_amplitude", "prbs_periods")


def _check_prbs(problems: _Problems, i: int, entry: ScenarioEntry) -> None:
    """A PRBS scenario's duration follows from its PRBS; PRBS keys need the excitation."""
    where = f"[simulation] scenario[{i + 1}]"
    given = [k for k in _PRBS_KEYS if getattr(entry, k) is not None]
    if entry.excitation != "prbs":
        for key in given:
            problems.add(
                f"{where}.{key}",
                'is a PRBS setting: add excitation = "prbs" to the scenario, or remove it',
                getattr(entry, key),
            )
        return
    if entry.duration is not None:
        problems.add(
            f"{where}.duration",
            "follows from the PRBS (prbs_periods x (2^prbs_bits - 1) x prbs_divider samples of "
            "[simulation] log_rate): remove it, or change prbs_periods",
            f"{entry.duration:g} s",
        )


def parse_simulation(problems: _Problems, sec: SimulationSection) -> SimSettings:
    """Settings from the validated ``[simulation]`` section; cross-field problems are recorded."""
    for i, entry in enumerate(sec.scenario or ()):
        _check_prbs(problems, i, entry)
    for i, ripple in enumerate(sec.ripple or ()):
        for key in ("harmonic", "amplitude"):
            if getattr(ripple, key) is None:
                problems.add(
                    f"[simulation] ripple[{i + 1}].{key}",
                    "is required: give each [[simulation.ripple]] its harmonic and amplitude "
                    "(e.g. harmonic = 6, amplitude = 0.02)",
                    None,
                )
    if any(r.harmonic is None or r.amplitude is None for r in sec.ripple or ()):
        return SimSettings()
    names = [s.name for s in sec.scenario or ()]
    for i, name in enumerate(names):
        if name in names[:i]:
            problems.add(
                f"[simulation] scenario[{i + 1}].name",
                "is used by an earlier scenario: give each [[simulation.scenario]] its own name",
                name,
            )
    settings = _settings(sec)
    for i, sc in enumerate(settings.scenarios):
        if sc.excitation == "prbs" and sc.duration > MAX_DURATION_S:
            problems.add(
                f"[simulation] scenario[{i + 1}].prbs_periods",
                f"{sc.prbs_periods} periods of the PRBS last {sc.duration:.6g} s, over the "
                f"{MAX_DURATION_S:g} s a scenario may run: give fewer periods or bits",
                sc.prbs_periods,
            )
    rate = settings.plant_rate_hz
    for key, hz in (
        ("speed_regulator_rate", settings.speed_regulator_rate_hz),
        ("log_rate", settings.log_rate_hz),
        ("tach_rate", settings.tach_rate_hz),
    ):
        if hz is None:
            continue
        if hz > rate * (1.0 + 1e-9):
            problems.add(
                f"[simulation] {key}",
                f"is above the plant rate {rate:.9g} Hz: the plant integrates every other rate's "
                "steps; lower it, or raise [simulation] plant_rate (at most 1 MHz)",
                f"{hz:.9g} Hz",
            )
            continue
        ratio = rate / hz
        if abs(ratio - round(ratio)) > 1e-6 * ratio or round(ratio) < 1:
            problems.add(
                f"[simulation] {key}",
                f"the plant rate {rate:.9g} Hz is not a whole multiple of it ({ratio:.6g}): "
                "choose rates that divide the plant rate (e.g. 18 kHz with 180 Hz and 1 kHz)",
                f"{hz:.9g} Hz",
            )
    return settings
