"""Accuracy against cost of every precision plan of the lab filters; writes results_plans.md.

For the lab REC and notch in q31 (in q15 every plan gives the same error:
its int32 words leave 16 guard bits below the output LSB), each realisable
plan of :mod:`recgen.fixedpoint.plans` (per section: plain, residue feedback,
or feedback with the residue carried on):

* predicted RMS rounding error (output LSB) from the noise model;
* measured RMS error (output LSB) of the exact reference model against
  float64 ``sosfilt`` of the unquantised design on bench_cmsis.py's input
  (seed 20010615, 12000 samples, float64 output peaking at 90 % of the
  output limit), so it includes coefficient quantisation;
* Cortex-M4F cost from the emulator (:mod:`recgen.cortexm`, strict -O2):
  ``_process`` instructions and estimated cycles per sample, ``_step``
  instructions per call, code bytes, bit-exact against the host build.

The q15 plans are measured for their cost alone. The per-operation weights of
the dial's cost estimate (:mod:`recgen.fixedpoint.dial`) are fitted by least
squares to every measured plan, q31 and q15, and written to
``recgen/fixedpoint/m4f_weights.json`` beside the table.

Run: ``python benchmarks/bench_plans.py [-o benchmarks/results_plans.md]``.
tests/cortexm/test_cortexm.py recomputes the notch rows and fails when they differ;
tests/fixedpoint/test_dial.py refits the weights from the committed table.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from recgen.cortexm import CORES
from recgen.cortexm.cmsis import find_sdist, wheel_output
from recgen.cortexm.table import (
    CMSIS_FOR,
    PLAN_HEADER,
    cmsis_rows,
    lab_implementations,
    plan_line,
    plan_rows,
)
from recgen.fixedpoint.dial import WEIGHTS_FILE, estimated_m4f_instructions, fit_weights
from recgen.fixedpoint.plans import bench_input, rms_error, with_plan

REPO = Path(__file__).resolve().parent.parent


def _cmsis_error_lsb(name: str, impl) -> float:
    """RMS error (output LSB) of the PyPI wheel's kernel on the plans' input."""
    x = bench_input(impl)
    return rms_error(impl, x, wheel_output(name, impl, x)) / impl.lsb_pu


def _against_cmsis(impls: dict, rows: dict) -> list[str]:
    """Per CMSIS q31 kernel: the most accurate plan at no more M4F instructions per sample."""
    sdist = find_sdist()
    if sdist is None:
        raise SystemExit("bench_plans: no cmsisdsp sdist (see .ci/run)")
    q31 = {p: {"q31": iv["q31"]} for p, iv in impls.items()}
    core = CORES["cortex-m4f"]
    kernels = {
        (r.filter, r.implementation.strip("`")): r
        for r in cmsis_rows(
            q31,
            sdist,
            core,
            builds=("strict -O2",),
            variants=("q31",),
        )
    }
    lines = [
        "## The most accurate plan at no more cost than each CMSIS-DSP q31 kernel",
        "",
        "CMSIS: instructions per sample inside a block on the emulated Cortex-M4F, built "
        "with the strict flags at `-O2` (results.md); its RMS error from the PyPI wheel's "
        "kernel on the same input (the integer kernels are bit-exact between the two).",
        "",
        "| filter | CMSIS kernel | CMSIS instr/sample | CMSIS RMS (LSB) | best plan within "
        "that cost | its instr/sample | its RMS (LSB) | at least as accurate |",
        "|---|---|---:|---:|---|---:|---:|---|",
    ]
    for prefix, iv in q31.items():
        for name in CMSIS_FOR["q31"]:
            k = kernels[(prefix, name)]
            cerr = _cmsis_error_lsb(name, iv["q31"])
            within = [
                r for r in rows[prefix] if r["cost"].process.instructions <= k.process.instructions
            ]
            best = min(within, key=lambda r: r["measured"]) if within else None
            if best is None:
                cheapest = min(rows[prefix], key=lambda r: r["cost"].process.instructions)
                lines.append(
                    f"| {prefix} | `{name}` | {k.process.instructions:.1f} | {cerr:.3g} | none "
                    f"(cheapest: {' + '.join(cheapest['plan'])}) "
                    f"| {cheapest['cost'].process.instructions:.1f} "
                    f"| {cheapest['measured']:.3g} | no: no plan that cheap |"
                )
                continue
            ok = "yes" if best["measured"] <= cerr else "no"
            lines.append(
                f"| {prefix} | `{name}` | {k.process.instructions:.1f} | {cerr:.3g} "
                f"| {' + '.join(best['plan'])} | {best['cost'].process.instructions:.1f} "
                f"| {best['measured']:.3g} | {ok} |"
            )
    return lines


def main(argv: list[str] | None = None) -> int:
    """Measure every plan and write the Markdown table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", default=str(REPO / "benchmarks" / "results_plans.md"))
    args = parser.parse_args(argv)
    sha, impls = lab_implementations(("q31", "q15"))
    lines = [
        "# Precision plans: predicted and measured error beside the Cortex-M4F cost",
        "",
        "Generated by `python benchmarks/bench_plans.py` (do not edit by hand). Lab drive, "
        f"design sha256 `{sha}`, variant q31 (q15 below). Plan: per section `plain` "
        "(rounded output recirculates through 1/A), `feedback` (residue feedback) or "
        "`carry` (feedback, and the residue carried into the next section or the output "
        "stage). Predicted: the noise model of `recgen.fixedpoint.plans` (rounding only); "
        "measured: the exact reference model against float64 `sosfilt` of the design "
        "(coefficient quantisation included), 12000 samples as in results.md. Cost: "
        "emulated Cortex-M4F, strict `-O2`, as in results.md's Cortex-M table. Every plan "
        "has the same coefficient words and "
        "passes the overflow proof.",
        "",
        *PLAN_HEADER,
    ]
    rows = {p: plan_rows(p, iv["q31"], sha) for p, iv in impls.items()}
    for prefix in impls:
        lines += [plan_line(r) for r in rows[prefix]]
    rows15 = {p: plan_rows(p, iv["q15"], sha) for p, iv in impls.items()}
    lines += [
        "",
        "## q15 plans (the cost of each; the dial's weights are fitted to both tables)",
        "",
        *PLAN_HEADER,
    ]
    for prefix in impls:
        lines += [plan_line(r) for r in rows15[prefix]]
    points = [  # the table's figures (0.1 instruction), so a test can refit them exactly
        (with_plan(impls[p][v], r["plan"]), round(r["cost"].process.instructions, 1))
        for v, table in (("q31", rows), ("q15", rows15))
        for p in impls
        for r in table[p]
    ]
    weights = fit_weights(points)
    lines += ["", *_against_cmsis(impls, rows), "", *_weights_lines(weights, points)]
    Path(args.output).write_text("\n".join(lines) + "\n")
    print(f"wrote {args.output}")
    out = REPO / "recgen" / "fixedpoint" / WEIGHTS_FILE
    doc = {
        "about": "Cortex-M4F instructions per operation of recgen.fixedpoint.dial; written "
        "by benchmarks/bench_plans.py, do not edit by hand",
        "weights": weights,
    }
    out.write_text(json.dumps(doc, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


def _weights_lines(weights: dict[str, float], points) -> list[str]:
    """The fitted weights and how well they reproduce the emulator (with the new weights)."""
    from recgen.fixedpoint import dial

    dial.M4F_WEIGHTS.update(weights)  # the estimate below uses the weights just fitted
    misfit = max(abs(estimated_m4f_instructions(im) / c - 1.0) for im, c in points)
    return [
        "## Cost model of the dial",
        "",
        f"Least squares over the {len(points)} plans above (q31 and q15): Cortex-M4F "
        "instructions per sample = sum of weight x count, the counts from "
        "`recgen.fixedpoint.dial.operation_counts`; written to "
        f"`recgen/fixedpoint/{WEIGHTS_FILE}`. Largest misfit {100 * misfit:.1f} %.",
        "",
        "| operation | weight (instructions) |",
        "|---|---:|",
        *(f"| {k} | {v:.1f} |" for k, v in weights.items()),
    ]


if __name__ == "__main__":
    sys.exit(main())
