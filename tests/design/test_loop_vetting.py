"""Loop vetting (recgen.design.loop_*) against hand results, python-control and the thesis."""

from __future__ import annotations

import dataclasses
import math
import warnings

import control
import numpy as np
import pytest
from _closed_loop import (
    closed_loop_poles,
    closed_loop_responses,
    damped_pairs,
    loop_regulator_by_hand,
    resonant_peak,
)

from recgen.commands.common import load_drive
from recgen.design.delay_margins import loop_margins, rhp_roots_exact_delay
from recgen.design.loop_plant import pade_closed, plant_model, stage_matrices
from recgen.design.loop_vetting import vet_loop, vet_multimass
from recgen.design.notch import design_notch
from recgen.design.rec import design_rec
from recgen.io.resources import example_config
from recgen.models.plant import drive_plant
from recgen.models.speed_regulator import speed_gains


@pytest.fixture(scope="module")
def lab():
    drive = load_drive(example_config("lab_15hp"))
    return drive, design_rec(drive)


@pytest.fixture(scope="module")
def mill():
    # the thesis' REC, designed for the loop's own 8 ms (the example over-estimates it on
    # purpose, 11 ms, which these checks of the design model do not want)
    drive = _thesis_design(load_drive(example_config("mill_stand")))
    return drive, design_rec(drive), design_notch(drive)


def _thesis_design(drive):
    """``drive`` with its REC designed for the budget's own total (no design_delay)."""
    return dataclasses.replace(drive, rec=dataclasses.replace(drive.rec, design_delay=None))


def _vet(drive, compensation="none", filt=None, derate=1.0, inner=None, outer=None):
    reg = drive.speed_regulator
    if inner is not None:
        reg = dataclasses.replace(reg, inner=inner, outer=outer)
    plant = plant_model(drive.mechanics, loop_regulator_by_hand(drive))  # as vet_drive
    m = drive.mechanics
    return vet_loop(plant, reg, m.total_inertia, m.resonance, compensation, filt, derate)


@pytest.mark.parametrize(("delay", "roots"), [(1.1, 0), (1.3, 2)])
def test_exact_delay_root_count_first_order(delay, roots):
    """s + 1 + 2 exp(-sT): stable iff T < acos(-1/2)/sqrt(3) = 1.2092 (hand result)."""
    assert math.acos(-0.5) / math.sqrt(3.0) == pytest.approx(1.2092, abs=1e-4)
    n = rhp_roots_exact_delay(np.array([[-1.0]]), np.array([1.0]), np.array([-2.0]), delay)
    assert n == roots


def test_margins_integrator_with_delay():
    """L = k e^{-sT}/s: PM = 90 - kT deg-rad, DM = (pi/2 - kT)/k, GM at w = pi/(2T)."""
    k, t = 10.0, 0.05
    m = loop_margins(lambda w: k * np.exp(-1j * w * t) / (1j * w), 0.1, 1e3)
    assert m.gain_crossover_rad_s == pytest.approx(k, rel=1e-9)
    assert m.phase_margin_deg == pytest.approx(90.0 - math.degrees(k * t), abs=1e-6)
    assert m.delay_margin_s == pytest.approx((math.pi / 2 - k * t) / k, rel=1e-8)
    assert m.phase_crossover_rad_s == pytest.approx(math.pi / (2 * t), rel=1e-9)
    assert m.gain_margin_db == pytest.approx(20 * math.log10(math.pi / (2 * t) / k), abs=1e-6)
    w = np.geomspace(0.1, 1e3, 200001)
    brute = np.min(np.abs(1 + k * np.exp(-1j * w * t) / (1j * w)))
    assert m.modulus_margin == pytest.approx(brute, abs=1e-6)


def _cascade_delay(delay: float, sections: int) -> control.StateSpace:
    """(1 - sT/2N)/(1 + sT/2N) ^ N: an independent rational delay, accurate to high w."""
    h = delay / sections
    sec = control.ss([[-2.0 / h]], [[1.0]], [[-4.0 / h]], [[1.0]])  # (1 - sh/2)/(1 + sh/2)
    out = sec
    for _ in range(sections - 1):
        out = control.series(out, sec)
    return out


def _count_with_cascade(loop, delay: float, sections: int = 60) -> int:
    pd = _cascade_delay(delay, sections)
    ad, bd, cd, dd = (np.asarray(x, dtype=float) for x in (pd.A, pd.B, pd.C, pd.D))
    a = np.block(
        [
            [loop.a + dd[0, 0] * np.outer(loop.b_ud, loop.c_v), np.outer(loop.b_ud, cd[0])],
            [np.outer(bd[:, 0], loop.c_v), ad],
        ]
    )
    return int(np.sum(np.linalg.eigvals(a).real > 1e-9))


def test_pade_closure_matches_python_control(lab):
    """Final closed-loop poles equal python-control's interconnection of the same blocks."""
    drive, rd = lab
    m = drive.mechanics
    gains = speed_gains(drive.speed_regulator, m.total_inertia)
    plant = drive_plant(m, loop_regulator_by_hand(drive), "pade")  # the loops' delay
    rec = control.ss(*rd.filter.state_space(), inputs=["tau_s"], outputs=["tau_rec"])
    k1, k2, k3 = gains.k1, gains.k2, gains.k3
    outer = control.ss(
        [[0.0]], [[1.0, -1.0]], [[k1]], [[k1 * k2, -k1 * k2]], inputs=["w_ref", "w_motor"]
    )
    outer.output_labels = ["u_o"]
    inner = control.ss([], [], [], [[k3, -k3]], inputs=["u_o", "w_motor"], outputs=["tau_spd"])
    total = control.summing_junction(["tau_spd", "tau_rec"], "tau_ref")
    with warnings.catch_warnings():  # tau_load and w_load stay unconnected on purpose
        warnings.simplefilter("ignore", UserWarning)
        sys = control.interconnect(
            [plant, rec, outer, inner, total], inplist=["w_ref"], outlist=["w_motor"]
        )
    ours = _vet(drive, "rec", rd.filter).closed_loop_poles
    ref = np.linalg.eigvals(sys.A)
    key = lambda z: (round(abs(z), 6), z.imag)  # noqa: E731
    assert len(ours) == len(ref)
    assert np.allclose(sorted(ours, key=key), sorted(ref, key=key), rtol=1e-7, atol=1e-7)


def test_lab_rec_on_20_10(lab):
    """Thesis 8.3: estimator REC, k = 0.55, inner loop derated 3 dB, on 20/10.

    The thesis' final lab design (figures 8-9, 8-10): dominant resonant pair at 20 %
    damping, speed regulator pole moved out to 13 rad/s, inertial pole at 20 rad/s.
    Pairs and real poles against the hand-assembled loop (tests/support/_closed_loop.py), closed
    through the budget's 7.9 ms (7.4 ms outside the REC + half a sample; the REC designed
    for 8 ms): 22.6 % and 11.9 rad/s (21.9 % at 8 ms before issue 20 split the budget).
    """
    drive, rd = lab
    assert rd.order == 3
    assert rd.output_gain == 0.55
    assert rd.derate_inner == pytest.approx(10 ** (-3 / 20), rel=1e-4)  # 3 dB
    r = _vet(drive, "rec", rd.filter, rd.derate_inner)
    assert r.stable and r.stable_exact_delay
    assert r.verdict == "stable"
    m, tr = drive.mechanics, loop_regulator_by_hand(drive)
    poles = closed_loop_poles(m, tr, 20.0, 10.0, "rec", rd.filter, rd.derate_inner)
    _pairs_match(r, damped_pairs(poles))
    assert r.min_resonant_damping == pytest.approx(0.226, abs=0.001)  # hand loop: 22.6 %
    assert r.min_resonant_damping == pytest.approx(0.20, abs=0.03)  # thesis: about 20 %
    real = sorted(-p.real for p in poles if abs(p.imag) < 1e-9 and p.real < 0)
    assert r.rigid_body_pole_rad_s == pytest.approx(real[0], rel=1e-9)
    assert r.rigid_body_pole_rad_s == pytest.approx(13.0, rel=0.1)  # thesis: about 13 rad/s
    assert real[1] == pytest.approx(20.0, rel=0.05)  # thesis: inertial pole at 20 rad/s


def test_mill_uncompensated_10_5_marginal(mill):
    """Thesis 11.3: 10/5 stable with the 1st-order Pade at ~20 Hz, just unstable exactly."""
    drive, _, _ = mill
    r = _vet(drive, inner=10.0, outer=5.0)
    assert r.stable
    res = min(r.resonant_pairs, key=lambda p: p.damping)
    assert res.frequency_rad_s / (2 * math.pi) == pytest.approx(20.0, rel=0.1)
    assert res.damping < 0.02
    assert r.verdict in ("marginal", "pade-only")
    # the exact-delay count agrees with an independent 60-section rational delay
    plant = plant_model(drive.mechanics, loop_regulator_by_hand(drive))
    reg = dataclasses.replace(drive.speed_regulator, inner=10.0, outer=5.0)
    gains = speed_gains(reg, drive.mechanics.total_inertia)
    loop = stage_matrices(plant, None, None, gains, "outer")
    assert r.final.unstable_roots_exact_delay == _count_with_cascade(loop, plant.delay)
    # ... and the Pade verdict with eig of the Pade closure
    assert np.all(np.linalg.eigvals(pade_closed(loop, plant.delay, 1)).real < 0)


def test_mill_uncompensated_20_10_unstable(mill):
    """Thesis 11.3: 20/10 is unstable; the inner locus crosses at about 126 rad/s."""
    drive, _, _ = mill
    r = _vet(drive)
    assert not r.stable and not r.stable_exact_delay
    inner = next(s for s in r.stages if s.name == "inner")
    assert inner.margins.phase_crossover_rad_s == pytest.approx(126.0, rel=0.05)


def _pairs_match(result, ref):
    """Each resonant pair recgen reports is one of the hand-assembled loop's, to 1e-9."""
    assert result.resonant_pairs
    for pair in result.resonant_pairs:
        w, z = min(ref, key=lambda x: abs(x[0] - pair.frequency_rad_s))
        assert pair.frequency_rad_s == pytest.approx(w, rel=1e-9)
        assert pair.damping == pytest.approx(z, abs=1e-9)
    assert result.min_resonant_damping == pytest.approx(
        min(p.damping for p in result.resonant_pairs), abs=1e-12
    )


def test_mill_rec_on_20_10(mill):
    """Thesis 14.2.1: estimator REC + 100 rad/s DC block allows 20/10, speed pole at 10.

    Pairs against the hand-assembled loop (tests/support/_closed_loop.py): measured 28.4 % at
    74 rad/s and 17.6 % at 163 rad/s, against the thesis' 20-30 %.
    """
    drive, rd, _ = mill
    assert rd.order == 4
    r = _vet(drive, "rec", rd.filter, rd.derate_inner)
    assert r.stable and r.stable_exact_delay
    m, tr = drive.mechanics, loop_regulator_by_hand(drive)
    ref = damped_pairs(closed_loop_poles(m, tr, 20.0, 10.0, "rec", rd.filter, rd.derate_inner))
    _pairs_match(r, ref)
    assert 0.15 <= r.min_resonant_damping <= 0.30  # thesis band 20-30 %, 5 points below
    assert r.rigid_body_pole_rad_s == pytest.approx(10.0, rel=0.15)


def test_mill_notch_on_20_10(mill):
    """Thesis 16.1: notch 110/0.1/0.2 with 20/10 is stable with lightly damped pairs.

    Pairs against the hand-assembled loop (tests/support/_closed_loop.py). Of the thesis' "about
    10 % and 15 %" the 10 % pair reproduces (10.7 % at 115 rad/s); the other is 5.7 % at
    139 rad/s with the example's 8 ms 1st-order Pade (12 % at 6 ms, 21 % at 4 ms), so only
    the first is held to the thesis.
    """
    drive, _, nd = mill
    r = _vet(drive, "notch", nd.filter)
    assert r.stable and r.stable_exact_delay
    m, tr = drive.mechanics, loop_regulator_by_hand(drive)
    ref = damped_pairs(closed_loop_poles(m, tr, 20.0, 10.0, "notch", nd.filter))
    _pairs_match(r, ref)
    first = min(ref, key=lambda x: abs(x[0] - 110.0))
    assert first[0] == pytest.approx(115.0, abs=5.0)
    assert first[1] == pytest.approx(0.10, abs=0.015)  # thesis: about 10 %
    assert 0.03 < r.min_resonant_damping < 0.10  # the 139 rad/s pair, measured 5.7 %


@pytest.mark.parametrize("name", ["lab_15hp", "mill_stand"])
@pytest.mark.parametrize("compensation", ["none", "rec", "notch"])
def test_closed_loop_poles_equal_the_hand_assembled_loop(name, compensation):
    """Every closed-loop pole at 20/10 equals tests/support/_closed_loop.py's to 1e-9 relative."""
    drive = load_drive(example_config(name))
    filt, derate = None, 1.0
    if compensation == "rec":
        rd = design_rec(drive)
        filt, derate = rd.filter, rd.derate_inner
    elif compensation == "notch":
        filt = design_notch(drive).filter
    ours = np.array(_vet(drive, compensation, filt, derate).closed_loop_poles)
    m, tr = drive.mechanics, loop_regulator_by_hand(drive)
    ref = closed_loop_poles(m, tr, 20.0, 10.0, compensation, filt, derate)
    assert len(ours) == len(ref)
    for q in ref:
        assert np.min(np.abs(ours - q)) <= 1e-9 * max(abs(q), 1.0), q
    if compensation == "none":  # thesis 11.3 / domain brief: 20/10 uncompensated is unstable
        assert np.max(ref.real) > 0.0
    else:
        assert np.max(ref.real) < 0.0


def test_rec_stage_leaves_rigid_body_pole_out(mill):
    """With the speed loops open the REC loop's poles are the REC design model's."""
    drive, rd, _ = mill
    r = _vet(drive, "rec", rd.filter, rd.derate_inner)
    rec_stage = r.stages[0]
    assert rec_stage.name == "rec" and rec_stage.stable
    ours = np.sort_complex(np.array(rec_stage.closed_loop_poles))
    ref = np.sort_complex(np.array(rd.rec_loop_poles))
    assert ours == pytest.approx(ref, rel=1e-6)


def test_multimass_plant_and_higher_modes():
    """Invisible modes are removed; the undamped 61 Hz mode needs damping under the REC."""
    # its springs carry ~2 % damping; the thesis' REC, designed for the budget's 8 ms with
    # the LTR weight 30 (the example's own 13 ms / 15 design also drives 145 Hz to the edge)
    example = _thesis_design(load_drive(example_config("mill_multimass")))
    example = dataclasses.replace(example, rec=dataclasses.replace(example.rec, ltr_q=30.0))
    springs = tuple(dataclasses.replace(s, damping=0.0) for s in example.multimass.springs)
    drive = dataclasses.replace(
        example, multimass=dataclasses.replace(example.multimass, springs=springs)
    )
    from recgen.models import multimass

    plant = plant_model(drive.multimass, drive.torque_regulator)
    w = np.geomspace(5.0, 3000.0, 400)
    tau, speed = plant.response(w)
    ref = multimass.frequency_responses(drive.multimass, w)
    lag = 200.0 / (1j * w + 200.0)
    sensor = multimass.spring_names(drive.multimass)[drive.multimass.sensor_spring]
    assert np.allclose(tau, lag * ref[f"tau_{sensor}"], rtol=1e-6)
    assert np.allclose(speed, lag * ref["motor_speed"], rtol=1e-6)
    # fewer states than the full model (lag + twists + speeds), every pole a natural mode
    full = 1 + len(drive.multimass.springs) + len(drive.multimass.inertias)
    assert plant.a.shape[0] < full
    nat = multimass.natural_frequencies(drive.multimass)
    for p in np.linalg.eigvals(plant.a):
        if abs(p.real + 200.0) > 1e-6:  # not the torque lag
            assert np.min(np.abs(nat - abs(p))) < 1e-6 * max(abs(p), 1.0)
    rd = design_rec(drive)
    undamped = vet_multimass(drive, rd.filter, rd.derate_inner, load_factors=())
    rec = next(r for r in undamped if r.compensation == "rec")
    assert not rec.stable
    bad = [p for p in rec.closed_loop_poles if p.real >= 0 and p.imag > 0]
    assert bad and all(abs(abs(p) - 384.6) < 5.0 for p in bad)
    rec = next(
        r
        for r in vet_multimass(example, rd.filter, rd.derate_inner, load_factors=())
        if r.compensation == "rec"
    )
    assert rec.stable and rec.stable_exact_delay


@pytest.mark.parametrize("name", ["lab_15hp", "mill_stand"])
@pytest.mark.parametrize("compensation", ["none", "rec", "notch"])
def test_response_peaks_equal_the_hand_block_algebra(name, compensation):
    """Torque and speed peaks over [2 wo, 3 w0] (Pade and exact delay) from support/_closed_loop.py.

    Mill notch at 20/10, for the record: shaft torque 14.3 dB (Pade) / 18.8 dB (exact) near
    138 rad/s against the thesis' 12 dB at 120 rad/s (fig. 16-3, a fuller model).
    """
    drive = load_drive(example_config(name))
    filt, derate = None, 1.0
    if compensation == "rec":
        rd = design_rec(drive)
        filt, derate = rd.filter, rd.derate_inner
    elif compensation == "notch":
        filt = design_notch(drive).filter
    r = _vet(drive, compensation, filt, derate)
    m, tr = drive.mechanics, loop_regulator_by_hand(drive)
    w = np.geomspace(2.0 * 10.0, 3.0 * m.resonance, 4000)
    for exact, (tp, sp) in (
        (False, (r.torque_response_peak, r.speed_response_peak)),
        (True, (r.torque_response_peak_exact_delay, r.speed_response_peak_exact_delay)),
    ):
        t_tau, t_w = closed_loop_responses(m, tr, 20.0, 10.0, w, compensation, filt, derate, exact)
        for got, h in ((tp, t_tau), (sp, t_w)):
            wf, db = resonant_peak(w, h)
            assert got.frequency_rad_s == pytest.approx(wf, rel=1e-9), exact
            assert got.gain_db == pytest.approx(db, abs=1e-6), exact
