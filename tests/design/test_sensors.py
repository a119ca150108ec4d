"""Sensors in loop terms (issue 20, item 6): counts at the regulator output, limit cycles.

The per-count figures are checked by hand (the issue's 2048-pulse tach at
180 Hz), against the simulator's own regulator (the torque-reference jumps
of a pulse-tach run are one count times the gain) and against the REC's
zpk evaluated with numpy; the suggested fixes are applied and must clear the
warning; ``inspect``, ``design`` and a diverging ``simulate`` name the tach.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import math

import numpy as np
import pytest

from recgen.cli import main
from recgen.config import parse_config
from recgen.core.scenarios import Scenario, SimSettings
from recgen.design.rec import design_rec
from recgen.design.sensors import (
    CLAMP_SHARE,
    SHAFT_KICK_PU,
    sensor_hint,
    sensor_resolutions,
)
from recgen.io.resources import example_config

LAB = example_config("lab_15hp").read_text(encoding="utf-8")
TACH = '\n[simulation]\ntach = "pulse"\ntach_pulses_per_rev = 2048\ntach_rate = "180 Hz"\n'


@pytest.fixture(scope="module")
def lab():
    return parse_config(LAB, "lab.toml")


def _with(drive, **settings):
    return dataclasses.replace(drive, simulation=SimSettings(**settings))


def _tach(drive):
    return sensor_resolutions(drive)[0]


def test_issue_case_tach_count_in_torque_by_hand(lab):
    # the issue's stand: 2048 pulses counted at 180 Hz = 0.029 pu speed per count (a speed
    # base of 19.04 rad/s), an inner gain K3 = JT wi = 44 (JT 2.2 s at 20 rad/s)
    wb = 2 * math.pi * 180 / (2048 * 0.029)
    mech = dataclasses.replace(
        lab.mechanics, motor_inertia=0.88, load_inertia=1.32
    )  # J2/J1 1.5, JT 2.2
    drive = dataclasses.replace(
        _with(lab, tach="pulse", tach_pulses_per_rev=2048.0, tach_rate_hz=180.0),
        mechanics=mech,
        speed_base=wb,
    )
    t = _tach(drive)
    assert t.per_count == pytest.approx(0.029, rel=1e-12)
    k3 = 2.2 * 20.0
    assert k3 == pytest.approx(44.0)
    # the conventional regulator's proportional path from the measured speed: K3 (1 + wo/wi)
    assert t.gain == pytest.approx(k3 * (1 + 10.0 / 20.0), rel=1e-12)
    assert t.torque_per_count_pu == pytest.approx(0.029 * 44 * 1.5, rel=1e-12)  # 1.9 pu
    assert t.limit_cycle and "tach_pulses_per_rev at least" in t.fix
    # 11 x too coarse: a count window 11 x longer is not offered (its lag would be the problem)
    assert t.torque_per_count_pu / t.allowed_pu > 4 and "tach_rate" not in t.fix
    assert t.allowed_pu == pytest.approx(min(CLAMP_SHARE * 2.0, SHAFT_KICK_PU / 0.6), rel=1e-12)
    assert "pulse tach" in sensor_hint((t,))


def test_ideal_sensors_are_stated_not_quantised(lab):
    tach, adc = sensor_resolutions(lab)
    assert not tach.quantised and not adc.quantised and not (tach.limit_cycle or adc.limit_cycle)
    assert sensor_hint((tach, adc)) == ""
    assert not _tach(_with(lab, tach="pulse", tach_fractional=True)).quantised


@pytest.mark.parametrize("outer", [False, True])
def test_per_count_torque_step_is_what_the_simulator_regulator_does(lab, outer):
    from recgen.simulate import run_scenario

    drive = _with(lab, tach="pulse", tach_pulses_per_rev=2048.0)
    t = _tach(drive)
    sc = Scenario("steady", duration=0.6, speed=0.5, outer_loop=outer)
    tr = run_scenario(drive, sc, compensation="off", engine="python")
    ref = tr.columns["torque_reference_pu"]
    jumps = np.abs(np.diff(ref))
    jumps = jumps[jumps > 0.5 * t.torque_per_count_pu]
    assert jumps.size > 10
    if outer:
        # plus the integrator's own step K3 K1 T e (|e| under a count): within 5 %
        assert np.median(jumps) == pytest.approx(t.torque_per_count_pu, rel=0.05)
    else:
        # inner loop alone: exactly K3 per count, no outer PI
        k3 = lab.mechanics.total_inertia * lab.speed_regulator.inner
        assert np.min(jumps) == pytest.approx(k3 * t.per_count, rel=1e-9)


def test_suggested_tach_fixes_clear_the_warning(lab):
    drive = _with(lab, tach="pulse", tach_pulses_per_rev=2048.0, tach_rate_hz=180.0)
    t = _tach(drive)
    assert t.limit_cycle
    ppr = int(t.fix.split("tach_pulses_per_rev at least ")[1].split(")")[0])
    rate = float(t.fix.split("tach_rate at most ")[1].split(" Hz")[0])
    more = _tach(_with(lab, tach="pulse", tach_pulses_per_rev=float(ppr), tach_rate_hz=180.0))
    slower = _tach(_with(lab, tach="pulse", tach_pulses_per_rev=2048.0, tach_rate_hz=rate * 0.999))
    assert not more.limit_cycle and not slower.limit_cycle
    assert more.torque_per_count_pu < t.torque_per_count_pu < 2.0 * more.torque_per_count_pu


def test_adc_count_through_the_rec_gain(lab):
    rec = design_rec(lab)
    w0 = lab.mechanics.resonance
    jw = 1j * w0
    zpk = rec.gain * np.prod([jw - z for z in rec.zeros]) / np.prod([jw - p for p in rec.poles])
    adc = sensor_resolutions(_with(lab, adc_bits=10, adc_full_scale=2.0), rec.filter)[1]
    assert adc.per_count == pytest.approx(2.0 / 512, rel=1e-15)
    assert adc.torque_per_count_resonance_pu == pytest.approx(abs(zpk) * 2.0 / 512, rel=1e-9)
    assert adc.torque_per_count_dc_pu == pytest.approx(abs(rec.dc_gain) * 2.0 / 512, rel=1e-6)
    assert adc.clamp_pu == lab.rec.output_clamp and not adc.limit_cycle
    coarse = sensor_resolutions(_with(lab, adc_bits=4, adc_full_scale=2.0), rec.filter)[1]
    assert coarse.limit_cycle and "adc_bits at least" in coarse.fix
    bits = int(coarse.fix.split("adc_bits at least ")[1].split(")")[0])
    fixed = sensor_resolutions(_with(lab, adc_bits=bits, adc_full_scale=2.0), rec.filter)[1]
    assert not fixed.limit_cycle


def _cli(*argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(list(argv))
    return rc, out.getvalue(), err.getvalue()


def test_inspect_and_design_state_the_tach_and_warn(tmp_path):
    cfg = tmp_path / "lab_tach.toml"
    cfg.write_text(LAB + TACH + "adc_bits = 12\n", encoding="utf-8")
    rc, text, _ = _cli("inspect", str(cfg))
    assert rc == 0
    assert "Sensors at the regulator output" in text
    assert "pulse tach (2048 pulses/rev counted over 5.556 ms)" in text
    assert "CAN SUSTAIN A LIMIT CYCLE" in text and "tach_pulses_per_rev at least" in text
    rc, js, _ = _cli("inspect", str(cfg), "--json")
    tach, adc = json.loads(js)["sensors"]
    assert tach["sensor"] == "tach" and tach["limit_cycle"] is True
    assert adc["sensor"] == "torque_adc" and adc["limit_cycle"] is False
    rc, js, _ = _cli("design", str(cfg), "--json", "--draws", "3")
    d = json.loads(js)
    assert [s["torque_per_count_pu"] for s in d["sensors"]] == [
        tach["torque_per_count_pu"],
        adc["torque_per_count_pu"],
    ]
    assert any("pulse tach" in w and "limit cycle" in w for w in d["warnings"])


def test_a_diverging_simulation_names_the_coarse_tach(tmp_path):
    # the inner loop alone at 400 rad/s with a 256-pulse tach: the run diverges, and the
    # advice names the tach beside the usual one
    cfg = tmp_path / "d.toml"
    cfg.write_text(
        LAB + '\n[simulation]\ntorque_limit = 1e9\ntach = "pulse"\ntach_pulses_per_rev = 256\n'
        '[[simulation.scenario]]\nname = "wild"\nduration = "1 s"\nouter_loop = false\n'
        'inner = "400 rad/s"\nspeed_step = 0.01\n',
        encoding="utf-8",
    )
    rc, _, err = _cli(
        "simulate",
        str(cfg),
        "--scenario",
        "wild",
        "--compensation",
        "off",
        "-o",
        str(tmp_path / "o"),
    )
    assert rc == 1 and "diverged at t = " in err
    assert "pulse tach (256 pulses/rev" in err and "tach_pulses_per_rev at least" in err


def test_build_failure_names_the_tach_and_its_fix_settles(tmp_path):
    """The issue's case on the lab: a 128-pulse tach at 180 Hz (about 5 pu torque per count)
    keeps the REC from settling the load step; the failure names the tach and carries the
    pulse count as data (a Fix recgen.stages.advise tries); that fix, written into the drive file
    by a plain text edit, settles it. (A 1024-pulse tach, 0.63 pu per count, fails too with
    the 8 ms delay but rings out just inside the run with 7.4 ms: the rule's settling test
    is coarse.)"""
    from recgen.core.advice import Failure
    from recgen.core.scenarios import scenario_by_name
    from recgen.pipeline import make_build
    from recgen.simulate.verdict import SETTLE_FIGURE, run_figure, simulate_for_build
    from recgen.stages.advise import candidate_fixes, figure_of

    text = LAB + TACH.replace("2048", "128")
    drive = parse_config(text, "lab_tach.toml")
    build = make_build(drive, ("f64",), vet=False)
    coarse = simulate_for_build(build)
    (failure,) = coarse.failures
    assert "does not settle" in failure
    assert "pulse tach (128 pulses/rev counted over 5.556 ms)" in failure
    ppr = int(failure.split("tach_pulses_per_rev at least ")[1].split(")")[0])
    # the sentence's fix as data: the same pulse count, and fractional counting
    assert isinstance(failure, Failure) and failure.kind == "simulation"
    pulses, fractional = failure.fixes
    assert (pulses.field, pulses.direction, pulses.value) == (
        "simulation.tach_pulses_per_rev",
        "raise",
        ppr,
    )
    assert (fractional.field, fractional.value) == ("simulation.tach_fractional", True)
    written = "set simulation.tach_fractional = true (count fractional pulses)"
    assert fractional.sentence() == written
    assert candidate_fixes(drive, failure)[:2] == [pulses, fractional]  # what advise tries
    # the figure: never settled, so the cycles the run holds after the load step (by hand)
    sc = scenario_by_name(drive.simulation, "load_step")
    w0 = drive.mechanics.resonance
    held = (sc.duration - sc.load_step_time) * w0 / (2.0 * math.pi)
    by = {(r["scenario"], r["compensation"]): r for r in coarse.runs}
    assert failure.figure.name == SETTLE_FIGURE and failure.figure.better == "lower"
    assert failure.figure.value == pytest.approx(held, rel=1e-12)
    assert failure.figure.limit == pytest.approx(by[("load_step", "off")]["settle_cycles"])
    # the fix applied to the file's text (not recgen's writer): the build's rule holds
    fixed_text = text.replace("tach_pulses_per_rev = 128", f"tach_pulses_per_rev = {ppr}")
    fixed_drive = parse_config(fixed_text, "lab_tach.toml")
    assert fixed_drive.simulation.tach_pulses_per_rev == ppr
    fixed = simulate_for_build(make_build(fixed_drive, ("f64",), vet=False))
    assert fixed.failures == []
    settled = {(r["scenario"], r["compensation"]): r for r in fixed.runs}
    cycles = settled[("load_step", "rec")]["settle_cycles"]
    assert cycles is not None and cycles < held
    # advise's own trial of the fix reads the same run's figure
    after = figure_of(fixed_drive, failure, {"simulation": run_figure})
    assert after == pytest.approx(cycles, rel=1e-9)


def test_tach_window_without_a_regulator_period_is_the_drive_speed_period(lab):
    # no [speed_regulator] sample_time, no tach_rate: the count window is the period the
    # speed loop runs at (the drive's speed_sample_time), not 1 / None
    drive = dataclasses.replace(
        _with(lab, tach="pulse", tach_pulses_per_rev=2048.0),
        speed_regulator=dataclasses.replace(lab.speed_regulator, sample_time=None),
    )
    t = _tach(drive)
    window = drive.speed_sample_time
    assert f"counted over {1e3 * window:.4g} ms" in t.description
    assert t.per_count == pytest.approx(2 * math.pi / (2048 * window) / drive.speed_base)
