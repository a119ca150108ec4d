"""The cost-first plan: its words, its C on the host and on the emulated Cortex-M4F, its table.

The stage loops (Thumb-2 assembly behind ``__ARM_FEATURE_DSP``) and the portable
C must give exactly the reference model's words; the emulated counts must be the
committed benchmarks/results_costfirst.md (written by benchmarks/bench_costfirst.py),
and the table must meet issue 25's targets against CMSIS-DSP's kernels measured
in the same run.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from recgen.fixedpoint.costfirst import cost_first
from recgen.fixedpoint.formats import UNIT_GAIN, is_folded
from recgen.fixedpoint.inrange import saturation_proof
from recgen.fixedpoint.plans import bench_input, measured_rms_lsb, plan_of
from recgen.fixedpoint.reference import simulate

RESULTS = Path(__file__).resolve().parents[2] / "benchmarks" / "results_costfirst.md"
CASES = [(f, v) for f in ("lab_15hp_rec", "lab_15hp_notch") for v in ("q31", "q15")]


@pytest.fixture(scope="module")
def lab():
    """(design sha256, {(filter, variant): (default Implementation, cost-first one)})."""
    from recgen.cortexm.table import lab_implementations

    sha, impls = lab_implementations(("q31", "q15"))
    return sha, {(f, v): (impls[f][v], cost_first(impls[f][v])) for f, v in CASES}


def _table() -> dict[tuple[str, str, str], list[str]]:
    """The committed main table: {(filter, variant, build): cells}."""
    rows = {}
    for line in RESULTS.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 15 and cells[0].startswith("lab_15hp_"):
            rows[(cells[0], cells[1], cells[2])] = cells
    return rows


def test_the_folded_words_keep_the_design_and_its_gain_is_exactly_a_power_of_two(lab):
    """Earlier sections' formats unchanged, the output stage 2**k, the design's response."""
    _, cases = lab
    for (name, v), (impl, folded) in cases.items():
        assert is_folded(folded) and not is_folded(impl)
        assert plan_of(folded) == ("fold",) * len(impl.sections)
        assert folded.output_gain == UNIT_GAIN[0]
        k = folded.output_shift - UNIT_GAIN[1]
        for a, b in zip(folded.sections[:-1], impl.sections[:-1], strict=True):
            assert (a.shift, a.design_b, a.design_a) == (b.shift, b.design_b, b.design_a)
        delta = np.zeros(4000)
        delta[0] = 1.0
        h_design = signal.sosfilt(impl.design_sos(), delta)
        h_stored = signal.sosfilt(folded.quantised_sos(), delta)
        rel = np.linalg.norm(h_stored - h_design) / np.linalg.norm(h_design)
        assert rel < 1e-6, (name, v, rel)  # the words' only error is quantisation
        proof = saturation_proof(folded).sections
        if v == "q31":  # the output word itself: no headroom, the last section saturates
            assert k == 0 and all(proof[:-1]) and not proof[-1]
        else:  # the smallest headroom that proves every section
            assert all(proof) and (k == 0 or not all(saturation_proof(
                __import__("recgen.fixedpoint.costfirst", fromlist=["x"]).fold_output_gain(
                    impl, k - 1)).sections))  # fmt: skip


@pytest.mark.parametrize("cc", ["gcc", "clang"])
def test_host_build_gives_the_reference_words(lab, tmp_path, cc):
    """gcc and clang (strict flags): _process (odd length), _step and a full-scale input."""
    from recgen.cortexm.costfirst import full_scale_input
    from recgen.cortexm.measure import write_filter
    from recgen.verify.build import FilterApi, compile_filters, find_compiler

    sha, cases = lab
    src = tmp_path / "src"
    apis = []
    for (name, v), (_, folded) in cases.items():
        prefix = f"{name}_{v}"
        write_filter(folded, prefix, sha, src)
        apis.append((FilterApi(prefix, v, f"{prefix}.h", f"{prefix}.c"), folded))
    if not find_compiler(cc):
        pytest.skip(f"{cc} not installed")
    built = compile_filters(src, [a for a, _ in apis], tmp_path / cc, compiler=cc)
    for api, folded in apis:
        f = built.filters[api.prefix]
        for x in (bench_input(folded)[:2001], full_scale_input(folded)):
            assert np.array_equal(f.run(x), simulate(folded, x)), (cc, api.prefix)
        st = f.new_state()
        x = bench_input(folded)[:50]
        assert [f.step(st, int(v)) for v in x] == simulate(folded, x).tolist()


def _needs_emulator() -> None:
    from recgen.core.errors import InputError
    from recgen.cortexm.oncore import require_tools

    try:
        require_tools(("cortex-m4f",))
    except InputError as exc:
        pytest.skip(str(exc))


@pytest.mark.parametrize(("name", "variant"), CASES)
def test_stage_loops_on_the_m4f_are_the_committed_row(lab, name, variant):
    """Emulated Cortex-M4F: reference words (in range and full scale) and the table's counts."""
    _needs_emulator()
    from recgen.cortexm.costfirst import measure_cost_first

    sha, cases = lab
    r = measure_cost_first(cases[(name, variant)][1], name, sha, asm=True)
    assert r.matches_reference
    row = _table()[(name, variant, "stage loops")]
    got = [f"{r.process.instructions:.1f}", f"{r.process.cycles:.1f}",
           f"{r.step.instructions:.1f}", str(r.text_bytes), "bit-exact"]  # fmt: skip
    assert got == row[3:8], "stale: run `python benchmarks/bench_costfirst.py`"


def test_the_table_meets_issue_25s_targets(lab):
    """q31: <= 1.5x df1_q31 in a block, below it per call, RMS <= 32x64's; q15: <= df1_q15, +20 dB.

    The RMS figures are recomputed from the reference model (the emulated words are it).
    """
    _, cases = lab
    rows = _table()
    accuracy = {}  # 32x64's error, from the targets table
    for m in re.finditer(r"\| (lab_15hp_\w+) \| q31 \| RMS error at most .*?'s ([\d.]+) LSB",
                         RESULTS.read_text()):  # fmt: skip
        accuracy[m.group(1)] = float(m.group(2))
    for (name, v), (_, folded) in cases.items():
        c = rows[(name, v, "stage loops")]
        mine, cmsis = float(c[3]), float(c[11])
        rms, cmsis_rms = measured_rms_lsb(folded), float(c[13])
        assert f"{rms:.3f}" == c[9]
        if v == "q31":
            assert mine <= 1.5 * cmsis and float(c[5]) < float(c[12])
            assert rms <= accuracy[name]
        else:
            assert mine <= cmsis and 20 * math.log10(cmsis_rms / rms) >= 20.0
        assert float(rows[(name, v, "portable C")][3]) > mine  # the assembly is what pays


def test_the_dial_counts_the_stage_loops(lab):
    """The dial's cost of the plan is its loops' count: the emulated figure without call set-up."""
    from recgen.fixedpoint.dial import estimated_m4f_instructions

    _, cases = lab
    rows = _table()
    for (name, v), (_, folded) in cases.items():
        emulated = float(rows[(name, v, "stage loops")][3])
        est = estimated_m4f_instructions(folded)
        # q15 cascades run 32-sample chunks: their calls add about one per sample
        assert est <= emulated <= est + (1.5 if v == "q15" and "rec" in name else 0.0)


def test_a_cost_budget_builds_the_plan_and_verify_passes_it(tmp_path, capsys):
    """Cost budgets: the dial picks the plan, the C has the stage loops, verify passes it.

    verify checks the errors of a q31 cost-first filter on its stimuli scaled into the
    linear range (its last section saturates beyond full scale), every word of the
    full-scale ones against the reference.
    """
    from recgen.cli import main
    from recgen.io.resources import example_config

    drive = tmp_path / "lab.toml"
    budgets = "\n[precision]\nrec_cost = 40\nnotch_cost = 20\n"
    drive.write_text(example_config("lab_15hp").read_text() + budgets)
    out = tmp_path / "g"
    assert main(["generate", str(drive), "--variant", "q31", "-o", str(out), "-q"]) == 0
    err = capsys.readouterr().err  # the overload price of the plan the budget chose, said
    assert "lab_15hp_rec [q31]: the [precision] budget chose the cost-first plan fold" in err
    assert "saturates inside its recursion" in err
    c = (out / "lab_15hp_rec.c").read_text()  # one variant: written into out itself
    assert "lab_15hp_rec_s1_block:" in c and "LAB_15HP_REC_STAGE_ASM 1" in c
    assert "lab_15hp_notch_s0_block:" in (out / "lab_15hp_notch.c").read_text()
    assert main(["verify", str(out), "--samples", "4000", "-q", "--cc", "gcc"]) == 0


@pytest.mark.parametrize(
    ("compiler", "flag"),
    [("arm-none-eabi-gcc", "-DRECGEN_CHECK_BOUNDS"), ("clang", "-frwpi")],
)
def test_the_stage_loops_give_way_to_the_c_where_the_c_must_run(lab, tmp_path, compiler, flag):
    """Under -DRECGEN_CHECK_BOUNDS (the check of every rounding is in the C) and under RWPI
    (clang's -frwpi: r9 is the static base the loop keeps data in) the M4's _process
    calls no stage loop."""
    import shutil
    import subprocess

    from recgen.cortexm.measure import write_filter

    if shutil.which(compiler) is None:
        pytest.skip(f"{compiler} not installed")
    sha, cases = lab
    _, folded = cases[("lab_15hp_rec", "q31")]
    write_filter(folded, "rec", sha, tmp_path)
    target = ["--target=thumbv7em-none-eabi"] if compiler == "clang" else []
    base = [compiler, *target, "-mcpu=cortex-m4", "-mthumb", "-O2", "-S", "-o", "-"]
    base += [f"-I{tmp_path}", "-ffreestanding", str(tmp_path / "rec.c")]
    plain = subprocess.run(base, capture_output=True, text=True, check=True).stdout
    assert "rec_s0_block" in plain  # the stage loop, by default
    flagged = subprocess.run([*base, flag], capture_output=True, text=True, check=True).stdout
    assert "rec_s0_block" not in flagged


def test_the_saturating_last_sections_accumulators_keep_their_proof(lab, monkeypatch):
    """Overloaded, the folded last section saturates and its state words sit at the int32
    rails, which its linear response does not bound (the lab notch's s0.acc5 peaks at 1.27x
    it): its accumulators are bounded term by term instead (sum of |word| x operand bound)
    and the traced peaks stay within them."""
    from recgen.cortexm.costfirst import full_scale_input
    from recgen.fixedpoint import analyse_bounds, simulate
    from recgen.fixedpoint import bounds as bounds_module

    _, cases = lab
    _, notch = cases[("lab_15hp_notch", "q31")]
    x = full_scale_input(notch)
    _, peaks = simulate(notch, np.stack([x, -x]), trace=True)
    with monkeypatch.context() as m:  # the negative control: the linear bound alone
        m.setattr(bounds_module, "_saturating_last_section", lambda impl, r, x_peak: r)
        linear = {nb.name: nb.bound for nb in analyse_bounds(notch).nodes}
    assert np.max(peaks["s0.acc5"]) > linear["s0.acc5"]
    for (name, v), (_, folded) in cases.items():
        if v != "q31":
            continue
        bounds = {nb.name: nb.bound for nb in analyse_bounds(folded).nodes}
        last = len(folded.sections) - 1
        sec = folded.sections[last]
        x_in = 2.0**31 if last == 0 else float(bounds[f"s{last - 1}.y"])
        b, a = np.abs(np.array(sec.b, float)), np.abs(np.array(sec.a, float))
        by_hand = np.cumsum([b[0] * x_in, b[1] * x_in, b[2] * x_in, a[0] * 2**31, a[1] * 2**31])
        x = full_scale_input(folded)
        _, peaks = simulate(folded, np.stack([x, -x]), trace=True)
        for k in range(1, 6):
            node = f"s{last}.acc{k}"
            assert bounds[node] >= by_hand[k - 1], (name, node)
            assert np.max(peaks[node]) <= bounds[node], (name, node)
