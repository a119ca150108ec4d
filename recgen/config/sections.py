"""The drive file's schema: one pydantic model per section and per ``[mechanics]`` form.

The models only check each value on its own (type, unit, range); what
several keys say together is checked while converting (:mod:`.mechanics`,
:mod:`.convert`). Docs, the JSON Schema (:mod:`recgen.schema`) and the tests
read the keys from :data:`SECTION_MODELS` and :data:`MECHANICS_FORMS`.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BeforeValidator, Field, StrictBool, StrictInt, StrictStr

from recgen.config.fields import (
    N,
    Q,
    _CName,
    _derate,
    _DriveName,
    _fail,
    _ltr_q,
    _number,
    _period,
    _quantity,
    _Section,
)
from recgen.config.precision import PrecisionSection
from recgen.config.simulation import SimulationSection
from recgen.config.sweep import SweepSection
from recgen.core.chart_defaults import MAX_DRAWS, MAX_VARIANCE, MIN_DRAWS

#: Sections of a drive file, in the order problems are reported.
SECTIONS: tuple[str, ...] = (
    "drive",
    "mechanics",
    "torque_regulator",
    "speed_regulator",
    "rec",
    "notch",
)
SECTIONS += ("simulation",)  # validated by recgen.config.simulation (recgen simulate)
SECTIONS += ("precision",)  # the accuracy/cost dial (recgen.config.precision)
SECTIONS += ("chart",)  # the Monte Carlo control chart (recgen.design.control_chart)
SECTIONS += ("sweep",)  # the time-domain Monte Carlo (recgen.config.sweep, recgen sweep)
#: Longest torque-path delay accepted (s): beyond it no resonance compensator helps.
MAX_DELAY_S = 0.1
#: Longest sample time accepted (s).
MAX_SAMPLE_TIME_S = 0.1


class DriveSection(_Section):
    """``[drive]``: name and per-unit bases."""

    name: Annotated[
        _DriveName | None, Field(default=None, description='a C identifier, "lab_15hp"')
    ]
    description: StrictStr | None = None
    torque_base: Annotated[float | None, *Q("torque", 'a torque, e.g. "6593 lbf*in"', gt=0.0)]
    speed_base: Annotated[float | None, *Q("speed", 'a speed, e.g. "150 rpm"', gt=0.0)]
    pole_pairs: Annotated[StrictInt | None, Field(default=None, ge=1, le=64)]


class PhysicalMechanics(_Section):
    """``[mechanics]`` as physical two-inertia values."""

    motor_inertia: Annotated[
        float | None, *Q("inertia", 'an inertia, e.g. "87.7 lbf*in*s^2"', gt=0.0)
    ]
    load_inertia: Annotated[
        float | None, *Q("inertia", 'an inertia, e.g. "36.9 lbf*in*s^2"', gt=0.0)
    ]
    stiffness: Annotated[
        float | None, *Q("stiffness", 'a stiffness, e.g. "2215800 lbf*in/rad"', gt=0.0)
    ]
    damping: Annotated[float | None, *Q("damping", 'a damping, e.g. "15 lbf*in*s/rad"', ge=0.0)]
    damping_ratio: Annotated[float | None, *N("a damping ratio in [0, 1)", ge=0.0, lt=1.0)]


class PerUnitMechanics(_Section):
    """``[mechanics]`` in per unit."""

    motor_inertia_pu: Annotated[
        float | None,
        BeforeValidator(_number(gt=0.0, seconds=True)),
        Field(default=None, description="per-unit seconds, e.g. 0.209"),
    ]
    load_inertia_pu: Annotated[
        float | None,
        BeforeValidator(_number(gt=0.0, seconds=True)),
        Field(default=None, description="per-unit seconds, e.g. 0.088"),
    ]
    stiffness_pu: Annotated[float | None, *N("per-unit stiffness (1/s), e.g. 5260", gt=0.0)]
    damping_pu: Annotated[float | None, *N("per-unit damping, e.g. 0.036", ge=0.0)]
    damping_ratio: Annotated[float | None, *N("a damping ratio in [0, 1)", ge=0.0, lt=1.0)]


class StatisticsMechanics(_Section):
    """``[mechanics]`` as measured statistics (thesis table 11-2)."""

    resonance: Annotated[float | None, *Q("rate", 'a rate, e.g. "114 rad/s"', gt=0.0)]
    antiresonance: Annotated[float | None, *Q("rate", 'a rate, e.g. "69 rad/s"', gt=0.0)]
    inertia: Annotated[
        float | None,
        BeforeValidator(_number(gt=0.0, seconds=True)),
        Field(default=None, description="total per-unit inertia in seconds, e.g. 0.71"),
    ]
    damping_ratio: Annotated[float | None, *N("a damping ratio in [0, 1)", ge=0.0, lt=1.0)]


class InertiaEntry(_Section):
    """One ``[[mechanics.inertia]]`` table."""

    name: Annotated[_CName | None, Field(default=None, description='a name, e.g. "motor"')]
    inertia: Annotated[float | None, *Q("inertia", 'an inertia, e.g. "87.7 lbf*in*s^2"', gt=0.0)]
    inertia_pu: Annotated[
        float | None,
        BeforeValidator(_number(gt=0.0, seconds=True)),
        Field(default=None, description="per-unit seconds on this shaft's bases"),
    ]
    gear_ratio: Annotated[float | None, *N("motor speed / this inertia's speed, e.g. 0.58", gt=0.0)]
    load_share: Annotated[
        float | None, *N("share of the load torque taken here, in [0, 1]", ge=0.0, le=1.0)
    ]


class SpringEntry(_Section):
    """One ``[[mechanics.spring]]`` table."""

    between: Annotated[
        list[StrictStr] | None,
        Field(default=None, min_length=2, max_length=2, description='two names, ["a", "b"]'),
    ]
    name: _CName | None = None
    stiffness: Annotated[
        float | None, *Q("stiffness", 'a stiffness, e.g. "2215800 lbf*in/rad"', gt=0.0)
    ]
    stiffness_pu: Annotated[float | None, *N("per-unit stiffness (1/s)", gt=0.0)]
    damping: Annotated[float | None, *Q("damping", 'a damping, e.g. "15 lbf*in*s/rad"', ge=0.0)]
    damping_pu: Annotated[float | None, *N("per-unit damping", ge=0.0)]
    sensor: StrictBool = False
    gear_ratio: Annotated[
        float | None, *N("motor speed / the speed of the shaft the stiffness refers to", gt=0.0)
    ]


class MultiMassMechanics(_Section):
    """``[mechanics]`` as inertias and springs (chain or tree)."""

    inertia: Annotated[list[InertiaEntry] | None, Field(default=None, min_length=2)]
    spring: Annotated[list[SpringEntry] | None, Field(default=None, min_length=1)]
    mode: Annotated[StrictInt, Field(ge=1, le=50)] = 1


class TorqueRegulatorSection(_Section):
    """``[torque_regulator]``: lag bandwidth (order 1 or 2), delay and its Pade order."""

    bandwidth: Annotated[float | None, *Q("rate", 'a rate, e.g. "200 rad/s"', gt=0.0)]
    delay: Annotated[float | None, *Q("time", 'a time, e.g. "8 ms"', ge=0.0, le=MAX_DELAY_S)]
    pade_order: Annotated[StrictInt, Field(ge=1, le=3)] = 2
    order: Annotated[StrictInt, Field(ge=1, le=2)] = 1
    damping: Annotated[
        float | None, *N("a damping ratio of the second-order regulator, e.g. 0.7", gt=0.0, le=2.0)
    ]


def _rate_pair(value: Any) -> tuple[float, float]:
    """``other_rates`` entry: [inner, outer] as rates, outer below inner."""
    if not isinstance(value, list) or len(value) != 2:
        raise _fail('expected pairs of rates, e.g. [["10 rad/s", "5 rad/s"]]')
    inner = _quantity("rate", gt=0.0)(value[0])
    outer = _quantity("rate", gt=0.0)(value[1])
    if not outer < inner:
        raise _fail(f"expected outer below inner, got {inner:.6g} and {outer:.6g} rad/s")
    return inner, outer


class SpeedRegulatorSection(_Section):
    """``[speed_regulator]``: conventional (inner, outer) or work_torque (closed_loop)."""

    type: Annotated[
        Literal["conventional", "work_torque"] | None,
        Field(default=None, description='"conventional" or "work_torque"'),
    ]
    inner: Annotated[float | None, *Q("rate", 'a rate, e.g. "20 rad/s"', gt=0.0)]
    outer: Annotated[float | None, *Q("rate", 'a rate, e.g. "10 rad/s"', gt=0.0)]
    closed_loop: Annotated[float | None, *Q("rate", 'a rate, e.g. "10 rad/s"', gt=0.0)]
    feedforward: Annotated[float | None, *Q("rate", 'a rate, e.g. "40 rad/s"', gt=0.0)]
    other_rates: list[Annotated[tuple[float, float], BeforeValidator(_rate_pair)]] = Field(
        default_factory=list
    )
    sample_time: Annotated[
        float | None,
        BeforeValidator(_period(gt=0.0, le=MAX_SAMPLE_TIME_S)),
        Field(default=None, description='a sample time or rate, e.g. "1 ms" or "180 Hz"'),
    ]


class RecSection(_Section):
    """``[rec]``: resonance compensator design and implementation."""

    sample_time: Annotated[
        float | None, *Q("time", 'a time, e.g. "1 ms"', gt=0.0, le=MAX_SAMPLE_TIME_S)
    ]
    target_damping: Annotated[
        float | None, *N("a damping ratio in (0, 1), e.g. 0.25", gt=0.0, lt=1.0)
    ]
    ltr_q: Annotated[Any, BeforeValidator(_ltr_q)] = None
    dynamics: Literal["estimator", "compensator"] | None = None
    output_gain: Annotated[float | None, *N("a gain > 0, e.g. 0.55", gt=0.0)]
    dc_block: Annotated[float | None, *Q("rate", 'a rate, e.g. "100 rad/s"', gt=0.0)]
    output_clamp: Annotated[float | None, *N("per-unit torque > 0, e.g. 0.67", gt=0.0)]
    input_full_scale: Annotated[float | None, *N("per-unit torque > 0, e.g. 2.0", gt=0.0)]
    output_full_scale: Annotated[float | None, *N("per-unit torque > 0, e.g. 1.0", gt=0.0)]
    derate_inner: Annotated[Any, BeforeValidator(_derate)] = None
    prewarp: Literal["resonance", "none"] | None = None
    sensor_bandwidth: Annotated[float | None, *Q("rate", 'a rate, e.g. "2000 rad/s"', gt=0.0)]
    damping_floor: Annotated[
        float | None, *N("a damping ratio in (0, 1), e.g. 0.2", gt=0.0, lt=1.0)
    ]
    design: Literal["continuous", "discrete"] | None = None
    computation_delay: Annotated[
        float | None,
        *Q(
            "time", 'a time of at most one sample_time, e.g. "0.2 ms"', ge=0.0, le=MAX_SAMPLE_TIME_S
        ),
    ]
    design_delay: Annotated[float | None, *Q("time", 'a time, e.g. "8 ms"', gt=0.0, le=MAX_DELAY_S)]


class NotchSection(_Section):
    """``[notch]``: biquad notch or first-order lag filter."""

    kind: Literal["notch", "lag"] = "notch"
    frequency: Annotated[float | None, *Q("rate", 'a rate, e.g. "285 rad/s"', gt=0.0)]
    preset: Literal["hard", "soft"] | None = None
    numerator_damping: Annotated[
        float | None, *N("a damping ratio in [0, 1), e.g. 0.0", ge=0.0, lt=1.0)
    ]
    denominator_damping: Annotated[
        float | None, *N("a damping ratio in (0, 1), e.g. 0.2", gt=0.0, lt=1.0)
    ]
    lag_frequency: Annotated[float | None, *Q("rate", 'a rate, e.g. "60 rad/s"', gt=0.0)]
    sample_time: Annotated[
        float | None, *Q("time", 'a time, e.g. "1 ms"', gt=0.0, le=MAX_SAMPLE_TIME_S)
    ]
    prewarp: Literal["notch", "none"] | None = None
    input_full_scale: Annotated[float | None, *N("per-unit > 0, e.g. 2.0", gt=0.0)]
    output_full_scale: Annotated[float | None, *N("per-unit > 0, e.g. 2.0", gt=0.0)]
    output_clamp: Annotated[float | None, *N("per-unit > 0, e.g. 1.0", gt=0.0)]


class ChartSection(_Section):
    """``[chart]``: the Monte Carlo control chart of ``recgen design`` (thesis ch. 17)."""

    draws: Annotated[
        StrictInt | None,
        Field(default=None, ge=MIN_DRAWS, le=MAX_DRAWS, description="draws, e.g. 500"),
    ]
    seed: Annotated[
        StrictInt | None,
        Field(default=None, ge=0, le=2**63 - 1, description="seed of the draws, e.g. 2001"),
    ]
    variance: Annotated[
        float | None,
        *N(
            f"relative variance of each drawn parameter in (0, {MAX_VARIANCE:g}], e.g. 0.01",
            gt=0.0,
            le=MAX_VARIANCE,
        ),
    ]
    max_unstable: Annotated[
        float | None,
        *N(
            "largest unstable share of a compensated loop's draws in [0, 1), e.g. 0.01",
            ge=0.0,
            lt=1.0,
        ),
    ]


#: The pydantic model of each [mechanics] form (docs and tests read the keys from here).
MECHANICS_FORMS: dict[str, type[_Section]] = {
    "multi-mass": MultiMassMechanics,
    "per-unit": PerUnitMechanics,
    "statistics": StatisticsMechanics,
    "physical": PhysicalMechanics,
}
#: The pydantic model of each section other than [mechanics].
SECTION_MODELS: dict[str, type[_Section]] = {
    "drive": DriveSection,
    "torque_regulator": TorqueRegulatorSection,
    "speed_regulator": SpeedRegulatorSection,
    "rec": RecSection,
    "notch": NotchSection,
    "simulation": SimulationSection,  # [simulation]: recgen simulate
    "precision": PrecisionSection,  # [precision]: recgen.fixedpoint.dial
    "chart": ChartSection,  # [chart]: recgen.design.control_chart
    "sweep": SweepSection,  # [sweep]: recgen sweep
}
#: The sections every drive file must have.
REQUIRED_SECTIONS = ("drive", "mechanics", "torque_regulator", "speed_regulator")
#: What a missing required section needs (the bundled examples show every field).
_SECTION_HINTS = {
    "drive": 'e.g. name = "lab_15hp", torque_base = "6593 lbf*in", speed_base = "150 rpm"',
    "mechanics": "e.g. motor_inertia, load_inertia, stiffness and damping with units",
    "torque_regulator": 'e.g. bandwidth = "200 rad/s", delay = "8 ms"',
    "speed_regulator": 'e.g. type = "conventional", inner = "20 rad/s", outer = "10 rad/s"',
}
