"""Issue 21 item 6: other sensors and sample times for ``recgen identify``.

The traces are open-loop PRBS records of the lab drive whose periodic steady
state is exactly the fit's model (``tests/support/_identify_sim.py``
:func:`periodic_trace`); the acceleration and position columns are the
speed's exact derivative and integral per harmonic in the simulator (the
position with the mean speed's ramp), not finite differences. Each must give
back the lab drive within the issue's tolerances (each value 1.5 %, the delay
0.05 ms), as the speed trace does; a trace without a time column and with
``--sample-time`` the very numbers the time column gives; a trace without a
shaft torque the modes and, where its speed response supports them, the
inertia and the drive file, else the modes alone with a sentence why.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from _identify_sim import LAB_TRUTH, periodic_trace, trace_csv

from recgen.cli import main
from recgen.config import load_config
from recgen.core.errors import InputError
from recgen.identify.prbs import PrbsSpec
from recgen.identify.traces import read_trace

#: 5 periods of 1023 samples: about 5 s at 1 kHz, a fit under a second.
SPEC = PrbsSpec(bits=10, divider=1, amplitude=0.04, periods=5)
#: The issue's first paragraph: every value within 1.5 %, the delay within 0.05 ms.
REL_TOL = 0.015
DELAY_TOL = 0.05e-3
KEYS = {
    "resonance": "resonance_rad_s",
    "antiresonance": "antiresonance_rad_s",
    "inertia": "inertia_pu_s",
    "damping_ratio": "damping_ratio",
    "bandwidth": "torque_bandwidth_rad_s",
}
#: The lab drive's speed base (150 rpm) for the physical-unit columns.
SPEED_BASE = 150.0 * 2.0 * np.pi / 60.0


def _run(tmp_path, capsys, cols, name, *extra, code=0):
    """Write the trace, run identify --json on it, return (report, drive path, stderr)."""
    path = tmp_path / f"{name}.csv"
    path.write_text(trace_csv(cols))
    out = tmp_path / f"{name}.toml"
    got = main(["identify", str(path), "-o", str(out), "--json", *extra])
    captured = capsys.readouterr()
    assert got == code, captured.err
    return json.loads(captured.out), out, captured.err


def _assert_lab(r: dict, keys=KEYS) -> None:
    for name, key in keys.items():
        assert abs(r[key] / LAB_TRUTH[name] - 1.0) <= REL_TOL, (name, r[key])
    assert abs(r["delay_s"] - LAB_TRUTH["delay"]) <= DELAY_TOL, r["delay_s"]


@pytest.fixture(scope="module")
def speed_report(tmp_path_factory):
    """The speed trace's report: what the other sensors must give back."""
    tmp = tmp_path_factory.mktemp("speed")
    path = tmp / "speed.csv"
    path.write_text(trace_csv(periodic_trace(LAB_TRUTH, SPEC)[0]))
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["identify", str(path), "--json"]) == 0
    return json.loads(buf.getvalue())


@pytest.mark.parametrize("kind", ["acceleration", "position"])
def test_acceleration_and_position_give_the_speed_trace_s_drive(
    tmp_path, capsys, speed_report, kind
):
    cols = periodic_trace(LAB_TRUTH, SPEC, output_kind=kind)[0]
    assert f"motor_{kind}" in cols and "motor_speed" not in cols
    if kind == "position":  # the mean speed's ramp is there: 0.5 pu s per second
        assert cols["motor_position"][-1] > 0.5 * 0.9 * cols["time"][-1]
    r, out, _ = _run(tmp_path, capsys, cols, kind, "--output-kind", kind)
    assert r["output_kind"] == kind and r["columns"]["speed"] == f"motor_{kind}"
    assert r["adequacy"]["verdict"] == "adequate", r["adequacy"]["reasons"]
    _assert_lab(r)
    _assert_lab(speed_report)
    for key in KEYS.values():  # and the speed trace's own numbers, to the same tolerance
        assert abs(r[key] / speed_report[key] - 1.0) <= REL_TOL, key
    assert abs(r["delay_s"] - speed_report["delay_s"]) <= DELAY_TOL
    assert any(f"motor {kind} logged" in n for n in r["notes"])
    drive = load_config(out)
    assert drive.mechanics.total_inertia == pytest.approx(r["inertia_pu_s"], rel=1e-5)


def test_acceleration_and_position_units_use_the_speed_base(tmp_path):
    """rad/s^2 and rev are converted with the speed base as the speed column is; a unit
    of the wrong kind is refused naming the column and --output-kind."""
    n = 300
    t = np.arange(n) * 1e-3
    acc = np.sin(t * 50.0)
    base = {"time": t, "torque_reference": np.cos(t * 7.0), "x": acc}
    bases = {"speed_base": SPEED_BASE}
    path = tmp_path / "units.csv"
    path.write_text(trace_csv(base, {"x": "rad/s^2"}))
    tr = read_trace(path, {"speed": "x"}, bases, "acceleration")
    np.testing.assert_allclose(tr.speed, acc / SPEED_BASE, rtol=1e-12)
    assert tr.torque is None and not tr.has_torque and tr.output_kind == "acceleration"
    tr = read_trace(path, {"speed": "x [rpm/s]"}, bases, "acceleration")
    np.testing.assert_allclose(tr.speed, acc * (2.0 * np.pi / 60.0) / SPEED_BASE, rtol=1e-12)
    tr = read_trace(path, {"speed": "x [rev]"}, bases, "position")
    np.testing.assert_allclose(tr.speed, acc * 2.0 * np.pi / SPEED_BASE, rtol=1e-12)
    tr = read_trace(path, {"speed": "x [pu*s]"}, bases, "position")
    np.testing.assert_allclose(tr.speed, acc)
    with pytest.raises(InputError, match=r"'x'.*--output-kind acceleration.*rad/s\^2"):
        read_trace(path, {"speed": "x [pu]"}, bases, "acceleration")
    with pytest.raises(InputError, match=r"'x' unit \[m/s\^2\] is not an acceleration"):
        read_trace(path, {"speed": "x [m/s^2]"}, bases, "acceleration")
    with pytest.raises(InputError, match="speed_base"):
        read_trace(path, {"speed": "x [rad]"}, {}, "position")


def test_no_time_column_with_sample_time_gives_the_same_numbers(tmp_path, capsys, speed_report):
    cols = periodic_trace(LAB_TRUTH, SPEC)[0]
    del cols["time"]
    r, _, _ = _run(tmp_path, capsys, cols, "untimed", "--sample-time", "1 ms")
    assert r["sample_time_s"] == speed_report["sample_time_s"] == 1e-3
    assert "time" not in r["columns"]
    for key in (*KEYS.values(), "delay_s", "reduced_chi2", "modes"):
        assert r[key] == speed_report[key], key
    # a plain number is seconds
    r2, _, _ = _run(tmp_path, capsys, cols, "untimed_s", "--sample-time", "0.001")
    assert r2["resonance_rad_s"] == r["resonance_rad_s"]
    # frequencies are in rad/s of the given sample time: half the rate, half the frequencies
    r3, _, _ = _run(tmp_path, capsys, cols, "untimed_2ms", "--sample-time", "2 ms")
    assert r3["resonance_rad_s"] == pytest.approx(0.5 * r["resonance_rad_s"], rel=1e-3)


def _exit2(tmp_path, capsys, cols, *extra) -> str:
    path = tmp_path / "bad.csv"
    path.write_text(trace_csv(cols))
    out = tmp_path / "bad.toml"
    code = main(["identify", str(path), "-o", str(out), *extra])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err and not out.exists()
    return err


def test_bad_combinations_exit_2_naming_the_option(tmp_path, capsys):
    cols = periodic_trace(LAB_TRUTH, PrbsSpec(9, 1, 0.04, 5))[0]
    # a time column at 1 ms and --sample-time 2 ms disagree
    err = _exit2(tmp_path, capsys, cols, "--sample-time", "2 ms")
    assert "--sample-time 2 ms disagrees with the time column 'time'" in err
    assert "1 ms between samples" in err
    err = _exit2(tmp_path, capsys, cols, "--sample-time", "-1 ms")
    assert "--sample-time" in err and "positive" in err
    err = _exit2(tmp_path, capsys, cols, "--sample-time", "3 rad/s")
    assert "--sample-time" in err
    untimed = {k: v for k, v in cols.items() if k != "time"}
    err = _exit2(tmp_path, capsys, untimed)
    assert "no column 'time'" in err and "--time COL" in err and "--sample-time" in err
    # --time named and missing: --sample-time does not excuse it
    err = _exit2(tmp_path, capsys, untimed, "--time", "t", "--sample-time", "1 ms")
    assert "no column 't'" in err and "--time COL" in err
    # the motion column of the kind given must be there; a named torque column too
    err = _exit2(tmp_path, capsys, cols, "--output-kind", "acceleration")
    assert "no column 'motor_acceleration' for the motor acceleration signal" in err
    assert "--speed COL" in err
    err = _exit2(tmp_path, capsys, cols, "--torque", "flange")
    assert "no column 'flange'" in err and "--torque COL" in err
    with pytest.raises(SystemExit) as stop:
        main(["identify", "x.csv", "--output-kind", "jerk"])
    assert stop.value.code == 2
    assert "--output-kind" in capsys.readouterr().err


def test_speed_only_trace_fits_the_modes_and_the_inertia(tmp_path, capsys):
    """No shaft torque column: the speed response alone gives the mode and, from its
    rigid-body slope in per-unit torque, the inertia with an honest error: a drive file."""
    cols = periodic_trace(LAB_TRUTH, SPEC, shaft_torque=False)[0]
    assert "shaft_torque" not in cols
    r, out, err = _run(tmp_path, capsys, cols, "speed_only")
    assert r["shaft_torque_logged"] is False and "torque" not in r["columns"]
    assert r["adequacy"]["verdict"] == "adequate", r["adequacy"]["reasons"]
    assert r["drive_file"] == str(out) and r["no_drive_file_reason"] is None
    _assert_lab(r)
    (mode,) = r["modes"]
    for name in ("resonance", "antiresonance", "damping_ratio"):
        key = KEYS[name]
        assert abs(mode[key] / LAB_TRUTH[name] - 1.0) <= REL_TOL, name
        # the error bar is honest: the truth within 3 standard errors
        assert abs(mode[key] - LAB_TRUTH[name]) <= 3.0 * mode[key + "_stderr"], name
    assert abs(r["inertia_pu_s"] - LAB_TRUTH["inertia"]) <= 3.0 * r["inertia_pu_s_stderr"]
    assert r["speed_sensor_delay_s"] is None and r["fit_percent_torque"] is None
    assert any("no shaft torque logged" in n for n in r["notes"])
    drive = load_config(out)
    assert drive.mechanics.total_inertia == pytest.approx(r["inertia_pu_s"], rel=1e-5)
    assert drive.mechanics.resonance == pytest.approx(r["resonance_rad_s"], rel=1e-5)
    header = out.read_text().split("\n\n")[0]
    assert "no shaft torque logged" in header
    table = (tmp_path / "speed_only.identify.csv").read_text().splitlines()[0]
    assert table.startswith("w_rad_s,speed_db,") and "torque" not in table


def test_speed_only_trace_without_support_for_the_regulator_gives_the_modes_alone(tmp_path, capsys):
    """A torque regulator far faster than the band: the speed response cannot tell its
    bandwidth from the delay. The modes stand (exit 0, modes[]); no drive file, and the
    sentence says why. The same trace with the shaft torque is refused outright (exit 1)."""
    truth = dict(LAB_TRUTH, bandwidth=3e4)
    cols = periodic_trace(truth, SPEC, shaft_torque=False)[0]
    out = tmp_path / "fast.toml"
    out.write_text("# recgen drive file identified by recgen identify (an earlier run)\n")
    r, out, err = _run(tmp_path, capsys, cols, "fast")
    assert r["drive_file"] is None and not out.exists()
    assert r["adequacy"]["verdict"] == "inadequate"
    assert r["adequacy"]["modes_verdict"] == "adequate"
    reason = r["no_drive_file_reason"]
    assert reason.startswith("modes fitted, no drive file written")
    assert "torque regulator bandwidth" in reason and "Log the shaft torque" in reason
    assert reason in err
    assert "bandwidth" in r["adequacy"]["unsupported_values"]
    assert "resonance" not in r["adequacy"]["unsupported_values"]
    capsys.readouterr()
    assert main(["identify", str(tmp_path / "fast.csv"), "-o", str(out)]) == 0
    console = capsys.readouterr().out
    assert re.search(r"torque lag .* rad/s  \(not supported by the data\)\n", console)
    assert re.search(r"  resonance .* rad/s\n", console) and "none (modes only" in console
    (mode,) = r["modes"]
    for name in ("resonance", "antiresonance", "damping_ratio"):
        assert abs(mode[KEYS[name]] / truth[name] - 1.0) <= REL_TOL, name
    # --force writes the drive file, its header saying why it was refused
    r, out, _ = _run(tmp_path, capsys, cols, "fast", "--force")
    assert r["drive_file"] == str(out) and "REFUSED by the adequacy check" in out.read_text()
    with_torque = periodic_trace(truth, SPEC)[0]
    r, out, err = _run(tmp_path, capsys, with_torque, "fast_torque", code=1)
    assert r["drive_file"] is None and not out.exists()
    assert "the data do not support the fit" in err


def test_speed_only_acceleration_of_a_chain_finds_both_modes(tmp_path, capsys):
    """A 3-mass chain (second mode at 448 rad/s in the band), an accelerometer and no shaft
    torque: both modes come back from the one response, and the chain's total inertia."""
    from _identify_sim import chain_mechanics

    inertias, stiffness = [0.2, 0.065, 0.032], [6500.0, 2900.0]
    k = np.array([[6500.0, -6500.0, 0.0], [-6500.0, 9400.0, -2900.0], [0.0, -2900.0, 2900.0]])
    free = np.sort(np.linalg.eigvals(np.diag(1.0 / np.array(inertias)) @ k).real)
    held = np.sort(np.linalg.eigvals(np.diag(1.0 / np.array(inertias[1:])) @ k[1:, 1:]).real)
    resonances, antiresonances = np.sqrt(free[1:]), np.sqrt(held)
    cols = periodic_trace(LAB_TRUTH, PrbsSpec(11, 1, 0.02, 6), seeds=(1,),
                          mechanics=chain_mechanics(inertias, stiffness, [0.4, 0.3]),
                          output_kind="acceleration", shaft_torque=False)[0]  # fmt: skip
    r, out, _ = _run(tmp_path, capsys, cols, "chain", "--output-kind", "acceleration")
    assert r["adequacy"]["verdict"] == "adequate", r["adequacy"]["reasons"]
    assert len(r["modes"]) == 2
    for mode, w0, wz in zip(r["modes"], resonances, antiresonances, strict=True):
        assert abs(mode["resonance_rad_s"] / w0 - 1.0) <= REL_TOL
        assert abs(mode["antiresonance_rad_s"] / wz - 1.0) <= REL_TOL
    assert abs(r["inertia_pu_s"] / sum(inertias) - 1.0) <= REL_TOL
    assert len(load_config(out).multimass.inertias) == 3
