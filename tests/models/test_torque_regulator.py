"""The second-order torque regulator (issue 21, deliverable 3): ``[torque_regulator] order = 2``.

``wr^2 / (s^2 + 2 zr wr s + wr^2)`` (``bandwidth`` = wr, ``damping`` = zr), the
form ``recgen identify`` fits, through the model, the design plant, the
departure-angle formulas, the simulator and a design that vets. Every number
is checked against the hand formula of the transfer function.
"""

from __future__ import annotations

import cmath
import dataclasses
import json
import math
import re
import shutil

import numpy as np
import pytest

from recgen.cli import main
from recgen.config import parse_config
from recgen.core.drive import TorqueRegulator
from recgen.core.errors import InputError
from recgen.core.scenarios import Scenario, SimSettings
from recgen.design.loop_plant import DelayCut, pade_closed, plant_model, stage_matrices
from recgen.io.resources import example_config
from recgen.models.pade import pade_delay
from recgen.models.speed_regulator import speed_gains
from recgen.models.stats import departure_angle_formula, drive_statistics, significant_time_lag
from recgen.models.torque_regulator import torque_lag, torque_path

WR, ZR = 500.0, 0.6
W = np.array([10.0, 150.0, 292.0, 500.0, 1200.0, 5000.0])


def _hand(w, wr=WR, zr=ZR):
    """wr^2 / (wr^2 - w^2 + j 2 zr wr w)."""
    return np.array([wr * wr / (wr * wr - x * x + 2j * zr * wr * x) for x in np.atleast_1d(w)])


def _ss_response(sys, w):
    a, b, c, d = (np.asarray(m) for m in (sys.A, sys.B, sys.C, sys.D))
    n = a.shape[0]
    return np.array([(c @ np.linalg.solve(1j * x * np.eye(n) - a, b) + d)[0, 0] for x in w])


def _lab(regulator: str, extra: str = "") -> str:
    text = example_config("lab_15hp").read_text(encoding="utf-8")
    text = re.sub(
        r"^\[torque_regulator\]\n(.*?\n)\n", f"[torque_regulator]\n{regulator}\n", text,
        count=1, flags=re.M | re.S,
    )  # fmt: skip
    # the lab's design_delay (8 ms) is its budget's over-estimate at 7.4 ms; at this
    # regulator's delay the budget's own total applies
    text = re.sub(r"^design_delay = .*$", "", text, count=1, flags=re.M)
    return text + extra


#: 7.5 ms outside the REC: the REC's 0.5 ms hold makes the budget's 8 ms design delay
ORDER2 = (
    f'order = 2\ndamping = {ZR}\nbandwidth = "{WR:g} rad/s"\ndelay = "7.5 ms"\npade_order = 2\n'
)


def test_the_lag_is_the_hand_formula():
    lag = torque_lag(WR, order=2, damping=ZR)
    np.testing.assert_allclose(_ss_response(lag, W), _hand(W), rtol=1e-12)
    assert lag.state_labels[-1] == "tau_a"
    reg = TorqueRegulator(WR, 0.0, order=2, damping=ZR)
    np.testing.assert_allclose(reg.response(W), _hand(W), rtol=1e-12)
    # the phase lag, past 90 deg above wr
    for x in W:
        assert reg.lag_angle(x) == pytest.approx(-cmath.phase(_hand(x)[0]), abs=1e-12)
    assert reg.lag_angle(WR) == pytest.approx(math.pi / 2.0, abs=1e-12)
    # order 1 unchanged: Tr/(s+Tr)
    one = TorqueRegulator(200.0, 0.0)
    assert one.lag_angle(292.0) == pytest.approx(math.atan(292.0 / 200.0), abs=1e-15)


def test_the_torque_path_is_the_pade_delay_then_the_lag():
    reg = TorqueRegulator(WR, 8e-3, 2, order=2, damping=ZR)
    path = torque_path(reg)
    pade = _ss_response(pade_delay(8e-3, 2), W)
    np.testing.assert_allclose(_ss_response(path, W), pade * _hand(W), rtol=1e-10)
    assert list(path.state_labels) == ["pade1", "pade2", "tau_rate", "tau_a"]


def test_the_design_plant_carries_the_regulator():
    """Torque reference -> shaft torque of the delay-free loop plant: R(jw) times the
    two-inertia shaft path (J2/JT)(w0^2 + 2 z w0 s)/(s^2 + 2 z w0 s + w0^2)."""
    drive = parse_config(_lab(ORDER2), "lab2.toml")
    m = drive.mechanics
    w0, z, share = m.resonance, m.damping_ratio, m.ripple_gain
    s = 1j * W
    shaft = share * (w0 * w0 + 2 * z * w0 * s) / (s * s + 2 * z * w0 * s + w0 * w0)
    tau, _speed = plant_model(m, drive.torque_regulator).response(W)
    np.testing.assert_allclose(tau, _hand(W) * shaft, rtol=1e-9)


def test_the_config_reads_order_and_damping():
    reg = parse_config(_lab(ORDER2), "lab2.toml").torque_regulator
    assert (reg.order, reg.damping, reg.bandwidth) == (2, ZR, WR)
    default = parse_config(_lab(ORDER2.replace(f"damping = {ZR}\n", "")), "d.toml")
    assert default.torque_regulator.damping == 0.7
    assert (
        parse_config(example_config("lab_15hp").read_text(), "l.toml").torque_regulator.order == 1
    )
    for text, where in (
        (ORDER2.replace("order = 2\n", "", 1), "[torque_regulator] damping"),
        (ORDER2.replace("order = 2", "order = 3", 1), "[torque_regulator] order"),
        (ORDER2.replace(f"damping = {ZR}", "damping = 0"), "[torque_regulator] damping"),
        (ORDER2.replace(f"damping = {ZR}", "damping = 2.5"), "[torque_regulator] damping"),
    ):
        with pytest.raises(InputError) as err:
            parse_config(_lab(text), "bad.toml")
        assert where in str(err.value)


def test_a_bad_damping_exits_2_naming_the_key(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(_lab(ORDER2.replace("order = 2\n", "", 1)), encoding="utf-8")
    assert main(["inspect", str(path)]) == 2
    err = capsys.readouterr().err
    assert "[torque_regulator] damping" in err and "order = 2" in err and "Traceback" not in err


def test_departure_angle_uses_the_regulators_phase():
    """Eq. 4.12 with the second-order phase, against the hand value and the root locus."""
    drive = parse_config(_lab(ORDER2), "lab2.toml")
    w0 = drive.mechanics.resonance
    lag = math.degrees(math.atan2(2 * ZR * WR * w0, WR * WR - w0 * w0))
    td = drive.torque_regulator.delay  # eq. 4.12's Td: the plant's, without sampling effects
    hand = 180.0 - lag - math.degrees(w0 * td)
    assert departure_angle_formula(w0, WR, td, order=2, damping=ZR) == pytest.approx(hand)
    st = drive_statistics(drive)
    assert st.departure_angle_deg == pytest.approx(hand, abs=1e-9)
    # without delay the formula and the locus of the (exact, delay-free) plant agree
    assert abs(st.departure_angle_no_delay_deg - st.departure_angle_locus_no_delay_deg) < 0.5
    # the significant time lag puts the angle at 90 deg
    stl = significant_time_lag(w0, WR, order=2, damping=ZR)
    assert stl == pytest.approx(st.significant_time_lag_s)
    assert departure_angle_formula(w0, WR, stl, order=2, damping=ZR) == pytest.approx(90.0)
    assert st.to_dict()["torque_regulator_order"] == 2
    assert st.to_dict()["torque_regulator_damping"] == ZR


def test_an_order_2_drive_designs_and_vets(tmp_path, capsys):
    path = tmp_path / "lab2.toml"
    path.write_text(_lab(ORDER2), encoding="utf-8")
    assert main(["design", str(path), "-o", str(tmp_path / "d")]) == 0
    out = capsys.readouterr().out
    assert "torque path: second order 500 rad/s, damping 0.6" in out
    assert "Design OK" in out
    design = json.loads((tmp_path / "d").read_text())
    assert design["ok"] is True


# ----------------------------------------------------------------------------- the simulator

gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")


def test_the_simulated_regulator_steps_like_the_hand_formula():
    """The exact ZOH matrices of the simulated plant: the applied torque's unit step response
    ``1 - e^{-zr wr t} (cos wd t + zr/sqrt(1 - zr^2) sin wd t)`` at every plant step."""
    from recgen.simulate.plant import build_plant, mechanics_of

    drive = parse_config(_lab(ORDER2), "lab2.toml")
    h = 1.0 / 18000.0
    plant = build_plant(drive, mechanics_of(drive), h)
    r = plant.regimes[()]
    x = np.zeros(plant.n)
    got = []
    for _ in range(200):
        x = r.phi @ x + r.g_new
        got.append(x[plant.i_tau_a])
    t = h * np.arange(1, 201)
    wd = WR * math.sqrt(1 - ZR * ZR)
    want = 1 - np.exp(-ZR * WR * t) * (
        np.cos(wd * t) + ZR / math.sqrt(1 - ZR * ZR) * np.sin(wd * t)
    )
    np.testing.assert_allclose(got, want, atol=1e-12)
    assert plant.torque_path == (2, WR, ZR)


@gcc
def test_an_order_2_drive_simulates_c_and_python_alike_and_as_design_vets():
    from recgen.simulate import run_scenario
    from recgen.simulate.ideal import ideal_loop
    from recgen.simulate.runner import design_filters, prepare

    drive = parse_config(_lab(ORDER2), "lab2.toml")
    des = design_filters(drive, ("rec",))
    sc = Scenario("short", duration=0.2, speed=0.5, load=0.1, load_step=0.4, load_step_time=0.02)
    st = SimSettings(adc_bits=12, tach="simple")
    c = run_scenario(drive, sc, compensation="rec", settings=st, designed=des)
    py = run_scenario(drive, sc, compensation="rec", settings=st, designed=des, engine="python")
    for name, col in py.columns.items():
        assert np.max(np.abs(c.columns[name] - col)) <= 1e-12, name
    # steady at the start: the second-order regulator's rate state at rest
    assert c.columns["applied_torque_pu"][0] == pytest.approx(0.1, abs=1e-12)
    assert np.max(np.abs(c.columns["applied_torque_pu"][:300] - 0.1)) < 1e-9
    # the ideal loop's poles hold those of the loop the design vets (same plant, gains, REC)
    inp, _ = prepare(drive, SimSettings(), sc, "rec", des)
    rec = des.filter_stage("rec").continuous
    loop = ideal_loop(inp, rec.state_space(), "rec")
    ours = np.linalg.eigvals(pade_closed(DelayCut(loop.a, loop.b_ud, loop.c_v), 8e-3, 2))
    gains = speed_gains(drive.speed_regulator, drive.mechanics.total_inertia, des.rec_derate)
    cut = stage_matrices(
        plant_model(drive.mechanics, drive.torque_regulator),
        rec.state_space(),
        None,
        gains,
        "outer",
    )
    theirs = np.linalg.eigvals(pade_closed(cut, 8e-3, 2))
    for p in theirs:
        assert np.min(np.abs(ours - p)) <= 1e-6 * max(abs(p), 1.0)
    assert len(ours) == len(theirs) + 1  # the motor angle the tach integrates


def test_the_simulation_what_if_still_squares_a_first_order_lag():
    """``[simulation] torque_regulator_order = 2`` on a first-order drive: (Tr/(s+Tr))^2."""
    from recgen.simulate.plant import build_plant, mechanics_of

    # 7.5 ms: a whole number of plant steps, so the new sample drives each step whole
    text = example_config("lab_15hp").read_text().replace('delay = "7.4 ms"', 'delay = "7.5 ms"')
    drive = parse_config(text, "lab.toml")
    h = 1.0 / 18000.0
    plant = build_plant(drive, mechanics_of(drive), h, order=2)
    r = plant.regimes[()]
    x = np.zeros(plant.n)
    for _ in range(100):
        x = r.phi @ x + r.g_new
    t, tr = 100 * h, 200.0
    assert x[plant.i_tau_a] == pytest.approx(1 - math.exp(-tr * t) * (1 + tr * t), abs=1e-12)
    assert dataclasses.astuple(drive.torque_regulator)[3] == 1


def test_the_control_charts_plants_carry_the_regulator():
    """The Monte Carlo chart's closed-form plant = the state-space design plant (exact delay)."""
    from recgen.design.control_chart import plant_responses

    drive = parse_config(_lab(ORDER2), "lab2.toml")
    m, tr = drive.mechanics, drive.torque_regulator
    params = np.array([[tr.bandwidth, tr.delay, m.stiffness, m.motor_inertia, m.load_inertia]])
    gt, gw = plant_responses(params, m.damping, W, order=2, regulator_damping=ZR)
    tau, speed = plant_model(m, tr).response(W)
    delay = np.exp(-1j * W * tr.delay)
    np.testing.assert_allclose(gt[0], tau * delay, rtol=1e-9)
    np.testing.assert_allclose(gw[0], speed * delay, rtol=1e-9)
