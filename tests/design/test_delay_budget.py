"""The one delay budget (issue 20): each latency counted once, and who uses which delay.

References here are independent of recgen.design.delay_budget: the budget by hand
(torque path + computation + half a sample), the issue's own measurements of the lab
REC loop sampled at 1 ms by plant delay with the REC designed for 8 ms (25.5 %,
23.1 %, 13.6 %: counted once, the 7.4 ms budget holds 23.1 %; counted twice, 8 ms plus
the hold, 13.6 %), and the drive-file errors by the field they name.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import re
from pathlib import Path

import pytest

from recgen import pipeline
from recgen.cli import main
from recgen.commands.common import load_drive
from recgen.core.errors import InputError
from recgen.design.delay_budget import delay_budget, design_regulator, plant_regulator
from recgen.design.loop_plant import plant_model
from recgen.design.loop_vetting import vet_drive
from recgen.design.notch import design_notch
from recgen.design.rec import design_rec
from recgen.design.sampled import sampled_loop
from recgen.fixedpoint import implement
from recgen.io.resources import example_config
from recgen.models.speed_regulator import speed_gains
from recgen.vetting import sampled_failures, vet_sampled

LAB_TEXT = Path(example_config("lab_15hp")).read_text()


@pytest.fixture(scope="module")
def lab():
    return load_drive(example_config("lab_15hp"))


def _rec_key(text: str, key: str, value: str | None) -> str:
    """The lab file with ``[rec] key`` set to ``value`` (None: removed)."""
    lines = [ln for ln in text.splitlines() if not ln.startswith(f"{key} =")]
    if value is not None:
        lines.insert(lines.index("[rec]") + 1, f"{key} = {value}")
    return "\n".join(lines) + "\n"


def _with(drive, *, delay=None, **rec):
    tr = drive.torque_regulator
    if delay is not None:
        tr = dataclasses.replace(tr, delay=delay)
    return dataclasses.replace(
        drive, torque_regulator=tr, rec=dataclasses.replace(drive.rec, **rec)
    )


def test_budget_arithmetic_by_hand(lab):
    d = _with(lab, delay=7.4e-3, computation_delay=0.2e-3, design_delay=None)
    b = delay_budget(d)
    # by hand: 7.4 ms outside + 0.2 ms computation = 7.6 ms plant; + 1 ms / 2 hold = 8.1 ms
    assert b.plant_delay_s == pytest.approx(7.6e-3, abs=1e-15)
    assert b.hold_s == pytest.approx(0.5e-3, abs=1e-15)
    assert b.loop_delay_s == pytest.approx(8.1e-3, abs=1e-15)
    assert b.total_s == pytest.approx(sum(t.seconds for t in b.terms), abs=1e-15)
    assert b.design_delay_s == pytest.approx(8.1e-3, abs=1e-15) and not b.design_delay_given
    assert [t.source for t in b.terms] == [
        "torque_regulator.delay",
        "rec.computation_delay",
        "rec.sample_time / 2",
    ]
    over = delay_budget(_with(d, design_delay=9e-3))
    assert over.design_delay_s == 9e-3 and over.design_delay_given
    assert over.design_margin_s == pytest.approx(0.9e-3, abs=1e-15)
    assert over.plant_delay_s == b.plant_delay_s  # the vetted plant does not move
    j = over.to_dict()
    assert j["plant_delay_s"] == over.plant_delay_s and j["design_delay_s"] == 9e-3
    assert [t["seconds"] for t in j["terms"]] == [7.4e-3, 0.2e-3, 0.5e-3]
    # the regulators the analyses close their loops through
    assert plant_regulator(d).delay == b.plant_delay_s
    assert design_regulator(_with(d, design_delay=9e-3)).delay == 9e-3


def test_lab_file_states_the_thesis_budget(lab):
    b = delay_budget(lab)
    assert lab.torque_regulator.delay == pytest.approx(5.3e-3 + 3 * 0.7e-3, abs=1e-12)
    assert b.total_s == pytest.approx(7.9e-3, abs=1e-12)
    assert b.design_delay_s == pytest.approx(8e-3, abs=1e-12)  # the thesis' 8 ms
    assert lab.rec.damping_floor == 0.2  # the default floor: no override in the file
    assert not [ln for ln in LAB_TEXT.splitlines() if ln.startswith("damping_floor")]


def _f64_sos(filt):
    _, cascade = pipeline.discretise(filt)
    return implement(cascade, "f64").quantised_sos()


@pytest.mark.parametrize(("plant_ms", "issue"), [(7.0, 0.255), (7.4, 0.231), (8.0, 0.136)])
def test_sampled_check_reproduces_the_issue_by_plant_delay(lab, plant_ms, issue):
    """REC designed for 8 ms, plant at 7.0 / 7.4 / 8.0 ms: the issue's 25.5, 23.1, 13.6 %."""
    rec = design_rec(lab)  # designed for rec.design_delay = 8 ms
    assert delay_budget(lab).design_delay_s == pytest.approx(8e-3)
    drive = _with(lab, delay=plant_ms * 1e-3)  # the vetted plant only (the filter is fixed)
    plant = plant_model(drive.mechanics, plant_regulator(drive))
    assert plant.delay == pytest.approx(plant_ms * 1e-3, abs=1e-15)  # no half sample added
    gains = speed_gains(drive.speed_regulator, drive.mechanics.total_inertia, rec.derate_inner)
    band = (2.0 * drive.speed_regulator.outer, 3.0 * drive.mechanics.resonance)
    s = sampled_loop(
        "f64",
        plant,
        gains,
        1e-3,
        band,
        rec_sos=_f64_sos(rec.filter),
        rec_period=1e-3,
        margins=False,
    )
    assert s.min_resonant_damping == pytest.approx(issue, abs=0.005)


def _vetted(drive):
    """Continuous loops and the f64 sampled loops of ``drive`` by the production path."""
    rec, notch = design_rec(drive), design_notch(drive)
    loops = vet_drive(drive, rec.filter, rec.derate_inner, notch.filter)
    impls = {
        (role, "f64"): implement(pipeline.discretise(f)[1], "f64")
        for role, f in (("rec", rec.filter), ("notch", notch.filter))
    }
    sampled = vet_sampled(
        drive, loops, rec.filter, notch.filter, variants=("f64",), implementations=impls
    )
    return rec, loops, sampled


def _rec_sampled(loops, sampled):
    (i,) = [k for k, r in enumerate(loops) if r.compensation == "rec" and r.configured]
    return loops[i], sampled[i].variants["f64"]


def test_computation_delay_adds_to_the_vetted_plant(lab):
    """7.1 ms + 0.3 ms computation vets exactly as 7.4 ms without: the same plant, once."""
    a = _with(lab, delay=7.1e-3, computation_delay=0.3e-3)
    b = _with(lab, delay=7.4e-3, computation_delay=0.0)
    assert delay_budget(a).plant_delay_s == pytest.approx(delay_budget(b).plant_delay_s)
    rec_a, loops_a, s_a = _vetted(a)
    _, loops_b, s_b = _vetted(b)
    la, za = _rec_sampled(loops_a, s_a)
    lb, zb = _rec_sampled(loops_b, s_b)
    assert za.min_resonant_damping == pytest.approx(zb.min_resonant_damping, abs=1e-9)
    assert la.min_resonant_damping == pytest.approx(lb.min_resonant_damping, abs=1e-9)
    # and it costs damping against no computation at all (7.1 ms plant)
    _, loops_c, s_c = _vetted(_with(lab, delay=7.1e-3, computation_delay=0.0))
    _, zc = _rec_sampled(loops_c, s_c)
    assert zc.min_resonant_damping > za.min_resonant_damping


def test_design_delay_changes_the_design_not_the_vetted_plant(lab):
    base = _with(lab, design_delay=8e-3)
    more = _with(lab, design_delay=8.5e-3)
    assert design_rec(base).filter != design_rec(more).filter  # a different REC
    for d in (base, more):  # the same vetted plant and continuous loops' delay
        assert delay_budget(d).plant_delay_s == pytest.approx(7.4e-3, abs=1e-15)
        assert delay_budget(d).loop_delay_s == pytest.approx(7.9e-3, abs=1e-15)


def _run(argv) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(argv)
    return rc, err.getvalue()


@pytest.mark.parametrize(
    ("key", "value", "says"),
    [
        ("computation_delay", '"1.5 ms"', "at most one sample_time"),
        ("computation_delay", '"-0.1 ms"', "computation_delay"),
        ("design_delay", '"7.5 ms"', "at least the delay budget's total 0.0079 s"),
        ("design_delay", '"7.5 ms"', "7.9 ms or more"),
        ("design_delay", '"banana"', "design_delay"),
    ],
)
def test_bad_values_exit_2_naming_the_field(tmp_path, key, value, says):
    path = tmp_path / "bad.toml"
    path.write_text(_rec_key(LAB_TEXT, key, value))
    rc, err = _run(["inspect", str(path)])
    assert rc == 2
    assert f"[rec] {key}" in err and says in err
    assert "Traceback" not in err


def test_design_api_refuses_a_design_delay_under_the_budget(lab):
    with pytest.raises(InputError, match="rec.design_delay"):
        design_rec(_with(lab, design_delay=7.0e-3))
    with pytest.raises(InputError, match="rec.computation_delay"):
        design_rec(_with(lab, computation_delay=2e-3))


def test_delay_advice_names_a_design_delay_that_lifts_the_failing_loop(tmp_path):
    """Counted twice (8 ms as the plant, the REC for 8.5): fails; the advice lifts it.

    The failure names ``rec.design_delay`` (never ``torque_regulator.delay``, which would
    raise the vetted plant too); :mod:`recgen.stages.advise` tries values on the file and keeps
    one that lifts the loop, and applying it here leaves the plant delay as it was.
    """
    from recgen.stages.advise import advise

    text = _rec_key(LAB_TEXT, "design_delay", None).replace('delay = "7.4 ms"', 'delay = "8 ms"')
    path = tmp_path / "lab_8ms.toml"
    path.write_text(text)
    drive = load_drive(path)
    _, loops, sampled = _vetted(drive)
    loop, before = _rec_sampled(loops, sampled)
    floor = drive.rec.damping_floor
    assert before.min_resonant_damping < floor  # 0.177: the sampled REC loop fails
    (failure,) = [f for f in sampled_failures(loops, sampled, floor, drive=drive) if "rec" in f]
    assert "torque_regulator.delay" not in failure  # raising it would raise the plant too
    assert "rec.design_delay" in failure
    (advised,) = advise(drive, [failure], text=text)
    delays = [f for f in advised.fixes if f.field == "rec.design_delay"]
    assert delays, advised.tried
    value = re.fullmatch(r"([0-9.]+) ms", delays[0].value).group(1)
    path.write_text(_rec_key(text, "design_delay", f'"{value} ms"'))
    fixed = load_drive(path)
    assert delay_budget(fixed).plant_delay_s == delay_budget(drive).plant_delay_s
    _, loops2, sampled2 = _vetted(fixed)
    _, after = _rec_sampled(loops2, sampled2)
    assert after.min_resonant_damping > before.min_resonant_damping + 0.02


def test_lab_build_passes_at_the_default_floor(lab_build):
    """recgen build of the lab: PASS, every variant's sampled REC loop at 0.20 or more."""
    out = Path(lab_build["first"])
    assert lab_build["rc_first"] == 0
    design = json.loads((out / "design.json").read_text())
    assert design["ok"] and design["failures"] == []
    budget = design["delay_budget"]
    assert budget["plant_delay_s"] == pytest.approx(7.4e-3)
    assert budget["design_delay_s"] == pytest.approx(8e-3)
    for loop in design["loops"]:
        if loop["compensation"] != "rec" or not loop["configured"]:
            continue
        for variant, s in loop["sampled"].items():
            assert s["stable"] and s["min_resonant_damping"] >= 0.20, variant
            # the issue's 23.1 % at 7.4 ms, the REC designed for 8 ms
            assert s["min_resonant_damping"] == pytest.approx(0.231, abs=0.005)
    sheet = (out / "sheet.md").read_text()
    assert "### Delay budget" in sheet and "`torque_regulator.delay` | 7.4 ms" in sheet
