"""Notch and lag filters against hand calculations, scipy and the thesis' departure angles."""

import json
import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.signal as sig

from recgen.core.drive import Drive, NotchSpec, RecSpec, SpeedRegulator, TorqueRegulator, TwoInertia
from recgen.core.errors import DesignError, InputError
from recgen.design.notch import departure_angle, design_notch

LBF_IN = 0.1129848290276167
T_B = 6593 * LBF_IN
W_B = 150 * 2 * math.pi / 60


def _pu(x):
    return W_B * x * LBF_IN / T_B


LAB_MECH = TwoInertia(_pu(87.7), _pu(36.9), _pu(2215800), _pu(15))
HARD = NotchSpec(
    frequency=285.0, numerator_damping=0.0, denominator_damping=0.2, preset="hard", sample_time=1e-3
)


def _lab(delay=0.006, notch=HARD):
    return Drive(
        "lab",
        LAB_MECH,
        TorqueRegulator(200.0, delay, 2),
        SpeedRegulator("conventional", 20.0, 10.0),
        RecSpec(),
        notch,
    )


MILL = Drive(
    "mill",
    TwoInertia.from_statistics(114.0, 69.0, 0.71),
    TorqueRegulator(200.0, 0.008, 1),
    SpeedRegulator("conventional", 20.0, 10.0),
    RecSpec(),
    NotchSpec(frequency=110.0, numerator_damping=0.1, denominator_damping=0.2),
)


def test_departure_angle_without_lag_is_124_deg():
    """Domain brief / thesis 4.1.3: the lab without lag departs at 124.4 deg."""
    assert departure_angle(LAB_MECH.resonance, 200.0, 0.0) == pytest.approx(124.4, abs=0.1)


def test_lab_hard_notch_departure_angle_thesis_4_21():
    six = design_notch(_lab(0.006))
    eight = design_notch(_lab(0.008))
    assert six.departure_angle_deg == pytest.approx(100.0, abs=3.0)  # thesis: 100 deg
    assert eight.departure_angle_deg == pytest.approx(70.0, abs=3.0)  # domain brief
    # Hand evaluation of eq. 4.21 with zn = 0: +90 from the upper zero.
    w0 = LAB_MECH.resonance
    alpha = math.degrees(math.atan((w0 - 285.0 * math.sqrt(1 - 0.04)) / (0.2 * 285.0)))
    hand = 180 - math.degrees(math.atan(w0 / 200)) - math.degrees(w0 * 0.006) + 90 - alpha
    assert six.departure_angle_deg == pytest.approx(hand, abs=1e-9)
    assert eight.warnings  # under 90 deg


def test_notch_zpk_and_response_against_scipy():
    n = design_notch(MILL)
    f = n.filter
    assert f.role == "notch" and f.order == 2 and f.gain == 1.0
    num = [1.0, 2 * 0.1 * 110.0, 110.0**2]
    den = [1.0, 2 * 0.2 * 110.0, 110.0**2]
    assert np.allclose(sorted(f.zeros, key=lambda z: z.imag), sorted(np.roots(num), key=np.imag))
    assert np.allclose(sorted(f.poles, key=lambda z: z.imag), sorted(np.roots(den), key=np.imag))
    w = np.logspace(0, 3.5, 80)
    _, ref = sig.freqs(num, den, worN=w)
    assert np.allclose(f.frequency_response(w), ref, rtol=1e-12)
    assert f.dc_gain == pytest.approx(1.0)
    # Depth at the notch frequency is zn / z0.
    assert abs(f.frequency_response(np.array([110.0]))[0]) == pytest.approx(0.5, rel=1e-12)
    assert n.depth_db == pytest.approx(20 * math.log10(0.5))
    _, at_w0 = sig.freqs(num, den, worN=[MILL.mechanics.resonance])
    assert n.phase_at_resonance_deg == pytest.approx(math.degrees(np.angle(at_w0[0])), abs=1e-9)
    assert f.prewarp == 110.0 and f.sample_time == 1e-3


def test_lag_filter():
    spec = NotchSpec(kind="lag", lag_frequency=75.0, sample_time=1 / 360, prewarp="none")
    n = design_notch(_lab(0.006, spec))
    f = n.filter
    w = np.logspace(0, 3, 30)
    assert np.allclose(f.frequency_response(w), 75.0 / (1j * w + 75.0), rtol=1e-12)
    assert f.prewarp is None and f.sample_time == pytest.approx(1 / 360)
    w0 = LAB_MECH.resonance
    expected = departure_angle(w0, 200.0, 0.006) - math.degrees(math.atan(w0 / 75.0))
    assert n.departure_angle_deg == pytest.approx(expected, abs=1e-9)


def test_notch_beyond_nyquist_is_a_design_error():
    spec = replace(HARD, frequency=285.0, sample_time=1 / 90)  # Nyquist 282.7 rad/s
    with pytest.raises(DesignError, match="Nyquist") as err:
        design_notch(_lab(notch=spec))
    assert err.value.exit_code == 1
    with pytest.raises(DesignError, match="Nyquist"):
        design_notch(_lab(notch=NotchSpec(kind="lag", lag_frequency=400.0, sample_time=1 / 120)))


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"frequency": 0.0}, "notch.frequency"),
        ({"numerator_damping": 0.3}, "notch.numerator_damping"),
        ({"denominator_damping": -0.1}, "notch.denominator_damping"),
        ({"kind": "bandstop"}, "notch.kind"),
        ({"prewarp": "resonance"}, "notch.prewarp"),
    ],
)
def test_bad_notch_input(changes, field):
    with pytest.raises(InputError, match=field) as err:
        design_notch(_lab(notch=replace(HARD, **changes)))
    assert err.value.exit_code == 2


def test_to_dict_json_keys():
    d = json.loads(json.dumps(design_notch(MILL).to_dict(), allow_nan=False))
    assert d["frequency_rad_s"] == 110.0
    assert d["numerator_damping"] == 0.1
    assert d["denominator_damping"] == 0.2
    assert len(d["zeros"]) == 2 and len(d["zeros"][0]) == 2
    hard = json.loads(json.dumps(design_notch(_lab()).to_dict(), allow_nan=False))
    assert hard["depth_db"] is None  # zn = 0: an infinitely deep notch
    assert hard["preset"] == "hard"
