"""Defects fixed at their depth (issue 26, item 2): no traceback where a value inside the
documented ranges used to break a stage."""

from __future__ import annotations

import re

import pytest

from recgen.cli import main
from recgen.resources import example_config


def _mill(ratio: str) -> str:
    text = example_config("mill_stand").read_text(encoding="utf-8")
    out = re.sub(
        r"^damping_ratio = 0\.0 .*$", f"damping_ratio = {ratio}", text, count=1, flags=re.M
    )
    assert out != text
    return out


def test_vanishing_damping_ratio_designs_like_zero(tmp_path, capsys):
    """damping_ratio = 1e-300 (a mode within rounding of the axis): the exact-delay check
    falls back to the determinant's phase and every loop verdict equals the undamped one."""
    import json

    docs = []
    for ratio in ("1e-300", "0.0"):
        path = tmp_path / f"m{len(docs)}.toml"
        path.write_text(_mill(ratio), encoding="utf-8")
        rc = main(["design", str(path), "--json", "-q"])
        docs.append((rc, json.loads(capsys.readouterr().out)))
    (rc_tiny, tiny), (rc_zero, zero) = docs
    assert rc_tiny == rc_zero
    keys = ("compensation", "stable", "stable_exact_delay")
    assert [[lp[k] for k in keys] for lp in tiny["loops"]] == [
        [lp[k] for k in keys] for lp in zero["loops"]
    ]
    for a, b in zip(tiny["loops"], zero["loops"], strict=True):
        za, zb = a["min_resonant_damping"], b["min_resonant_damping"]
        assert (za is None) == (zb is None) and (za is None or za == pytest.approx(zb, abs=1e-6))


@pytest.mark.parametrize("variant", ["q31", "q15"])
def test_notch_poles_rounding_onto_one_is_a_design_error(tmp_path, capsys, variant):
    """A notch at 0.05 rad/s sampled at 0.1 ms (w T = 5e-6, both in range): its poles round
    onto z = 1 in the words; exit 1 with a sentence naming notch.sample_time, no traceback."""
    text = example_config("lab_15hp").read_text(encoding="utf-8")
    text = text.replace('frequency = "285 rad/s"', 'frequency = "0.05 rad/s"')
    head = text.index("[notch]")
    text = text[:head] + text[head:].replace('sample_time = "1 ms"', 'sample_time = "0.1 ms"')
    path = tmp_path / "slow_notch.toml"
    path.write_text(text, encoding="utf-8")
    out = tmp_path / "c"
    rc = main(["generate", str(path), "-o", str(out), "--variant", variant, "-q"])
    err = capsys.readouterr().err
    assert rc == 1, err
    assert "Traceback" not in err and "notch.sample_time" in err and "z = 1" in err
    assert not out.exists()


def test_inspect_refuses_an_overdamped_shaft(tmp_path, capsys):
    """inspect runs the design's physical check: a damping that makes the mode overdamped
    (15 lbf in s/rad x 9^9: zeta = 383023 by hand, 15 x 9^9 / (2 sqrt(K Je))) is exit 2."""
    import math

    text = example_config("lab_15hp").read_text(encoding="utf-8")
    text = re.sub(
        r'^damping = "15 lbf\*in\*s/rad".*$',
        'damping = "15 lbf*in*s/rad*9**9"',
        text,
        count=1,
        flags=re.M,
    )
    path = tmp_path / "overdamped.toml"
    path.write_text(text, encoding="utf-8")
    assert main(["inspect", str(path)]) == 2
    err = capsys.readouterr().err
    j1, j2, k = 87.7, 36.9, 2215800.0  # lbf in s^2, lbf in/rad: the ratio has no unit
    zeta = 15 * 9**9 / (2 * math.sqrt(k * j1 * j2 / (j1 + j2)))
    assert "[mechanics] damping" in err and f"{zeta:.6g}" in err and "Traceback" not in err
