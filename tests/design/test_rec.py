"""REC design against the thesis' pole lists, python-control, scipy and hand results."""

import json
import math
from dataclasses import replace

import control
import numpy as np
import pytest
import scipy.signal as sig
from _design_keys import REC_KEYS

from recgen.core.drive import Drive, NotchSpec, RecSpec, SpeedRegulator, TorqueRegulator, TwoInertia
from recgen.core.errors import DesignError, InputError
from recgen.design.delay_budget import design_regulator
from recgen.design.ltr import grid_margins
from recgen.design.rec import LTR_FLOOR_FACTOR, LTR_LADDER, design_rec, lqe_gain
from recgen.models import rec_design_plant

LBF_IN = 0.1129848290276167  # N m, exact
T_B = 6593 * LBF_IN
W_B = 150 * 2 * math.pi / 60


def _pu(x):
    return W_B * x * LBF_IN / T_B


# The thesis designs both for 8 ms: 7.5 ms outside the compensator plus the hold's half
# of the 1 ms sample (recgen.design.delay_budget, issue 20).
LAB = Drive(
    "lab",
    TwoInertia(_pu(87.7), _pu(36.9), _pu(2215800), _pu(15)),
    TorqueRegulator(200.0, 0.0075, 2),
    SpeedRegulator("conventional", 20.0, 10.0),
    RecSpec(target_damping=0.25, ltr_q=100.0),
    NotchSpec(),
)
MILL = Drive(
    "mill",
    TwoInertia.from_statistics(114.0, 69.0, 0.71),
    TorqueRegulator(200.0, 0.0075, 1),
    SpeedRegulator("conventional", 20.0, 10.0),
    RecSpec(target_damping=0.3, dc_block=100.0),
    NotchSpec(),
)


def _with(drive, **rec):
    return replace(drive, rec=replace(drive.rec, **rec))


@pytest.fixture(scope="module")
def lab_est():
    return design_rec(LAB)


@pytest.fixture(scope="module")
def lab_comp():
    return design_rec(_with(LAB, dynamics="compensator"))


def _match(actual, expected, rel):
    """Every expected pole has an actual one within ``rel`` of its magnitude."""
    for e in expected:
        d = min(abs(a - e) for a in actual)
        assert d <= rel * abs(e), (e, actual)


THESIS_EST = [-375 + 216.51j, -375 - 216.51j, -383.37 + 713.50j, -383.37 - 713.50j, -770.51]
THESIS_COMP = [-176.95, -267.45 + 772.35j, -267.45 - 772.35j, -852.36 + 434.39j, -852.36 - 434.39j]


def test_lab_estimator_poles_thesis_7_1_4(lab_est):
    assert len(lab_est.estimator_poles) == 5
    _match(lab_est.estimator_poles, THESIS_EST, 0.005)


def test_lab_compensator_poles_thesis_7_1_4(lab_est):
    assert len(lab_est.compensator_poles) == 5
    _match(lab_est.compensator_poles, THESIS_COMP, 0.02)


def test_lab_estimator_rec_is_third_order_with_estimator_poles(lab_est):
    assert lab_est.order == 3
    assert lab_est.full_order == 5
    # The reduced filter keeps the three non-Pade estimator poles (thesis 7.1.3).
    _match(lab_est.poles, THESIS_EST[2:], 0.005)
    assert lab_est.reduction_error < 1e-9


def test_lab_dc_gain_and_sign_convention(lab_est):
    # Thesis "about -0.51" is y = Km x_hat (subtracted); the delivered filter adds -k y.
    assert lab_est.feedback_dc_gain == pytest.approx(-0.51, abs=0.01)
    assert lab_est.dc_gain == pytest.approx(-lab_est.output_gain * lab_est.feedback_dc_gain)
    assert lab_est.load_offset == pytest.approx(abs(lab_est.dc_gain))


def test_reduced_filter_equals_full_python_control(lab_est):
    """Reduced zpk against the unreduced 5-state filter evaluated by python-control."""
    plant = rec_design_plant(LAB, reg=design_regulator(LAB))
    a, b, c = plant.system.A, plant.system.B, plant.system.C
    km = np.array([lab_est.state_feedback_gain])
    kf = lqe_gain(a, b, c, 100.0)
    full = control.ss(a - kf @ c, kf, -km, [[0.0]])
    w = np.logspace(0, 3.5, 50)
    ref = np.array([complex(full(1j * x)) for x in w])
    got = lab_est.filter.frequency_response(w)
    assert np.max(np.abs(got - ref) / np.abs(ref)) < 1e-8


def test_lqr_target_met_and_pair_is_the_resonance(lab_est):
    assert lab_est.achieved_damping == pytest.approx(0.25, abs=1e-3)
    # Independent: python-control's lqr with the found weight.
    plant = rec_design_plant(LAB, reg=design_regulator(LAB))
    n = plant.system.nstates
    q = np.zeros((n, n))
    q[plant.velocity_state, plant.velocity_state] = lab_est.lqr_weight
    k, _, poles = control.lqr(plant.system.A, plant.system.B, q, 1.0)
    res = poles[np.argmin(np.abs(poles - lab_est.resonant_pole))]
    assert -res.real / abs(res) == pytest.approx(0.25, abs=1e-3)
    assert np.allclose(k.ravel(), lab_est.state_feedback_gain, rtol=1e-6)
    # Not the Pade pair (which stays at -375 +- 216.51j) and near the open-loop 292 rad/s.
    assert abs(res - (-375 + 216.51j)) > 50
    assert 250 < abs(res) < 350


def test_mill_lqr_target_and_dc_block_order(request):
    d = design_rec(MILL)
    assert d.achieved_damping == pytest.approx(0.3, abs=1e-3)
    assert d.order == 4  # 1st-order Pade removed, DC block added
    assert d.dc_gain == pytest.approx(0.0, abs=1e-12)
    assert 0.0 in d.zeros and -100.0 in d.poles
    assert d.reduction_error < 1e-9


def test_impossible_target_fails_with_largest_reachable():
    with pytest.raises(DesignError) as err:
        design_rec(_with(LAB, target_damping=0.95))
    assert err.value.exit_code == 1
    msg = str(err.value)
    assert "rec.target_damping" in msg
    # Cheap-control limit: the resonant pair goes to infinity on the 2nd-order
    # Butterworth pattern (relative degree 2 from tau_ref to dw), damping 1/sqrt(2).
    best = float(msg.split("at most to ")[1].split(" ")[0])
    assert best == pytest.approx(1 / math.sqrt(2), abs=0.005)


def test_mill_compensator_dynamics_derating_thesis_14_1_1():
    d = design_rec(_with(MILL, dynamics="compensator", dc_block=None, derate_inner="auto"))
    assert d.derating_db == pytest.approx(-4.0, abs=0.5)
    # 1 - R2 = observer polynomial / compensator polynomial (thesis 6.26) at s = 0.
    ratio = np.prod(-np.array(d.estimator_poles)) / np.prod(-np.array(d.compensator_poles))
    assert d.one_minus_r2_dc == pytest.approx(ratio.real, rel=1e-8)
    assert d.derate_inner == pytest.approx(10 ** (d.derating_db / 20), rel=1e-12)


def test_lab_derating_from_pole_lists(lab_est):
    """The thesis' own pole lists give about -1.2 dB at DC (domain brief)."""
    ratio = np.prod(-np.array(THESIS_EST)) / np.prod(-np.array(THESIS_COMP))
    assert lab_est.derating_db == pytest.approx(20 * math.log10(ratio.real), abs=0.15)
    assert lab_est.derate_inner == 1.0  # derate_inner None
    assert design_rec(_with(LAB, derate_inner=0.8)).derate_inner == 0.8


def test_rec_loop_sign_compensator_dynamics(lab_comp):
    """Closing H positively on the Pade plant gives separation: sf poles U estimator poles."""
    plant = rec_design_plant(LAB, reg=design_regulator(LAB)).system
    f = lab_comp.filter
    h = control.ss(*f.state_space())
    cl = control.feedback(plant, h, sign=+1).poles()
    expected = np.concatenate([lab_comp.state_feedback_poles, lab_comp.estimator_poles])
    _match(cl, expected, 1e-4)  # the Pade pair is double: sqrt(eps) sensitivity
    res = cl[np.argmin(np.abs(cl - lab_comp.resonant_pole))]
    assert -res.real / abs(res) == pytest.approx(0.25, abs=1e-3)
    assert lab_comp.rec_loop_damping == pytest.approx(0.25, abs=1e-3)
    # And the wrong sign would not damp it.
    bad = control.feedback(plant, h, sign=-1).poles()
    bad_res = bad[np.argmin(np.abs(bad - lab_comp.resonant_pole))]
    assert -bad_res.real / abs(bad_res) < 0.2


def test_compensator_dynamics_keeps_full_order(lab_comp):
    assert lab_comp.order == 5
    _match(lab_comp.poles, THESIS_COMP, 0.02)


def test_noise_gain_against_scipy_impulse_response(lab_est):
    """sqrt(sum h^2) of the (prewarped) bilinear filter, by scipy's zpk route."""
    f = lab_est.filter
    assert f.prewarp == pytest.approx(LAB.mechanics.resonance)
    # Prewarped bilinear = plain bilinear at fs' = w / (2 tan(w T / 2)).
    fs = f.prewarp / (2 * math.tan(f.prewarp * f.sample_time / 2))
    zd, pd, kd = sig.bilinear_zpk(f.zeros, f.poles, f.gain, fs)
    b, a = sig.zpk2tf(zd, pd, kd)
    _, (h,) = sig.dimpulse((b, a, 1.0), n=20000)
    assert lab_est.noise_gain == pytest.approx(math.sqrt(np.sum(h**2)), rel=1e-6)


def test_auto_ltr_q_meets_its_stated_criterion():
    d = design_rec(_with(LAB, ltr_q=None))
    assert d.ltr_q_auto and d.ltr_q in LTR_LADDER
    assert d.ltr_error <= LTR_FLOOR_FACTOR * d.ltr_error_best
    # Independent recomputation of the criterion at the chosen q and the rung below.
    plant = rec_design_plant(LAB, reg=design_regulator(LAB)).system
    a, b, c = plant.A, plant.B, plant.C
    km = np.array([d.state_feedback_gain])
    w = np.logspace(math.log10(LAB.mechanics.resonance / 100), math.log10(29209), 1500)

    def err(q):
        kf = lqe_gain(a, b, c, q)
        ideal = control.ss(a, b, km, 0)
        comp = control.ss(a - kf @ c - b @ km, kf, km, 0)
        li = np.array([complex(ideal(1j * x)) for x in w])
        lr = np.array([complex((comp * plant)(1j * x)) for x in w])
        return np.max(np.abs(li - lr) / np.abs(1 + li))

    assert err(d.ltr_q) == pytest.approx(d.ltr_error, rel=1e-6)
    below = LTR_LADDER[LTR_LADDER.index(d.ltr_q) - 1]
    assert err(below) > LTR_FLOOR_FACTOR * d.ltr_error_best


def test_ideal_loop_has_lqr_phase_margin(lab_est):
    """Kalman's inequality: an LQR loop has at least 60 deg phase margin."""
    assert lab_est.recovery.ideal.phase_margin_deg >= 60.0
    assert lab_est.recovery.recovered.phase_margin_deg < lab_est.recovery.ideal.phase_margin_deg


def test_grid_margins_against_python_control():
    loop = control.tf([2000.0], [1.0, 30.0, 300.0, 1000.0])
    w = np.logspace(-1, 3, 4000)
    lw = np.array([complex(loop(1j * x)) for x in w])
    gm, pm, *_ = control.stability_margins(loop)
    m = grid_margins(lw, w)
    assert m.gain_margin_up == pytest.approx(gm, rel=1e-3)
    assert m.phase_margin_deg == pytest.approx(pm, abs=0.05)


def test_warnings_sensor_bandwidth_and_clamp():
    d = design_rec(_with(LAB, sensor_bandwidth=600.0, output_clamp=0.3))
    text = " ".join(d.warnings)
    assert "sensor bandwidth" in text and "3 x the resonance" in text
    assert "clamp" in text  # 0.51 pu offset over a 0.3 pu clamp
    assert design_rec(_with(LAB, sensor_bandwidth=2000.0)).warnings == ()


def test_pole_beyond_nyquist_is_a_design_error():
    with pytest.raises(DesignError, match="Nyquist"):
        design_rec(_with(LAB, sample_time=0.005))  # Nyquist 628 rad/s < 770


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("target_damping", 1.5),
        ("dynamics", "observer"),
        ("ltr_q", -1.0),
        ("output_gain", 0.0),
        ("dc_block", -5.0),
        ("derate_inner", "sometimes"),
    ],
)
def test_bad_rec_input(field, value):
    with pytest.raises(InputError, match=f"rec.{field}") as err:
        design_rec(_with(LAB, **{field: value}))
    assert err.value.exit_code == 2


def test_to_dict_is_json_with_issue_keys(lab_est):
    d = json.loads(json.dumps(lab_est.to_dict(), allow_nan=False))
    for key in REC_KEYS:
        assert key in d
    assert d["order"] == 3 and len(d["poles"]) == 3 and len(d["poles"][0]) == 2
    assert d["gain"] == pytest.approx(lab_est.filter.gain)
