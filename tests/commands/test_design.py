"""``recgen design``: summary, design.json, atomic -o, exit statuses 0 / 1 / 2."""

from __future__ import annotations

import contextlib
import io
import json
import re

import numpy as np
import pytest
from _closed_loop import closed_loop_poles, damped_pairs, loop_regulator_by_hand
from _design_keys import REC_KEYS

from recgen.cli import main
from recgen.commands.common import load_drive
from recgen.design.notch import design_notch
from recgen.design.rec import design_rec
from recgen.io.resources import example_config


@pytest.fixture(scope="module")
def mill_runs(tmp_path_factory):
    """Run the mill stand twice: --json to stdout, and the summary with -o (capsys is
    function-scoped, so stdout is redirected by hand for this module-scoped fixture)."""
    out = tmp_path_factory.mktemp("design")
    results = []
    for argv in (
        ["design", str(example_config("mill_stand")), "--json"],
        ["design", str(example_config("mill_stand")), "-o", str(out / "design.json")],
    ):
        stdout, stderr = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            rc = main(argv)
        results.append((rc, stdout.getvalue(), stderr.getvalue()))
    return results, out / "design.json"


def test_mill_json_has_the_issue_keys(mill_runs):
    """design.json carries rec.*, notch.* and loops entries as the issue lists them."""
    (rc, text, _), _ = mill_runs[0]
    assert rc == 0
    d = json.loads(text)
    rec = d["rec"]
    for key in REC_KEYS:
        assert key in rec, key
    assert rec["order"] == 4 == len(rec["poles"])
    assert all(len(p) == 2 for p in rec["poles"])  # complex as [re, im]
    assert rec["ltr_q"] == 30.0 and rec["output_gain"] == 1.0
    assert d["notch"]["frequency_rad_s"] == 110.0
    assert d["notch"]["numerator_damping"] == 0.1
    assert d["notch"]["denominator_damping"] == 0.2
    comps = {(x["compensation"], x["inner_rad_s"], x["outer_rad_s"]) for x in d["loops"]}
    assert {("none", 20.0, 10.0), ("rec", 20.0, 10.0), ("notch", 20.0, 10.0)} <= comps
    assert [x["configured"] for x in d["loops"]][:3] == [True, True, True]
    for loop in d["loops"]:
        for key in (
            "stable",
            "stable_exact_delay",
            "closed_loop_poles",
            "min_resonant_damping",
            "rigid_body_pole_rad_s",
        ):
            assert key in loop, key
    # the configured 20/10 loops against the hand-assembled closed loop
    # (tests/support/_closed_loop.py)
    drive = load_drive(example_config("mill_stand"))
    filters = {"none": (None, 1.0), "notch": (design_notch(drive).filter, 1.0)}
    rd = design_rec(drive)
    filters["rec"] = (rd.filter, rd.derate_inner)
    for loop in d["loops"][:3]:
        filt, derate = filters[loop["compensation"]]
        ref = closed_loop_poles(
            drive.mechanics,
            loop_regulator_by_hand(drive),
            20.0,
            10.0,
            loop["compensation"],
            filt,
            derate,
        )
        got = np.array([complex(*p) for p in loop["closed_loop_poles"]])
        assert len(got) == len(ref)
        for q in ref:
            assert np.min(np.abs(got - q)) <= 1e-9 * max(abs(q), 1.0), (loop["compensation"], q)
        # the speed pole: the slowest real closed-loop pole (about 9-9.5 rad/s, target 10)
        slow = min(abs(q) for q in ref if abs(q.imag) < 1e-9)
        assert loop["rigid_body_pole_rad_s"] == pytest.approx(slow, rel=1e-9)
        assert loop["rigid_body_pole_rad_s"] == pytest.approx(10.0, rel=0.15)
    rec_loop = next(x for x in d["loops"] if x["compensation"] == "rec")
    assert rec_loop["stable"] and rec_loop["stable_exact_delay"]
    none_loop = next(x for x in d["loops"] if x["compensation"] == "none")
    assert not none_loop["stable"]  # a finding, not a failure: exit 0 above
    assert d["ok"] is True and d["failures"] == []


def test_mill_summary_and_atomic_output(mill_runs):
    """-o writes the same bytes as --json (deterministic), no temp files left behind."""
    ((_, text, _), (rc, summary, _)), path = mill_runs
    assert rc == 0
    assert path.read_text() == text
    assert [p.name for p in path.parent.iterdir()] == ["design.json"]
    assert "about 10 % and 15 %" in summary
    # the notch's own pairs are printed beside the thesis' numbers
    line = next(x for x in summary.splitlines() if "about 10 % and 15 %" in x)
    found = [float(v) for v in re.findall(r"([0-9.]+) %", line.split("here")[0])]
    drive = load_drive(example_config("mill_stand"))
    ref = closed_loop_poles(
        drive.mechanics,
        loop_regulator_by_hand(drive),
        20.0,
        10.0,
        "notch",
        design_notch(drive).filter,
    )
    light = sorted((z for w, z in damped_pairs(ref) if w > 100.0), reverse=True)
    assert found == pytest.approx([100 * z for z in light], abs=0.051)  # printed to 0.1 %
    assert re.search(r"rec   two-inertia 20/10: stable \(Pade and exact delay\)", summary)
    assert "Design OK" in summary


def test_default_config_is_the_lab(lab_design):
    """No CONFIG: the bundled lab drive; exit 0 with a verdict line per loop."""
    assert lab_design["rc"] == 0
    out = lab_design["out"]
    assert out.startswith("recgen design: lab_15hp")
    assert "rec   two-inertia 20/10: stable" in out
    assert "none  two-inertia 20/10: UNSTABLE" in out
    assert "lab REC on 20/10" in out


def test_missing_config_is_exit_2(tmp_path, capsys):
    assert main(["design", str(tmp_path / "nope.toml")]) == 2
    err = capsys.readouterr().err
    assert "nope.toml" in err and "Traceback" not in err


def test_output_folder_missing_is_exit_2_before_work(tmp_path, capsys):
    target = tmp_path / "no" / "such" / "design.json"
    assert main(["design", str(example_config("mill_stand")), "-o", str(target)]) == 2
    err = capsys.readouterr().err
    assert "-o" in err and "does not exist" in err
    assert not (tmp_path / "no").exists()


def test_unreachable_damping_is_exit_1(tmp_path, capsys):
    """Target 0.95 cannot be reached: exit 1, the largest reachable damping named."""
    text = example_config("mill_stand").read_text()
    text = text.replace("target_damping = 0.3", "target_damping = 0.95")
    cfg = tmp_path / "mill.toml"
    cfg.write_text(text)
    out = tmp_path / "design.json"
    assert main(["design", str(cfg), "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert "target_damping" in err and "at most" in err
    assert not out.exists()


def test_unstable_higher_mode_is_exit_1(tmp_path, capsys):
    """The multi-mass example with its shaft damping removed: the REC destabilises a
    higher mode (61 Hz) -> exit 1."""
    text = example_config("mill_multimass").read_text()
    undamped = re.sub(r'(?m)^damping = "[^"]+"\n', "", text)
    assert undamped != text
    cfg = tmp_path / "undamped.toml"
    cfg.write_text(undamped)
    out = tmp_path / "design.json"
    rc = main(["design", str(cfg), "-o", str(out)])
    captured = capsys.readouterr()
    assert rc == 1
    assert "multi-mass" in captured.err and "not written" in captured.err
    assert "FAILED its own checks" in captured.out
    assert not out.exists()
