"""Plant models against hand calculations, python-control and the thesis' pole lists."""

import math

import control
import numpy as np
import pytest

from recgen.core.drive import (
    Drive,
    NotchSpec,
    RecSpec,
    SpeedRegulator,
    TorqueRegulator,
    TwoInertia,
)
from recgen.models import (
    drive_plant,
    outer_regulator,
    pade_delay,
    rec_design_plant,
    speed_gains,
    torque_path,
    two_inertia_full,
)

LBF_IN = 0.1129848290276167  # N m, exact
T_B = 6593 * LBF_IN
W_B = 150 * 2 * math.pi / 60


def _pu(x_in_lbf):
    return W_B * x_in_lbf * LBF_IN / T_B


LAB = TwoInertia(_pu(87.7), _pu(36.9), _pu(2215800), _pu(15))
LAB_TR = TorqueRegulator(200.0, 0.008, 2)


def _drive(mech=LAB, tr=LAB_TR):
    return Drive(
        "lab", mech, tr, SpeedRegulator("conventional", 20.0, 10.0), RecSpec(), NotchSpec()
    )


def test_lab_statistics_by_hand():
    j1, j2, k = _pu(87.7), _pu(36.9), _pu(2215800)
    assert LAB.total_inertia == pytest.approx(0.297, abs=5e-4)
    assert LAB.resonance == pytest.approx(math.sqrt(k * (j1 + j2) / (j1 * j2)), rel=1e-12)
    assert LAB.resonance == pytest.approx(292, abs=0.5)
    assert LAB.antiresonance == pytest.approx(245, abs=0.5)
    assert LAB.ripple_gain == pytest.approx(36.9 / 124.6, rel=1e-9)


def test_from_statistics_round_trip():
    mech = TwoInertia.from_statistics(114.0, 69.0, 0.71, 0.05)
    assert mech.resonance == pytest.approx(114.0, rel=1e-12)
    assert mech.antiresonance == pytest.approx(69.0, rel=1e-12)
    assert mech.total_inertia == pytest.approx(0.71, rel=1e-12)
    assert mech.damping_ratio == pytest.approx(0.05, rel=1e-12)


@pytest.mark.parametrize("order", [1, 2, 3])
def test_pade_matches_python_control(order):
    num, den = control.pade(0.008, order)
    w = np.logspace(0, 3.5, 40)
    expected = np.polyval(num, 1j * w) / np.polyval(den, 1j * w)
    assert np.allclose(pade_delay(0.008, order)(1j * w), expected, rtol=1e-10)
    # all-pass: unit magnitude
    assert np.allclose(np.abs(expected), 1.0, rtol=1e-12)


def test_pade_poles_are_the_thesis_pair():
    poles = np.sort_complex(pade_delay(0.008, 2).poles())
    assert np.allclose(poles, [-375 - 216.51j, -375 + 216.51j], atol=0.01)


def test_plant_poles_and_transfer():
    plant = drive_plant(LAB, LAB_TR)
    poles = plant.poles()
    w0 = LAB.resonance
    assert np.any(np.isclose(poles, -200.0))
    assert np.min(np.abs(poles)) < 1e-9  # rigid-body mode
    res = poles[np.argmin(np.abs(np.abs(poles) - w0))]
    assert abs(res) == pytest.approx(w0, rel=1e-9)
    # torque reference -> motor speed at low frequency behaves as 1/(s JT) (after the lag)
    w = 1.0
    h = plant(1j * w)[1, 0]  # w_motor / tau_ref
    pd = pade_delay(0.008, 2)(1j * w)
    expected = pd * 200 / (1j * w + 200) / (1j * w * LAB.total_inertia)
    assert h == pytest.approx(expected, rel=2e-4)


def test_rec_design_form_equals_full_model_shaft_torque():
    full = two_inertia_full(LAB)
    design = rec_design_plant(_drive())
    w = np.logspace(1, 3.3, 30)
    path = torque_path(LAB_TR)
    expected = [path(1j * x) * full(1j * x)[0, 0] for x in w]
    got = [design.system(1j * x) for x in w]
    assert np.allclose(got, expected, rtol=1e-9)
    assert design.system.state_labels[design.velocity_state] == "dw"
    assert design.pade_states == (0, 1)


def test_conventional_gains_and_outer_pi():
    gains = speed_gains(SpeedRegulator("conventional", 20.0, 10.0), LAB.total_inertia)
    assert gains.k3 == pytest.approx(LAB.total_inertia * 20.0)
    assert gains.k1 == 10.0 and gains.k2 == pytest.approx(1 / 20)
    pi = outer_regulator(gains)
    # e -> u_o is K1 (1/s + K2) = 10 (1/s + 1/20): zero at -20 cancels the inner pole
    s = 2j
    assert pi(s)[0, 0] == pytest.approx(10 * (1 / s + 1 / 20))


def test_work_torque_gains():
    gains = speed_gains(SpeedRegulator("work_torque", 20.0, 5.0, closed_loop=10.0), 0.5)
    assert (gains.k1, gains.k2, gains.k3) == pytest.approx((5.0, 0.5, 0.5 * 20.0))
