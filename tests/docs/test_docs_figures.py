"""A measured figure quoted in README, docs or benchmarks agrees with the table it comes from.

A quote is a link to its table cell (benchmarks/figures.py explains the
``fig:`` title); every quote must equal its cell as written. A seconds
figure in a paragraph that names a timing benchmark or its table, without
such a link, is refused, so a quote cannot dodge the check. No wall clock
is read here: only that the prose says what the committed tables say.
"""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]


def _figures():
    """benchmarks/figures.py as a module (the benchmarks are scripts, not a package)."""
    spec = importlib.util.spec_from_file_location("figures", REPO / "benchmarks" / "figures.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("figures", mod)
    spec.loader.exec_module(mod)
    return mod


fig = _figures()
#: the timing benchmarks and their tables (bench_cmsis.py's end-to-end table is in results.md)
TIMING = re.compile(
    r"bench_(simulate|identify|control_chart|build|reference|sweep|hostile)|"
    r"results_(simulate|identify|control_chart|build|reference|sweep|hostile)\.md"
)
#: a wall- or CPU-time figure: a number of seconds (not "60 s of data", "1.5 s simulated")
SECONDS = re.compile(r"\b\d+(?:\.\d+)? ?s\b(?! of\b| simulated\b| at\b| ramp\b)")


def test_the_mechanism_on_a_made_up_table(tmp_path):
    """A quote equal to its cell passes; one off or a missing row is found; requote fixes it."""
    (tmp_path / "t.md").write_text(
        "| stage | lab | mill |\n|---|---:|---:|\n| **total** | **9.18 / 10.65** | 9.62 |\n"
    )
    assert fig.cell(tmp_path / "t.md", "total", "lab") == "9.18 / 10.65"
    assert fig.cell(tmp_path / "t.md", "total; 9.62", "mill") == "9.62"
    doc = tmp_path / "d.md"
    doc.write_text(
        'ok [10.65 s](t.md "fig: total | lab #2"), stale [9.6 s](t.md "fig: total | mill")'
    )
    found = [(fig.quoted_number(t), fig.table_number(*q)) for t, *q in fig.quotes(doc)]
    assert found == [("10.65", "10.65"), ("9.6", "9.62")]
    with pytest.raises(ValueError, match="0 cells"):
        fig.cell(tmp_path / "t.md", "total", "stand")
    assert fig.requote(doc) == 1
    assert "[9.62 s](t.md" in doc.read_text()


@pytest.mark.parametrize("doc", fig.documents(), ids=lambda p: p.name)
def test_quoted_figures_equal_their_tables(doc):
    for text, table, row, column, index in fig.quotes(doc):
        assert table.is_file(), f"{doc.name}: {text!r} points at {table}, which does not exist"
        want = fig.table_number(table, row, column, index)
        assert fig.quoted_number(text) == want, (
            f"{doc.name} quotes {text!r} for {table.name} ({row} | {column}), the table says "
            f"{want}: run `python benchmarks/figures.py` after the benchmark"
        )


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_timing_figures_near_a_benchmark_are_quoted_from_its_table(doc):
    """A paragraph naming a timing benchmark gives its seconds only through ``fig:`` links."""
    for para in re.split(r"\n\s*\n", doc.read_text(encoding="utf-8")):
        if not TIMING.search(para):
            continue
        bare = fig.FIG.sub("", para)
        bare = re.sub(r"`[^`]*`", "", bare)  # code spans: commands and options, not figures
        loose = SECONDS.findall(bare)
        assert not loose, (
            f"{doc.name}: {loose} beside a timing benchmark without a table link; write it "
            f'as [figure](path/to/results_x.md "fig: ROW | COLUMN"):\n{para[:300]}'
        )


def test_every_timing_table_records_the_machine_load():
    """The timing tables say how loaded the machine was (benchmarks/machine.py's sentence)."""
    names = ("simulate", "identify", "control_chart", "build", "reference", "sweep", "hostile")
    for name in (*names, "identify_coverage"):
        text = (REPO / "benchmarks" / f"results_{name}.md").read_text(encoding="utf-8")
        assert re.search(r"CPUs \(nproc\), .*load average \(1 / 5 / 15 min\) [\d.]+", text), name
    results = (REPO / "benchmarks" / "results.md").read_text(encoding="utf-8")
    end_to_end = results.split("## End to end", 1)[1].split("\n## ", 1)[0]
    assert "load average (1 / 5 / 15 min)" in end_to_end


def test_the_cortexm_breakdown_totals_are_the_measured_tables():
    """docs/cortexm.md's breakdown (bench_breakdown.py) sums to results.md / results_plans.md."""
    doc = REPO / "docs" / "cortexm.md"
    results, plans = REPO / "benchmarks" / "results.md", REPO / "benchmarks" / "results_plans.md"
    column = "process instr/sample"
    want = {}
    for label, prefix in (("REC", "lab_15hp_rec"), ("notch", "lab_15hp_notch")):
        for v in ("q31", "q15"):
            name = f"{label} {v} default" if v == "q31" else f"{label} {v}"
            key = f"cortex-m4f; {prefix}; recgen {v}; strict -O2; linear"
            want[name] = fig.cell(results, key, column)
        plain = " + ".join(["plain"] * (2 if label == "REC" else 1))
        text = plans.read_text(encoding="utf-8")
        rows = [
            r
            for h, rs in fig.tables_of_text(text)
            if column in h
            for r in rs
            if r[:2] == [prefix, plain]
        ]
        want[f"{label} q31 plain"] = rows[0][5]  # the q31 table comes first
    section = doc.read_text(encoding="utf-8").split("<!-- breakdown:start -->", 1)[1]
    header, rows = fig.tables_of_text(section)[0]
    total = next(r for r in rows if r[0] == "total")
    got = dict(zip(header[1:], total[1:], strict=True))
    assert got == want, "docs/cortexm.md's breakdown is stale: run benchmarks/bench_breakdown.py"
