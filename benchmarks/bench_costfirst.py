"""The cost-first plan against CMSIS-DSP on the emulated Cortex-M4F; writes results_costfirst.md.

For the lab REC and notch, q31 and q15: the cost-first plan
(:mod:`recgen.fixedpoint.costfirst`, its stage loops in Thumb-2 assembly and,
as a second row, the portable C) beside the CMSIS-DSP kernel for the same job,
all built with recgen's strict flags at ``-O2`` (recgen.cortexm.costfirst),
on the linear-range input (float64 output peaking at 90 % of its limit, no
sample clamped); the targets of issue 25 checked on the figures; what an
overload does to the plan's saturating last section; and the merged
third-order REC section (benchmarks/merged3.py), measured and reported.

Run: ``python benchmarks/bench_costfirst.py [-o benchmarks/results_costfirst.md]``.
tests/fixedpoint/test_costfirst.py recomputes the notch rows and checks the targets on the table.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import merged3  # noqa: E402

from recgen.cortexm import CORES  # noqa: E402
from recgen.cortexm.cmsis import find_sdist  # noqa: E402
from recgen.cortexm.costfirst import (  # noqa: E402
    full_scale_input,
    measure_cmsis,
    measure_cost_first,
)
from recgen.cortexm.measure import BLOCKS, run_recgen  # noqa: E402
from recgen.cortexm.table import lab_implementations  # noqa: E402
from recgen.fixedpoint.costfirst import cost_first  # noqa: E402
from recgen.fixedpoint.plans import bench_input, predicted_rms_lsb, rms_error  # noqa: E402
from recgen.fixedpoint.reference import simulate  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
#: issue 25: in a block at most this multiple of the CMSIS kernel's instructions
RATIO = {"q31": 1.5, "q15": 1.0}
#: q15: the error at least this many dB below arm_biquad_cascade_df1_q15's
Q15_DB = 20.0

HEADER = (
    "| filter | variant | build | process instr/sample | process cycles/sample "
    "| step instr/call | code bytes | matches reference | predicted RMS (LSB) "
    "| measured RMS (LSB) | CMSIS kernel | CMSIS instr/sample | CMSIS step instr/call "
    "| CMSIS RMS (LSB) | instr ratio |",
    "|---|---|---|---:|---:|---:|---:|---|---:|---:|---|---:|---:|---:|---:|",
)


def row_line(r, k, predicted: float) -> str:
    """The Markdown line of one cost-first row beside its CMSIS kernel row."""
    return (
        f"| {r.filter} | {r.variant} | {r.build} | {r.process.instructions:.1f} "
        f"| {r.process.cycles:.1f} | {r.step.instructions:.1f} | {r.text_bytes} "
        f"| {'bit-exact' if r.matches_reference else 'DIFFERS'} | {predicted:.3f} "
        f"| {r.rms_lsb:.3f} | `{k.kernel}` | {k.process.instructions:.1f} "
        f"| {k.step.instructions:.1f} | {k.rms_lsb:.3f} "
        f"| {r.process.instructions / k.process.instructions:.2f} |"
    )


def target_lines(r, k) -> list[str]:
    """The issue-25 criteria of one stage-loop row, each with its measured figure."""
    ratio = r.process.instructions / k.process.instructions
    lim = RATIO[r.variant]
    rows = [(f"in a block at most {lim}x `{k.kernel}`", f"{ratio:.2f}x", ratio <= lim)]
    if r.variant == "q31":
        rows += [
            (f"per call below `{k.kernel}`'s {k.step.instructions:.0f}",
             f"{r.step.instructions:.1f}", r.step.instructions < k.step.instructions),
            (f"RMS error at most `arm_biquad_cas_df1_32x64_q31`'s {k.accuracy_rms_lsb:.2f} LSB",
             f"{r.rms_lsb:.2f} LSB", r.rms_lsb <= k.accuracy_rms_lsb),
        ]  # fmt: skip
    else:
        db = 20.0 * math.log10(k.rms_lsb / r.rms_lsb)
        rows.append(
            (f"RMS error at least {Q15_DB:g} dB below `{k.kernel}`'s {k.rms_lsb:.2f} LSB",
             f"{db:.1f} dB", db >= Q15_DB)
        )  # fmt: skip
    return [
        f"| {r.filter} | {r.variant} | {what} | {got} | {'yes' if ok else 'NO'} |"
        for what, got, ok in rows
    ]


def _settle(y: np.ndarray, alone: np.ndarray, tol: int = 10) -> int:
    """Samples until ``y`` stays within ``tol`` LSB of ``alone`` (its run without the overload)."""
    late = np.maximum.accumulate(np.abs(y - alone)[::-1])[::-1]  # max over [n, end)
    return int(np.argmax(late <= tol)) if np.any(late <= tol) else len(y)


def overload_line(prefix: str, impl, folded) -> str:
    """What a full-scale burst does: the output during it, and the recovery after it."""
    burst = full_scale_input(impl, 600)
    after = bench_input(impl)[:4000]
    x = np.concatenate([burst, after])
    y_fold = simulate(folded, x).astype(np.int64)
    y_def = simulate(impl, x).astype(np.int64)
    n = len(burst)
    during = float(np.sqrt(np.mean(impl.from_word(y_fold[:n] - y_def[:n]) ** 2)))
    fold = _settle(y_fold[n:], simulate(folded, after).astype(np.int64))
    default = _settle(y_def[n:], simulate(impl, after).astype(np.int64))
    ms = impl.sample_time * 1e3
    return (
        f"| {prefix} | {impl.variant} | {during:.3g} | {fold} ({fold * ms:.0f} ms) "
        f"| {default} ({default * ms:.0f} ms) |"
    )


def merged_lines(impl, sha: str) -> list[str]:
    """The merged third-order section: model error, C cost on the M4F, bit-exact on the core."""
    m = merged3.merge(impl)
    x = bench_input(impl)
    err = rms_error(impl, x, merged3.simulate(m, x)) / impl.lsb_pu
    with tempfile.TemporaryDirectory(prefix="recgen-merged3-") as tmp:
        src = Path(tmp) / "src" / "m3.c"
        src.parent.mkdir()
        src.write_text(merged3.c_source(m, "m3"))
        core = CORES["cortex-m4f"]
        cost, ys = run_recgen(src, "m3", x[: BLOCKS[1]], core, Path(tmp) / "b", "-O2")
    ref = merged3.simulate(m, x[: BLOCKS[1]])
    same = np.array_equal(ys["process"], ref) and np.array_equal(ys["step"], ref[: BLOCKS[0]])
    return [
        "| form | multiplies | roundings | RMS error (LSB) | process instr/sample "
        "| step instr/call | code bytes | matches model |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
        f"| merged third-order, residue feedback and output residue (C, -O2) | 12 | 4 "
        f"| {err:.3f} | {cost.process.instructions:.1f} | {cost.step.instructions:.1f} "
        f"| {cost.text_bytes} | {'bit-exact' if same else 'DIFFERS'} |",
    ]


def main(argv: list[str] | None = None) -> int:
    """Measure and write the Markdown file."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", default=str(REPO / "benchmarks" / "results_costfirst.md"))
    args = parser.parse_args(argv)
    sdist = find_sdist()
    if sdist is None:
        raise SystemExit("bench_costfirst: no cmsisdsp sdist (see .ci/run)")
    sha, impls = lab_implementations(("q31", "q15"))
    items = [(im, p) for p, iv in impls.items() for im in iv.values()]
    kernels = measure_cmsis(items, sdist)
    lines = [
        "# The cost-first plan against CMSIS-DSP on the Cortex-M4F",
        "",
        "Generated by `python benchmarks/bench_costfirst.py` (do not edit by hand). Lab drive, "
        f"design sha256 `{sha}`. The cost-first plan (`recgen.fixedpoint.costfirst`, "
        'docs/arithmetic.md "The cost-first plan"): output gain folded into the last '
        "section, every section plain, `_process` as CMSIS-style stage loops in Thumb-2 "
        "assembly behind `__ARM_FEATURE_DSP` ('stage loops'), the same file with "
        "`-DRECGEN_NO_STAGE_ASM` ('portable C', what other cores run). Emulated Cortex-M4F "
        "(unicorn, `recgen/cortexm/`), recgen's strict flags at `-O2` for both recgen and "
        "CMSIS-DSP 1.10.3 (from the PyPI sdist, `-DARM_MATH_LOOPUNROLL`, as results.md's "
        "'strict -O2'). `process`: per sample inside a block (two block lengths, "
        f"{BLOCKS[1]} and {BLOCKS[0]}, differenced); `step`: one whole call "
        "(CMSIS: `blockSize = 1`). Input: fixed-seed white noise scaled so the float64 "
        "output peaks at 90 % of its limit (no sample clamped; "
        "`recgen.fixedpoint.plans.bench_input`), 12000 samples for the errors (RMS against "
        "float64 `sosfilt` of the design, coefficient quantisation included). Matches "
        "reference: `_process` over both blocks, `_step` sample by sample and `_process` "
        "over a full-scale input (the last section saturates, the clamp acts) give exactly "
        "the reference model's words. Instruction counts on the core exclude instructions an "
        "IT block skips.",
        "",
        *HEADER,
    ]
    rows = []
    for p, iv in impls.items():
        for v, im in iv.items():
            folded = cost_first(im)
            pred = predicted_rms_lsb(folded)
            for asm in (True, False):
                r = measure_cost_first(folded, p, sha, asm)
                rows.append((r, kernels[(p, v)]))
                lines.append(row_line(r, kernels[(p, v)], pred))
            print(f"bench_costfirst: {p} {v} done")
    lines += [
        "",
        "## Issue 25's targets, on the stage-loop rows above",
        "",
        "| filter | variant | target | measured | met |",
        "|---|---|---|---|---|",
    ]
    for r, k in rows:
        if r.build == "stage loops":
            lines += target_lines(r, k)
    lines += [
        "",
        "## Overload: the saturating last section",
        "",
        "The plan's price: the last section *is* the output (its gain folded in), so an "
        "output beyond full scale saturates its recursion instead of a memoryless output "
        "stage (CMSIS-DSP's `arm_biquad_cascade_df1_q31` wraps instead). q15 takes headroom "
        "(its last section is proved in range, like every recgen plan), q31 cannot without "
        "losing the accuracy target. Input: 600 samples of full-scale white noise, then the "
        "linear-range input. RMS difference of the output from recgen's default plan's "
        "during the overload (the default plan's output stage saturates and clamps without "
        "touching a recursion, so its output is the clamped design), and for both plans the "
        "in-range samples until the output stays within 10 LSB of its own output on the "
        "in-range input alone (reference model, bit-exact with the C).",
        "",
        "| filter | variant | RMS difference from the default plan during overload (pu) "
        "| cost-first: samples to recover | default: samples to recover |",
        "|---|---|---:|---:|---:|",
    ]
    for p, iv in impls.items():
        for im in iv.values():
            lines.append(overload_line(p, im, cost_first(im)))
    lines += [
        "",
        "## The merged third-order REC section (reported, not emitted)",
        "",
        "The lab REC's two sections multiplied out into one third-order direct form I "
        "with residue feedback and the output residue (benchmarks/merged3.py: exact-integer "
        "model, nearest-rounded words, L1-scaled as recgen scales), against the default "
        "plan's 16 multiplies and 7 roundings (carry + carry, 0.288 LSB) and the cost-first "
        "plan above. Its C (portable, strict flags, `-O2`) on the emulated Cortex-M4F, "
        "checked word for word against the model:",
        "",
        *merged_lines(impls["lab_15hp_rec"]["q31"], sha),
    ]
    Path(args.output).write_text("\n".join(lines) + "\n")
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
