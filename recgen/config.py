"""Read a drive's TOML file, validate it, and convert it once to per unit.

A drive file has the sections ``[drive]``, ``[mechanics]``,
``[torque_regulator]``, ``[speed_regulator]`` and, optionally, ``[rec]`` and
``[notch]``. Quantities are strings with units (see :mod:`recgen.units`);
per-unit and dimensionless values are plain numbers. Every problem found is
reported at once, one line each, as ``<file>: [section] key: what was
expected``, in one :class:`recgen.errors.InputError` (exit status 2).

``[mechanics]`` takes one of four forms, told apart by its keys:

* physical two-inertia: ``motor_inertia``, ``load_inertia`` (``"lbf*in*s^2"``,
  ``"kg*m^2"``, or WK^2 ``"lb*ft^2"``), ``stiffness`` (torque per radian),
  optional ``damping`` (torque per rad/s) or ``damping_ratio``; needs
  ``[drive] torque_base`` and ``speed_base``;
* per unit: ``motor_inertia_pu``, ``load_inertia_pu`` (seconds: a number or
  ``"0.21 s"``), ``stiffness_pu`` (1/s), optional ``damping_pu`` or
  ``damping_ratio``; bases optional;
* statistics, as a site measures them: ``resonance``, ``antiresonance``
  (rates), ``inertia`` (total, per-unit seconds), optional ``damping_ratio``;
  bases optional;
* multi-mass: ``[[mechanics.inertia]]`` tables (``name``, ``inertia`` or
  ``inertia_pu``, ``gear_ratio`` = motor speed / this inertia's speed,
  ``load_share``) and ``[[mechanics.spring]]`` tables (``between = ["a",
  "b"]``, ``stiffness`` or ``stiffness_pu``, optional ``damping`` or
  ``damping_pu``, ``sensor = true`` on the one shaft with the torque sensor,
  ``gear_ratio`` when the spring joins shafts at different speeds), a chain or
  a tree, plus an optional ``mode`` (which motor-visible mode the equivalent
  two-inertia model matches, 1 = first). The first inertia is the motor.
  Each shaft is put in per unit on its own bases (``w_b/GR``, ``T_b GR``),
  i.e. reflected to the motor by ``1/GR^2``; ``Drive.mechanics`` is then the
  equivalent two-inertia model of :func:`recgen.models.multimass.equivalent_two_inertia`.

Assumed when absent: ``[rec]`` takes the :class:`recgen.drive.RecSpec`
defaults; a missing ``[notch]`` is ``preset = "hard"``; a preset notch sits at
0.975 x the resonance (under-estimate, as the thesis advises: 285 rad/s
against the lab's 292) unless ``frequency`` is given.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    StrictBool,
    StrictInt,
    StrictStr,
    ValidationError,
    ValidationInfo,
    field_validator,
)
from pydantic_core import PydanticCustomError

from recgen.drive import (
    Drive,
    MultiMass,
    NotchSpec,
    RecSpec,
    SpeedRegulator,
    Spring,
    TorqueRegulator,
    TwoInertia,
)
from recgen.errors import InputError
from recgen.limits import check_derived, check_range
from recgen.names import MAX_NAME_LENGTH, ROLES, c_identifier_problem, check_c_identifier
from recgen.units import QuantityError, convert, parse_number

__all__ = [
    "load_config",
    "parse_config",
    "check_c_identifier",
    "c_identifier_problem",
    "drive_name_problem",
    "SECTIONS",
    "MAX_DELAY_S",
    "MAX_SAMPLE_TIME_S",
    "PRESET_FREQUENCY_FACTOR",
    "NOTCH_PRESETS",
    "MAX_NAME_LENGTH",
    "MAX_CONFIG_BYTES",
    "SECTION_MODELS",
    "MECHANICS_FORMS",
    "mechanics_form",
]

#: Sections of a drive file, in the order problems are reported.
SECTIONS = ("drive", "mechanics", "torque_regulator", "speed_regulator", "rec", "notch")
SECTIONS += ("simulation",)  # validated by recgen.simulate.config (recgen simulate)
#: Longest torque-path delay accepted (s): beyond it no resonance compensator helps.
MAX_DELAY_S = 0.1
#: Longest sample time accepted (s).
MAX_SAMPLE_TIME_S = 0.1
#: A preset notch sits this far below the resonance (thesis: under-estimate w).
PRESET_FREQUENCY_FACTOR = 0.975
#: Notch presets (thesis 4.2): (numerator damping zn, denominator damping z0).
NOTCH_PRESETS = {"hard": (0.0, 0.2), "soft": (0.15, 0.45)}
#: Largest drive file read (the bundled ones are a few kB).
MAX_CONFIG_BYTES = 1_000_000
#: Longest line read (tomllib takes seconds for a dotted key thousands of parts deep).
MAX_LINE_LENGTH = 2000
#: Load shares must add up to one within this.
_SHARE_TOLERANCE = 1e-6

# --------------------------------------------------------------------------- field types


def _fail(message: str) -> PydanticCustomError:
    """A pydantic error whose text is exactly ``message``."""
    return PydanticCustomError("recgen", "{message}", {"message": message})


def _fmt(value: float, unit: str) -> str:
    """A value for a message: 6 significant digits and its SI unit."""
    return f"{value:.6g} {unit}".strip()


def _range_check(
    value: float,
    unit: str,
    gt: float | None,
    ge: float | None,
    lt: float | None,
    le: float | None,
) -> None:
    """Raise a pydantic error when ``value`` is outside the given bounds."""
    got = _fmt(value, unit)
    if gt == 0.0 and not value > 0.0:
        raise _fail(f"expected a positive value, got {got}")
    if gt is not None and not value > gt:
        raise _fail(f"expected a value above {_fmt(gt, unit)}, got {got}")
    if ge is not None and not value >= ge:
        raise _fail(f"expected a value of at least {_fmt(ge, unit)}, got {got}")
    if lt is not None and not value < lt:
        raise _fail(f"expected a value below {_fmt(lt, unit)}, got {got}")
    if le is not None and not value <= le:
        raise _fail(f"expected a value of at most {_fmt(le, unit)}, got {got}")


_SI_UNIT = {
    "inertia": "kg*m^2",
    "wk2": "kg*m^2",
    "torque": "N*m",
    "speed": "rad/s",
    "rate": "rad/s",
    "time": "s",
    "stiffness": "N*m/rad",
    "damping": "N*m*s/rad",
}


def _quantity(kind: str, *, gt=None, ge=None, lt=None, le=None) -> Callable[[Any], float]:
    """A before-validator: text with units -> SI float of ``kind``, range-checked."""

    def validate(value: Any) -> float:
        try:
            si = convert(value, kind)
        except QuantityError as exc:
            raise _fail(str(exc)) from None
        _range_check(si, _SI_UNIT[kind], gt, ge, lt, le)
        return si

    return validate


def _number(*, gt=None, ge=None, lt=None, le=None, seconds=False) -> Callable[[Any], float]:
    """A before-validator: a plain (per-unit) number, or seconds, range-checked."""

    def validate(value: Any) -> float:
        try:
            number = parse_number(value, "s" if seconds else "")
        except QuantityError as exc:
            raise _fail(str(exc)) from None
        _range_check(number, "s" if seconds else "", gt, ge, lt, le)
        return number

    return validate


def Q(kind: str, description: str, **bounds: float) -> Any:
    """An optional quantity field of ``kind`` (see :data:`recgen.units.KINDS`)."""
    return Annotated[
        float | None,
        BeforeValidator(_quantity(kind, **bounds)),
        Field(default=None, description=description),
    ]


def N(description: str, **bounds: Any) -> Any:
    """An optional plain-number field."""
    return Annotated[
        float | None,
        BeforeValidator(_number(**bounds)),
        Field(default=None, description=description),
    ]


def _ltr_q(value: Any) -> float | None:
    """``ltr_q``: a number > 0, or "auto" (None: the design chooses)."""
    if value == "auto":
        return None
    if isinstance(value, str):
        raise _fail('expected a number > 0 or "auto"')
    return _number(gt=0.0)(value)


def _derate(value: Any) -> str | float:
    """``derate_inner``: "auto" or a factor in (0, 1]."""
    if value == "auto":
        return "auto"
    if isinstance(value, str):
        raise _fail('expected "auto" or a factor in (0, 1]')
    return _number(gt=0.0, le=1.0)(value)


def _name(value: Any) -> str:
    """A C identifier (drive and shaft names)."""
    problem = c_identifier_problem(value)
    if problem is not None:
        raise _fail(problem)
    return value


_CName = Annotated[StrictStr, BeforeValidator(_name)]


def drive_name_problem(name: object) -> str | None:
    """Say why ``name`` cannot be a drive name, or None: it prefixes every generated symbol.

    Beyond :func:`c_identifier_problem`, the names derived from it must be
    valid too: ``<name>_<role>`` (``lab_15hp_notch``, at most
    :data:`MAX_NAME_LENGTH` characters, no ``__``) and the upper-case
    macros (``LAB_15HP_REC_H``, reserved when they start with ``_``).
    """
    problem = c_identifier_problem(name, letter_first=True)
    if problem is not None:
        return problem
    assert isinstance(name, str)
    longest = max(len(role) for role in ROLES) + 1
    if len(name) + longest > MAX_NAME_LENGTH:
        return (
            f"expected at most {MAX_NAME_LENGTH - longest} characters (the C prefix "
            f"{name}_{max(ROLES, key=len)} must fit in {MAX_NAME_LENGTH}), got {len(name)}"
        )
    if name.startswith("_"):
        return (
            f"must start with a letter: the generated macros ({name.upper()}_REC_H ...) "
            "would start with '_' and a capital, reserved in C"
        )
    if name.endswith("_"):
        return f"must not end with '_': the C prefix {name}_rec would hold '__', reserved in C"
    for role in ROLES:
        if c_identifier_problem(f"{name}_{role}") is not None:
            return f"makes the C prefix {name}_{role}, which is not a valid C identifier"
    return None


def _drive_name(value: Any) -> str:
    """A drive name (C prefix of every generated symbol)."""
    problem = drive_name_problem(value)
    if problem is not None:
        raise _fail(problem)
    return value


_DriveName = Annotated[StrictStr, BeforeValidator(_drive_name)]


class _Section(BaseModel):
    """Common settings: unknown keys are errors, values are frozen."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    @field_validator("*", mode="after")
    @classmethod
    def _in_range(cls, value: Any, info: ValidationInfo) -> Any:
        """Every value inside its physical range (:mod:`recgen.limits`)."""
        return check_range(cls.__name__, info.field_name or "", value)


# --------------------------------------------------------------------------- sections


class DriveSection(_Section):
    """``[drive]``: name and per-unit bases."""

    name: Annotated[
        _DriveName | None, Field(default=None, description='a C identifier, "lab_15hp"')
    ]
    description: StrictStr | None = None
    torque_base: Q("torque", 'a torque, e.g. "6593 lbf*in"', gt=0.0)
    speed_base: Q("speed", 'a speed, e.g. "150 rpm"', gt=0.0)
    pole_pairs: Annotated[StrictInt | None, Field(default=None, ge=1, le=64)]


class PhysicalMechanics(_Section):
    """``[mechanics]`` as physical two-inertia values."""

    motor_inertia: Q("inertia", 'an inertia, e.g. "87.7 lbf*in*s^2"', gt=0.0)
    load_inertia: Q("inertia", 'an inertia, e.g. "36.9 lbf*in*s^2"', gt=0.0)
    stiffness: Q("stiffness", 'a stiffness, e.g. "2215800 lbf*in/rad"', gt=0.0)
    damping: Q("damping", 'a damping, e.g. "15 lbf*in*s/rad"', ge=0.0)
    damping_ratio: N("a damping ratio in [0, 1)", ge=0.0, lt=1.0)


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
    stiffness_pu: N("per-unit stiffness (1/s), e.g. 5260", gt=0.0)
    damping_pu: N("per-unit damping, e.g. 0.036", ge=0.0)
    damping_ratio: N("a damping ratio in [0, 1)", ge=0.0, lt=1.0)


class StatisticsMechanics(_Section):
    """``[mechanics]`` as measured statistics (thesis table 11-2)."""

    resonance: Q("rate", 'a rate, e.g. "114 rad/s"', gt=0.0)
    antiresonance: Q("rate", 'a rate, e.g. "69 rad/s"', gt=0.0)
    inertia: Annotated[
        float | None,
        BeforeValidator(_number(gt=0.0, seconds=True)),
        Field(default=None, description="total per-unit inertia in seconds, e.g. 0.71"),
    ]
    damping_ratio: N("a damping ratio in [0, 1)", ge=0.0, lt=1.0)


class InertiaEntry(_Section):
    """One ``[[mechanics.inertia]]`` table."""

    name: Annotated[_CName | None, Field(default=None, description='a name, e.g. "motor"')]
    inertia: Q("inertia", 'an inertia, e.g. "87.7 lbf*in*s^2"', gt=0.0)
    inertia_pu: Annotated[
        float | None,
        BeforeValidator(_number(gt=0.0, seconds=True)),
        Field(default=None, description="per-unit seconds on this shaft's bases"),
    ]
    gear_ratio: N("motor speed / this inertia's speed, e.g. 0.58", gt=0.0)
    load_share: N("share of the load torque taken here, in [0, 1]", ge=0.0, le=1.0)


class SpringEntry(_Section):
    """One ``[[mechanics.spring]]`` table."""

    between: Annotated[
        list[StrictStr] | None,
        Field(default=None, min_length=2, max_length=2, description='two names, ["a", "b"]'),
    ]
    name: _CName | None = None
    stiffness: Q("stiffness", 'a stiffness, e.g. "2215800 lbf*in/rad"', gt=0.0)
    stiffness_pu: N("per-unit stiffness (1/s)", gt=0.0)
    damping: Q("damping", 'a damping, e.g. "15 lbf*in*s/rad"', ge=0.0)
    damping_pu: N("per-unit damping", ge=0.0)
    sensor: StrictBool = False
    gear_ratio: N("motor speed / the speed of the shaft the stiffness refers to", gt=0.0)


class MultiMassMechanics(_Section):
    """``[mechanics]`` as inertias and springs (chain or tree)."""

    inertia: Annotated[list[InertiaEntry] | None, Field(default=None, min_length=2)]
    spring: Annotated[list[SpringEntry] | None, Field(default=None, min_length=1)]
    mode: Annotated[StrictInt, Field(ge=1, le=50)] = 1


class TorqueRegulatorSection(_Section):
    """``[torque_regulator]``: lag bandwidth, delay and its Pade order."""

    bandwidth: Q("rate", 'a rate, e.g. "200 rad/s"', gt=0.0)
    delay: Q("time", 'a time, e.g. "8 ms"', ge=0.0, le=MAX_DELAY_S)
    pade_order: Annotated[StrictInt, Field(ge=1, le=3)] = 2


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
    inner: Q("rate", 'a rate, e.g. "20 rad/s"', gt=0.0)
    outer: Q("rate", 'a rate, e.g. "10 rad/s"', gt=0.0)
    closed_loop: Q("rate", 'a rate, e.g. "10 rad/s"', gt=0.0)
    feedforward: Q("rate", 'a rate, e.g. "40 rad/s"', gt=0.0)
    other_rates: list[Annotated[tuple[float, float], BeforeValidator(_rate_pair)]] = Field(
        default_factory=list
    )


class RecSection(_Section):
    """``[rec]``: resonance compensator design and implementation."""

    sample_time: Q("time", 'a time, e.g. "1 ms"', gt=0.0, le=MAX_SAMPLE_TIME_S)
    target_damping: N("a damping ratio in (0, 1), e.g. 0.25", gt=0.0, lt=1.0)
    ltr_q: Annotated[Any, BeforeValidator(_ltr_q)] = None
    dynamics: Literal["estimator", "compensator"] | None = None
    output_gain: N("a gain > 0, e.g. 0.55", gt=0.0)
    dc_block: Q("rate", 'a rate, e.g. "100 rad/s"', gt=0.0)
    output_clamp: N("per-unit torque > 0, e.g. 0.67", gt=0.0)
    input_full_scale: N("per-unit torque > 0, e.g. 2.0", gt=0.0)
    output_full_scale: N("per-unit torque > 0, e.g. 1.0", gt=0.0)
    derate_inner: Annotated[Any, BeforeValidator(_derate)] = None
    prewarp: Literal["resonance", "none"] | None = None
    sensor_bandwidth: Q("rate", 'a rate, e.g. "2000 rad/s"', gt=0.0)
    damping_floor: N("a damping ratio in (0, 1), e.g. 0.2", gt=0.0, lt=1.0)


class NotchSection(_Section):
    """``[notch]``: biquad notch or first-order lag filter."""

    kind: Literal["notch", "lag"] = "notch"
    frequency: Q("rate", 'a rate, e.g. "285 rad/s"', gt=0.0)
    preset: Literal["hard", "soft"] | None = None
    numerator_damping: N("a damping ratio in [0, 1), e.g. 0.0", ge=0.0, lt=1.0)
    denominator_damping: N("a damping ratio in (0, 1), e.g. 0.2", gt=0.0, lt=1.0)
    lag_frequency: Q("rate", 'a rate, e.g. "60 rad/s"', gt=0.0)
    sample_time: Q("time", 'a time, e.g. "1 ms"', gt=0.0, le=MAX_SAMPLE_TIME_S)
    prewarp: Literal["notch", "none"] | None = None
    input_full_scale: N("per-unit > 0, e.g. 2.0", gt=0.0)
    output_full_scale: N("per-unit > 0, e.g. 2.0", gt=0.0)
    output_clamp: N("per-unit > 0, e.g. 1.0", gt=0.0)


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
}
_REQUIRED_SECTIONS = ("drive", "mechanics", "torque_regulator", "speed_regulator")
#: What a missing required section needs (the bundled examples show every field).
_SECTION_HINTS = {
    "drive": 'e.g. name = "lab_15hp", torque_base = "6593 lbf*in", speed_base = "150 rpm"',
    "mechanics": "e.g. motor_inertia, load_inertia, stiffness and damping with units",
    "torque_regulator": 'e.g. bandwidth = "200 rad/s", delay = "8 ms"',
    "speed_regulator": 'e.g. type = "conventional", inner = "20 rad/s", outer = "10 rad/s"',
}


# --------------------------------------------------------------------------- problems


class _Problems:
    """Collects every problem of one file; raises them as one InputError."""

    def __init__(self, label: str) -> None:
        self.label = label
        self.lines: list[str] = []

    def add(self, where: str, message: str, value: Any = None) -> None:
        """Record ``<file>: <where> = <value>: <message>``."""
        shown = "" if value is None else f" = {_show(value)}"
        self.lines.append(f"{self.label}: {where}{shown}: {message}")

    def _order(self, line: str) -> int:
        """Report problems in section order (unknown sections last)."""
        section = re.split(r"[\].]", line[len(self.label) + 2 :].lstrip("["), maxsplit=1)[0]
        return SECTIONS.index(section) if section in SECTIONS else len(SECTIONS)

    def raise_if_any(self) -> None:
        """Raise the collected problems as one InputError (one line each)."""
        if not self.lines:
            return
        if len(self.lines) == 1:
            raise InputError(self.lines[0])
        lines = sorted(self.lines, key=self._order)
        head = f"{len(lines)} problems in {self.label}:"
        raise InputError("\n  ".join([head, *lines]))


def _show(value: Any) -> str:
    """A config value as the user wrote it."""
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, dict):
        return "{...}"
    if isinstance(value, list):
        return "[" + ", ".join(_show(v) for v in value) + "]"
    if isinstance(value, int) and abs(value) >= 10**20:  # a 400-digit integer: say so
        return f"{str(value)[:12]}... ({len(str(abs(value)))} digits)"
    return repr(value)


def _where(section: str, loc: tuple[Any, ...]) -> str:
    """``[section] key`` for a pydantic location; tables of arrays get a number."""
    if section == "mechanics" and len(loc) >= 2 and isinstance(loc[1], int):
        rest = ".".join(str(p) for p in loc[2:])
        return f"[[{section}.{loc[0]}]] #{loc[1] + 1}" + (f" {rest}" if rest else "")
    return f"[{section}] " + "".join(
        f"[{p + 1}]" if isinstance(p, int) else (f".{p}" if i else str(p))
        for i, p in enumerate(loc)
    )


def _model_at(model: type[BaseModel], loc: tuple[Any, ...]) -> type[BaseModel]:
    """The (nested) model that owns the last key of ``loc``."""
    current = model
    for part in loc[:-1]:
        if isinstance(part, int):
            continue
        field = current.model_fields.get(str(part))
        if field is None:
            break
        nested = _nested_model(field.annotation)
        if nested is None:
            break
        current = nested
    return current


def _nested_model(annotation: Any) -> type[BaseModel] | None:
    """The BaseModel inside ``list[Model] | None`` and the like."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in getattr(annotation, "__args__", ()) or ():
        found = _nested_model(arg)
        if found is not None:
            return found
    return None


def _suggest(key: str, known: list[str]) -> str:
    """``did you mean 'x'?`` or the list of known keys."""
    close = difflib.get_close_matches(key, known, n=1, cutoff=0.6)
    if close:
        return f"unknown key; did you mean '{close[0]}'?"
    return "unknown key; expected one of " + ", ".join(known)


def _validate(
    problems: _Problems,
    section: str,
    model: type[_Section],
    data: dict[str, Any],
    foreign: dict[str, str] | None = None,
) -> _Section | None:
    """Validate one section; record pydantic's errors readably; None if any."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        for err in exc.errors(include_url=False):
            loc = tuple(err["loc"])
            where = _where(section, loc)
            kind = err["type"]
            if kind == "extra_forbidden":
                key = str(loc[-1])
                if foreign and len(loc) == 1 and key in foreign:
                    message = foreign[key]
                else:
                    owner = _model_at(model, loc)
                    message = _suggest(key, list(owner.model_fields))
                problems.add(where, message)
                continue
            if kind == "missing":
                owner = _model_at(model, loc)
                field = owner.model_fields.get(str(loc[-1]))
                desc = field.description if field is not None and field.description else ""
                problems.add(where, f"missing: expected {desc}".rstrip(": "))
                continue
            message = err["msg"]
            ctx = err.get("ctx") or {}
            if kind in ("too_short", "too_long"):
                bound = ctx.get("min_length") if kind == "too_short" else ctx.get("max_length")
                word = "at least" if kind == "too_short" else "at most"
                message = f"expected {word} {bound} items, got {ctx.get('actual_length')}"
            elif kind in ("model_type", "dict_type", "model_attributes_type"):
                message = "expected a table (key = value lines under a [[...]] header)"
            elif kind == "literal_error":
                message = message.replace("Input should be", "expected")
            elif kind.startswith(("greater", "less")):
                message = message.replace("Input should be", "expected a value")
            elif kind.startswith(("int_", "bool_", "string_", "list_", "too_", "model_")):
                message = message.replace("Input should be", "expected")
            problems.add(where, message, err.get("input"))
        return None


def _require(problems: _Problems, section: str, values: _Section, keys: tuple[str, ...]) -> bool:
    """Record each of ``keys`` that is None as missing; True when all are present."""
    ok = True
    for key in keys:
        if getattr(values, key) is None:
            desc = type(values).model_fields[key].description or ""
            problems.add(f"[{section}] {key}", f"missing: expected {desc}".rstrip(": "))
            ok = False
    return ok


# --------------------------------------------------------------------------- mechanics


def mechanics_form(raw: dict[str, Any]) -> str:
    """Which form a ``[mechanics]`` table is in, from its keys (physical by default)."""
    if "spring" in raw or isinstance(raw.get("inertia"), list):
        return "multi-mass"
    best, best_count = "physical", 0
    for form in ("physical", "per-unit", "statistics"):
        count = sum(
            1 for key in MECHANICS_FORMS[form].model_fields if key in raw and key != "damping_ratio"
        )
        if count > best_count:
            best, best_count = form, count
    return best


def _foreign_keys(form: str) -> dict[str, str]:
    """Messages for keys that belong to another mechanics form than ``form``."""
    own = set(MECHANICS_FORMS[form].model_fields)
    messages: dict[str, str] = {}
    for other, model in MECHANICS_FORMS.items():
        if other == form:
            continue
        for key in model.model_fields:
            if key not in own and key not in messages:
                messages[key] = (
                    f"belongs to the {other} form, but this [mechanics] is in the {form} "
                    f"form; give one form only"
                )
    return messages


def _bases(problems: _Problems, drive: DriveSection | None, why: str) -> tuple[float, float] | None:
    """(T_b in N m, w_b in rad/s), recording a problem for each missing base."""
    if drive is None:
        return None
    missing = False
    for key, example in (("torque_base", '"6593 lbf*in"'), ("speed_base", '"150 rpm"')):
        if getattr(drive, key) is None:
            problems.add(f"[drive] {key}", f"missing: {why} needs it (e.g. {example})")
            missing = True
    if missing:
        return None
    return drive.torque_base, drive.speed_base  # type: ignore[return-value]


def _two_inertia(
    problems: _Problems,
    form: str,
    mech: _Section,
    drive: DriveSection | None,
) -> TwoInertia | None:
    """Per-unit two-inertia mechanics from the physical, per-unit or statistics form."""
    if form == "physical":
        assert isinstance(mech, PhysicalMechanics)
        present = _require(
            problems, "mechanics", mech, ("motor_inertia", "load_inertia", "stiffness")
        )
        bases = _bases(problems, drive, "[mechanics] in physical units")
        if not present or bases is None or not _one_damping(problems, mech, "damping"):
            return None
        tb, wb = bases
        j1, j2, k = (wb * v / tb for v in (mech.motor_inertia, mech.load_inertia, mech.stiffness))
        lpu = wb * mech.damping / tb if mech.damping is not None else None
        return _with_damping(j1, j2, k, lpu, mech.damping_ratio)
    if form == "per-unit":
        assert isinstance(mech, PerUnitMechanics)
        keys = ("motor_inertia_pu", "load_inertia_pu", "stiffness_pu")
        if not _require(problems, "mechanics", mech, keys):
            return None
        if not _one_damping(problems, mech, "damping_pu"):
            return None
        return _with_damping(
            mech.motor_inertia_pu, mech.load_inertia_pu, mech.stiffness_pu,
            mech.damping_pu, mech.damping_ratio,
        )  # fmt: skip
    assert isinstance(mech, StatisticsMechanics)
    if not _require(problems, "mechanics", mech, ("resonance", "antiresonance", "inertia")):
        return None
    if not mech.antiresonance < mech.resonance:
        problems.add(
            "[mechanics] antiresonance",
            f"expected a value below the resonance ({mech.resonance:.6g} rad/s), got "
            f"{mech.antiresonance:.6g} rad/s: a two-inertia anti-resonance sqrt(K/J2) is "
            f"always below its resonance",
        )
        return None
    return TwoInertia.from_statistics(
        mech.resonance, mech.antiresonance, mech.inertia, mech.damping_ratio or 0.0
    )


def _one_damping(problems: _Problems, mech: _Section, key: str) -> bool:
    """Refuse both a damping and a damping ratio."""
    if getattr(mech, key) is not None and mech.damping_ratio is not None:
        problems.add(f"[mechanics] {key}", "give either it or damping_ratio, not both")
        return False
    return True


def _with_damping(
    j1: float, j2: float, k: float, lpu: float | None, zeta: float | None
) -> TwoInertia:
    """A TwoInertia with damping L given directly or from zeta = L / (2 sqrt(K Je))."""
    if lpu is None:
        je = j1 * j2 / (j1 + j2)
        lpu = 2.0 * (zeta or 0.0) * math.sqrt(k * je)
    return TwoInertia(j1, j2, k, lpu)


def _multimass(
    problems: _Problems, mech: MultiMassMechanics, drive: DriveSection | None
) -> tuple[MultiMass, TwoInertia] | None:
    """Reflect a multi-mass description to per unit; check it is a tree with one sensor."""
    if not _require(problems, "mechanics", mech, ("inertia", "spring")):
        return None
    entries, springs = mech.inertia or [], mech.spring or []
    start = len(problems.lines)
    names: list[str] = []
    for i, entry in enumerate(entries):
        where = f"[[mechanics.inertia]] #{i + 1}"
        if entry.name is None:
            problems.add(f"{where} name", 'missing: expected a name, e.g. "motor"')
        elif entry.name in names:
            problems.add(f"{where} name", "expected a unique name", entry.name)
        names.append(entry.name or f"#{i + 1}")
        if (entry.inertia is None) == (entry.inertia_pu is None):
            problems.add(f"{where} inertia", "expected exactly one of inertia and inertia_pu")
    if entries and entries[0].gear_ratio not in (None, 1.0):
        problems.add(
            "[[mechanics.inertia]] #1 gear_ratio",
            "expected 1: the first inertia is the motor",
            entries[0].gear_ratio,
        )
    ratios = [e.gear_ratio if e.gear_ratio is not None else 1.0 for e in entries]
    shares = [e.load_share or 0.0 for e in entries]
    if abs(sum(shares) - 1.0) > _SHARE_TOLERANCE:
        problems.add(
            "[[mechanics.inertia]] load_share",
            f"expected shares adding up to 1, got {sum(shares)!r}",
        )
    else:  # within the tolerance: make them sum to 1 exactly, as the model requires
        shares = [share / sum(shares) for share in shares]
    needs_bases = any(e.inertia is not None for e in entries) or any(
        s.stiffness is not None or s.damping is not None for s in springs
    )
    bases = _bases(problems, drive, "[mechanics] in physical units") if needs_bases else None
    index = {n: i for i, n in enumerate(names)}
    parent = list(range(len(names)))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    links: list[tuple[int, int, float]] = []
    sensors = [k for k, s in enumerate(springs) if s.sensor]
    for k, spring in enumerate(springs):
        where = f"[[mechanics.spring]] #{k + 1}"
        if spring.between is None:
            problems.add(f"{where} between", 'missing: expected two names, e.g. ["motor", "hub"]')
            continue
        if (spring.stiffness is None) == (spring.stiffness_pu is None):
            problems.add(f"{where} stiffness", "expected exactly one of stiffness and stiffness_pu")
        if spring.damping is not None and spring.damping_pu is not None:
            problems.add(f"{where} damping", "give either damping or damping_pu, not both")
        unknown = [n for n in spring.between if n not in index]
        if unknown:
            guess = difflib.get_close_matches(unknown[0], names, n=1)
            hint = f"; did you mean '{guess[0]}'?" if guess else f"; inertias are {names}"
            problems.add(
                f"{where} between", f"no inertia named '{unknown[0]}'{hint}", spring.between
            )
            continue
        a, b = index[spring.between[0]], index[spring.between[1]]
        if a == b:
            problems.add(
                f"{where} between", "a spring joins two different inertias", spring.between
            )
            continue
        if root(a) == root(b):
            problems.add(
                f"{where} between",
                "closes a loop: the springs must form a chain or a tree",
                spring.between,
            )
            continue
        parent[root(a)] = root(b)
        if spring.gear_ratio is not None:
            ratio = spring.gear_ratio
        elif abs(ratios[a] - ratios[b]) <= 1e-12 * max(ratios[a], ratios[b]):
            ratio = ratios[a]
        else:
            problems.add(
                f"{where} gear_ratio",
                f"missing: the spring joins shafts at different speeds (gear ratios "
                f"{ratios[a]:g} and {ratios[b]:g}); say which one its stiffness refers to",
            )
            continue
        links.append((a, b, ratio))
    if names and len(problems.lines) == start:
        lonely = [names[i] for i in range(len(names)) if root(i) != root(0)]
        if lonely:
            problems.add(
                "[[mechanics.spring]] between",
                f"inertia '{lonely[0]}' is not joined to the motor '{names[0]}' by springs",
            )
    if len(sensors) != 1:
        problems.add(
            "[[mechanics.spring]] sensor",
            f"expected exactly one spring with sensor = true (the torque-sensor shaft), "
            f"got {len(sensors)}",
        )
    if mech.mode > len(entries) - 1:
        problems.add(
            "[mechanics] mode",
            f"expected a mode number up to {len(entries) - 1} (non-rigid modes)",
            mech.mode,
        )
    if len(problems.lines) != start or (needs_bases and bases is None):
        return None
    tb, wb = bases if bases is not None else (1.0, 1.0)

    def pu(physical: float | None, per_unit: float | None, ratio: float) -> float:
        if per_unit is not None:
            return per_unit
        return wb * (physical or 0.0) / (tb * ratio**2)

    inertias = tuple(pu(e.inertia, e.inertia_pu, r) for e, r in zip(entries, ratios, strict=True))
    shafts = tuple(
        Spring(
            a, b, pu(s.stiffness, s.stiffness_pu, ratio), pu(s.damping, s.damping_pu, ratio),
            s.name or "",
        )
        for s, (a, b, ratio) in zip(springs, links, strict=True)
    )  # fmt: skip
    mm = MultiMass(
        inertias=inertias,
        springs=shafts,
        gear_ratios=tuple(ratios),
        load_split=tuple(shares),
        sensor_spring=sensors[0],
        names=tuple(names),
        mode=mech.mode,
    )
    from recgen.models.multimass import equivalent_two_inertia

    try:
        return mm, equivalent_two_inertia(mm)
    except InputError as exc:
        text = str(exc)
        if text.startswith("multimass.mode: "):
            problems.add("[mechanics] mode", text.removeprefix("multimass.mode: "))
        else:
            problems.add("[mechanics]", text)
        return None


# --------------------------------------------------------------------------- the rest


def _torque_regulator(problems: _Problems, sec: TorqueRegulatorSection) -> TorqueRegulator | None:
    """TorqueRegulator from its section (bandwidth and delay are required)."""
    if not _require(problems, "torque_regulator", sec, ("bandwidth", "delay")):
        return None
    return TorqueRegulator(sec.bandwidth, sec.delay, sec.pade_order)  # type: ignore[arg-type]


_SPEED_KEYS = {"conventional": ("inner", "outer"), "work_torque": ("closed_loop", "feedforward")}


def _speed_regulator(
    problems: _Problems, sec: SpeedRegulatorSection, tr: TorqueRegulator | None
) -> SpeedRegulator | None:
    """SpeedRegulator; work-torque rates derive inner = 2 wc, outer = wc / 2."""
    if sec.type is None:
        problems.add("[speed_regulator] type", 'missing: expected "conventional" or "work_torque"')
        return None
    start = len(problems.lines)
    other = "work_torque" if sec.type == "conventional" else "conventional"
    for key in _SPEED_KEYS[other]:
        if getattr(sec, key) is not None:
            problems.add(
                f"[speed_regulator] {key}",
                f'belongs to type = "{other}", not "{sec.type}"',
            )
    if sec.type == "conventional":
        if not _require(problems, "speed_regulator", sec, ("inner", "outer")):
            return None
        inner, outer = sec.inner, sec.outer
        if not outer < inner:  # type: ignore[operator]
            problems.add(
                "[speed_regulator] outer",
                f"expected a rate below inner ({inner:.6g} rad/s), got {outer:.6g} rad/s",
            )
        closed, feed = None, None
    else:
        if not _require(problems, "speed_regulator", sec, ("closed_loop",)):
            return None
        closed, feed = sec.closed_loop, sec.feedforward
        inner, outer = 2.0 * closed, closed / 2.0  # type: ignore[operator]
        if feed is not None and not feed > closed:  # type: ignore[operator]
            problems.add(
                "[speed_regulator] feedforward",
                f"expected a rate above closed_loop ({closed:.6g} rad/s), got {feed:.6g} rad/s",
            )
        if feed is not None and tr is not None and not feed < tr.bandwidth:
            problems.add(
                "[speed_regulator] feedforward",
                f"expected a rate below the torque regulator bandwidth "
                f"({tr.bandwidth:.6g} rad/s), got {feed:.6g} rad/s",
            )
    if tr is not None and not inner < tr.bandwidth:  # type: ignore[operator]
        problems.add(
            "[speed_regulator] " + ("inner" if sec.type == "conventional" else "closed_loop"),
            f"expected an inner speed loop ({inner:.6g} rad/s) below the torque regulator "
            f"bandwidth ({tr.bandwidth:.6g} rad/s)",
        )
    for i, (other_inner, _) in enumerate(sec.other_rates):
        if tr is not None and not other_inner < tr.bandwidth:
            problems.add(
                f"[speed_regulator] other_rates[{i}]",
                f"expected an inner rate ({other_inner:.6g} rad/s) below the torque regulator "
                f"bandwidth ({tr.bandwidth:.6g} rad/s)",
            )
    if len(problems.lines) != start:
        return None
    return SpeedRegulator(
        kind=sec.type,
        inner=inner,  # type: ignore[arg-type]
        outer=outer,  # type: ignore[arg-type]
        closed_loop=closed,
        feedforward=feed,
        other_rates=tuple(sec.other_rates),
    )


def _given(sec: _Section) -> dict[str, Any]:
    """The keys of a section that were written, with their converted values."""
    return {k: getattr(sec, k) for k in sec.model_fields_set}


def _rec(problems: _Problems, sec: RecSection, mech: TwoInertia | None) -> RecSpec | None:
    """RecSpec from ``[rec]``: RecSpec's defaults for what is not written."""
    values = _given(sec)
    spec = RecSpec(**values)
    if mech is not None and mech.resonance * spec.sample_time >= math.pi:
        problems.add(
            "[rec] sample_time",
            f"expected a sample time below pi / resonance = {math.pi / mech.resonance:.6g} s "
            f"(the resonance must be below the Nyquist rate), got {spec.sample_time:.6g} s",
        )
        return None
    return spec


def _notch(
    problems: _Problems, sec: NotchSection, mech: TwoInertia | None, present: bool
) -> NotchSpec | None:
    """NotchSpec from ``[notch]``; presets fix the dampings, and w = 0.975 w0 if not given."""
    start = len(problems.lines)
    values = _given(sec)
    preset = sec.preset if present else "hard"
    if sec.kind == "lag":
        for key in ("frequency", "preset", "numerator_damping", "denominator_damping"):
            if key in values:
                problems.add(f"[notch] {key}", 'applies to kind = "notch" only, not "lag"')
        if sec.lag_frequency is None:
            problems.add("[notch] lag_frequency", 'missing: expected a rate, e.g. "60 rad/s"')
        if len(problems.lines) != start:
            return None
        return NotchSpec(**values)
    if "lag_frequency" in values:
        problems.add("[notch] lag_frequency", 'applies to kind = "lag" only')
    if preset is not None:
        for key in ("numerator_damping", "denominator_damping"):
            if key in values:
                problems.add(
                    f"[notch] {key}",
                    f'preset = "{preset}" sets the dampings; give the preset or the '
                    f"dampings, not both",
                )
        zn, z0 = NOTCH_PRESETS[preset]
        values.update(numerator_damping=zn, denominator_damping=z0, preset=preset)
        if sec.frequency is None:
            if mech is None:
                return None
            values["frequency"] = PRESET_FREQUENCY_FACTOR * mech.resonance
    else:
        for key, desc in (
            ("frequency", 'a rate, e.g. "285 rad/s"'),
            ("numerator_damping", "a damping ratio in [0, 1), e.g. 0.0"),
            ("denominator_damping", "a damping ratio in (0, 1), e.g. 0.2"),
        ):
            if key not in values:
                problems.add(
                    f"[notch] {key}", f'missing: expected {desc} (or preset = "hard" | "soft")'
                )
        if len(problems.lines) == start and not sec.numerator_damping < sec.denominator_damping:
            problems.add(
                "[notch] numerator_damping",
                f"expected a value below denominator_damping ({sec.denominator_damping:g}), "
                f"got {sec.numerator_damping:g}: a notch needs zn < z0",
            )
    if len(problems.lines) != start:
        return None
    spec = NotchSpec(**values)
    if spec.frequency * spec.sample_time >= math.pi:
        problems.add(
            "[notch] sample_time",
            f"expected a sample time below pi / frequency = {math.pi / spec.frequency:.6g} s, "
            f"got {spec.sample_time:.6g} s",
        )
        return None
    return spec


def _flatten(raw: dict[str, Any]) -> dict[str, str]:
    """``{"section.key": "text as written"}`` for the coefficient sheet."""
    out: dict[str, str] = {}

    def walk(prefix: str, value: Any) -> None:
        if isinstance(value, dict):
            for key, sub in value.items():
                walk(f"{prefix}.{key}" if prefix else str(key), sub)
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            for i, sub in enumerate(value):
                walk(f"{prefix}[{i}]", sub)
        elif isinstance(value, str):
            out[prefix] = value
        else:
            out[prefix] = _show(value)

    walk("", raw)
    return dict(sorted(out.items()))


def parse_config(text: str, path_label: str = "<config>") -> Drive:
    """Validate a drive file's text and convert it to a per-unit :class:`Drive`.

    ``path_label`` names the file in messages. Raises one InputError listing
    every problem found.
    """
    problems = _Problems(path_label)
    longest = max(text.splitlines() or [""], key=len)
    if len(longest) > MAX_LINE_LENGTH:  # tomllib is quadratic in a dotted key's depth
        raise InputError(
            f"{path_label}: not a drive file: line {text.splitlines().index(longest) + 1} has "
            f"{len(longest)} characters (at most {MAX_LINE_LENGTH} are read); a drive file is "
            "[section] headers with short key = value lines"
        )
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(
            f"{path_label}: not valid TOML: {exc}: fix the syntax there "
            "(key = value lines under [section] headers, text and quantities in quotes, "
            'e.g. speed_base = "150 rpm")'
        ) from None
    except (RecursionError, ValueError) as exc:  # arrays/tables nested thousands deep, huge ints
        what = (
            "arrays or tables nested too deeply"
            if isinstance(exc, RecursionError)
            else "a number too long"
        )
        raise InputError(
            f"{path_label}: not a drive file: it holds {what} to read; a drive file is "
            "[section] headers with key = value lines"
        ) from None
    for key in raw:
        if key not in SECTIONS:
            close = difflib.get_close_matches(str(key), SECTIONS, n=1, cutoff=0.6)
            hint = (
                f"did you mean [{close[0]}]?"
                if close
                else "expected " + ", ".join(f"[{s}]" for s in SECTIONS)
            )
            problems.add(f"[{key}]", f"unknown section; {hint}")
        elif not isinstance(raw[key], dict):
            problems.add(f"[{key}]", "expected a table ([section] followed by key = value lines)")
    for section in _REQUIRED_SECTIONS:
        if section not in raw:
            problems.add(f"[{section}]", f"missing section: add it, {_SECTION_HINTS[section]}")
    tables = {s: raw[s] for s in SECTIONS if isinstance(raw.get(s), dict)}

    sections: dict[str, Any] = {}
    for name, model in SECTION_MODELS.items():
        sections[name] = _validate(problems, name, model, tables.get(name, {}))
    form = mechanics_form(tables.get("mechanics", {}))
    mech_sec = None
    if "mechanics" in tables:
        mech_sec = _validate(
            problems,
            "mechanics",
            MECHANICS_FORMS[form],
            tables["mechanics"],
            _foreign_keys(form),
        )
    drive_sec: DriveSection | None = sections["drive"]
    if drive_sec is not None and drive_sec.name is None and "drive" in tables:
        problems.add("[drive] name", 'missing: expected a C identifier, e.g. "lab_15hp"')

    mechanics, multimass = None, None
    if mech_sec is not None:
        if form == "multi-mass":
            result = _multimass(problems, mech_sec, drive_sec)  # type: ignore[arg-type]
            if result is not None:
                multimass, mechanics = result
        else:
            mechanics = _two_inertia(problems, form, mech_sec, drive_sec)
    tr = None
    if sections["torque_regulator"] is not None and "torque_regulator" in tables:
        tr = _torque_regulator(problems, sections["torque_regulator"])
    sr = None
    if sections["speed_regulator"] is not None and "speed_regulator" in tables:
        sr = _speed_regulator(problems, sections["speed_regulator"], tr)
    rec = _rec(problems, sections["rec"], mechanics) if sections["rec"] is not None else None
    notch = None
    if sections["notch"] is not None:
        notch = _notch(problems, sections["notch"], mechanics, "notch" in tables)
    simulation = None  # [simulation]: recgen simulate (recgen.simulate.config)
    if sections["simulation"] is not None and "simulation" in tables:
        simulation = parse_simulation(problems, sections["simulation"])
    check_derived(problems.add, mechanics, rec, notch)  # ranges of several keys together
    problems.raise_if_any()
    assert drive_sec is not None and mechanics is not None and tr is not None
    assert sr is not None and rec is not None and notch is not None
    return Drive(
        name=drive_sec.name,  # type: ignore[arg-type]
        mechanics=mechanics,
        torque_regulator=tr,
        speed_regulator=sr,
        rec=rec,
        notch=notch,
        torque_base=drive_sec.torque_base,
        speed_base=drive_sec.speed_base,
        pole_pairs=drive_sec.pole_pairs,
        multimass=multimass,
        config_path=path_label,
        source=_flatten(raw),
        simulation=simulation,
    )


def load_config(path: str | Path) -> Drive:
    """Read and validate the drive file at ``path`` (see :func:`parse_config`)."""
    label = str(path)
    file = Path(path)
    try:
        if file.exists() and not file.is_dir() and not file.is_file():
            raise InputError(
                f"{label}: not a regular file (a device or pipe); give the path of a drive "
                ".toml file"
            )
        if file.is_file() and file.stat().st_size > MAX_CONFIG_BYTES:
            raise InputError(
                f"{label}: {file.stat().st_size} bytes is too large for a drive file "
                f"(at most {MAX_CONFIG_BYTES}); give the path of a drive .toml file"
            )
        data = file.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{label}: no such file; give the path of a drive .toml file") from None
    except IsADirectoryError:
        raise InputError(f"{label}: is a directory; give the path of a drive .toml file") from None
    except OSError as exc:
        raise InputError(
            f"{label}: cannot read: {exc.strerror}; give the path of a readable drive .toml file"
        ) from None
    if b"\0" in data:
        raise InputError(
            f"{label}: not a text file (it holds NUL bytes); give the path of a drive .toml file"
        )
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{label}: not UTF-8 text; save the drive file as UTF-8") from None
    # A byte-order mark (Windows editors write one) is not part of the TOML text.
    return parse_config(text.removeprefix("\ufeff"), label)


# [simulation] (recgen simulate) has its models in recgen.simulate.config, which builds on
# the field helpers above; registered last so that the import order stays acyclic.
from recgen.simulate.config import SimulationSection, parse_simulation  # noqa: E402

SECTION_MODELS["simulation"] = SimulationSection

# [precision] (the accuracy/cost dial) has its model in recgen.precision_config.
from recgen.precision_config import PrecisionSection  # noqa: E402

SECTIONS += ("precision",)
SECTION_MODELS["precision"] = PrecisionSection
