"""The accuracy/cost dial: ``[precision]`` budgets choose a filter's precision plan."""

from __future__ import annotations

import pytest
from _arith_cases import ALL, REAL

from recgen.config import parse_config
from recgen.core.drive import Budget
from recgen.core.errors import InputError
from recgen.discrete import discretize, to_sos
from recgen.fixedpoint.bounds import analyse_bounds
from recgen.fixedpoint.dial import apply_budget, choose_plan, estimated_m4f_instructions
from recgen.fixedpoint.plans import default_plan, dial_plans, plan_of, predicted_rms_lsb
from recgen.fixedpoint.realise import implement
from recgen.io.resources import example_config

FOLD2 = ("fold", "fold")


@pytest.fixture(scope="module")
def rec_q31():
    """The frozen lab REC (two sections, default plan carry + carry)."""
    return implement(to_sos(discretize(REAL["lab15_rec"]())), "q31")


def _lab_text(extra: str) -> str:
    return example_config("lab_15hp").read_text() + "\n[precision]\n" + extra


def test_budgets_are_read_from_the_drive_file():
    drive = parse_config(_lab_text("rec_error_lsb = 6.0\nnotch_cost = 60\n"), "lab.toml")
    assert drive.precision_budget("rec") == Budget(error_lsb=6.0)
    assert drive.precision_budget("notch") == Budget(cost=60.0)
    assert parse_config(_lab_text(""), "lab.toml").precision_budget("rec") is None


@pytest.mark.parametrize(
    ("extra", "where"),
    [
        ("rec_error_lsb = 1\nrec_cost = 90\n", "[precision] rec_cost = 90: rec_error_lsb is given"),
        ("notch_cost = 0\n", "[precision] notch_cost = 0"),
        ("rec_eror_lsb = 1\n", "did you mean 'rec_error_lsb'"),
    ],
)
def test_bad_budgets_name_the_key(extra, where):
    with pytest.raises(InputError, match=__import__("re").escape(where)):
        parse_config(_lab_text(extra), "lab.toml")


def test_error_budget_takes_the_cheapest_plan_within_it(rec_q31):
    """Hand-checked against the plan table: within 6 LSB the plans that carry s1's residue
    and the cost-first plan.

    predicted RMS: plain+carry 5.67, feedback+carry 5.88, carry+carry 0.289, fold 5.69 LSB
    (the others >= 6.4); cheapest of the four: fold (30 instructions, counted from its
    stage loops); without it, plain + carry (one feedback section fewer).
    """
    errs = {p: predicted_rms_lsb(im) for p, im in dial_plans(rec_q31)}
    within = {p for p, e in errs.items() if e <= 6.0}
    assert within == {("plain", "carry"), ("feedback", "carry"), ("carry", "carry"), FOLD2}
    c = choose_plan(rec_q31, Budget(error_lsb=6.0))
    assert c.met and c.plan == FOLD2
    assert c.predicted_rms_lsb == pytest.approx(errs[c.plan])
    assert analyse_bounds(c.implementation).overflow_free
    costs = {p: estimated_m4f_instructions(im) for p, im in dial_plans(rec_q31)}
    assert min((costs[p], p) for p in within - {FOLD2})[1] == ("plain", "carry")
    # tighter than every plan: the most accurate is taken, and the choice says so
    tight = choose_plan(rec_q31, Budget(error_lsb=0.1))
    assert not tight.met and tight.plan == default_plan(rec_q31) == ("carry", "carry")


def test_cost_budget_takes_the_most_accurate_plan_within_it(rec_q31):
    costs = {p: estimated_m4f_instructions(im) for p, im in dial_plans(rec_q31)}
    budget = costs[("plain", "feedback")] + 0.5  # dearer plans out
    c = choose_plan(rec_q31, Budget(cost=budget))
    assert c.met and c.estimated_instructions <= budget
    cheaper = [im for p, im in dial_plans(rec_q31) if costs[p] <= budget]
    assert c.predicted_rms_lsb == min(predicted_rms_lsb(im) for im in cheaper)
    assert plan_of(c.implementation) == c.plan
    low = choose_plan(rec_q31, Budget(cost=1.0))
    assert not low.met and low.plan == FOLD2  # the cheapest, flagged
    assert min(costs, key=costs.get) == FOLD2


def test_apply_budget_leaves_floats_and_unbudgeted_filters_alone():
    cascade = to_sos(discretize(ALL["lab_notch"]()))
    budget = Budget(error_lsb=100.0)
    q31 = implement(cascade, "q31")
    chosen, choice = apply_budget(q31, budget)
    assert plan_of(chosen) == ("fold",) and choice.met  # the cheapest: the cost-first plan
    assert apply_budget(q31, None) == (q31, None)
    f32 = implement(cascade, "f32")
    assert apply_budget(f32, budget) == (f32, None)


def test_a_budget_no_plan_meets_is_a_warning_of_the_build_and_of_generate(capsys, tmp_path):
    """0.1 LSB is below every plan of the lab REC (the most accurate predicts 0.289 LSB)."""
    from recgen.cli import main
    from recgen.pipeline import make_build

    path = tmp_path / "lab.toml"
    path.write_text(_lab_text("rec_error_lsb = 0.1\n"))
    build = make_build(parse_config(path.read_text(), str(path)), ("q31",), vet=False)
    (warning,) = build.warnings
    assert warning.startswith("lab_15hp_rec [q31]: no precision plan meets [precision] ")
    assert "rec_error_lsb = 0.1" in warning and "carry + carry" in warning
    assert main(["generate", str(path), "--variant", "q31", "-o", str(tmp_path / "g"), "-q"]) == 0
    assert f"recgen generate: warning: {warning}" in capsys.readouterr().err


def test_a_budget_is_part_of_the_drive_identity():
    """A budget changes the generated C, so it changes the drive's one identity too."""
    from recgen.core.drive import drive_sha256

    plain = parse_config(_lab_text(""), "lab.toml")
    budget = parse_config(_lab_text("rec_error_lsb = 6.0\n"), "elsewhere/lab.toml")
    assert budget.precision == (("rec", Budget(error_lsb=6.0)),)
    assert drive_sha256(plain) != drive_sha256(budget)
    assert drive_sha256(budget) == drive_sha256(parse_config(_lab_text("rec_error_lsb = 6\n"), "x"))


def _plan_tables(text: str) -> dict[str, list[tuple[str, tuple[str, ...], float]]]:
    """results_plans.md's q31 and q15 plan tables: (filter, plan, process instr/sample)."""
    tables: dict[str, list] = {"q31": [], "q15": []}
    variant = "q31"
    for line in text.splitlines():
        if line.startswith("## "):
            variant = "q15" if line.startswith("## q15 plans") else None
        cells = [c.strip() for c in line.strip("|").split("|")]
        if variant and line.startswith("| lab_15hp_") and len(cells) == 10:
            tables[variant].append((cells[0], tuple(cells[1].split(" + ")), float(cells[5])))
    return tables


def test_cost_weights_are_the_fit_of_the_committed_plan_table():
    """m4f_weights.json is the least-squares fit of benchmarks/results_plans.md (both tables).

    The table's rows are themselves recomputed on the emulator by
    tests/cortexm/test_cortexm.py, so emulator -> table -> weights cannot go stale.
    """
    import json
    from pathlib import Path

    from recgen.cortexm.table import lab_implementations
    from recgen.fixedpoint import dial
    from recgen.fixedpoint.plans import with_plan

    repo = Path(__file__).resolve().parents[2]
    tables = _plan_tables((repo / "benchmarks" / "results_plans.md").read_text())
    _, impls = lab_implementations(("q31", "q15"))
    assert len(tables["q31"]) == 11 and len(tables["q15"]) == 11
    points = [
        (with_plan(impls[f][v], plan), instr)
        for v, rows in tables.items()
        for f, plan, instr in rows
    ]
    committed = json.loads((repo / "recgen" / "fixedpoint" / dial.WEIGHTS_FILE).read_text())
    stale = "stale: run `python benchmarks/bench_plans.py`"
    assert dial.fit_weights(points) == committed["weights"], stale
    for im, instr in points:  # the fit reproduces every plan within 10 %
        assert dial.estimated_m4f_instructions(im) == pytest.approx(instr, rel=0.10)
