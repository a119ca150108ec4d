"""Advice that works (issue 20, item 8): every kind of failure carries its fix as data, and
applying the first suggested fix to the drive file improves the failing figure.

Each case provokes one kind of failure from the bundled lab file, reads the fix recgen
suggests, applies it to the file with a plain text edit of the key (not recgen's own
tomlkit writer), designs again with the default settings, and computes the failing figure
from design.json (not from recgen's advice code).
"""

from __future__ import annotations

import re

import pytest

from recgen.config import parse_config
from recgen.core.advice import Failure
from recgen.core.errors import DesignError
from recgen.design import design_drive
from recgen.io.resources import example_config
from recgen.pipeline import make_build
from recgen.stages.advise import advise, advise_error

LAB = example_config("lab_15hp").read_text(encoding="utf-8")


def _set_key(text: str, field: str, value) -> str:
    """``text`` with ``section.key = value`` (the line replaced, or added under its section)."""
    section, key = field.split(".", 1)
    written = f'"{value}"' if isinstance(value, str) else repr(value)
    line = re.compile(rf"^(#\s*)?{re.escape(key)}\s*=.*$", re.M)
    head = text.index(f"[{section}]")
    nxt = text.find("\n[", head + 1)
    end = len(text) if nxt < 0 else nxt
    body = text[head:end]
    if line.search(body):
        body = line.sub(f"{key} = {written}", body, count=1)
    else:
        body = body.rstrip("\n") + f"\n{key} = {written}\n"
    return text[:head] + body + text[end:]


def _provoke(field: str, value) -> str:
    text = _set_key(LAB, field, value)
    assert text != LAB
    return text


def _design_json(text: str, sampled: bool) -> dict:
    drive = parse_config(text)
    design = design_drive(drive)
    if sampled:
        design = make_build(drive, design=design).design
    return design.to_dict()


def _least_damping(poles) -> float:
    return min(-re / abs(complex(re, im)) for re, im in poles if abs(complex(re, im)) > 0)


def _configured(doc: dict, comp: str) -> dict:
    return next(lp for lp in doc["loops"] if lp["compensation"] == comp and lp["configured"])


def _advised(text: str, sampled: bool) -> tuple[Failure, ...]:
    return _advised_with_json(text, sampled)[0]


def _advised_with_json(text: str, sampled: bool) -> tuple[tuple[Failure, ...], dict]:
    """The advised failures of ``text`` and its design.json (one design for both)."""
    drive = parse_config(text)
    design = design_drive(drive)
    if sampled:
        design = make_build(drive, design=design).design
    return tuple(advise(drive, design.failures, text=text)), design.to_dict()


def _check_fixes(failure: Failure) -> None:
    """Every kept fix is data, improves the figure recgen measured, and the best comes first."""
    assert failure.fixes, failure.tried
    for fix in failure.fixes:
        assert fix.field.count(".") == 1 and fix.direction in ("raise", "lower", "set")
        assert fix.figure_after > failure.figure.value
    afters = [f.figure_after for f in failure.fixes if not f.meets_limit]
    assert afters == sorted(afters, reverse=True)
    assert failure.tried.startswith("tried ")


def test_sampled_failure_fix_improves_sampled_damping():
    """A sampled loop under the floor (continuous passes): the fix raises the sampled damping."""
    # the delay counted twice: 8 ms as the plant and the REC designed for 8.5 ms
    text = re.sub(r"^design_delay = .*$", "", LAB, count=1, flags=re.M)
    text = _set_key(text, "torque_regulator.delay", "8 ms")
    advised, doc = _advised_with_json(text, sampled=True)
    failures = [f for f in advised if getattr(f, "kind", "") == "sampled"]
    assert failures, "the provoked drive should fail its sampled check"
    failure = failures[0]
    _check_fixes(failure)
    before = _configured(doc, "rec")["sampled"]
    names = failure.subject["variants"]
    z0 = min(before[v]["min_resonant_damping"] for v in names)
    assert failure.figure.value == pytest.approx(z0, abs=1e-9)
    fix = failure.fixes[0]
    after = _configured(_design_json(_set_key(text, fix.field, fix.value), sampled=True), "rec")
    z1 = min(after["sampled"][v]["min_resonant_damping"] for v in names)
    assert z1 > z0 + 1e-3
    assert z1 == pytest.approx(fix.figure_after, abs=2e-3)


def test_unstable_loop_fix_moves_poles_left():
    """An unstable continuous REC loop (output gain far too high): the fix damps it."""
    text = _provoke("rec.output_gain", 2.5)
    advised, doc = _advised_with_json(text, sampled=False)
    failures = [f for f in advised if getattr(f, "kind", "") == "loop"]
    assert failures
    failure = failures[0]
    assert failure.subject["compensation"] == "rec"
    _check_fixes(failure)
    z0 = _least_damping(_configured(doc, "rec")["closed_loop_poles"])
    assert z0 < 0.0  # unstable: a pole in the right half plane
    assert failure.figure.value == pytest.approx(z0, abs=1e-9)
    fix = failure.fixes[0]
    doc = _design_json(_set_key(text, fix.field, fix.value), sampled=False)
    z1 = _least_damping(_configured(doc, "rec")["closed_loop_poles"])
    assert z1 > z0 + 1e-3
    assert z1 == pytest.approx(fix.figure_after, abs=1e-9)  # the trial's figure is the build's


def test_notch_loop_fix():
    """An unstable notch loop (a notch far too sharp): the fix improves the notch loop."""
    text = _provoke("notch.denominator_damping", 0.02)
    advised, doc = _advised_with_json(text, sampled=False)
    failures = [
        f
        for f in advised
        if getattr(f, "kind", "") == "loop" and f.subject["compensation"] == "notch"
    ]
    assert failures
    failure = failures[0]
    _check_fixes(failure)
    z0 = _least_damping(_configured(doc, "notch")["closed_loop_poles"])
    fix = failure.fixes[0]
    doc = _design_json(_set_key(text, fix.field, fix.value), sampled=False)
    z1 = _least_damping(_configured(doc, "notch")["closed_loop_poles"])
    assert z1 > z0 + 1e-3
    assert z1 == pytest.approx(fix.figure_after, abs=1e-9)  # the trial's figure is the build's


@pytest.mark.parametrize(
    ("field", "value", "fixed_field"),
    [
        ("rec.target_damping", 0.9, "rec.target_damping"),  # beyond what the LQR locus reaches
        ("rec.sample_time", "8 ms", "rec.sample_time"),  # a REC pole beyond Nyquist
    ],
)
def test_design_error_fix_makes_the_design(field, value, fixed_field):
    """A design that cannot be made names a fix; with it applied the design is made."""
    base = re.sub(r"^design_delay = .*$", "", LAB, count=1, flags=re.M)  # the budget's own
    text = _set_key(base, field, value)
    drive = parse_config(text)
    with pytest.raises(DesignError) as caught:
        design_drive(drive)
    assert caught.value.fixes and caught.value.fixes[0].field == fixed_field
    advised = advise_error(drive, caught.value, text=text)
    assert advised.fixes, str(advised)
    fix = advised.fixes[0]
    assert "the design can be made with" in str(advised)
    design_drive(parse_config(_set_key(text, fix.field, fix.value)))  # no DesignError


def test_advice_in_design_json_and_console(tmp_path, capsys):
    """``recgen design`` prints each kept fix and design.json's ``advice`` lists them as data."""
    from recgen.cli import main

    path = tmp_path / "hot.toml"
    path.write_text(_provoke("rec.output_gain", 2.5), encoding="utf-8")
    assert main(["design", str(path), "--json", "-q"]) == 1
    out = capsys.readouterr()
    import json

    doc = json.loads(out.out)
    advice = [a for a in doc["advice"] if a["kind"] == "loop"]
    assert advice and advice[0]["fixes"]
    first = advice[0]["fixes"][0]
    assert set(first) >= {"field", "direction", "value", "figure_after", "verified"}
    assert first["verified"] is True


def test_a_diverged_compensated_run_fails_with_the_time_it_stayed_bounded():
    """A compensated run that diverges is a simulation failure whose figure is the time it
    stayed bounded (read from the simulator's sentence) against the scenario's length."""
    from recgen.core.advice import Figure, Fix
    from recgen.core.errors import DesignError
    from recgen.core.scenarios import Scenario
    from recgen.simulate.verdict import BOUNDED_FIGURE, _diverged_failure

    sc = Scenario("wild", duration=1.5, speed=0.5, speed_step=0.01)
    exc = DesignError("the simulation diverged at t = 0.4125 s: w1 = 1e+09 (non-finite)")
    fix = Fix("simulation.tach_pulses_per_rev", "raise", 4096, "a finer tach count")
    failure = _diverged_failure("simulation wild [rec]: diverged", exc, sc, "rec", (fix,))
    assert failure.kind == "simulation" and failure.fixes == (fix,)
    assert failure.figure == Figure(BOUNDED_FIGURE, 0.4125, 1.5, "higher")
    assert failure.subject == {"compensation": "rec", "scenario": "wild"}
    assert failure.figure.improved(1.5) and failure.figure.meets(1.5)
