"""Margins the field uses (issue 20, item 7): disk margins, delay margin, bandwidth / wz.

References independent of recgen's own margin code:

* the delay margin of a textbook loop with three gain crossovers, its
  crossovers the roots (numpy) of the polynomial ``|L(jw)|^2 = 1``, its
  phase by hand; and of the lab's sampled loops, by adding the margin to the
  plant delay of the exact modified-z-transform loop: the closed loop must
  then sit on the stability boundary;
* the disk margins against python-control 0.10.2's ``disk_margins`` on the
  same discrete LTI loop (``control.ss(..., dt=T)``);
* the bandwidth against a rigid drive, where the conventional speed
  regulator's outer lead cancels the inner pole and the closed speed loop is
  exactly ``wo / (s + wo)`` (bandwidth ``wo``), and the anti-resonance against
  ``sqrt(K / J2)``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import control
import numpy as np
import pytest

from recgen import pipeline
from recgen.commands.common import load_drive
from recgen.core.drive import SpeedRegulator, TorqueRegulator, TwoInertia
from recgen.design.loop_plant import plant_model
from recgen.design.loop_vetting import vet_loop
from recgen.design.notch import design_notch
from recgen.design.rec import design_rec
from recgen.design.sampled import (
    delay_margin_from_response,
    disk_margins_from_response,
    loop_matrices,
    monodromy,
    sampled_loop,
)
from recgen.fixedpoint import implement
from recgen.models.speed_regulator import speed_gains

T = 1e-3


@pytest.fixture(scope="module")
def lab():
    drive = load_drive(None)
    rec = design_rec(drive)
    plant = plant_model(drive.mechanics, drive.torque_regulator)
    jt = drive.mechanics.total_inertia
    gains_rec = speed_gains(drive.speed_regulator, jt, rec.derate_inner)
    gains = speed_gains(drive.speed_regulator, jt)

    def stored(filt):
        _, cascade = pipeline.discretise(
            dataclasses.replace(filt, io=dataclasses.replace(filt.io, sample_time=T))
        )
        return implement(cascade, "f64").quantised_sos()

    loops = {
        "rec": (gains_rec, {"rec_sos": stored(rec.filter), "rec_period": T}),
        "notch": (gains, {"notch_sos": stored(design_notch(drive).filter)}),
    }
    return drive, plant, loops


def test_delay_margin_is_the_least_over_all_crossovers_hand_calculation():
    # L(s) = k wn^2 / (s (s^2 + 2 z wn s + wn^2)): one crossover near k, two around the
    # resonance (its peak k / (2 z wn) = 2.5 > 1); the least delay is not at the lowest one
    k, wn, z = 0.5, 10.0, 0.01

    def loop(w):
        s = 1j * w
        return k * wn**2 / (s * (s * s + 2 * z * wn * s + wn**2))

    # |L|^2 = 1  <=>  x ((wn^2 - x)^2 + (2 z wn)^2 x) - k^2 wn^4 = 0 with x = w^2
    c2 = 2 * z * wn
    poly = [1.0, -2 * wn**2 + c2**2, wn**4, -(k**2) * wn**4]
    x = np.roots(poly)
    wc = np.sort(np.sqrt(x[(np.abs(x.imag) < 1e-9) & (x.real > 0)].real))
    assert wc.size == 3
    phase = -math.pi / 2 - np.arctan2(c2 * wc, wn**2 - wc**2)  # arg L, by hand
    delays = np.mod(phase + math.pi, 2 * math.pi) / wc
    expected = float(np.min(delays))
    assert int(np.argmin(delays)) != 0  # the lowest crossover is not the binding one
    d, at = delay_margin_from_response(np.geomspace(1e-2, 1e3, 4000), loop)
    assert d == pytest.approx(expected, rel=1e-8)
    assert at == pytest.approx(wc[int(np.argmin(delays))], rel=1e-8)
    # no crossover: no finite delay margin
    assert delay_margin_from_response(np.geomspace(1.0, 1e3, 500), lambda w: 0.1 / (1j * w)) == (
        None,
        None,
    )


@pytest.mark.parametrize("comp", ["rec", "notch"])
def test_delay_margin_puts_the_sampled_loop_on_the_stability_boundary(lab, comp):
    drive, plant, loops = lab
    gains, kw = loops[comp]
    s = sampled_loop(comp, plant, gains, T, (20.0, 3 * drive.mechanics.resonance), **kw)
    assert s.stable and s.delay_margin_s is not None
    assert s.delay_margin_samples == pytest.approx(s.delay_margin_s / T, rel=1e-12)

    def radius(extra: float) -> float:
        more = dataclasses.replace(plant, delay=plant.delay + extra)
        m = loop_matrices(more, gains, T, **kw)
        return float(np.max(np.abs(np.linalg.eigvals(monodromy(m)))))

    assert radius(s.delay_margin_s) == pytest.approx(1.0, abs=1e-4)
    assert radius(0.97 * s.delay_margin_s) < 1.0 < radius(1.03 * s.delay_margin_s)


@pytest.mark.parametrize("comp", ["rec", "notch"])
def test_disk_margins_match_python_control(lab, comp):
    drive, plant, loops = lab
    gains, kw = loops[comp]
    s = sampled_loop(comp, plant, gains, T, (20.0, 3 * drive.mechanics.resonance), **kw)
    m = loop_matrices(plant, gains, T, **kw)
    # the loop broken at the torque reference, closed with v_in = v_out: L = -c (zI - a)^-1 b
    loop = control.ss(m.a[0], m.b[0][:, None], -m.c[0][None, :], 0.0, dt=T)
    w = np.linspace(0.5, math.pi / T * (1 - 1e-9), 20000)
    # dense around each lightly damped closed-loop pole (the notch loop's is at 0.03 %)
    z = np.linalg.eigvals(m.a[0] + np.outer(m.b[0], m.c[0])).astype(complex)
    poles = np.log(z[np.abs(z) > 1e-12]) / T
    for p in poles[(poles.imag > 0) & (-poles.real < 0.2 * np.abs(poles))]:
        zeta = max(-p.real / abs(p), 1e-7)
        w = np.concatenate([w, p.imag * (1 + zeta * np.linspace(-20, 20, 4001))])
    w = np.unique(w[(w > 0) & (w < math.pi / T)])
    alpha, dgm, dpm = control.disk_margins(loop, w, skew=0.0)
    assert s.disk_margin == pytest.approx(alpha, rel=1e-4)
    assert s.disk_gain_margin_db == pytest.approx(dgm, rel=1e-4)
    assert s.disk_phase_margin_deg == pytest.approx(dpm, rel=1e-4)
    # a disk is inside the classical margins: never more than them
    assert s.disk_gain_margin_db <= abs(s.gain_margin_db) + 1e-9
    assert s.disk_phase_margin_deg <= s.phase_margin_deg + 1e-9


def test_disk_margin_of_a_textbook_loop_matches_python_control():
    # continuous L = 4 / (s (s + 1)(s + 2)) (classical GM 3.5 dB): the same definition
    sys = control.tf([4.0], [1.0, 3.0, 2.0, 0.0])
    w = np.geomspace(1e-2, 1e2, 5000)
    alpha, dgm, dpm = control.disk_margins(sys, w, skew=0.0)
    mine = disk_margins_from_response(w, lambda ww: 4.0 / (1j * ww * (1j * ww + 1) * (1j * ww + 2)))
    assert mine.alpha == pytest.approx(alpha, rel=1e-6)
    assert mine.gain_margin_db == pytest.approx(dgm, rel=1e-6)
    assert mine.phase_margin_deg == pytest.approx(dpm, rel=1e-6)


def test_rigid_drive_bandwidth_is_the_outer_rate():
    # a shaft 1e6 x stiffer than the lab's, a 1e5 rad/s torque path, 1 us delay: rigid
    mech = TwoInertia(0.2, 0.1, 5e9, 0.0)
    plant = plant_model(mech, TorqueRegulator(1e5, 1e-6, 1))
    reg = SpeedRegulator("conventional", 20.0, 10.0)
    r = vet_loop(plant, reg, mech.total_inertia, mech.resonance, "none")
    assert r.speed_bandwidth_rad_s == pytest.approx(10.0, rel=2e-3)
    assert r.antiresonance_rad_s == pytest.approx(mech.antiresonance, rel=1e-9)
    assert r.bandwidth_over_antiresonance == pytest.approx(10.0 / mech.antiresonance, rel=2e-3)


def test_lab_design_json_and_sheet_carry_the_field_margins(lab_build):
    first = Path(lab_build["first"])
    d = json.loads((first / "design.json").read_text())
    drive = load_drive(None)
    wz = math.sqrt(drive.mechanics.stiffness / drive.mechanics.load_inertia)
    keys = {
        "disk_gain_margin_db",
        "disk_phase_margin_deg",
        "delay_margin_s",
        "delay_margin_samples",
    }
    seen = 0
    for loop in d["loops"]:
        assert loop["antiresonance_rad_s"] == pytest.approx(wz, rel=1e-9)
        bw = loop["speed_bandwidth_rad_s"]
        if loop["stable_exact_delay"] and loop["stable"]:
            assert bw is not None and 0.0 < bw < wz
            assert loop["bandwidth_over_antiresonance"] == pytest.approx(bw / wz, rel=1e-12)
        for entry in loop["sampled"].values():
            assert keys <= set(entry)
            if not entry["stable"]:
                assert all(entry[k] is None for k in keys)
                continue
            seen += 1
            assert all(entry[k] is not None for k in keys)
            assert entry["delay_margin_samples"] == pytest.approx(
                entry["delay_margin_s"] / entry["frame_period_s"], rel=1e-12
            )
            assert entry["disk_gain_margin_db"] <= abs(entry["gain_margin_db"]) + 1e-9
            assert entry["disk_phase_margin_deg"] <= entry["phase_margin_deg"] + 1e-9
    assert seen >= 8  # rec and notch, four variants each
    md = (first / "sheet.md").read_text()
    assert "Speed bandwidth (x wz)" in md and "disk GM dB" in md
    rec = next(x for x in d["loops"] if x["compensation"] == "rec" and x["configured"])
    assert f"({rec['bandwidth_over_antiresonance']:.2g} wz)" in md
    # the sensors (ideal in the lab file) are stated on the sheet too
    assert "Sensors at the regulator output" in md and "| ideal tach | - |" in md
    assert [s["sensor"] for s in d["sensors"]] == ["tach", "torque_adc"]


def test_multi_rate_loop_has_no_disk_or_delay_margin(lab):
    drive, plant, loops = lab
    gains, kw = loops["rec"]
    # the speed regulator every 2 ms around the 1 ms REC: periodically time-varying
    s = sampled_loop("f64", plant, gains, 2 * T, (20.0, 3 * drive.mechanics.resonance), **kw)
    assert s.frame_period_s == pytest.approx(2 * T)
    assert s.gain_margin_db is not None and s.phase_margin_deg is None
    assert (s.disk_margin, s.disk_gain_margin_db, s.disk_phase_margin_deg) == (None, None, None)
    assert s.delay_margin_s is None and s.delay_margin_samples is None
    assert any("disk and delay margins undefined" in n for n in s.notes)
