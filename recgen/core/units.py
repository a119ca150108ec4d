"""Quantities with units, as a field engineer writes them, turned into SI floats.

One pint registry converts text such as ``"87.7 lbf*in*s^2"``, ``"150 rpm"``,
``"8 ms"`` or ``"18 Hz"`` into SI numbers (kg m^2, N m, rad/s, s, N m/rad,
N m s/rad). pint's definitions are exact (lbf = 0.45359237 kg x 9.80665 m/s^2,
in = 0.0254 m, ft = 0.3048 m), so the usual field factors come out exactly.

Two pitfalls of unit libraries are handled here, not left to the caller:

* pint treats the radian as dimensionless, so it would turn ``"18 Hz"`` into
  18 rad/s. Hertz (any prefix) is read as *cycles* per second here, so
  ``"18 Hz"`` is 2 pi 18 = 113.097 rad/s. ``rpm`` and ``cycle/s`` already
  carry their 2 pi through pint.
* pint would accept a stiffness in ``"N*m"`` (no ``/rad``) or a speed in
  ``"1/s"``. The angle is tracked separately and must be stated: a stiffness
  is torque per angle, a damping torque per angular speed, a speed an angle
  per time.

Hyphens between unit names are read as products (``"in-lbf-s^2"`` is
``"in*lbf*s^2"``). Mass-based pounds (``lb``) and force-based pounds (``lbf``)
are kept apart: an inertia ``"87.7 in-lb-s^2"`` is refused with a hint, and
``"lb*ft^2"`` is the WK^2 convention (weight in pounds times radius of gyration
squared), which is an inertia: 1 lb ft^2 = 0.0421401100938048 kg m^2.
"""

from __future__ import annotations

import difflib
import math
import re
from dataclasses import dataclass

import pint

from recgen.core.errors import InputError

__all__ = [
    "ureg",
    "KINDS",
    "QuantityError",
    "convert",
    "parse_quantity",
    "parse_number",
]

#: The one unit registry of recgen ("rev" added: field data writes rev/s).
ureg: pint.UnitRegistry[float] = pint.UnitRegistry()
ureg.define("rev = turn")

_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class _Kind:
    """What a field holds: pint dimensions, allowed angle exponents, SI unit, hint."""

    noun: str  # "a stiffness"
    describe: str  # "torque per radian"
    example_unit: str  # "lbf*in/rad"
    dims: dict[str, float]
    angles: tuple[int, ...]
    si: str  # pint unit to convert to, without the angle


_INERTIA_DIMS: dict[str, float] = {"[mass]": 1, "[length]": 2}
_TORQUE_DIMS: dict[str, float] = {"[mass]": 1, "[length]": 2, "[time]": -2}
_DAMPING_DIMS: dict[str, float] = {"[mass]": 1, "[length]": 2, "[time]": -1}
_RATE_DIMS: dict[str, float] = {"[time]": -1}

#: The kinds ``expected`` may name, with what they accept.
KINDS: dict[str, _Kind] = {
    "inertia": _Kind(
        "an inertia",
        "lbf*in*s^2, kg*m^2, or WK^2 in lb*ft^2",
        "lbf*in*s^2",
        _INERTIA_DIMS,
        (0, -1),
        "kg*m^2",
    ),
    "wk2": _Kind(
        "a WK^2",
        "weight in pound mass times radius of gyration squared",
        "lb*ft^2",
        _INERTIA_DIMS,
        (0,),
        "kg*m^2",
    ),
    "torque": _Kind("a torque", "lbf*in or N*m", "lbf*in", _TORQUE_DIMS, (0,), "N*m"),
    "speed": _Kind("a speed", "angle per time: rpm, rad/s or Hz", "rpm", _RATE_DIMS, (1,), "1/s"),
    "rate": _Kind("a rate", "angular frequency: rad/s or Hz", "rad/s", _RATE_DIMS, (1,), "1/s"),
    "time": _Kind("a time", "s or ms", "ms", {"[time]": 1}, (0,), "s"),
    "stiffness": _Kind(
        "a stiffness",
        "torque per radian",
        "lbf*in/rad",
        _TORQUE_DIMS,
        (-1,),
        "N*m",
    ),
    "damping": _Kind(
        "a damping",
        "torque per rad/s",
        "lbf*in*s/rad",
        _DAMPING_DIMS,
        (-1,),
        "N*m*s",
    ),
}

#: What a parsed quantity looks like, for "got a ..." in messages (first match wins).
_SHAPES: tuple[tuple[str, dict[str, float], int], ...] = (
    ("an inertia", _INERTIA_DIMS, 0),
    ("an inertia", _INERTIA_DIMS, -1),
    ("a torque (or a stiffness without its '/rad')", _TORQUE_DIMS, 0),
    ("a stiffness", _TORQUE_DIMS, -1),
    ("a damping", _DAMPING_DIMS, -1),
    ("a torque times time (or a damping without its '/rad')", _DAMPING_DIMS, 0),
    ("a speed", _RATE_DIMS, 1),
    ("a frequency without an angle (write rad/s, rpm or Hz)", _RATE_DIMS, 0),
    ("a time", {"[time]": 1}, 0),
    ("a length", {"[length]": 1}, 0),
    ("a mass", {"[mass]": 1}, 0),
    ("a force", {"[mass]": 1, "[length]": 1, "[time]": -2}, 0),
    ("a power", {"[mass]": 1, "[length]": 2, "[time]": -3}, 0),
    (
        "a force times an area (for WK^2 write lb*ft^2, pound mass)",
        {"[mass]": 1, "[length]": 3, "[time]": -2},
        0,
    ),
    (
        "a mass times length times time^2 (for a torque unit write lbf, pound-force, not lb)",
        {"[mass]": 1, "[length]": 1, "[time]": 2},
        0,
    ),
    ("an angle", {}, 1),
    ("a plain number", {}, 0),
)

_NUMBER = re.compile(r"^\s*([+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?)\s*(.*?)\s*$")
_HYPHEN = re.compile(r"(?<=[A-Za-z)])\s*-\s*(?=[A-Za-z(])")

#: Units offered in "did you mean" hints.
_COMMON_UNITS = (
    "rad/s", "rpm", "Hz", "kHz", "s", "ms", "us", "lbf*in", "lbf*ft", "N*m", "kN*m",
    "lbf*in*s^2", "kg*m^2", "lb*ft^2", "kgf*m*s^2", "lbf*in/rad", "N*m/rad",
    "lbf*in*s/rad", "N*m*s/rad", "rad", "deg", "rev", "cycle", "in", "ft", "m", "lbf",
    "lb", "kg", "kgf", "N", "min", "hour",
)  # fmt: skip


class QuantityError(ValueError):
    """A quantity's text does not fit its field; the message says what was expected."""


#: Longest unit text read (the longest real one, "lbf*in*s^2/rad", has 14 characters).
MAX_UNIT_LENGTH = 60
#: Largest power written in a unit (|n| in "s^n"): a field unit needs 3 at most.
MAX_UNIT_EXPONENT = 10
_POWER = re.compile(r"\*\*|\^")
_EXPONENT = re.compile(r"\s*(?:\(\s*([+-]?\s*\d+(?:\.\d*)?)\s*\)|([+-]?\s*\d+(?:\.\d*)?))")


def _unit_text_problem(text: str) -> str | None:
    """Why a unit text is refused before pint reads it (None: it may be read).

    pint evaluates the text as arithmetic, so ``"9**9**9"`` would run for
    ever and ``"kHz^400"`` overflow: powers must be plain numbers of at most
    :data:`MAX_UNIT_EXPONENT`, written once (no towers ``a^b^c``, no power of
    a bracket that holds a power), and the text at most
    :data:`MAX_UNIT_LENGTH` characters. Larger factors still reach the
    per-key range check.
    """
    if len(text) > MAX_UNIT_LENGTH:
        return f"the unit has {len(text)} characters, more than the {MAX_UNIT_LENGTH} read"
    for match in _POWER.finditer(text):
        exponent = _EXPONENT.match(text, match.end())
        if exponent is None:
            return "a power must be a plain number (e.g. s^2)"
        rest = text[exponent.end() :].lstrip()
        if _POWER.match(rest):
            return "a power of a power (a^b^c) is not read; write the unit out (e.g. s^2)"
        power = (exponent.group(1) or exponent.group(2)).replace(" ", "")
        if abs(float(power)) > MAX_UNIT_EXPONENT:
            return f"the power {power} is beyond the largest read, {MAX_UNIT_EXPONENT}"
        head = text[: match.start()].rstrip()
        if head.endswith(")"):
            depth, i = 0, len(head) - 1
            while i >= 0:
                depth += {")": 1, "(": -1}.get(head[i], 0)
                if depth == 0:
                    break
                i -= 1
            if _POWER.search(head[i:]):
                return "a power of a bracket that holds a power is not read; write it out"
    return None


def _describe_shape(dims: dict[str, float], angle: int) -> str:
    """Name the physical kind of a parsed quantity for an error message."""
    for noun, shape, shape_angle in _SHAPES:
        if dims == shape and angle == shape_angle:
            return noun
    text = " * ".join(f"{k}^{v:g}" for k, v in sorted(dims.items())) or "dimensionless"
    if angle:
        text += f" * [angle]^{angle}"
    return f"a quantity of dimension {text}"


def _expectation(kind: _Kind, number: str) -> str:
    """The "expected ..." part of a message, with a worked example."""
    example = f'"{number} {kind.example_unit}"'
    return f"expected {kind.noun} ({kind.describe}, e.g. {example})"


def convert(text: object, expected: str) -> float:
    """Convert ``text`` (e.g. ``"18 Hz"``) to SI for the kind ``expected``; raise QuantityError.

    SI here means kg m^2 (inertia, wk2), N m (torque), rad/s (speed, rate), s
    (time), N m/rad (stiffness), N m s/rad (damping).
    """
    kind = KINDS[expected]
    example_number = "1"
    if isinstance(text, bool) or not isinstance(text, (str, int, float)):
        raise QuantityError(f"{_expectation(kind, example_number)} as a string with a unit")
    if not isinstance(text, str):
        shown = f"{text:g}" if isinstance(text, float) or abs(text) < 10**15 else "1"
        raise QuantityError(
            f"{_expectation(kind, shown)}: a bare number has no unit; "
            f"write it as a string with a unit"
        )
    match = _NUMBER.match(text) if "," not in text else None
    if match is None:
        hint = ""
        if "," in text:
            hint = "; write numbers without commas (no thousands separators)"
        elif re.match(r"^\s*[+-]?(nan|inf)", text, re.IGNORECASE):
            hint = "; NaN and infinity are not values"
        raise QuantityError(f"{_expectation(kind, example_number)}: no number found{hint}")
    number, unit_text = match.group(1), match.group(2)
    magnitude = float(number)
    if not unit_text:
        raise QuantityError(f"{_expectation(kind, number)}: no unit given")
    unit_text = _HYPHEN.sub("*", unit_text.replace("·", "*"))
    problem = _unit_text_problem(unit_text)
    if problem is not None:
        raise QuantityError(f"{_expectation(kind, number)}: {problem}")
    try:
        return _convert(kind, expected, number, magnitude, unit_text)
    except QuantityError:
        raise
    except (ArithmeticError, ValueError, RecursionError):  # overflow, 1/0 in the unit text
        raise QuantityError(
            f"{_expectation(kind, number)}: the value is out of range (too large or too small)"
        ) from None


def _convert(kind: _Kind, expected: str, number: str, magnitude: float, unit_text: str) -> float:
    """:func:`convert` once the text is split: read the unit with pint, check, go to SI."""
    try:
        unit = ureg.parse_expression(unit_text)
    except pint.errors.UndefinedUnitError as exc:
        names = getattr(exc, "unit_names", None) or ()
        bad = names[0] if isinstance(names, (list, tuple)) and names else str(names)
        guess = difflib.get_close_matches(str(bad), _COMMON_UNITS, n=1, cutoff=0.5)
        hint = f" (did you mean '{guess[0]}'?)" if guess else ""
        raise QuantityError(f"{_expectation(kind, number)}: unknown unit '{bad}'{hint}") from None
    except Exception:  # pint raises many exception types for malformed text
        raise QuantityError(
            f"{_expectation(kind, number)}: cannot read unit '{unit_text}'"
        ) from None
    if not isinstance(unit, pint.Quantity):
        raise QuantityError(f"{_expectation(kind, number)}: no unit given")
    # Hertz counts cycles: multiply by one turn (2 pi rad) per hertz.
    hertz = 0
    for name, exponent in unit.unit_items():
        if any(parsed[1] == "hertz" for parsed in ureg.parse_unit_name(name)):
            hertz += int(exponent.real)  # pint's type admits complex powers; units have real
    if hertz:
        unit = unit * ureg.turn**hertz
    root = (magnitude * unit).to_root_units()
    angle_exp = root.unit_items()
    angle = 0
    for name, exponent in angle_exp:
        if name == "radian":
            angle = int(exponent)
    dims = {k: float(v) for k, v in root.dimensionality.items()}
    if expected == "wk2" and any(
        "[time]" in ureg.Quantity(1, name).dimensionality for name, _ in unit.unit_items()
    ):
        raise QuantityError(
            f"{_expectation(kind, number)}, got an inertia in force-based units; "
            f"write WK^2 with pound mass, lb*ft^2"
        )
    if dims != {k: float(v) for k, v in kind.dims.items()} or angle not in kind.angles:
        got = _describe_shape(dims, angle)
        raise QuantityError(f"{_expectation(kind, number)}, got {got}")
    value = float((root / ureg.radian**angle).to(kind.si).magnitude)
    if not math.isfinite(value):
        raise QuantityError(f"{_expectation(kind, number)}: the value is not finite")
    return value


def parse_quantity(text: object, field: str, expected: str) -> float:
    """Convert ``text`` to SI for ``expected``; raise InputError naming ``field`` on failure.

    ``field`` is the label used in the message, e.g. ``"lab.toml: [mechanics] stiffness"``.
    """
    if expected not in KINDS:
        raise ValueError(f"unknown quantity kind {expected!r}; one of {sorted(KINDS)}")
    try:
        return convert(text, expected)
    except QuantityError as exc:
        shown = f'"{text}"' if isinstance(text, str) else repr(text)
        raise InputError(f"{field} = {shown}: {exc}") from None


def parse_number(value: object, unit: str = "") -> float:
    """Read a per-unit or dimensionless value: a number, or a string with ``unit`` (e.g. "s").

    Bare numbers are taken as already in ``unit`` (per unit seconds for a
    per-unit inertia); raise QuantityError for NaN/inf, booleans or other units.
    """
    if isinstance(value, bool):
        raise QuantityError("expected a number, got true/false")
    if isinstance(value, int) and abs(value) > 10**300:
        raise QuantityError("expected a number of sensible size, got an integer beyond 1e300")
    if isinstance(value, (int, float)):
        number = float(value)
    elif isinstance(value, str) and unit:
        if unit != "s":
            raise ValueError(f"parse_number handles seconds only, not {unit!r}")
        number = convert(value, "time")
    elif isinstance(value, str):
        raise QuantityError("expected a plain number without quotes (per unit, no unit)")
    else:
        raise QuantityError("expected a number")
    if not math.isfinite(number):
        raise QuantityError("expected a finite number, got NaN or infinity")
    return number
