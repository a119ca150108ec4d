"""``--core``: a generated folder's filters on an emulated Cortex-M core (recgen.cortexm.oncore).

The figures are checked against benchmarks/results.md's Cortex-M table (the
benchmark's own runs of the same filters), bit-exactness against the reference
model is shown to fail on a tampered coefficient, and a missing cross compiler
is a clear exit 2.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from recgen.cli import main

RESULTS = Path(__file__).resolve().parents[2] / "benchmarks" / "results.md"


def _needs_emulator() -> None:
    """Skip (with what to install) unless the --core tools are there."""
    from recgen.core.errors import InputError
    from recgen.cortexm.oncore import require_tools

    try:
        require_tools(("cortex-m4f",))
    except InputError as exc:
        pytest.skip(str(exc))


@pytest.fixture(scope="module")
def q15_on_m4f(lab_generate):
    """``recgen verify <lab q15 folder> --core cortex-m4f --json``: (exit status, report)."""
    _needs_emulator()
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        status = main(
            ["verify", str(lab_generate / "q15"), "--core", "cortex-m4f", "--json", "-q",
             "--samples", "1000"]
        )  # fmt: skip
    return status, json.loads(out.getvalue())


def _committed_row(prefix: str, impl: str) -> list[str]:
    """results.md's Cortex-M table line of ``impl`` on the M4F at strict -O2, headline input.

    ``--core`` runs the measurement's headline input (``linear``), so its figures are
    that row's, not the ``clamped`` one's.
    """
    for line in RESULTS.read_text().splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if (
            len(cells) == 13
            and cells[:2] == ["cortex-m4f", prefix]
            and cells[3:6] == [impl, "strict -O2", "linear"]
        ):
            return cells
    raise AssertionError(f"no results.md row for {prefix} {impl}")


def test_verify_core_runs_every_filter_bit_exact_at_the_benchmarks_cost(q15_on_m4f):
    status, report = q15_on_m4f
    assert status == 0 and report["passed"] and report["cortex_m_failures"] == []
    entries = {e["filter"]: e for e in report["cortex_m"]}
    assert set(entries) == {"lab_15hp_rec", "lab_15hp_notch"}
    for prefix, e in entries.items():
        assert e["core"] == "cortex-m4f" and e["variant"] == "q15" and e["bit_exact"] is True
        assert e["compiler"].startswith("arm-none-eabi-gcc") and e["worst_case_inputs"] >= 2
        row = _committed_row(prefix, "recgen q15")  # the benchmark's run of the same C
        assert f"{e['process_instructions_per_sample']:.1f}" == row[6]
        assert f"{e['process_cycles_per_sample']:.1f}" == row[8]
        assert f"{e['step_instructions_per_call']:.1f}" == row[9]
        assert f"{e['step_cycles_per_call']:.1f}" == row[10]
        assert str(e["code_bytes"]) == row[11]


def test_the_sheet_rows_of_a_core_run(q15_on_m4f):
    from recgen.sheet.context import core_rows

    _, report = q15_on_m4f
    rows = core_rows(report["cortex_m"] + [
        {"core": "cortex-m4f", "filter": "x", "variant": "f64", "opt": "-O2",
         "skipped": "not run: the cortex-m4f has a single-precision FPU only"}
    ])  # fmt: skip
    assert [r["filter"] for r in rows] == ["lab_15hp_notch", "lab_15hp_rec", "x"]
    assert rows[0]["bit_exact"] == "yes" and rows[0]["ok"]
    assert rows[-1]["step"] == "-" and "single-precision" in rows[-1]["note"]


def test_the_dial_shows_the_measured_cost_of_the_plan_in_the_c(q15_on_m4f):
    from recgen.manifest import load_manifest
    from recgen.sheet.precision import precision_rows

    _, report = q15_on_m4f
    entry = next(e for e in report["cortex_m"] if e["filter"] == "lab_15hp_rec")
    folder = Path(report["variants"][0]["path"])
    impl = next(f for f in load_manifest(folder).filters if f.name == "lab_15hp_rec")
    rows = precision_rows(impl.implementation, entry)
    measured = [r for r in rows if r["measured"]]
    assert len(measured) == 1 and "in the C" in measured[0]["mark"]
    assert measured[0]["measured"] == f"{entry['process_instructions_per_sample']:.1f}"


def test_a_changed_coefficient_is_not_bit_exact_on_the_core(lab_generate, tmp_path):
    """The on-core run compares with the reference model: an edited word in the C fails it."""
    _needs_emulator()
    from recgen.cortexm.oncore import failures, run_on_cores

    folder = tmp_path / "q31"
    shutil.copytree(lab_generate / "q31", folder)
    src = folder / "lab_15hp_notch.c"
    text = src.read_text()
    line = next(s for s in text.splitlines() if "/* s0 b0 = " in s)
    word = int(line.split(",")[0])
    src.write_text(text.replace(line, line.replace(str(word), str(word + 4096), 1)))
    entries = run_on_cores(folder, ("cortex-m4f",))
    by_filter = {e["filter"]: e for e in entries}
    assert by_filter["lab_15hp_rec"]["bit_exact"] is True
    assert by_filter["lab_15hp_notch"]["bit_exact"] is False
    (sentence,) = failures(entries)
    assert "lab_15hp_notch [q31] on the cortex-m4f" in sentence


def test_c_that_does_not_cross_compile_is_a_failure_not_a_traceback(lab_generate, tmp_path):
    _needs_emulator()
    from recgen.cortexm.oncore import failures, run_on_cores

    folder = tmp_path / "q15"
    shutil.copytree(lab_generate / "q15", folder)
    src = folder / "lab_15hp_rec.c"
    src.write_text(src.read_text() + "\nthis is not C;\n")
    entries = {e["filter"]: e for e in run_on_cores(folder, ("cortex-m4f",))}
    bad = entries["lab_15hp_rec"]
    assert bad["bit_exact"] is False and "error" in bad["error"]
    assert entries["lab_15hp_notch"]["bit_exact"] is True
    (sentence,) = failures(list(entries.values()))
    assert sentence.startswith("lab_15hp_rec [q15] on the cortex-m4f (emulated, -O2): did not")


def test_variants_the_core_does_not_run_are_listed_as_skipped(lab_generate):
    _needs_emulator()
    from recgen.cortexm.oncore import run_on_cores

    entries = run_on_cores(lab_generate / "f64", ("cortex-m4f",))
    assert len(entries) == 2
    assert all("single-precision FPU only" in e["skipped"] for e in entries)


def test_missing_cross_compiler_is_exit_2_naming_the_package(lab_generate, monkeypatch, capsys):
    import recgen.cortexm.oncore as oncore

    monkeypatch.setattr(oncore.shutil, "which", lambda name: None)
    status = main(["verify", str(lab_generate / "q31"), "--core", "cortex-m4f"])
    err = capsys.readouterr().err
    assert status == 2
    assert "gcc-arm-none-eabi" in err and "--core" in err and "Traceback" not in err
