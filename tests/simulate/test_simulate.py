"""recgen simulate: the closed loop with the generated C in it (issue 11).

Short scenarios throughout (the C kernel is fast; the Python reference and
the ideal loop step in Python). Every compiled kernel is cached per process.
"""

from __future__ import annotations

import dataclasses
import math
import shutil

import numpy as np
import pytest
from cinfra import require
from scipy import signal

from recgen.config import load_config, parse_config
from recgen.core.errors import DesignError, InputError
from recgen.core.scenarios import Scenario
from recgen.design.loop_plant import DelayCut, pade_closed, plant_model, stage_matrices
from recgen.io.resources import example_config
from recgen.models.speed_regulator import speed_gains
from recgen.simulate import SimSettings, run_scenario
from recgen.simulate.ideal import ideal_loop, run_ideal
from recgen.simulate.metrics import run_metrics
from recgen.simulate.runner import design_filters, prepare

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")

LAB = example_config("lab_15hp").read_text(encoding="utf-8")
#: Thesis sec. 8.5: 10 r/s work-torque regulator with 25 r/s feedforward, 180 Hz speed
#: regulator, 200 r/s torque regulator, 80 pu/s rate limit, DT tach, A/D, sensor bandwidth.
SEC85 = LAB.replace(
    'type = "conventional"          # inner proportional loop, outer PI loop\n'
    'inner = "20 rad/s"\nouter = "10 rad/s"             # must be below inner\n'
    'sample_time = "1 ms"',
    'type = "work_torque"\nclosed_loop = "10 rad/s"\nfeedforward = "25 rad/s"\n'
    'sample_time = "180 Hz"',  # the speed regulator of sec. 8.5
) + (
    "\n[simulation]\n"
    'plant_rate = "18 kHz"\ntach = "simple"\n'
    'torque_sensor_bandwidth = "2000 rad/s"\nadc_bits = 12\nrate_limit = 80\n'
)


@pytest.fixture(scope="session")
def lab():
    drive = parse_config(LAB, "lab_15hp.toml")
    return drive, design_filters(drive)


@pytest.fixture(scope="session")
def sec85():
    assert 'type = "work_torque"' in SEC85 and '"180 Hz"' in SEC85
    drive = parse_config(SEC85, "sec85.toml")
    return drive, design_filters(drive)


SHORT = Scenario("short_load", duration=0.35, load_step=0.5, load_step_time=0.05)
#: Every effect on: pulse tach, A/D with noise, spikes and dropouts, ripple, backlash, rate clamp.
EVERYTHING = SimSettings(
    tach="pulse",
    torque_sensor_bandwidth=2000.0,
    adc_bits=12,
    adc_noise=0.002,
    spike_rate=20.0,
    spike_amplitude=0.3,
    dropout_rate=20.0,
    rate_limit=80.0,
    backlash=(0.004,),
)


# ----------------------------------------------------------------------------- C == Python


@pytest.mark.parametrize("variant", ["f64", "f32", "q31", "q15"])
def test_c_loop_matches_the_python_reference(lab, variant):
    """The C loop around the compiled generated filter = the Python loop around its model."""
    drive, des = lab
    sc = dataclasses.replace(SHORT, ripple=True, speed=0.6)
    sc = dataclasses.replace(sc, duration=0.25)
    for comp in ("rec",) if variant != "f64" else ("off", "notch", "rec"):
        kw = dict(compensation=comp, variant=variant, settings=EVERYTHING, designed=des)
        c = run_scenario(drive, sc, engine="c", **kw)
        py = run_scenario(drive, sc, engine="python", **kw)
        for name, col in py.columns.items():
            assert np.max(np.abs(c.columns[name] - col)) <= 1e-12, (comp, name)
        assert c.columns["backlash_gap"].any() and c.columns["rate_clamp"].any()


def test_injection_reaches_the_torque_reference(lab):
    """The identification hook: a PRBS added to the torque reference, speed loop closed."""
    drive, des = lab
    sc = Scenario("id", duration=0.2, speed=0.5, load=0.2)
    st = SimSettings(adc_bits=12, backlash=(0.004,))
    steps = round(sc.duration * st.plant_rate_hz)
    prbs = 0.05 * np.sign(np.sin(np.arange(steps) * 0.37) + 1e-9)
    base = run_scenario(drive, sc, settings=st, designed=des)
    hit = run_scenario(drive, sc, settings=st, designed=des, injection=prbs)
    # at t = 0 nothing has reached the speed loop yet: the reference moves by the injection
    diff = hit.columns["torque_reference_pu"] - base.columns["torque_reference_pu"]
    assert diff[0] == pytest.approx(prbs[0], abs=1e-15)
    # it reaches the applied torque exactly one plant delay later: the lab's 7.4 ms (no
    # computation delay, the hold is the simulated REC's own) = 133.2 plant steps, so the
    # first step it acts in is step 133 and the applied torque moves from sample 134 on
    steps_of_delay = 7.4e-3 * st.plant_rate_hz
    assert steps_of_delay == pytest.approx(133.2, abs=1e-9)
    moved = np.abs(hit.columns["applied_torque_pu"] - base.columns["applied_torque_pu"]) > 0.0
    assert not moved[:134].any() and moved[134]
    with pytest.raises(InputError, match="injection"):
        run_scenario(drive, sc, settings=st, designed=des, injection=prbs[:10])


def test_quantised_filters_stay_within_the_predicted_rounding_error(lab):
    """q31/q15 in the loop: REC output vs the exact linear response of the stored
    coefficients to the same A/D readings stays within the worst-case rounding bound."""
    from recgen.verify.checks import rounding_bound_lsb

    drive, des = lab
    st = SimSettings(tach="pulse", adc_bits=12)
    for variant in ("q31", "q15"):
        run = run_scenario(
            drive, SHORT, compensation="rec", variant=variant, settings=st, designed=des
        )
        impl = des.implementation("rec", variant)
        n = round(impl.sample_time * st.plant_rate_hz)
        x = run.columns["measured_torque_pu"][::n]
        y = run.columns["rec_output_pu"][::n]
        sos = impl.quantised_sos()
        xw = impl.input_from_word(impl.to_word(x))  # the 12-bit readings are on the word grid
        assert np.array_equal(xw, x)
        lin, _ = signal.sosfilt(sos, xw, zi=signal.sosfilt_zi(sos) * x[0])
        clamp = impl.clamp_word / impl.output_scale  # the clamp as the C stores it
        lin = np.clip(lin, -clamp, clamp)
        bound = rounding_bound_lsb(impl) / impl.output_scale
        assert np.max(np.abs(y - lin)) <= bound * 1.0001, variant
        assert np.ptp(y) > 0.1  # the REC was working hard


# ----------------------------------------------------------------------------- ideal path


def test_ideal_loop_is_the_loop_design_vets(lab):
    """Its Pade-closed poles contain the design's outer-stage poles (same plant, gains, REC)."""
    drive, des = lab
    st = SimSettings()
    inp, _ = prepare(drive, st, SHORT, "rec", des)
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
    # the one extra pole is the motor angle the tach integrates (at 0)
    assert len(ours) == len(theirs) + 1


@pytest.mark.parametrize("step", ["load", "speed"])
def test_linear_simulation_converges_to_the_ideal_loop(lab, step):
    """Nonlinearities off, ideal sensors, f64, the regulator at the plant rate: speeds and the
    torque reference within 1e-3 pu of the continuous loop with the exact delay, and the
    gap halves with the plant step (first order: the regulator's sample and hold)."""
    drive, des = lab
    sc = Scenario(
        "lin",
        duration=0.3,
        load_step=0.5 if step == "load" else 0.0,
        speed_step=0.025 if step == "speed" else 0.0,
        load_step_time=0.05,
        speed_step_time=0.05,
    )
    gaps = []
    for rate in (9000.0, 18000.0):
        st = SimSettings(plant_rate_hz=rate, speed_regulator_rate_hz=rate, torque_limit=None)
        inp, _ = prepare(drive, st, sc, "off", des)
        ideal = run_ideal(inp)
        sim = run_scenario(drive, sc, settings=st, designed=des)
        gap = {
            k: float(np.max(np.abs(ideal.columns[k] - sim.columns[k])))
            for k in ("motor_speed_pu", "load_speed_pu", "torque_reference_pu", "shaft_torque_pu")
        }
        gaps.append(gap)
    for k in ("motor_speed_pu", "load_speed_pu", "torque_reference_pu"):
        assert gaps[1][k] <= 1e-3, (k, gaps)
    for k in gaps[0]:
        assert gaps[1][k] / gaps[0][k] == pytest.approx(0.5, abs=0.08), (k, gaps)


# ----------------------------------------------------------------------------- thesis checks


def test_sec_8_5_rec_removes_the_ringing(sec85):
    """Sec. 8.5: REC off rings for many cycles; REC on: gone in about 4 cycles with the
    80 pu/s rate limit, about 2 without.

    Measured here (settled = oscillation under 10 % of its first peak): about 3.1 cycles
    with the rate limit and the same without. The difference to the thesis' "about 2"
    without the limit: in this model the in-loop clamp bites only for about 5 ms (the
    200 r/s lag rarely asks for more than 80 pu/s), so removing it changes little; the
    thesis read its cycles off VisSim plots. So the test holds the REC to the thesis'
    4 cycles and requires that removing the limit does not make it slower.
    """
    drive, des = sec85
    load = Scenario("ls", duration=1.2, load_step=0.5)
    w0 = drive.mechanics.resonance
    off = run_metrics(run_scenario(drive, load, designed=des), load, w0)
    rec = run_metrics(run_scenario(drive, load, compensation="rec", designed=des), load, w0)
    free = dataclasses.replace(load, rate_limit=False)
    rec_free = run_metrics(run_scenario(drive, free, compensation="rec", designed=des), free, w0)
    # REC off: about 1 pu peak (0.5 pu load step on a barely damped shaft) and no settling
    assert 0.8 <= off["peak_shaft_torque_pu"] <= 1.05
    assert off["settle_cycles"] is None and off["effective_damping"] < 0.01
    assert rec["settle_cycles"] is not None and rec["settle_cycles"] <= 4.5
    assert rec["effective_damping"] > 0.1
    assert rec_free["settle_cycles"] <= rec["settle_cycles"] + 0.05
    assert rec["peak_shaft_torque_pu"] < off["peak_shaft_torque_pu"]
    assert rec["speed_droop_pu"] < off["speed_droop_pu"]  # "note reduced speed droop"


def test_sec_8_5_rec_barely_changes_the_speed_step(sec85):
    drive, des = sec85
    sc = Scenario("ss", duration=1.0, speed_step=0.025)
    off = run_scenario(drive, sc, designed=des).columns
    rec = run_scenario(drive, sc, compensation="rec", designed=des).columns
    # the speed response moves by under 15 % of the step; the shaft ringing goes
    assert np.max(np.abs(off["motor_speed_pu"] - rec["motor_speed_pu"])) < 0.15 * 0.025
    w0 = drive.mechanics.resonance
    assert run_metrics(sc_traces(rec), sc, w0)["effective_damping"] > 0.1


def sc_traces(columns):
    from recgen.simulate.loop import Traces

    return Traces(columns, 1.0 / 18000.0)


def _swapped(share: float) -> str:
    """Sec. 3.3's lab drive: JT 0.297 s, motor share ``share``, same resonance, zeta 1.5 %."""
    jt, w0 = 0.297, 292.0
    j1, j2 = share * jt, (1.0 - share) * jt
    k = w0**2 * j1 * j2 / jt
    return (
        '[drive]\nname = "lab33"\n[mechanics]\n'
        f"motor_inertia_pu = {j1!r}\nload_inertia_pu = {j2!r}\nstiffness_pu = {k!r}\n"
        "damping_ratio = 0.015\n"
        '[torque_regulator]\nbandwidth = "200 rad/s"\ndelay = "0 ms"\n'
        '[speed_regulator]\ntype = "conventional"\ninner = "20 rad/s"\nouter = "10 rad/s"\n'
    )


def test_sec_3_3_the_heavier_load_damps_more():
    """Sec. 3.3 (no DT effects, no lag): motor share 29.6 % damps more than 70.4 %."""
    damping = {}
    sc = Scenario("ls", duration=0.6, load_step=0.5, load_step_time=0.05)
    for share in (0.704, 0.296):
        drive = parse_config(_swapped(share))
        inp, _ = prepare(
            drive,
            SimSettings(plant_rate_hz=9000.0, speed_regulator_rate_hz=9000.0),
            sc,
            "off",
            None,
        )
        tr = run_ideal(inp)
        damping[share] = run_metrics(tr, sc, drive.mechanics.resonance)["effective_damping"]
    assert damping[0.296] > 1.5 * damping[0.704] > 0.0


def test_sec_12_1_backlash_hook():
    """Sec. 12.1 on the site two-inertia model (mill stand): outer loop off, inner 10 r/s,
    2 % load, 5 % down step, +/-0.002 rad backlash: the shaft crosses the gap, the motor
    speed dips deeper than without backlash and is pulled back (the hook); on this
    underdamped plant the backlash even damps the ripple that rings on without it."""
    drive = load_config(example_config("mill_stand"))
    des = None  # compensation off: no filter design needed
    st = SimSettings(speed_regulator_rate_hz=1800.0)
    sc = Scenario(
        "bl",
        duration=1.0,
        speed_step=-0.05,
        speed_step_time=0.05,
        load=0.02,
        outer_loop=False,
        inner=10.0,
        backlash=0.004,
    )
    hooked = run_scenario(drive, sc, settings=st, designed=des).columns
    plain = run_scenario(
        drive, dataclasses.replace(sc, backlash=0.0), settings=st, designed=des
    ).columns
    t = hooked["time_s"]
    first = (t >= 0.05) & (t <= 0.1)
    assert hooked["backlash_gap"][first].any()
    w_h, w_p = hooked["motor_speed_pu"][first], plain["motor_speed_pu"][first]
    assert w_h.min() < w_p.min() - 2e-3  # deeper dip while the motor runs free in the gap
    i = int(np.argmin(w_h))
    assert w_h[i:].max() - w_h[i] > 5e-3  # ... then the hook back up
    late = t >= 0.5
    assert np.std(hooked["shaft_torque_pu"][late]) < np.std(plain["shaft_torque_pu"][late])


# ----------------------------------------------------------------------------- CLI contract


def _cli(*argv):
    from recgen.cli import main

    return main(list(argv))


def test_cli_json_contract_and_determinism(tmp_path, capsys):
    import json

    cfg = tmp_path / "d.toml"
    cfg.write_text(
        LAB + '\n[[simulation.scenario]]\nname = "quick"\nduration = "0.3 s"\n'
        'load_step = 0.5\nload_step_time = "0.05 s"\n',
        encoding="utf-8",
    )
    outs = []
    for _ in range(2):
        out = tmp_path / "o"
        rc = _cli(
            "simulate",
            str(cfg),
            "--scenario",
            "quick",
            "--compensation",
            "off",
            "--compensation",
            "notch",
            "-o",
            str(out),
            "--json",
            "--no-plots",
        )
        assert rc == 0
        files = {p.name: p.read_bytes() for p in out.iterdir()}
        outs.append((out, json.loads(capsys.readouterr().out), files))
    runs = outs[0][1]["runs"]
    assert [(r["scenario"], r["compensation"]) for r in runs] == [
        ("quick", "off"),
        ("quick", "notch"),
    ]
    keys = {
        "scenario",
        "compensation",
        "variant",
        "peak_shaft_torque_pu",
        "taf",
        "settle_cycles",
        "settle_s",
        "effective_damping",
        "resonant_damping",
        "resonant_frequency_rad_s",
        "speed_droop_pu",
        "recovery_s",
        "rate_clamp_s",
        "torque_limit_s",
        "dac_clamp_s",
        "backlash_s",
        "taf_events",
        "speed_overshoot_pct",
        "rise_time_s",
        "t63_s",
        "torque_reference_noise_rms_pu",
        "shaft_torque_noise_rms_pu",
        "noise_window_s",
        "trace",
    }
    assert set(runs[0]) == keys
    head = (outs[0][0] / "quick_notch_f64.csv").read_text().splitlines()
    assert head[0] == (
        "time_s,speed_reference_pu,motor_speed_pu,load_speed_pu,shaft_torque_pu,"
        "torque_reference_pu,applied_torque_pu,load_torque_pu"
    )
    assert runs[1]["trace"].endswith("quick_notch_f64.csv")
    assert outs[0][2] == outs[1][2]  # same input, same bytes (the folder is replaced)
    npz = np.load(outs[0][0] / "quick_notch_f64.npz")
    assert npz["shaft_torque_pu"].size == round(0.3 * 18000)
    # the load step lands at time_s = 0.05 in the trace
    rows = np.loadtxt(outs[0][0] / "quick_off_f64.csv", delimiter=",", skiprows=1)
    i = np.searchsorted(rows[:, 0], 0.05)
    assert rows[i - 1, 7] == 0.0 and rows[i, 7] == 0.5


BAD = {
    "unknown scenario key": ('[[simulation.scenario]]\nname = "x"\nlod_step = 1\n', "lod_step"),
    "negative clamp": ("[simulation]\ntorque_limit = -1\n", "torque_limit"),
    "backlash wider than pi": ('[simulation]\nbacklash = "4 rad"\n', "backlash"),
    "not a multiple": ('[simulation]\nspeed_regulator_rate = "170 Hz"\n', "speed_regulator_rate"),
    "longer than an hour": ('[[simulation.scenario]]\nname = "x"\nduration = "2 h"\n', "duration"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_simulation_input_exits_2(tmp_path, capsys, case):
    text, field = BAD[case]
    cfg = tmp_path / "d.toml"
    cfg.write_text(LAB + "\n" + text, encoding="utf-8")
    assert _cli("simulate", str(cfg), "-o", str(tmp_path / "o")) == 2
    err = capsys.readouterr().err
    assert field in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_unknown_scenario_name_and_filter_rate_exit_2(tmp_path, capsys):
    assert _cli("simulate", "--scenario", "nope", "-o", str(tmp_path / "o")) == 2
    assert "load_step" in capsys.readouterr().err
    cfg = tmp_path / "d.toml"
    # a 1.1 ms REC is 9.9 plant steps at 9 kHz: refused (before any design work)
    cfg.write_text(
        LAB.replace(
            'sample_time = "1 ms"\ntarget_damping', 'sample_time = "1.1 ms"\ntarget_damping'
        )
        + '\n[simulation]\nplant_rate = "9 kHz"\n',
        encoding="utf-8",
    )
    assert _cli("simulate", str(cfg), "--compensation", "rec", "-o", str(tmp_path / "o")) == 2
    assert "[rec] sample_time" in capsys.readouterr().err


def test_divergence_exits_1_and_says_when(tmp_path, capsys):
    cfg = tmp_path / "d.toml"
    cfg.write_text(
        LAB + '\n[simulation]\ntorque_limit = 1e9\n[[simulation.scenario]]\nname = "wild"\n'
        'duration = "1 s"\nouter_loop = false\ninner = "400 rad/s"\nspeed_step = 0.01\n',
        encoding="utf-8",
    )
    assert (
        _cli(
            "simulate",
            str(cfg),
            "--scenario",
            "wild",
            "--compensation",
            "off",
            "-o",
            str(tmp_path / "o"),
        )
        == 1
    )
    err = capsys.readouterr().err
    assert "diverged at t = " in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()
    drive = parse_config(cfg.read_text())
    with pytest.raises(DesignError, match="diverged"):
        run_scenario(drive, "wild", engine="python")
    assert math.isfinite(1.0)


def test_lab_example_has_no_simulation_section_and_loads():
    assert load_config(example_config("lab_15hp")).simulation is None


def test_build_verdict_includes_the_simulation(lab_build):
    """recgen build ran the default scenarios and judged them by the stated rule."""
    import json
    from pathlib import Path

    from recgen.simulate.verdict import RULE

    out = Path(lab_build["first"])  # the shared lab build of conftest.py
    sim = json.loads((out / "simulation.json").read_text())
    assert sim["rule"] == RULE and sim["passed"] is True
    runs = {(r["scenario"], r["compensation"]) for r in sim["runs"]}
    names = ("load_step", "speed_step", "ramp", "backlash_step")
    assert runs == {(s, c) for s in names for c in ("off", "notch", "rec")}
    by = {(r["scenario"], r["compensation"]): r for r in sim["runs"]}
    rec, off = by[("load_step", "rec")], by[("load_step", "off")]
    assert rec["settle_cycles"] is not None
    assert off["settle_cycles"] is None or rec["settle_cycles"] < off["settle_cycles"]
    assert "Time simulation" in (out / "sheet.md").read_text()
    assert json.loads((out / "build.json").read_text())["passed"] is True


@pytest.mark.parametrize("variant", [None, "q15", "f32"])
def test_kernel_is_clean_under_clang_strict_flags(lab, tmp_path, variant):
    """The hand-written kernel passes the strict warning set under clang as well as gcc."""
    import subprocess

    from recgen.pipeline import emit_variant
    from recgen.simulate.kernel import kernel_source
    from recgen.verify.build import STRICT_FLAGS

    require("clang")
    _drive, des = lab
    prefix = None
    if variant is not None:
        for name, text in emit_variant(des.stages, variant).items():
            (tmp_path / name).write_text(text)
        prefix = des.filter_stage("rec").prefix
    src = tmp_path / "kernel.c"
    src.write_text(kernel_source(prefix, variant or "f64"))
    res = subprocess.run(
        [
            "clang",
            *STRICT_FLAGS,
            "-O2",
            f"-I{tmp_path}",
            "-c",
            str(src),
            "-o",
            str(tmp_path / "k.o"),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert res.returncode == 0, res.stderr


def test_plots_are_svg_and_deterministic(lab):
    """One SVG per scenario (compensations side by side) and a spectrogram for a ramp."""
    from recgen.simulate.plots import PlotRun, scenario_plots
    from recgen.simulate.session import Session

    drive, des = lab
    sc = Scenario(
        "r", duration=0.3, speed=0.1, ramp_to=0.3, ramp_start=0.05, ramp_duration=0.2, ripple=True
    )
    tr = run_scenario(drive, sc, designed=des)
    session = Session(runs=[], plots=[PlotRun.of(sc, "off", tr)], files={})
    first, second = scenario_plots(session), scenario_plots(session)
    assert sorted(first) == ["r.svg", "r_spectrogram.svg"]
    assert first == second
    assert all(text.startswith("<svg") for text in first.values())


def test_build_of_a_drive_without_pole_pairs_skips_the_ramp(tmp_path, capsys):
    """The ramp's ripple needs [drive] pole_pairs; a file without it still builds (exit 0)."""
    import json
    from pathlib import Path

    from recgen.cli import main

    require("gcc")
    text = example_config("lab_15hp").read_text()
    lines = [s for s in text.splitlines() if not s.startswith("pole_pairs")]
    cfg = tmp_path / "no_poles.toml"
    cfg.write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    assert main(["build", str(cfg), "--variant", "f64", "-o", str(out), "--quiet"]) == 0
    sim = json.loads((Path(out) / "simulation.json").read_text())
    assert {r["scenario"] for r in sim["runs"]} == {"load_step", "speed_step", "backlash_step"}
    assert any("simulation ramp: not run" in f and "pole_pairs" in f for f in sim["findings"])
