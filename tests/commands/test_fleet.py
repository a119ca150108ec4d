"""Fleet builds (issue 24): ``recgen build A.toml B.toml ...`` builds every drive into its own
folder in worker processes, a failing drive never stops the others, and the summary's numbers
are the ones each drive's own files hold (the C header's CRC define, design.json's sampled
loops, simulation.json's load step)."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import re
import shutil
from pathlib import Path

import pytest

from recgen.cli import main
from recgen.io.resources import example_config

pytestmark = pytest.mark.skipif(
    shutil.which("gcc") is None and shutil.which("clang") is None, reason="needs gcc or clang"
)


def _run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


BUILD_SWEEP = """
[sweep]
build_draws = 2
torque_rating = 0.75
scenario = "short_step"

[[simulation.scenario]]
name = "short_step"
duration = "0.3 s"
load_step = 0.5
load_step_time = "0.05 s"
"""


def _failing_lab(folder: Path) -> Path:
    """The lab drive renamed, its delay counted twice: the sampled REC loop misses the floor."""
    text = example_config("lab_15hp").read_text()
    text = text.replace('name = "lab_15hp"', 'name = "lab_twice"', 1)
    text = text.replace('delay = "7.4 ms" ', 'delay = "8 ms" ')
    text = text.replace('design_delay = "8 ms" ', "# design_delay removed ")
    assert "lab_twice" in text and "# design_delay removed" in text
    path = folder / "lab_twice.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def fleet(tmp_path_factory) -> dict:
    """One fleet build of a folder: the lab drive (passes) and its failing twin, f64 only."""
    folder = tmp_path_factory.mktemp("mill")
    # the lab drive also runs a small Monte Carlo in its build ([sweep] build_draws)
    (folder / "lab_15hp.toml").write_text(example_config("lab_15hp").read_text() + BUILD_SWEEP)
    _failing_lab(folder)
    out = tmp_path_factory.mktemp("fleet") / "out"
    rc, stdout, stderr = _run(["build", str(folder), "-o", str(out), "--variant", "f64", "-j", "2"])
    return {"rc": rc, "out": out, "stdout": stdout, "stderr": stderr}


@pytest.mark.slow
def test_a_failing_drive_is_named_and_never_stops_the_others(fleet):
    assert fleet["rc"] == 1
    assert "FAILED: drive lab_twice (FAIL)" in fleet["stderr"]
    assert "lab_15hp" not in fleet["stderr"].split("FAILED")[1]
    for name, passed in (("lab_15hp", True), ("lab_twice", False)):
        record = json.loads((fleet["out"] / name / "build.json").read_text())
        assert record["drive"] == name and record["passed"] is passed
    summary = json.loads((fleet["out"] / "fleet.json").read_text())
    assert [r["drive"] for r in summary["drives"]] == ["lab_15hp", "lab_twice"]  # file order
    assert summary["failed"] == ["lab_twice"] and summary["passed"] is False


@pytest.mark.slow
def test_summary_numbers_are_those_of_each_drive_folder(fleet):
    summary = {
        r["drive"]: r for r in json.loads((fleet["out"] / "fleet.json").read_text())["drives"]
    }
    for name, row in summary.items():
        folder = fleet["out"] / name
        for role in ("rec", "notch"):
            header = (folder / "f64" / f"{name}_{role}.h").read_text()
            (crc,) = re.findall(
                rf"#define {name.upper()}_{role.upper()}_COEFF_CRC32 (0x[0-9A-Fa-f]+)", header
            )
            assert int(row["crc32"][role]["f64"], 16) == int(crc, 16)
        design = json.loads((folder / "design.json").read_text())
        (rec_loop,) = [
            lp for lp in design["loops"] if lp["compensation"] == "rec" and lp["configured"]
        ]
        least = min(v["min_resonant_damping"] for v in rec_loop["sampled"].values())
        assert row["least_sampled_damping"]["rec"] == least  # every variant's stored words
        sim = json.loads((folder / "simulation.json").read_text())
        (rec_run,) = [
            r for r in sim["runs"] if r["scenario"] == "load_step" and r["compensation"] == "rec"
        ]
        assert row["settle_cycles"]["rec"] == rec_run["settle_cycles"]
    assert summary["lab_twice"]["least_sampled_damping"]["rec"] < 0.2  # the floor it misses
    assert summary["lab_15hp"]["least_sampled_damping"]["rec"] > 0.2
    rows = list(csv.DictReader((fleet["out"] / "fleet.csv").read_text().splitlines()))
    assert [r["drive"] for r in rows] == ["lab_15hp", "lab_twice"]
    assert [r["verdict"] for r in rows] == ["PASS", "FAIL"]
    assert "lab_twice" in fleet["stdout"] and "CRC-32" in fleet["stdout"]


def test_two_drives_of_one_name_are_refused_before_any_work(tmp_path):
    a = tmp_path / "a.toml"
    b = tmp_path / "b.toml"
    shutil.copy(example_config("lab_15hp"), a)
    shutil.copy(example_config("lab_15hp"), b)
    out = tmp_path / "out"
    rc, _, err = _run(["build", str(a), str(b), "-o", str(out)])
    assert rc == 2 and "a.toml and" in err and "lab_15hp" in err and "Traceback" not in err
    assert not out.exists()


def test_a_fleet_folder_that_is_one_drives_build_is_refused(tmp_path):
    out = tmp_path / "one"
    out.mkdir()
    (out / "build.json").write_text("{}")
    rc, _, err = _run(
        [
            "build",
            str(example_config("lab_15hp")),
            str(example_config("mill_stand")),
            "-o",
            str(out),
        ]
    )
    assert rc == 2 and "one drive's output folder" in err


def test_an_empty_folder_of_drive_files_is_bad_input(tmp_path):
    rc, _, err = _run(["build", str(tmp_path), "-o", str(tmp_path / "out")])
    assert rc == 2 and "no drive file" in err


@pytest.mark.slow
def test_build_draws_add_the_sweep_to_the_build_folder(fleet):
    folder = fleet["out"] / "lab_15hp"
    record = json.loads((folder / "build.json").read_text())
    assert {"sweep.json", "sweep_draws.csv"} <= set(record["files"])
    sweep = json.loads((folder / "sweep.json").read_text())
    assert sweep["draws"] == 2 and sweep["scenario"] == "short_step"
    rows = list(csv.DictReader((folder / "sweep_draws.csv").read_text().splitlines()))
    assert [(r["draw"], r["compensation"]) for r in rows] == [
        (str(i), c) for i in range(2) for c in ("off", "notch", "rec")
    ]
    for comp, entry in sweep["summary"].items():
        k = sum(float(r["peak_shaft_torque_pu"]) > 0.75 for r in rows if r["compensation"] == comp)
        assert entry["exceedance"]["exceeding"] == k
        if k == 0:  # exact interval of 0 of 2: [0, 1 - 0.025^(1/2)]
            assert entry["exceedance"]["ci95"][1] == pytest.approx(1 - 0.025**0.5, rel=1e-9)
    assert not (fleet["out"] / "lab_twice" / "sweep.json").exists()  # no [sweep], no sweep


def test_the_summary_takes_the_configured_rates_the_verdict_is_made_at():
    """Another speed-loop rate's weaker sampled loop (a warning there) is not the drive's figure."""
    from recgen.commands.fleet import fleet_row

    def loop(configured, zeta):
        sampled = {"f64": {"min_resonant_damping": zeta}, "q31": {"min_resonant_damping": zeta}}
        return {"compensation": "rec", "configured": configured, "sampled": sampled}

    design = {"loops": [loop(True, 0.223), loop(False, 0.160)]}
    record = {"drive": "d", "passed": True, "design_sha256": "0" * 64, "failures": []}
    row = fleet_row(record, {"design.json": json.dumps(design)})
    assert row["least_sampled_damping"]["rec"] == 0.223
