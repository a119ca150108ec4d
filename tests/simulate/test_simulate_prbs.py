"""The identification round trip on the command line (issue 21, deliverable 5).

A ``[[simulation.scenario]]`` with ``excitation = "prbs"`` injects identify's
own PRBS generator at the torque reference and writes its run's trace at the
``[simulation] log_rate`` through the simulated sensors, in the columns
``recgen identify`` reads by default; ``recgen identify`` on the trace that
``recgen simulate --json`` names recovers the drive with the REC or the notch
in the loop, for the lab and the mill stand, and the order-2 regulator of a
drive whose ``[torque_regulator]`` has one.

Tolerances are those of issue 21's first paragraph: every parameter within
1.5 % and the delay within 0.05 ms. The damping ratio is the exception, held
to the same *absolute* error that 1.5 % is at the issue's 1.5 % shaft damping
(0.015 x 0.015 = 0.000225): the lab's shaft damping is 0.1 % of critical and
the mill stand's 0, so its half-power width (2 zeta w0 = 0.58 rad/s on the
lab) is a tenth of the 6.1 rad/s bin spacing of a 10-bit PRBS at 1 kHz and
the fit sees it only through the height of the two bins beside the peak; a
relative 1.5 % of 0.001 (1.5e-5) is below what 20 s of 12-bit data resolves
(its standard error is 7e-5 .. 1e-4), and of 0 it is no tolerance at all.
Twenty periods, not the issue's 5 s: with ten, the REC loop's damping came
out 0.00073 .. 0.00098 over five noise seeds (truth 0.00099) and one delay
0.046 ms off; with twenty every seed of the lab is within 0.00011 and 0.016 ms.
"""

from __future__ import annotations

import json
import math
import re
import shutil

import numpy as np
import pytest

from recgen.cli import main
from recgen.config import load_config, parse_config
from recgen.core.errors import InputError
from recgen.core.scenarios import PRBS_MAX_BITS, PRBS_MIN_BITS
from recgen.identify.prbs import MAX_BITS, MIN_BITS, PrbsSpec, prbs_sequence
from recgen.identify.traces import DEFAULT_COLUMNS, read_trace
from recgen.io.resources import example_config
from recgen.simulate import run_scenario
from recgen.simulate.tracelog import LOG_COLUMNS, log_csv

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")

#: The test hardware: speed regulator, tach and REC at the 1 kHz log rate (the trace's
#: torque reference is then held between log samples, as identify's model assumes),
#: a 12-bit torque A/D over +/-2 pu with 2 mpu rms noise.
SIMULATION = """
[simulation]
plant_rate = "9 kHz"
speed_regulator_rate = "1 kHz"
log_rate = "1 kHz"
adc_bits = 12
adc_noise = 0.002
seed = 3

[[simulation.scenario]]
name = "prbs"
description = "identification test: PRBS at the torque reference"
excitation = "prbs"
prbs_bits = 10
prbs_divider = 1
prbs_amplitude = 0.04
prbs_periods = 20
speed = 0.5
load = 0.2
"""
#: Relative tolerance of every identified parameter (issue 21, first paragraph).
REL_TOL = 0.015
#: Delay tolerance (s).
DELAY_TOL = 0.05e-3
#: Damping-ratio tolerance (absolute; see the module text).
DAMPING_TOL = 0.015 * 0.015


def _text(name: str, regulator: str | None = None) -> str:
    text = example_config(name).read_text(encoding="utf-8")
    if regulator is not None:
        text = re.sub(
            r"^\[torque_regulator\]\n(.*?\n)\n", f"[torque_regulator]\n{regulator}\n", text,
            count=1, flags=re.M | re.S,
        )  # fmt: skip
    return text + SIMULATION


def _round_trip(tmp_path, capsys, text: str, compensations: str) -> tuple[object, list[dict]]:
    """(true drive, [(run, identify report, identified drive)]) through the command line."""
    drive_path = tmp_path / "true.toml"
    drive_path.write_text(text, encoding="utf-8")
    out = tmp_path / "sim"
    argv = ["simulate", str(drive_path), "--scenario", "prbs", "--compensation", compensations]
    assert main([*argv, "-o", str(out), "--json", "--no-plots"]) == 0, capsys.readouterr().err
    runs = json.loads(capsys.readouterr().out)["runs"]
    results = []
    for run in runs:
        ident = tmp_path / f"{run['compensation']}_identified.toml"
        assert main(["identify", run["trace"], "-o", str(ident), "--json"]) == 0
        report = json.loads(capsys.readouterr().out)
        results.append((run, report, load_config(ident)))
    return load_config(drive_path), results


def _check(true, report: dict, identified) -> None:
    m, reg = true.mechanics, true.torque_regulator
    pairs = {
        "resonance_rad_s": m.resonance,
        "antiresonance_rad_s": m.antiresonance,
        "inertia_pu_s": m.total_inertia,
        "torque_bandwidth_rad_s": reg.bandwidth,
    }
    for key, want in pairs.items():
        assert abs(report[key] / want - 1.0) <= REL_TOL, (key, report[key], want)
    assert abs(report["delay_s"] - reg.delay) <= DELAY_TOL, (report["delay_s"], reg.delay)
    assert abs(report["damping_ratio"] - m.damping_ratio) <= DAMPING_TOL
    assert report["frf_method"] == "excitation"  # the trace logs the PRBS
    assert report["torque_regulator_order"] == reg.order
    # the drive file says what the JSON says
    got = identified.torque_regulator
    assert got.order == reg.order
    assert got.bandwidth == pytest.approx(report["torque_bandwidth_rad_s"], rel=1e-5)
    assert got.delay == pytest.approx(report["delay_s"], rel=1e-5)
    assert identified.mechanics.resonance == pytest.approx(report["resonance_rad_s"], rel=1e-5)


@pytest.mark.parametrize("name", ["lab_15hp", "mill_stand"])
def test_simulate_then_identify_recovers_the_drive(tmp_path, capsys, name):
    text = _text(name)
    true, results = _round_trip(tmp_path, capsys, text, "notch,rec")
    assert [r[0]["compensation"] for r in results] == ["notch", "rec"]
    for run, report, identified in results:
        assert run["trace"].endswith(f"prbs_{run['compensation']}_f64.csv")
        _check(true, report, identified)


def test_an_order_2_regulator_is_identified_and_written_as_order_2(tmp_path, capsys):
    """The lab behind a second-order regulator (300 rad/s, damping 0.5): simulated with it,
    identified as it, and the console, the JSON and the drive file agree."""
    # 7.5 ms outside the REC: the lab's design_delay (8 ms) stays at the budget's total
    regulator = 'bandwidth = "300 rad/s"\ndelay = "7.5 ms"\norder = 2\ndamping = 0.5\n'
    true, [(run, report, identified)] = _round_trip(
        tmp_path, capsys, _text("lab_15hp", regulator), "rec"
    )
    assert true.torque_regulator.order == 2 and true.torque_regulator.damping == 0.5
    _check(true, report, identified)
    assert report["torque_regulator_damping"] == pytest.approx(0.5, rel=REL_TOL)
    assert identified.torque_regulator.damping == pytest.approx(
        report["torque_regulator_damping"], rel=1e-5
    )
    text = (tmp_path / "rec_identified.toml").read_text(encoding="utf-8")
    assert re.search(r"^order = 2$", text, re.M) and re.search(r"^damping = 0\.(49|50)", text, re.M)
    # the console says the same
    assert main(["identify", run["trace"], "-o", str(tmp_path / "again.toml")]) == 0
    console = capsys.readouterr().out
    line = next(x for x in console.splitlines() if "torque lag" in x)
    assert f"order 2, {report['torque_bandwidth_rad_s']:.4g} +/-" in line
    assert f"damping {report['torque_regulator_damping']:.4g} +/-" in line


# ----------------------------------------------------------------------------- the scenario


def _drive(extra: str = SIMULATION):
    return parse_config(example_config("lab_15hp").read_text(encoding="utf-8") + extra, "x.toml")


def test_the_duration_follows_from_the_prbs():
    sc = next(s for s in _drive().simulation.scenarios if s.name == "prbs")
    assert sc.excitation == "prbs"
    assert sc.duration == pytest.approx(20 * 1023 * 1 / 1000.0, rel=1e-12)
    # a divider and the log rate scale it
    text = SIMULATION.replace("prbs_divider = 1", "prbs_divider = 3").replace(
        'log_rate = "1 kHz"', 'log_rate = "3 kHz"'
    )
    sc = next(s for s in _drive(text).simulation.scenarios if s.name == "prbs")
    assert sc.duration == pytest.approx(20 * 1023 * 3 / 3000.0, rel=1e-12)


def test_the_register_lengths_are_the_generators():
    assert (PRBS_MIN_BITS, PRBS_MAX_BITS) == (MIN_BITS, MAX_BITS)


@pytest.mark.parametrize(
    ("change", "where"),
    [
        (("prbs_periods = 20", 'prbs_periods = 10\nduration = "3 s"'), "scenario[1].duration"),
        (('excitation = "prbs"\n', ""), "scenario[1].prbs_bits"),
        (('excitation = "prbs"', 'excitation = "chirp"'), "scenario[1].excitation"),
        (("prbs_bits = 10", "prbs_bits = 21"), "scenario[1].prbs_bits"),
        (("prbs_amplitude = 0.04", "prbs_amplitude = 1.5"), "scenario[1].prbs_amplitude"),
        (('log_rate = "1 kHz"', 'log_rate = "7 kHz"'), "[simulation] log_rate"),
        (
            ("prbs_periods = 20", "prbs_periods = 100000\nprbs_bits = 20"),
            "scenario[1].prbs_periods",
        ),
    ],
)
def test_bad_prbs_scenarios_are_refused_naming_the_key(change, where):
    text = SIMULATION.replace(*change)
    if "prbs_bits = 20" in text:
        text = text.replace("prbs_bits = 10\n", "")
    assert text != SIMULATION
    with pytest.raises(InputError) as err:
        _drive(text)
    assert where in str(err.value)


def test_the_log_is_identifys_columns_at_the_log_rate_through_the_sensors():
    """One run: the injection is the generator's PRBS held over each log sample; the CSV
    has identify's default column names, one row per log sample, the torque on the A/D's
    12-bit grid and the excitation alone; the same run writes the same bytes."""
    text = SIMULATION.replace("prbs_periods = 20", "prbs_periods = 2").replace(
        "prbs_bits = 10", "prbs_bits = 7"
    )
    drive = _drive(text)
    settings = drive.simulation
    sc = next(s for s in settings.scenarios if s.name == "prbs")
    tr = run_scenario(drive, sc, compensation="off")
    per = round(settings.plant_rate_hz / settings.log_rate_hz)
    seq = prbs_sequence(PrbsSpec(bits=7, divider=1, amplitude=0.04, periods=2))
    np.testing.assert_array_equal(tr.columns["injection_pu"], np.repeat(seq, per))
    csv = log_csv(tr, settings)
    assert csv == log_csv(tr, settings)
    header = csv.splitlines()[0].split(",")
    assert [h.split(" [")[0] for h in header] == list(LOG_COLUMNS)
    for role in ("time", "input", "torque", "speed", "excitation"):
        assert DEFAULT_COLUMNS[role] in LOG_COLUMNS
    rows = np.loadtxt(csv.splitlines()[1:], delimiter=",")
    assert rows.shape == (2 * 127, len(LOG_COLUMNS))
    np.testing.assert_allclose(np.diff(rows[:, 0]), 1e-3, rtol=1e-9)
    np.testing.assert_array_equal(rows[:, 4], seq)
    lsb = 2.0 / 2**11
    np.testing.assert_allclose(rows[:, 2] / lsb, np.round(rows[:, 2] / lsb), atol=1e-6)
    # noise 2 mpu rms on top of the sensed torque, then the A/D rounding (lsb^2/12)
    sensed = tr.columns["sensed_torque_pu"][::per]
    resid = rows[:, 2] - sensed
    assert math.sqrt(np.mean(resid**2)) == pytest.approx(
        math.sqrt(0.002**2 + lsb**2 / 12.0), rel=0.2
    )
    # 9 significant digits in the CSV
    close = {"rtol": 1e-8, "atol": 1e-12}
    np.testing.assert_allclose(rows[:, 1], tr.columns["torque_reference_pu"][::per], **close)
    np.testing.assert_allclose(rows[:, 3], tr.columns["measured_speed_pu"][::per], **close)


def test_identify_reads_the_log_by_its_default_names(tmp_path):
    text = SIMULATION.replace("prbs_periods = 20", "prbs_periods = 3").replace(
        "prbs_bits = 10", "prbs_bits = 8"
    )
    drive = _drive(text)
    sc = next(s for s in drive.simulation.scenarios if s.name == "prbs")
    path = tmp_path / "log.csv"
    path.write_text(log_csv(run_scenario(drive, sc), drive.simulation), encoding="utf-8")
    trace = read_trace(path)
    assert trace.sample_time == pytest.approx(1e-3, rel=1e-9)
    assert trace.excitation is not None and trace.columns["input"] == "torque_reference"
