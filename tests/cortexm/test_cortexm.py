"""Cortex-M cost harness (recgen.cortexm): cycle model by hand, the committed table is current.

The emulated figures in benchmarks/results.md are deterministic (exact
instruction counts of the compiled code, cycles from a fixed table, code
bytes), so a subset is recomputed here and each recomputed line must stand
in the committed file: the Cortex-M4F rows of recgen's three variants at
-O2 and of CMSIS-DSP's four kernels in the strict -O2 build (the M7, M0+ and
-O3 rows use the same code paths; the full recount takes about a minute).
The same runs prove the harness against independent builds: recgen's words
on the core equal the host build's, CMSIS's integer kernels give the PyPI
wheel's x86-64 words.
"""

from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

import pytest

from recgen.cortexm import CORES

RESULTS = Path(__file__).resolve().parents[2] / "benchmarks" / "results.md"
STALE = "benchmarks/results.md is stale: run `python benchmarks/bench_cmsis.py`"

if shutil.which("arm-none-eabi-gcc") is None:
    pytest.skip("arm-none-eabi-gcc not installed (gcc-arm-none-eabi)", allow_module_level=True)
if importlib.util.find_spec("unicorn") is None:
    pytest.skip("unicorn not installed (pip install unicorn)", allow_module_level=True)

# Hand-counted: push {r4, lr}; movs; 3 x (adds, subs, bne: taken, taken, not); mov; pop {r4, pc}
_LOOP_S = """\
    .syntax unified
    .thumb
    .text
    .global tri
    .type tri, %function
tri:
    push {r4, lr}
    movs r1, #0
1:  adds r1, r1, r0
    subs r0, r0, #1
    bne 1b
    mov r0, r1
    pop {r4, pc}
    .size tri, . - tri
"""


@pytest.mark.parametrize(
    ("core", "cycles"),
    [
        # push 1+2, movs 1, adds/subs 6 x 1, bne 2 x (1+2) + 1, mov 1, pop {r4,pc} 1+2+2
        ("cortex-m4f", 3 + 1 + 6 + 7 + 1 + 5),
        # push 1+2, movs 1, adds/subs 6 x 1, bne 2 x 2 + 1, mov 1, pop {r4,pc} 3+2
        ("cortex-m0plus", 3 + 1 + 6 + 5 + 1 + 5),
    ],
)
def test_counts_and_cycles_by_hand(tmp_path, core, cycles):
    from recgen.cortexm.cycles import estimate_cycles
    from recgen.cortexm.emulator import Machine
    from recgen.cortexm.firmware import build_firmware

    src = tmp_path / "tri.s"
    src.write_text(_LOOP_S)
    fw = build_firmware([src], CORES[core], tmp_path / "b", entry=["tri"], flags=())
    m = Machine(fw)
    result, trace = m.counted("tri", 3)
    assert result == 3 + 2 + 1
    assert len(trace) == 13
    assert estimate_cycles(fw, trace) == cycles


@pytest.fixture(scope="session")
def lab():
    from recgen.cortexm.table import lab_implementations

    return lab_implementations()


@pytest.fixture(scope="session")
def lab_all_variants():
    """The lab filters in all four variants (the host table also has f64 rows)."""
    from recgen.cortexm.table import lab_implementations

    return lab_implementations(("f64", "f32", "q31", "q15"))


@pytest.fixture(scope="session")
def committed() -> set[str]:
    return set(RESULTS.read_text().splitlines())


def test_recgen_rows_on_m4f_are_bit_exact_and_committed(lab, committed):
    from recgen.cortexm.table import format_row, recgen_rows

    sha, impls = lab
    rows = recgen_rows(impls, sha, CORES["cortex-m4f"], opts=("-O2",))
    assert len(rows) == 6 and {r.input for r in rows} == {"linear"}
    # the second, labelled row: the clamped input (q31: the REC clamps most samples there)
    clamped = recgen_rows(
        impls, sha, CORES["cortex-m4f"], opts=("-O2",), variants=("q31",), inputs=("clamped",)
    )
    rec = {
        r.input: r
        for r in rows + clamped
        if r.filter == "lab_15hp_rec" and "q31" in r.implementation
    }
    # skipping the output rounding and clamp compares on clamped samples makes it cheaper
    assert rec["clamped"].step.instructions < rec["linear"].step.instructions
    for r in rows + clamped:
        assert r.matches_host == "bit-exact", f"{r.filter} {r.implementation}: emulated != host"
        assert format_row(r) in committed, f"{STALE}; missing line:\n{format_row(r)}"


def test_cmsis_rows_on_m4f_match_the_wheel_and_are_committed(lab, committed):
    from recgen.cortexm.cmsis import find_sdist, wheel_output
    from recgen.cortexm.measure import BLOCKS, stimulus
    from recgen.cortexm.table import CMSIS_FOR, cmsis_rows, format_row

    pytest.importorskip("cmsisdsp")
    sdist = find_sdist()
    if sdist is None:
        pytest.skip("no cmsisdsp sdist: .ci/run fetches it with pip download (see there)")
    _, impls = lab
    host = {  # the headline input, as the table's first row of each kernel
        (p, n, "linear"): wheel_output(n, iv[v], stimulus(iv[v], BLOCKS[1], "linear"))
        for p, iv in impls.items()
        for v, names in CMSIS_FOR.items()
        for n in names
    }
    from recgen.fixedpoint.plans import bench_input

    inputs = {p: {v: bench_input(im) for v, im in iv.items()} for p, iv in impls.items()}
    rows = cmsis_rows(
        impls, sdist, CORES["cortex-m4f"], builds=("strict -O2",), host_outputs=host,
        error_inputs=inputs,
    )  # fmt: skip
    assert len(rows) == 8
    section = _bench("cortexm_section")
    goal = {
        (g[0], g[1], g[2], g[3], g[4]): g
        for g in _table(RESULTS.read_text().splitlines(), section.GOAL_HEADER[0])
    }
    for r in rows:
        if "f32" not in r.implementation:
            assert r.matches_host == "bit-exact", f"{r.filter} {r.implementation} != wheel"
        assert format_row(r) in committed, f"{STALE}; missing line:\n{format_row(r)}"
        # the goal table's CMSIS error is this build's own emulated output's
        v = next(v for v, names in CMSIS_FOR.items() if r.implementation.strip("`") in names)
        impl = impls[r.filter][v]
        err = section._unit(r.error_pu, impl.lsb_pu if impl.is_fixed else None)
        g = goal[("cortex-m4f", r.filter, v, r.implementation, "strict -O2")]
        assert g[7] == err, f"{STALE}; {r.filter} {r.implementation}: {g[7]} != {err}"


def test_cmsis_q15_rows_with_the_other_headers_are_committed(lab, committed):
    """The CMSIS-Core 5 / CMSIS 6 style cmsis_compiler.h builds (q15, strict -O2) as committed.

    The header moves the q15 kernel's count (docs/cortexm.md, "Which cmsis_compiler.h"); each
    build still gives the PyPI wheel's words.
    """
    from recgen.cortexm.cmsis import find_sdist, wheel_output
    from recgen.cortexm.measure import BLOCKS, stimulus
    from recgen.cortexm.table import HEADER_BUILDS, cmsis_rows, format_row

    pytest.importorskip("cmsisdsp")
    sdist = find_sdist()
    if sdist is None:
        pytest.skip("no cmsisdsp sdist: .ci/run fetches it with pip download (see there)")
    _, impls = lab
    name = "arm_biquad_cascade_df1_q15"
    host = {
        (p, name, "linear"): wheel_output(name, iv["q15"], stimulus(iv["q15"], BLOCKS[1]))
        for p, iv in impls.items()
    }
    builds = tuple(b for b in HEADER_BUILDS if b.startswith("strict -O2"))
    rows = cmsis_rows(
        impls, sdist, CORES["cortex-m4f"], builds=builds, host_outputs=host, variants=("q15",)
    )
    assert len(rows) == 2 * len(builds)
    for r in rows:
        assert r.matches_host == "bit-exact", f"{r.filter} {r.build} != wheel"
        assert format_row(r) in committed, f"{STALE}; missing line:\n{format_row(r)}"


def test_plan_rows_of_the_notch_are_committed(lab):
    """benchmarks/results_plans.md: the lab notch's three q31 plans recomputed."""
    from recgen.cortexm.table import plan_line, plan_rows

    sha, impls = lab
    committed = set((RESULTS.parent / "results_plans.md").read_text().splitlines())
    from recgen.fixedpoint.dial import estimated_m4f_instructions
    from recgen.fixedpoint.plans import with_plan

    impl = impls["lab_15hp_notch"]["q31"]
    rows = plan_rows("lab_15hp_notch", impl, sha)
    lines = [plan_line(r) for r in rows]
    assert len(lines) == 3
    for r in rows:  # the dial's cost model (fitted to the REC and notch plans) within 10 %
        est = estimated_m4f_instructions(with_plan(impl, r["plan"]))
        assert est == pytest.approx(r["cost"].process.instructions, rel=0.10), r["plan"]
    for line in lines:
        assert "bit-exact" in line, line
        assert line in committed, (
            "benchmarks/results_plans.md is stale: run `python benchmarks/bench_plans.py`; "
            f"missing line:\n{line}"
        )


def _bench(name: str = "bench_cmsis"):
    """A script of benchmarks/ as a module (its helpers measure the committed figures)."""
    import importlib.util
    import sys

    bench = RESULTS.parent
    if str(bench) not in sys.path:
        sys.path.insert(0, str(bench))
    spec = importlib.util.spec_from_file_location(name, bench / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("variant", ["f64", "f32", "q31", "q15"])
@pytest.mark.parametrize("name", ["lab_15hp_rec", "lab_15hp_notch"])
def test_host_callgrind_rows_are_committed(lab_all_variants, committed, tmp_path, name, variant):
    """Issue 10 item 6: the host (x86-64 callgrind) instr/sample of every recgen lab row.

    Recomputed exactly as benchmarks/bench_cmsis.py does (gcc -O3 strict, the difference of
    two run lengths inside ``_process``); each must open a committed row of the first table.
    The CMSIS wheel's rows need valgrind around Python (about a minute each): left to the
    benchmark.
    """
    for tool in ("gcc", "valgrind", "callgrind_annotate"):
        if shutil.which(tool) is None:
            pytest.skip(f"{tool} not installed (valgrind, gcc)")
    bench = _bench()
    sha, impls = lab_all_variants
    ips, _, _ = bench._recgen_runs(name, impls[name][variant], sha, tmp_path)
    head = f"| {name} | {variant} | {ips:.1f} | "
    assert any(line.startswith(head) for line in committed), f"{STALE}; no line opens {head}"


def _table(lines: list[str], header: str) -> list[list[str]]:
    """Cells of the Markdown table whose header line is ``header``."""
    i = lines.index(header)
    rows = []
    for line in lines[i + 2 :]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip("|").split("|")])
    return rows


def _headline_rows(lines: list[str], header: str) -> dict[tuple, list[str]]:
    """The Cortex-M table's rows on the headline input, by (core, filter, implementation, build).

    The goal tables compare the ``linear`` rows; the ``clamped`` ones are the second row.
    """
    rows = _table(lines, header)
    assert {r[5] for r in rows} == {"linear", "clamped"}
    return {(r[0], r[1], r[3], r[4]): r for r in rows if r[5] == "linear"}


@pytest.mark.parametrize("per", ["process", "step"])
def test_m4f_goal_lines_agree_with_the_measured_table(per):
    """The M4F goal tables (inside a block, per control interrupt) repeat the Cortex-M table.

    Instructions and cycles of recgen's strict -O2 row and of CMSIS's strict -O2 and shipped
    builds, the ratio of the two, and a verdict against each build.
    """
    from recgen.cortexm.table import HEADER

    section = _bench("cortexm_section")
    lines = RESULTS.read_text().splitlines()
    cm = _headline_rows(lines, HEADER[0])
    title = section.GOAL_MEASURES[per][0]
    start = lines.index(title)
    goal = _table(lines[start:], section.GOAL_LINES_HEADER[0])
    assert len(goal) == 2 * 4  # two filters x (f32, two q31 kernels, q15)
    instr, cycles = (6, 8) if per == "process" else (9, 10)
    for g in goal:
        prefix, v, kernel = g[:3]
        r = cm[("cortex-m4f", prefix, f"recgen {v}", "strict -O2")]
        cs = [cm[("cortex-m4f", prefix, kernel, b)] for b in ("strict -O2", "shipped -O3")]
        assert g[3] == r[instr] and g[6] == r[cycles], g
        assert g[4] == f"{cs[0][instr]} / {cs[1][instr]}", g
        assert g[7] == f"{cs[0][cycles]} / {cs[1][cycles]}", g
        ratios = [float(r[instr]) / float(c[instr]) for c in cs]  # rounded cells, 2-digit ratio
        cells = [float(q) for q in g[5].split(" / ")]
        assert cells == pytest.approx(ratios, rel=0.01, abs=0.0051), g
        assert g[10] == r[11], g
        assert len(g[13].split(" / ")) == 2, g


def test_goal_table_agrees_with_the_measured_tables():
    """Every goal-table line repeats the Cortex-M table's figures of the same runs.

    The Cortex-M table itself is recomputed above, so a stale goal table fails here;
    the M4F q31 plan cells equal results_plans.md's (recomputed for the notch above).
    """
    from recgen.cortexm.table import HEADER, PLAN_HEADER

    lines = RESULTS.read_text().splitlines()
    cm = _headline_rows(lines, HEADER[0])
    goal = _table(lines, _bench("cortexm_section").GOAL_HEADER[0])
    plan_lines = (RESULTS.parent / "results_plans.md").read_text().splitlines()
    plans = {(r[0], r[1]): r for r in _table(plan_lines, PLAN_HEADER[0])}
    # cores x filters x CMSIS builds x kernels per filter (4 with f32; the M0+ has no f32)
    assert len(goal) == 2 * 2 * 3 * 4 + 2 * 3 * 3
    for g in goal:
        core, prefix, v, kernel, build = g[:5]
        c = cm[(core, prefix, kernel, build)]
        r = cm[(core, prefix, f"recgen {v}", "strict -O2")]
        assert g[5:7] == [c[6], c[8]] and g[8].split(" + ")[0] == c[11], g
        assert g[9:11] == [r[6], r[8]] and g[12] == r[11], g
        if core == "cortex-m4f" and v == "q31" and g[13] != "none":
            p = plans[(prefix, g[13].removesuffix(" (default)"))]
            assert g[14:16] == [p[5], p[6]] and g[17] == p[8], g
