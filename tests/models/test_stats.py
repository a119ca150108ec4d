"""Drive statistics against hand calculations from the raw thesis numbers."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import scipy.linalg

from recgen.commands.common import load_drive
from recgen.core.drive import (
    Drive,
    MultiMass,
    NotchSpec,
    RecSpec,
    SpeedRegulator,
    Spring,
    TorqueRegulator,
    TwoInertia,
)
from recgen.io.resources import example_config
from recgen.models import multimass as mmod
from recgen.models.plant import drive_plant
from recgen.models.stats import departure_angle_root_locus, drive_statistics

# Thesis tables 5-1, 5-2 in their own units (in-lbf-s^2, in-lbf/rad, in-lbf-s/rad, in-lbf)
J1, J2, K, L, TB = 87.7, 36.9, 2_215_800.0, 15.0, 6593.0
WB = 150.0 * 2.0 * math.pi / 60.0  # 150 rpm in rad/s
TR, TD = 200.0, 8e-3


def _lab_by_hand(damping: float = L, delay: float = TD, order: int = 2) -> Drive:
    """The lab drive built from the dataclasses: J_pu = w_b J / T_b, K_pu = w_b K / T_b."""
    pu = WB / TB
    mech = TwoInertia(J1 * pu, J2 * pu, K * pu, damping * pu)
    return Drive(
        name="lab",
        mechanics=mech,
        torque_regulator=TorqueRegulator(TR, delay, order),
        speed_regulator=SpeedRegulator("conventional", 20.0, 10.0),
        rec=RecSpec(),
        notch=NotchSpec(frequency=285.0),
    )


def _hand_w0() -> float:
    return math.sqrt(K * (J1 + J2) / (J1 * J2))


@pytest.fixture(scope="module")
def lab_file_stats():
    return drive_statistics(load_drive(example_config("lab_15hp")))


@pytest.mark.parametrize("source", ["hand", "file"])
def test_lab_statistics_match_the_thesis_numbers(source, lab_file_stats):
    st = drive_statistics(_lab_by_hand()) if source == "hand" else lab_file_stats
    # the file states the thesis' 7.4 ms budget outside the compensator (issue 20)
    td = TD if source == "hand" else 7.4e-3
    w0 = _hand_w0()
    wz = math.sqrt(K / J2)
    jpu = WB * (J1 + J2) / TB
    # against the hand calculation (the model's arithmetic only): tight
    assert st.resonance_rad_s == pytest.approx(w0, rel=1e-9)
    assert st.antiresonance_rad_s == pytest.approx(wz, rel=1e-9)
    assert st.inertia_pu_s == pytest.approx(jpu, rel=1e-9)
    assert st.motor_inertia_pu_s == pytest.approx(WB * J1 / TB, rel=1e-9)
    assert st.ripple_gain == pytest.approx(36.9 / 124.6, rel=1e-12)
    zeta = L / (2.0 * math.sqrt(K * J1 * J2 / (J1 + J2)))
    assert st.damping_ratio == pytest.approx(zeta, rel=1e-9)
    stl = (math.pi / 180.0) * (90.0 - math.degrees(math.atan(w0 / TR))) / w0
    assert st.significant_time_lag_s == pytest.approx(stl, rel=1e-9)
    phi0 = 180.0 - math.degrees(math.atan(w0 / TR))
    assert st.departure_angle_no_delay_deg == pytest.approx(phi0, rel=1e-12)
    assert st.departure_angle_deg == pytest.approx(phi0 - w0 * td * 180.0 / math.pi, rel=1e-9)
    # against the printed thesis values (their rounding)
    assert st.inertia_pu_s == pytest.approx(0.297, abs=0.0005)
    assert st.resonance_rad_s == pytest.approx(292.0, abs=0.5)
    assert st.resonance_hz == pytest.approx(46.5, abs=0.05)
    assert st.antiresonance_rad_s == pytest.approx(245.0, abs=0.5)
    assert st.ripple_gain == pytest.approx(0.296, abs=0.0005)
    assert st.significant_time_lag_s == pytest.approx(2.06e-3, abs=0.005e-3)
    assert st.departure_angle_no_delay_deg == pytest.approx(124.4, abs=0.05)


def test_significant_time_lag_at_100_rad_s_is_11_07_ms():
    from recgen.models.stats import significant_time_lag

    # domain brief: 11.07 ms at 100 rad/s (Tr 200 rad/s)
    assert significant_time_lag(100.0, 200.0) == pytest.approx(11.07e-3, abs=0.005e-3)
    # and it is the delay that puts eq. 4.12 at exactly 90 degrees
    from recgen.models.stats import departure_angle_formula

    assert departure_angle_formula(100.0, 200.0, significant_time_lag(100.0, 200.0)) == (
        pytest.approx(90.0, abs=1e-9)
    )


def test_resonant_gain_is_the_shaft_torque_peak_of_the_hand_transfer_function():
    st = drive_statistics(_lab_by_hand())
    w0 = _hand_w0()
    s = 1j * w0
    jt = J1 + J2
    peak = abs(J2 * (L * s + K) / (J1 * J2 * s**2 + L * jt * s + K * jt))  # physical units
    assert st.resonant_gain == pytest.approx(peak, rel=1e-9)
    assert st.resonant_gain == pytest.approx(149.77, abs=0.01)


def _pade2_phase_deg(w: float, td: float) -> float:
    """Phase of (1 - sT/2 + (sT)^2/12) / (1 + sT/2 + (sT)^2/12) at s = jw (hand)."""
    x = w * td
    re, im = 1.0 - x * x / 12.0, x / 2.0
    return math.degrees(math.atan2(-im, re) - math.atan2(im, re))


def test_root_locus_departure_angle_of_the_undamped_pade_plant_is_exact():
    # zero damping: the resonant pole is at j w0 exactly, so the angle condition gives
    # 180 - atan(w0/Tr) + phase(Pade(j w0)) (the Pade's poles and zeros, by hand)
    drive = _lab_by_hand(damping=0.0)
    st = drive_statistics(drive)
    w0 = _hand_w0()
    expect = 180.0 - math.degrees(math.atan(w0 / TR)) + _pade2_phase_deg(w0, TD)
    assert st.departure_angle_locus_deg == pytest.approx(expect, abs=1e-6)
    assert st.departure_angle_locus_no_delay_deg == pytest.approx(
        180.0 - math.degrees(math.atan(w0 / TR)), abs=1e-6
    )
    # eq. 4.12 uses the exact delay: the Pade's phase error at w0 is the whole difference
    assert st.departure_angle_deg - st.departure_angle_locus_deg == pytest.approx(
        -math.degrees(w0 * TD) - _pade2_phase_deg(w0, TD), abs=1e-6
    )
    assert st.departure_angles_differ  # 3.9 deg apart: reported both


def test_root_locus_departure_angle_matches_a_small_gain_closed_loop():
    # independent: close the inner loop with a tiny gain and watch the resonant pole move
    drive = _lab_by_hand()
    plant = drive_plant(drive.mechanics, drive.torque_regulator)
    a = np.asarray(plant.A)
    b = np.asarray(plant.B)[:, plant.input_labels.index("tau_ref")]
    c = np.asarray(plant.C)[plant.output_labels.index("w_motor"), :]
    p0 = scipy.linalg.eigvals(a)
    target = p0[np.argmin(np.abs(p0 - 1j * _hand_w0()))]
    k = 1e-5
    p1 = scipy.linalg.eigvals(a - k * np.outer(b, c))
    moved = p1[np.argmin(np.abs(p1 - target))]
    angle = math.degrees(np.angle(moved - target))
    assert departure_angle_root_locus(drive.mechanics, drive.torque_regulator) == pytest.approx(
        angle, abs=0.01
    )


def test_mill_statistics_from_the_bundled_example():
    st = drive_statistics(load_drive(example_config("mill_stand")))
    assert st.resonance_rad_s == pytest.approx(114.0, rel=1e-12)
    assert st.antiresonance_rad_s == pytest.approx(69.0, rel=1e-12)
    assert st.inertia_pu_s == pytest.approx(0.71, rel=1e-12)
    # hand: J1 = JT (wz/w0)^2, J2 = JT - J1
    j1 = 0.71 * (69.0 / 114.0) ** 2
    assert st.motor_inertia_pu_s == pytest.approx(j1, rel=1e-12)
    assert st.ripple_gain == pytest.approx(1.0 - (69.0 / 114.0) ** 2, rel=1e-12)
    assert st.ripple_gain == pytest.approx(0.63, abs=0.005)  # table 11-2
    assert st.load_inertia_pu_s / st.motor_inertia_pu_s == pytest.approx(1.74, abs=0.015)
    assert st.damping_ratio == 0.0
    assert st.resonant_gain is None
    d = st.to_dict()
    assert d["resonant_gain"] is None
    json.dumps(d, allow_nan=False)  # no inf/nan reaches JSON
    # 7.5 ms outside the compensator (the thesis' lumped 8 ms less the 0.5 ms hold; issue 20)
    phi = 180.0 - math.degrees(math.atan(114.0 / 200.0)) - math.degrees(114.0 * 7.5e-3)
    assert st.departure_angle_deg == pytest.approx(phi, rel=1e-12)
    assert "natural_frequencies_hz" not in d


def test_multimass_drive_reports_modes_and_the_equivalent_model():
    # a 4-inertia chain (motor, coupling hub, gearbox, rolls) in per unit, damped shafts
    j = (0.20, 0.02, 0.05, 0.40)
    ks = (3000.0, 1500.0, 900.0)
    mm = MultiMass(
        inertias=j,
        springs=tuple(Spring(i, i + 1, k, 0.3) for i, k in enumerate(ks)),
        gear_ratios=(1.0, 1.0, 0.58, 0.58),
        load_split=(0.0, 0.0, 0.0, 1.0),
        sensor_spring=0,
        names=("motor", "hub", "gearbox", "rolls"),
    )
    eq = mmod.equivalent_two_inertia(mm)
    drive = Drive(
        name="chain",
        mechanics=eq,
        torque_regulator=TorqueRegulator(200.0, 8e-3, 1),
        speed_regulator=SpeedRegulator("conventional", 20.0, 10.0),
        rec=RecSpec(),
        notch=NotchSpec(frequency=100.0),
        multimass=mm,
    )
    st = drive_statistics(drive)
    jm = np.diag(j)
    km = np.zeros((4, 4))
    for i, k in enumerate(ks):  # by hand: + k on both diagonals, - k off the diagonal
        km[i, i] += k
        km[i + 1, i + 1] += k
        km[i, i + 1] -= k
        km[i + 1, i] -= k
    ref = np.sqrt(np.clip(scipy.linalg.eigh(km, jm, eigvals_only=True), 0, None)) / (2 * math.pi)
    hz = st.multimass.natural_frequencies_hz
    assert hz[0] == 0.0
    assert np.allclose(hz[1:], ref[1:], rtol=1e-10)
    assert st.resonance_rad_s == pytest.approx(2 * math.pi * ref[1], rel=1e-9)
    assert st.multimass.sensor_shaft == "K12"
    d = st.to_dict()
    assert d["natural_frequencies_hz"] == list(hz)
    assert set(d["modes"][1]["shape"]) == {"motor", "hub", "gearbox", "rolls"}
    assert d["equivalent_two_inertia"]["resonance_rad_s"] == pytest.approx(2 * math.pi * ref[1])
    # rigid-body mode: every inertia moves alike, no shaft twists
    assert d["modes"][0]["shape"] == pytest.approx(dict.fromkeys(d["modes"][0]["shape"], 1.0))
    assert all(abs(t) < 1e-9 for t in d["modes"][0]["shaft_twist"].values())
    assert st.damping_ratio == pytest.approx(st.multimass.modal_damping_ratios[1], rel=1e-9)
    json.dumps(d, allow_nan=False)
