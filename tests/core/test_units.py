"""Unit parsing: exact field factors, Hz with its 2 pi, rpm, and refused quantities."""

import math

import pytest

from recgen.core.errors import InputError
from recgen.core.units import QuantityError, convert, parse_number, parse_quantity

# Exact definitions (NIST SP 811): pound, standard gravity, inch, foot.
LB_KG = 0.45359237
G = 9.80665
IN_M = 0.0254
FT_M = 0.3048


def test_lbf_in_is_exact():
    """1 lbf in = 0.45359237 x 9.80665 x 0.0254 N m = 0.1129848290276167 N m."""
    hand = LB_KG * G * IN_M
    assert convert("1 lbf*in", "torque") == pytest.approx(hand, rel=1e-15)
    assert convert("1 lbf*in", "torque") == pytest.approx(0.1129848290276167, rel=1e-15)
    # the same factor turns in-lbf-s^2 into kg m^2
    assert convert("1 lbf*in*s^2", "inertia") == pytest.approx(hand, rel=1e-15)


def test_wk2_is_exact():
    """1 lb ft^2 = 0.45359237 x 0.3048^2 kg m^2 = 0.0421401100938048 kg m^2."""
    hand = LB_KG * FT_M**2
    assert hand == pytest.approx(0.0421401100938048, rel=1e-15)
    assert convert("1 lb*ft^2", "inertia") == pytest.approx(hand, rel=1e-15)
    assert convert("1000 lb*ft^2", "wk2") == pytest.approx(1000 * hand, rel=1e-15)
    # the thesis' rule of thumb: J in kg m^2 is WK^2 in lb ft^2 divided by 23.73
    assert convert("2373 lb*ft^2", "inertia") == pytest.approx(100.0, rel=1e-4)


def test_kgf_m_s2_uses_standard_gravity():
    """1 kgf m s^2 = 9.80665 kg m^2."""
    assert convert("1 kgf*m*s^2", "inertia") == pytest.approx(G, rel=1e-15)


def test_hertz_gets_its_two_pi():
    """pint alone reads 18 Hz as 18 rad/s; recgen must give 2 pi 18 = 113.097 rad/s."""
    assert convert("18 Hz", "rate") == pytest.approx(2 * math.pi * 18, rel=1e-14)
    assert convert("18 Hz", "rate") == pytest.approx(113.097, abs=5e-4)
    assert convert("1 kHz", "rate") == pytest.approx(2000 * math.pi, rel=1e-14)
    assert convert("18 cycle/s", "rate") == pytest.approx(2 * math.pi * 18, rel=1e-14)
    assert convert("46.5 Hz", "rate") == pytest.approx(292.168, abs=1e-3)


def test_46_49_hz_is_292_1_rad_s():
    """The lab resonance written both ways agrees to the digits given (1e-4)."""
    hz = convert("46.49 Hz", "rate")
    assert hz == pytest.approx(2 * math.pi * 46.49, rel=1e-14)
    assert hz == pytest.approx(convert("292.1 rad/s", "rate"), rel=1e-4)


def test_rpm_and_speeds():
    """150 rpm = 150 x 2 pi / 60 = 5 pi rad/s; 60 rpm = 1 Hz = 1 rev/s."""
    assert convert("150 rpm", "speed") == pytest.approx(5 * math.pi, rel=1e-15)
    assert convert("60 rpm", "speed") == pytest.approx(convert("1 Hz", "speed"), rel=1e-15)
    assert convert("1 rev/s", "speed") == pytest.approx(2 * math.pi, rel=1e-15)
    assert convert("180 deg/s", "speed") == pytest.approx(math.pi, rel=1e-15)


def test_stiffness_damping_time():
    """Angles in the denominator convert exactly (1 N m/deg = 180/pi N m/rad)."""
    assert convert("2215800 lbf*in/rad", "stiffness") == pytest.approx(
        2215800 * LB_KG * G * IN_M, rel=1e-15
    )
    assert convert("1 N*m/deg", "stiffness") == pytest.approx(180 / math.pi, rel=1e-15)
    assert convert("15 lbf*in*s/rad", "damping") == pytest.approx(15 * LB_KG * G * IN_M, rel=1e-15)
    assert convert("8 ms", "time") == pytest.approx(0.008, rel=1e-15)
    assert convert("250 us", "time") == pytest.approx(250e-6, rel=1e-15)


def test_hyphenated_units_are_products():
    """ "in-lbf-s^2" as written in the thesis is in*lbf*s^2."""
    assert convert("87.7 in-lbf-s^2", "inertia") == convert("87.7 in*lbf*s^2", "inertia")
    assert convert("6593 lbf-in", "torque") == pytest.approx(6593 * LB_KG * G * IN_M, rel=1e-15)


@pytest.mark.parametrize(
    ("text", "kind", "needle"),
    [
        ("2215800 rpm", "stiffness", "got a speed"),
        ("2215800 N*m", "stiffness", "without its '/rad'"),
        ("200 1/s", "rate", "without an angle"),
        ("200 rmp", "rate", "did you mean 'rpm'"),
        ("200 furlongs", "rate", "got a length"),
        ("nan rad/s", "rate", "NaN"),
        ("inf s", "time", "NaN and infinity"),
        ("1e400 s", "time", "not finite"),
        ("rad/s", "rate", "no number"),
        ("200", "rate", "no unit"),
        ("2,215,800 lbf*in/rad", "stiffness", "commas"),
        ("87.7 in-lb-s^2", "inertia", "pound-force"),
        ("1000 lbf*ft^2", "inertia", "for WK^2 write lb*ft^2"),
        ("87.7 lbf*in*s^2", "wk2", "force-based units"),
        ("5 N*m", "time", "got a torque"),
    ],
)
def test_refused_quantities(text, kind, needle):
    """Each mistake is refused with a message that says what is wrong."""
    with pytest.raises(QuantityError) as info:
        convert(text, kind)
    assert needle in str(info.value)
    assert "expected" in str(info.value)


def test_bare_toml_number_needs_a_unit():
    """A TOML number in a unit field is refused: the unit would be a guess."""
    with pytest.raises(QuantityError, match="bare number has no unit"):
        convert(8, "time")
    with pytest.raises(QuantityError, match="string with a unit"):
        convert(True, "time")


def test_parse_quantity_names_the_field():
    """The InputError names the field and repeats the text, as in the brief's example."""
    with pytest.raises(InputError) as info:
        parse_quantity("2215800 rpm", "lab.toml: [mechanics] stiffness", "stiffness")
    assert str(info.value) == (
        'lab.toml: [mechanics] stiffness = "2215800 rpm": expected a stiffness '
        '(torque per radian, e.g. "2215800 lbf*in/rad"), got a speed'
    )
    assert info.value.exit_code == 2
    with pytest.raises(ValueError, match="unknown quantity kind"):
        parse_quantity("1 s", "x", "voltage")


def test_parse_number():
    """Per-unit numbers: plain numbers, or seconds for per-unit inertias."""
    assert parse_number(0.297) == 0.297
    assert parse_number(2) == 2.0
    assert parse_number("0.71 s", "s") == pytest.approx(0.71, rel=1e-15)
    assert parse_number("710 ms", "s") == pytest.approx(0.71, rel=1e-15)
    for bad in (float("nan"), float("inf"), True, "0.5", None):
        with pytest.raises(QuantityError):
            parse_number(bad)
