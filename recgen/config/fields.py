"""Field types of the drive file: quantities with units, plain numbers, C names.

Each field is a pydantic before-validator that turns what the user wrote
into an SI (or per-unit) float and checks its range, failing with a message
that is exactly the sentence the user reads (:func:`_fail`). :class:`_Section`
is the base of every section model: unknown keys are errors, values frozen,
every value inside its physical range (:mod:`recgen.core.limits`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Annotated, Any

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    StrictStr,
    ValidationInfo,
    field_validator,
)
from pydantic.fields import FieldInfo
from pydantic_core import PydanticCustomError

from recgen.core.limits import check_range
from recgen.core.names import c_identifier_problem, drive_name_problem
from recgen.core.units import QuantityError, convert, parse_number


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


def _quantity(
    kind: str,
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
) -> Callable[[Any], float]:
    """A before-validator: text with units -> SI float of ``kind``, range-checked."""

    def validate(value: Any) -> float:
        try:
            si = convert(value, kind)
        except QuantityError as exc:
            raise _fail(str(exc)) from None
        _range_check(si, _SI_UNIT[kind], gt, ge, lt, le)
        return si

    return validate


def _number(
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    seconds: bool = False,
) -> Callable[[Any], float]:
    """A before-validator: a plain (per-unit) number, or seconds, range-checked."""

    def validate(value: Any) -> float:
        try:
            number = parse_number(value, "s" if seconds else "")
        except QuantityError as exc:
            raise _fail(str(exc)) from None
        _range_check(number, "s" if seconds else "", gt, ge, lt, le)
        return number

    return validate


def Q(kind: str, description: str, **bounds: float) -> tuple[BeforeValidator, FieldInfo]:
    """An optional quantity field of ``kind`` (see :data:`recgen.core.units.KINDS`).

    The metadata of ``Annotated[float | None, *Q(...)]``: a call is no type, so the
    field's type stays in the annotation where a type checker reads it.
    """
    return BeforeValidator(_quantity(kind, **bounds)), FieldInfo.from_field(
        None, description=description
    )


def _period(*, gt: float | None = None, le: float | None = None) -> Callable[[Any], float]:
    """A before-validator: a sample time (``"5.56 ms"``) or a sample rate (``"180 Hz"``) -> s.

    A rate is the number of samples per second: ``"180 Hz"`` is a period of 1/180 s
    (an angular rate in rad/s is read the same way, 2 pi / w).
    """

    def validate(value: Any) -> float:
        try:
            si = convert(value, "time")
        except QuantityError:
            try:
                rate = convert(value, "rate")
            except QuantityError:
                raise _fail(
                    "expected a sample time or a sample rate as a string with a unit, "
                    'e.g. "5.56 ms" or "180 Hz"'
                ) from None
            if not rate > 0.0:
                raise _fail(f"expected a positive rate, got {_fmt(rate, 'rad/s')}") from None
            si = 2.0 * math.pi / rate
        _range_check(si, "s", gt, None, None, le)
        return si

    return validate


def N(
    description: str,
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
) -> tuple[BeforeValidator, FieldInfo]:
    """An optional plain-number field: the metadata of ``Annotated[float | None, *N(...)]``."""
    validate = _number(gt=gt, ge=ge, lt=lt, le=le)
    return BeforeValidator(validate), FieldInfo.from_field(None, description=description)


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
    assert isinstance(value, str)  # c_identifier_problem refuses every non-string
    return value


_CName = Annotated[StrictStr, BeforeValidator(_name)]


def _drive_name(value: Any) -> str:
    """A drive name (C prefix of every generated symbol)."""
    problem = drive_name_problem(value)
    if problem is not None:
        raise _fail(problem)
    assert isinstance(value, str)  # drive_name_problem refuses every non-string
    return value


_DriveName = Annotated[StrictStr, BeforeValidator(_drive_name)]


class _Section(BaseModel):
    """Common settings: unknown keys are errors, values are frozen."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    @field_validator("*", mode="after")
    @classmethod
    def _in_range(cls, value: Any, info: ValidationInfo) -> Any:
        """Every value inside its physical range (:mod:`recgen.core.limits`)."""
        return check_range(cls.__name__, info.field_name or "", value)


def _present(*values: float | None) -> tuple[float, ...]:
    """Values a ``_require`` found given, narrowed to floats for the type checker."""
    assert all(value is not None for value in values), "_require let a missing value through"
    return tuple(value for value in values if value is not None)
