"""recgen sweep (issue 24): the draws, the exceedance interval, the perturbed plant, and the
2-worker LocalCluster's table equal to the serial run's draw for draw; --resume."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from recgen.cli import main
from recgen.config import load_config, parse_config
from recgen.core.errors import DesignError
from recgen.core.scenarios import SimSettings, SweepQuantity, SweepSettings
from recgen.io.resources import example_config
from recgen.sweep.draws import Draw, make_draws, quantities_of
from recgen.sweep.engine import perturbed
from recgen.sweep.summary import exceedance

needs_cc = pytest.mark.skipif(
    shutil.which("gcc") is None and shutil.which("clang") is None, reason="needs gcc or clang"
)

#: The lab drive with a short load step (0.3 s) and a rating, so a few draws run in seconds.
SHORT = """
[sweep]
torque_rating = 0.75
scenario = "short_step"

[[simulation.scenario]]
name = "short_step"
duration = "0.3 s"
load_step = 0.5
load_step_time = "0.05 s"
"""


def _lab(tmp_path: Path, extra: str = SHORT) -> Path:
    path = tmp_path / "lab.toml"
    path.write_text(example_config("lab_15hp").read_text() + extra)
    return path


def test_draw_i_is_the_same_whatever_the_number_of_draws():
    qs = quantities_of(SweepSettings(), SimSettings())
    few, many = make_draws(7, 3, qs), make_draws(7, 50, qs)
    assert few == many[:3]
    assert len({d.noise_seed for d in many}) == 50


def test_default_quantities_are_the_charts_five_with_sigma_ten_percent():
    qs = quantities_of(SweepSettings(), SimSettings())
    assert [q.name for q in qs] == [
        "torque_bandwidth",
        "delay",
        "stiffness",
        "motor_inertia",
        "load_inertia",
    ]
    with_hw = quantities_of(SweepSettings(), SimSettings(backlash=(0.004,), adc_noise=0.002))
    assert [q.name for q in with_hw][-2:] == ["backlash", "adc_noise"]
    # 4000 normal draws with sigma 0.1: the sample sigma within 5 % (its own sd is 1.1 %)
    factors = np.array([d.factor("stiffness") for d in make_draws(3, 4000, qs)])
    assert abs(np.std(factors, ddof=1) - 0.1) < 0.005
    assert abs(np.mean(factors) - 1.0) < 0.005


def test_uniform_and_fixed_quantities_follow_the_file():
    spec = SweepSettings(
        quantities=(SweepQuantity("stiffness", "uniform", 0.2), SweepQuantity("delay", "fixed"))
    )
    qs = quantities_of(spec, SimSettings())
    assert "delay" not in [q.name for q in qs]
    k = np.array([d.factor("stiffness") for d in make_draws(1, 2000, qs)])
    assert k.min() >= 0.8 and k.max() <= 1.2
    assert abs(np.std(k) - 0.2 / math.sqrt(3.0)) < 0.006  # uniform half-width a: sd a/sqrt 3


def test_exceedance_interval_is_clopper_pearson():
    # k = 0 of n: upper bound 1 - 0.025^(1/n) (hand formula of the exact interval)
    e = exceedance(0, 4)
    assert e["ci95"][0] == 0.0
    assert e["ci95"][1] == pytest.approx(1.0 - 0.025 ** (1.0 / 4.0), rel=1e-9)
    # k = n: lower bound 0.025^(1/n)
    assert exceedance(10, 10)["ci95"][0] == pytest.approx(0.025**0.1, rel=1e-9)


def test_perturbed_plant_scales_the_plant_and_keeps_the_regulator(tmp_path):
    drive = load_config(example_config("lab_15hp"))
    draw = Draw(0, (("stiffness", 1.21), ("load_inertia", 0.5), ("delay", 2.0)), 99)
    plant, sim = perturbed(drive, SimSettings(), draw)
    m0, m = drive.mechanics, plant.mechanics
    je = m0.motor_inertia * 0.5 * m0.load_inertia / (m0.motor_inertia + 0.5 * m0.load_inertia)
    assert m.resonance == pytest.approx(math.sqrt(1.21 * m0.stiffness / je), rel=1e-12)
    assert plant.torque_regulator.delay == pytest.approx(2.0 * drive.torque_regulator.delay)
    assert plant.speed_regulator == drive.speed_regulator and plant.rec == drive.rec
    assert sim.seed == 99


def test_a_diverged_run_is_unstable_not_an_error(monkeypatch):
    from recgen.sweep import engine
    from recgen.sweep.engine import draw_rows

    def diverge(*args, **kwargs):
        raise DesignError("the simulation diverged at t = 0.1 s")

    monkeypatch.setattr(engine, "run_scenario", diverge)
    drive = load_config(example_config("lab_15hp"))
    rows = draw_rows(drive, SimSettings(), None, ("off",), "f64", Draw(0, (), 1))
    assert rows[0]["diverged"] is True and rows[0]["stable"] is False
    assert rows[0]["peak_shaft_torque_pu"] is None


def test_sweep_section_refuses_a_quantity_twice():
    twice = '[[sweep.parameter]]\nname = "stiffness"\n' * 2
    text = example_config("lab_15hp").read_text() + "\n[sweep]\n" + twice
    with pytest.raises(Exception, match=r"\[sweep\] parameter\[2\]\.name"):
        parse_config(text)


def _sweep(argv: list[str]) -> tuple[int, dict, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["sweep", *argv, "--json", "-q"])
    return rc, (json.loads(out.getvalue()) if rc == 0 else {}), err.getvalue()


@needs_cc
@pytest.mark.slow  # a LocalCluster of two processes, each designing and compiling once
def test_two_worker_cluster_table_equals_the_serial_one(tmp_path):
    cfg = _lab(tmp_path)
    common = [str(cfg), "--draws", "3", "--seed", "11", "--compensation", "off"]
    common += ["--compensation", "rec"]
    rc, serial, err = _sweep([*common, "--workers", "0", "-o", str(tmp_path / "serial")])
    assert rc == 0, err
    rc, dask, err = _sweep([*common, "--workers", "2", "-o", str(tmp_path / "dask")])
    assert rc == 0, err
    assert dask["ran"]["engine"] == "dask" and dask["ran"]["workers"] == 2
    a = Path(serial["draws_table"]).read_bytes()
    assert a == Path(dask["draws_table"]).read_bytes()
    rows = list(csv.DictReader(a.decode().splitlines()))
    assert [(r["draw"], r["compensation"]) for r in rows] == [
        (str(i), c) for i in range(3) for c in ("off", "rec")
    ]
    assert (tmp_path / "serial" / "draws.parquet").read_bytes() == (
        tmp_path / "dask" / "draws.parquet"
    ).read_bytes()
    # the summary's exceedance is the table's count, with its exact interval
    for comp in ("off", "rec"):
        k = sum(r["exceeds_rating"] == "true" for r in rows if r["compensation"] == comp)
        ex = serial["summary"][comp]["exceedance"]
        assert ex["exceeding"] == k and ex["draws"] == 3
        assert ex["ci95"] == exceedance(k, 3)["ci95"]
    # the REC damps the load step: on every draw its peak shaft torque is under no compensation's
    by = {(r["draw"], r["compensation"]): r for r in rows}
    for i in range(3):
        rec, off = by[(str(i), "rec")], by[(str(i), "off")]
        assert float(rec["peak_shaft_torque_pu"]) < float(off["peak_shaft_torque_pu"])


@needs_cc
def test_resume_runs_only_the_draws_an_interrupted_sweep_did_not_finish(tmp_path, monkeypatch):
    import recgen.sweep.cluster as cluster

    cfg = _lab(tmp_path)
    args = [str(cfg), "--draws", "3", "--seed", "5", "--compensation", "rec", "--workers", "0"]
    rc, whole, err = _sweep([*args, "-o", str(tmp_path / "whole")])
    assert rc == 0, err
    real = cluster._task
    ran: list[int] = []

    def interrupted(job, draw):
        if draw.index == 2:
            raise KeyboardInterrupt
        ran.append(draw.index)
        return real(job, draw)

    monkeypatch.setattr(cluster, "_task", interrupted)
    out = tmp_path / "resumed"
    rc, _, err = _sweep([*args, "-o", str(out)])
    assert rc == 130 and not out.exists()
    journal = tmp_path / "resumed.journal.jsonl"
    assert len(journal.read_text().splitlines()) == 3  # header and draws 0 and 1
    ran.clear()
    monkeypatch.setattr(
        cluster, "_task", lambda job, draw: ran.append(draw.index) or real(job, draw)
    )
    rc, resumed, err = _sweep([*args, "-o", str(out), "--resume"])
    assert rc == 0, err
    assert ran == [2] and not journal.exists()
    assert Path(resumed["draws_table"]).read_bytes() == Path(whole["draws_table"]).read_bytes()


@needs_cc
def test_resume_refuses_the_journal_of_another_sweep(tmp_path):
    cfg = _lab(tmp_path)
    (tmp_path / "out.journal.jsonl").write_text(json.dumps({"sweep": {"seed": 1}}) + "\n")
    rc, _, err = _sweep(
        [str(cfg), "--draws", "2", "--workers", "0", "-o", str(tmp_path / "out"), "--resume"]
    )
    assert rc == 2 and "different sweep" in err


@needs_cc
@pytest.mark.slow  # a LocalCluster of two processes, one of them killed mid-sweep
def test_a_killed_workers_draws_are_rerun_and_the_table_is_unchanged(tmp_path):
    import os
    import signal

    from distributed import default_client

    from recgen.config import load_config
    from recgen.core.scenarios import scenario_by_name, settings_of
    from recgen.sweep.cluster import run_draws
    from recgen.sweep.summary import columns_of, table_csv, table_rows

    drive = load_config(_lab(tmp_path))
    settings = settings_of(drive)
    job = (drive, settings, scenario_by_name(settings, "short_step"), ("off",), "f64")
    qs = quantities_of(drive.sweep, settings)
    draws = make_draws(3, 12, qs)
    serial: dict[int, list[dict]] = {}
    run_draws(job, draws, lambda rows: serial.setdefault(rows[0]["draw"], rows), workers=0)
    got: dict[int, list[dict]] = {}
    killed: list[str] = []

    def keep(rows):
        got[rows[0]["draw"]] = rows
        if not killed:  # the first result in: kill one worker process, draws still in flight
            pids = default_client().run(os.getpid)  # worker address -> process id
            victim = pids[sorted(pids)[0]]
            os.kill(victim, signal.SIGKILL)
            killed.append(victim)

    ran = run_draws(job, draws, keep, workers=2)
    assert killed and ran["engine"] == "dask"
    assert sorted(got) == list(range(12))
    cols = columns_of(qs)
    assert table_csv(table_rows(got, ("off",), 0.75), cols) == table_csv(
        table_rows(serial, ("off",), 0.75), cols
    )
