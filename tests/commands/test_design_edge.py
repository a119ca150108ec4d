"""``recgen design`` on extreme but valid, and on unrealisable, drives: an exit status and a
message naming the field, never a traceback.

Every case is the mill stand of the thesis (statistics form, 114 rad/s, 8 ms, 20/10 rad/s)
with a few keys changed; the numbers checked come from the config itself or from hand
calculations stated beside them.
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import math
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
from _closed_loop import closed_loop_poles, loop_regulator_by_hand
from _shared import once

from recgen.cli import main
from recgen.commands.common import load_drive

MILL = {
    "drive": {"name": "edge"},
    "mechanics": {
        "resonance": "114 rad/s",
        "antiresonance": "69 rad/s",
        "inertia": 0.71,
        "damping_ratio": 0.0,
    },
    "torque_regulator": {"bandwidth": "200 rad/s", "delay": "8 ms", "pade_order": 1},
    "speed_regulator": {"type": "conventional", "inner": "20 rad/s", "outer": "10 rad/s"},
    "rec": {
        "sample_time": "1 ms",
        "target_damping": 0.3,
        "ltr_q": 30,
        "dynamics": "estimator",
        "output_gain": 1.0,
        "dc_block": "100 rad/s",
    },
    "notch": {
        "frequency": "110 rad/s",
        "numerator_damping": 0.1,
        "denominator_damping": 0.2,
        "sample_time": "1 ms",
    },
}
PER_UNIT = {"motor_inertia_pu": 0.5, "stiffness_pu": 5000.0, "damping_pu": 0.0}
NYQUIST_1MS = f"{math.pi / 1e-3:.0f}"  # "3142" rad/s
NYQUIST_20MS = f"{math.pi / 20e-3:.0f}"  # "157" rad/s

#: name -> (changes as {"section.key": value or None to drop, "section": whole table},
#: exit status, regex the last stderr line must match ("" for exit 0))
CASES = {
    "target_damping_out_of_reach": (
        {"rec.target_damping": 0.95},
        1,
        r"rec\.target_damping 0\.95 is out of reach: .* at most to 0\.\d+",
    ),
    "target_damping_at_plant_damping": (
        {"mechanics.damping_ratio": 0.4, "rec.target_damping": 0.2},
        1,
        r"rec\.target_damping 0\.2 is not above the plant's own damping 0\.4000",
    ),
    "target_damping_barely_above_zero": (
        {"rec.target_damping": 1e-7},
        1,
        r"rec\.target_damping 1e-07 is too close to the plant's own damping 0 ",
    ),
    "ltr_q_pole_beyond_nyquist": (
        {"rec.ltr_q": 1e6},
        1,
        rf"REC pole at \d+ rad/s is at or beyond the Nyquist frequency {NYQUIST_1MS} rad/s"
        r".*lower rec\.ltr_q",
    ),
    "dc_block_beyond_nyquist": (
        {"rec.dc_block": "5000 rad/s"},
        1,
        rf"REC pole at 5000 rad/s is at or beyond the Nyquist frequency {NYQUIST_1MS} rad/s",
    ),
    "sample_time_too_long_for_the_rec": (
        {"rec.sample_time": "20 ms", "notch.sample_time": "20 ms"},
        1,
        rf"Nyquist frequency {NYQUIST_20MS} rad/s of rec\.sample_time",
    ),
    "output_gain_huge": (
        {"rec.output_gain": 1e3},
        1,
        r"rec loop on the two-inertia model at 20/10 rad/s is unstable.*rec\.output_gain",
    ),
    "output_gain_tiny_uncompensated_unstable": (
        {"rec.output_gain": 1e-6},
        1,
        r"rec loop .* 20/10 rad/s is unstable \(so is the uncompensated loop\)",
    ),
    "derate_inner_over_one": ({"rec.derate_inner": 10}, 2, r"\[rec\] derate_inner = 10"),
    # J2/J1 = 0.01 (w0 1005 rad/s): the REC loop is Pade-stable only, as is the bare loop
    "inertia_ratio_tiny": (
        {"mechanics": {**PER_UNIT, "load_inertia_pu": 0.005}},
        1,
        r"rec loop .* 20/10 rad/s is unstable with the exact delay \(stable only with Pade\)",
    ),
    # J2/J1 = 100: the load barely moves the motor; no 20/10 loop is stable
    "inertia_ratio_huge": (
        {"mechanics": {**PER_UNIT, "load_inertia_pu": 50.0, "stiffness_pu": 50000.0}},
        1,
        r"rec loop .* 20/10 rad/s is unstable \(so is the uncompensated loop\)",
    ),
    "resonance_near_speed_loop": (
        {
            "mechanics.resonance": "25 rad/s",
            "mechanics.antiresonance": "15 rad/s",
            "notch.frequency": "24 rad/s",
        },
        0,
        "",
    ),
    "pade_order_3": ({"torque_regulator.pade_order": 3}, 0, ""),
    "compensator_auto_ltr_pade_order_3": (
        {"torque_regulator.pade_order": 3, "rec.dynamics": "compensator", "rec.ltr_q": "auto"},
        0,
        "",
    ),
    "no_delay": ({"torque_regulator.delay": "0 ms"}, 0, ""),
    # these two test the rates and the derating, not the floor: sampled at 1 ms their REC
    # loops end just under 0.2 (about 0.197, the hold's half-sample lag), which now fails
    # the design (sampled loops, recgen.vetting), so the floor is lowered here
    "work_torque_feedforward": (
        {
            "rec.damping_floor": 0.15,
            "speed_regulator": {
                "type": "work_torque",
                "closed_loop": "10 rad/s",
                "feedforward": "40 rad/s",
            },
        },
        0,
        "",
    ),
    "derate_inner_numeric": ({"rec.derate_inner": 0.8, "rec.damping_floor": 0.15}, 0, ""),
    "derate_inner_auto": ({"rec.derate_inner": "auto", "rec.dc_block": None}, 0, ""),
    "lag_filter": (
        {"notch": {"kind": "lag", "lag_frequency": "60 rad/s", "sample_time": "1 ms"}},
        1,
        r"notch loop on the two-inertia model at 20/10 rad/s is unstable.*notch\.",
    ),
}


def _toml(cfg: dict) -> str:
    """A drive file from nested dicts (flat tables of strings and numbers only)."""
    lines = []
    for section, table in cfg.items():
        lines.append(f"[{section}]")
        lines += [f"{k} = {json.dumps(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def _config(changes: dict) -> dict:
    cfg = copy.deepcopy(MILL)
    for key, value in changes.items():
        section, _, field = key.partition(".")
        if not field:
            cfg[section] = value
        elif value is None:
            cfg[section].pop(field)
        else:
            cfg[section][field] = value
    return cfg


def _design(root: Path, name: str) -> dict:
    """``recgen design CASE --json --quiet`` in ``root``: exit status, stdout, stderr."""
    path = root / f"{name}.toml"
    path.write_text(_toml(_config(CASES[name][0])))
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)  # e.g. 0/0 in a sweep
            rc = main(["design", str(path), "--json", "--quiet"])
    return {"rc": rc, "out": out.getvalue(), "err": err.getvalue()}


@pytest.fixture(scope="session")
def runs(tmp_path_factory):
    """Each case's design, run once per test run (whichever xdist worker asks first).

    The structure tests below read the same runs as the parametrised test, so a case
    is designed once even when its tests land on different workers (:func:`_shared.once`).
    """

    def run(name: str) -> tuple[int, str, str]:
        r = once(tmp_path_factory, f"design-edge-{name}", lambda root: _design(root, name))
        return int(r["rc"]), r["out"], r["err"]

    return run


@pytest.mark.parametrize("name", list(CASES))
def test_exit_status_and_message(name, runs, tmp_path):
    """The expected exit status (0/1 where the case decides it), a one-line reason."""
    _, status, pattern = CASES[name]
    rc, out, err = runs(name)
    assert "Traceback" not in err
    assert rc in (0, 1, 2)
    if status is not None:
        assert rc == status, err
    if rc == 0:
        assert err == "" and json.loads(out)["ok"]
    else:
        assert err.startswith("recgen design: error: ") and err.count("\n") == 1
        assert re.search(pattern, err), err
    if rc == 1 and out:  # a design that fails its own checks still prints design.json
        d = json.loads(out)
        assert not d["ok"] and "; ".join(d["failures"]) in err
    if rc == 2:
        assert out == ""  # bad input: nothing designed, nothing printed
    conventional = _config(CASES[name][0])["speed_regulator"]["type"] == "conventional"
    if out and conventional:
        d = json.loads(out)
        assert d["rec"]["achieved_damping"] == pytest.approx(
            _config(CASES[name][0])["rec"]["target_damping"], abs=1e-3
        )
        _check_loops_by_hand(name, d, tmp_path)


def _json(name, runs) -> dict:
    rc, out, err = runs(name)
    assert rc == 0, err
    return json.loads(out)


def test_pade_order_3_structure(runs):
    """Plant states: twist + velocity difference, torque lag, 3 Pade (+ the DC block) = 7;
    estimator dynamics drop the Pade states whatever their number: order 2 + 1 + 1 = 4."""
    rec = _json("pade_order_3", runs)["rec"]
    assert rec["full_order"] == 2 + 1 + 3 + 1
    assert rec["order"] == 2 + 1 + 1


def test_compensator_pade_order_3_keeps_every_state(runs):
    """Compensator dynamics keep the Pade states: order 2 + 1 + 3 + 1 = 7, and the zpk form
    (zeros of a badly scaled realisation) still matches the state space to 1e-7."""
    rec = _json("compensator_auto_ltr_pade_order_3", runs)["rec"]
    assert rec["order"] == rec["full_order"] == 2 + 1 + 3 + 1
    assert len(rec["zeros"]) == 6  # relative degree 1: C B != 0 (a zero was lost before)
    assert rec["reduction_error"] < 1e-7


def test_no_delay_outside_the_rec_still_has_its_hold(runs):
    """torque_regulator.delay 0: the loops still see the REC's hold, half of its 1 ms.

    Issue 20's budget: the design and the continuous loops take 0 + 0.5 ms (Pade
    states present), the delay sweep runs 0 .. 2.5 ms around that nominal.
    """
    d = _json("no_delay", runs)
    assert d["delay_budget"]["plant_delay_s"] == 0.0
    assert d["delay_budget"]["design_delay_s"] == pytest.approx(0.5e-3, abs=1e-15)
    assert d["rec"]["full_order"] == 2 + 1 + 1 + 1  # one (first-order) Pade state
    sweep = next(s for s in d["robustness"]["sweeps"] if s["parameter"] == "delay")
    assert sweep["nominal"] == pytest.approx(0.5e-3, abs=1e-15)
    assert sweep["points"][0]["value"] == 0.0
    assert sweep["points"][-1]["value"] == pytest.approx(2.5e-3, abs=1e-15)


def test_work_torque_feedforward_rates(runs):
    """Work-torque wc = 10 rad/s: inner 2 wc = 20, outer wc / 2 = 5, rigid-body pole at wc."""
    loops = _json("work_torque_feedforward", runs)["loops"]
    for r in (r for r in loops if r["configured"]):
        assert (r["inner_rad_s"], r["outer_rad_s"]) == (20.0, 5.0)
        assert r["rigid_body_target_rad_s"] == 10.0


def test_derate_inner_numeric_and_auto(runs):
    """A numeric factor reaches the REC loop's K3 as given; "auto" is |1 - R2(0)|."""
    d = _json("derate_inner_numeric", runs)
    rec_loops = [r for r in d["loops"] if r["compensation"] == "rec"]
    assert rec_loops and all(r["inner_derate"] == 0.8 for r in rec_loops)
    assert all(r["inner_derate"] == 1.0 for r in d["loops"] if r["compensation"] != "rec")
    rec = _json("derate_inner_auto", runs)["rec"]
    assert rec["derate_inner"] == pytest.approx(abs(rec["one_minus_r2_dc"]), rel=1e-15)
    assert 0.0 < rec["derate_inner"] < 1.0


class _Zpk:
    """A filter as the hand-assembled loop needs it: zeros, poles, gain."""

    def __init__(self, zeros, poles, gain):
        self.zeros, self.poles, self.gain = list(zeros), list(poles), gain


def _notch_by_hand(table: dict) -> _Zpk:
    """The config's notch (s^2 + 2 zn w s + w^2)/(s^2 + 2 z0 w s + w^2) or lag wl/(s + wl)."""
    if table.get("kind") == "lag":
        wl = float(table["lag_frequency"].split()[0])
        return _Zpk([], [-wl], wl)
    w = float(table["frequency"].split()[0])
    zn, z0 = table["numerator_damping"], table["denominator_damping"]
    return _Zpk(np.roots([1.0, 2 * zn * w, w * w]), np.roots([1.0, 2 * z0 * w, w * w]), 1.0)


def _check_loops_by_hand(name: str, d: dict, folder) -> None:
    """Each configured two-inertia loop's poles and Pade verdict equal tests/support/_closed_loop's
    (the notch from the config by hand, the REC from design.json's zpk)."""
    cfg = _config(CASES[name][0])
    path = folder / "drive.toml"
    path.write_text(_toml(cfg))
    drive = load_drive(path)
    rec = d["rec"]
    filters = {
        "none": None,
        "rec": _Zpk(
            [complex(*z) for z in rec["zeros"]], [complex(*p) for p in rec["poles"]], rec["gain"]
        ),
        "notch": _notch_by_hand(cfg["notch"]),
    }
    checked = 0
    for loop in d["loops"]:
        if not loop["configured"] or loop["plant"] != "two-inertia":
            continue
        comp = loop["compensation"]
        m, tr = drive.mechanics, loop_regulator_by_hand(drive)
        inner, outer = loop["inner_rad_s"], loop["outer_rad_s"]
        ref = closed_loop_poles(m, tr, inner, outer, comp, filters[comp], loop["inner_derate"])
        got = np.array([complex(*p) for p in loop["closed_loop_poles"]])
        assert len(got) == len(ref), comp
        for q in ref:
            assert np.min(np.abs(got - q)) <= 1e-8 * max(abs(q), 1.0), (comp, q)
        assert loop["stable"] == bool(np.max(ref.real) < 0.0), comp
        checked += 1
    assert checked == 3
