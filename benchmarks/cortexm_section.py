"""The Cortex-M sections of benchmarks/results.md (used by bench_cmsis.py).

Emulated instruction counts and estimated cycles on Cortex-M4F, M7 and M0+
(:mod:`recgen.cortexm`), recgen's variants beside CMSIS-DSP's kernels built
from their sources, and the issue-15 goal comparison on the Cortex-M4F with
the host RMS errors of the same implementations beside the costs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from recgen.cortexm import CORES
from recgen.cortexm.cmsis import BUILDS_DOC, wheel_output
from recgen.cortexm.cycles import __doc__ as CYCLES_DOC
from recgen.cortexm.measure import BLOCKS, INPUTS, stimulus
from recgen.cortexm.table import (
    BUILDS,
    CMSIS_FOR,
    HEADER,
    HEADER_BUILDS,
    cmsis_rows,
    format_row,
    recgen_rows,
)


def _cycle_table_text() -> list[str]:
    doc = CYCLES_DOC.split("\n\n", 1)[1].rsplit("\n\nEach number", 1)[0]
    return ["Cycle tables (`recgen/cortexm/cycles.py`):", "", "```text", *doc.splitlines(), "```"]


def cortexm_lines(impls: dict, sha: str, sdist: Path) -> tuple[list[str], dict]:
    """Markdown lines of the emulated table, and {(core, filter, impl, build): Row}."""
    host = {
        (p, n, kind): wheel_output(n, iv[v], stimulus(iv[v], BLOCKS[1], kind))
        for p, iv in impls.items()
        for v, names in CMSIS_FOR.items()
        for n in names
        for kind in INPUTS
    }
    from recgen.fixedpoint.plans import bench_input

    error_inputs = {p: {v: bench_input(im) for v, im in iv.items()} for p, iv in impls.items()}
    rows = []
    both = tuple(INPUTS)
    for core in CORES.values():
        rows += recgen_rows(impls, sha, core, inputs=both)
        rows += cmsis_rows(
            impls, sdist, core, host_outputs=host, error_inputs=error_inputs, inputs=both
        )
        if core.name == "cortex-m4f":
            rows += cmsis_rows(
                impls, sdist, core, builds=tuple(HEADER_BUILDS), host_outputs=host,
                error_inputs=error_inputs, inputs=both,
            )  # fmt: skip
        print(f"cortex-m: {core.name} done")
    lines = [
        "## Cortex-M: instructions and estimated cycles per sample (emulated)",
        "",
        "The compiled Thumb-2 code (`arm-none-eabi-gcc`, flags below) run in unicorn's "
        "Cortex-M mode with a code hook counting every executed instruction "
        "(`recgen/cortexm/`); the M0+ is emulated as unicorn's Cortex-M0 (the same ARMv6-M "
        "instruction set). Instruction counts are exact for the emulated code; cycles are "
        "estimated from the per-instruction tables below (zero-wait-state memory).",
        f"`process`: the filter's `_process` (CMSIS: the kernel) over {BLOCKS[1]} and "
        f"{BLOCKS[0]} samples, the difference per sample, so set-up cancels: the cost inside "
        f"a block. `step`: one whole call per sample (`_step`; CMSIS: `blockSize = 1`), "
        f"averaged over {BLOCKS[0]} samples: the cost per control interrupt.",
        "Input: **`linear`** (the headline row) is the first samples of the error figures' "
        "input (seed 20010615 white noise scaled so the float64 output peaks at 90 % of its "
        "limit: no sample clamped, what a drive feeds the filter in its linear range); "
        "`clamped` (the second row) is the same seed's white noise at 90 % of the input full "
        "scale, which drives the REC into its output clamp on most samples and so skips the "
        "output rounding and the clamp compares (the figures committed before issue 25). "
        "Every other table of this file and of results_plans.md, and the dial's weights, "
        "use `linear`.",
        "recgen: the generated filter with recgen's strict flags at `-O2` and `-O3`; code "
        "bytes = `text` of the filter's object (code and coefficient table; "
        "without the CRC self-test `<prefix>_coeff_crc32()`, `-DRECGEN_NO_COEFF_CRC`). CMSIS-DSP "
        "1.10.3 from the sources in the PyPI `cmsisdsp` sdist, " + BUILDS_DOC + "; code "
        "bytes = the kernel and its init function (shared by every filter; each filter adds "
        "its coefficients, 5 words per section, and state). "
        "`cmsis_compiler.h`: CMSIS-Core is not in the sdist, so CMSIS-DSP's intrinsics come "
        "from a header recgen writes (`recgen/cortexm/cmsis.py`). Every CMSIS row uses "
        "recgen's **stand-in** (SSAT, SMLALD, SMUAD, SMUADX, QADD, QSUB as GCC's ACLE "
        "built-ins, PKHBT as inline asm) unless its build names another: 'CMSIS-Core 5 "
        "style' re-states CMSIS-Core 5's `cmsis_gcc.h` mechanism (SSAT and the DSP "
        "instructions as volatile inline asm, SMLALD through a two-word union), 'CMSIS 6 "
        "style' CMSIS 6's (`arm_acle.h` names such as `__ssat` and `__smlald` without "
        "casts); those rows are on the Cortex-M4F only, where the DSP paths run.",
        "Matches host: recgen's `_process` over both blocks and `_step` sample by sample give "
        "exactly the words of the x86-64 host build (gcc, strict flags); CMSIS's kernels "
        "against the PyPI wheel's x86-64 kernels on the same input (float: the wheel is built "
        "with `-ffast-math`, and so is the shipped Cortex-M build, so words may differ; "
        "'blockSize 1 differs': the shipped build's block loop and the sample-by-sample calls "
        "give different float words).",
        "",
        *_cycle_table_text(),
        "",
        *HEADER,
    ]
    lines += [format_row(r) for r in rows]
    headline = [r for r in rows if r.input == "linear"]
    return lines, {(r.core, r.filter, r.implementation, r.build): r for r in headline}


def _unit(e: float, lsb: float | None) -> str:
    return f"{e / lsb:.3g} LSB" if lsb else f"{e:.3g} pu"


def _ratio(a: float, b: float) -> str:
    return f"{a / b:.2f}"


#: the two ways a drive can run a filter, as goal_lines compares them
GOAL_MEASURES = {
    "process": (
        "## Goal on the Cortex-M4F: cost and accuracy side by side (inside a block)",
        "Instructions per sample inside a block (`process`: recgen's `_process`, CMSIS's "
        "kernel over a block, the difference of two block lengths per sample)",
    ),
    "step": (
        "## Goal on the Cortex-M4F per control interrupt (one sample per call)",
        "Instructions per call with one sample per call (`step`: recgen's `_step`, CMSIS's "
        "kernel with `blockSize = 1`, averaged over 32 calls), which is how a drive runs the "
        "REC and the notch: one new sample per current- or speed-loop interrupt, the output "
        "needed before the next, so no block to amortise the call over",
    ),
}


GOAL_LINES_HEADER = (
    "| filter | recgen | CMSIS kernel | recgen instr | CMSIS instr (strict -O2 / shipped) "
    "| ratio (strict / shipped) | recgen cycles | CMSIS cycles (strict -O2 / shipped) "
    "| recgen error | CMSIS error (strict -O2 / shipped) "
    "| recgen code bytes | CMSIS kernel + table bytes | target | met (strict -O2 / shipped) |",
    "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---|",
)


def goal_lines(rows: dict, errors: dict, impls: dict, per: str = "process") -> list[str]:
    """The issue-15 goal on the Cortex-M4F, one line per recgen variant and CMSIS kernel.

    ``per`` is ``"process"`` (cost inside a block) or ``"step"`` (cost of one call per
    sample, a control interrupt's). ``errors`` maps (filter, variant, kernel) to (recgen RMS
    error, CMSIS RMS error, LSB or None) from the host runs (recgen's words are the same on
    the core: bit-exact above); CMSIS's error here is each build's own emulated output
    (``Row.error_pu``).
    """
    core = "cortex-m4f"
    title, what = GOAL_MEASURES[per]
    lines = [
        title,
        "",
        what + " (emulated, from the table above; recgen and CMSIS both with the strict "
        "flags at `-O2`, the Cortex-M build's level, and CMSIS also as shipped); RMS errors on "
        "the first table's input (12000 samples): recgen's from the host run (its words are "
        "bit-exact on the core), CMSIS's from each build's own output on the emulated core "
        "(the integer builds give the wheel's words; each float build its own, as its flags "
        "evaluate it). Code: recgen's filter object against CMSIS's shared kernel plus this "
        "filter's coefficient table. Targets (issue 15): q31 at most 1.5x "
        "`arm_biquad_cascade_df1_q31`'s instructions with an error no larger than "
        "`arm_biquad_cas_df1_32x64_q31`'s; q15 at most `arm_biquad_cascade_df1_q15`'s "
        "instructions with an SNR at least 20 dB higher; f32 at most "
        "`arm_biquad_cascade_df2T_f32`'s instructions at equal or better error; met against "
        "the strict -O2 build and against the build as shipped.",
        "",
        *GOAL_LINES_HEADER,
    ]
    for prefix, by_variant in impls.items():
        for v in CORES[core].variants:
            impl = by_variant[v]
            r = rows[(core, prefix, f"recgen {v}", "strict -O2")]
            rc = getattr(r, per)
            for name in CMSIS_FOR[v]:
                builds = [
                    rows[(core, prefix, f"`{name}`", b)] for b in ("strict -O2", "shipped -O3")
                ]
                err, _, lsb = errors[(prefix, v, name)]
                table = 5 * len(impl.sections) * (2 if v == "q15" else 4)
                verdicts, cerrs = [], []
                for b in builds:
                    cerr = b.error_pu
                    e64 = None
                    if name == "arm_biquad_cascade_df1_q31":
                        r64 = rows[(core, prefix, "`arm_biquad_cas_df1_32x64_q31`", b.build)]
                        e64 = r64.error_pu
                    target, met = _target(
                        v, name, rc.instructions, getattr(b, per).instructions, err, cerr, e64
                    )
                    verdicts.append(met)
                    cerrs.append(_unit(cerr, lsb))
                ci = [getattr(b, per) for b in builds]
                lines.append(
                    f"| {prefix} | {v} | `{name}` | {rc.instructions:.1f} "
                    f"| {ci[0].instructions:.1f} / {ci[1].instructions:.1f} "
                    f"| {_ratio(rc.instructions, ci[0].instructions)} / "
                    f"{_ratio(rc.instructions, ci[1].instructions)} "
                    f"| {rc.cycles:.1f} | {ci[0].cycles:.1f} / {ci[1].cycles:.1f} "
                    f"| {_unit(err, lsb)} | {' / '.join(cerrs)} "
                    f"| {r.code_bytes} | {builds[0].code_bytes} + {table} | {target} "
                    f"| {' / '.join(verdicts)} |"
                )
    return lines


def _target(v, name, ri, ci, err, cerr, e64) -> tuple[str, str]:
    """(the issue's target for this pair, 'yes' / 'no: why'); ``e64``: 32x64's error."""
    if name == "arm_biquad_cascade_df1_q31":
        ok_cost, ok_err = ri <= 1.5 * ci, err <= e64
        target = "<= 1.5x instr, error <= 32x64's"
    elif name == "arm_biquad_cas_df1_32x64_q31":
        ok_cost, ok_err = ri <= ci, err <= cerr
        target = "<= instr, error <= (as accurate at no more cost)"
    elif name == "arm_biquad_cascade_df1_q15":
        ok_cost, ok_err = ri <= ci, 20 * np.log10(cerr / err) >= 20.0
        target = "<= instr, SNR >= +20 dB"
    else:
        ok_cost, ok_err = ri <= ci, err <= cerr
        target = "<= instr, error <="
    if ok_cost and ok_err:
        return target, "yes"
    why = [w for w, ok in (("cost", ok_cost), ("error", ok_err)) if not ok]
    return target, "no: " + " and ".join(why)


__all__ = [
    "BUILDS", "GOAL_LINES_HEADER", "GOAL_MEASURES", "cortexm_lines", "goal_lines",
]  # fmt: skip


def plan_costs(impls: dict, sha: str) -> dict:
    """{(core, filter, variant, plan): (Cost of _process, code bytes, measured RMS LSB)}.

    Every precision plan of every fixed-point variant on every core (strict -O2), so the
    goal table can name the cheapest plan that meets a CMSIS kernel's error on each core.
    """
    import tempfile

    from recgen.cortexm.measure import measure_filter
    from recgen.fixedpoint.plans import all_plans, measured_rms_lsb

    out = {}
    for prefix, by_variant in impls.items():
        for v in ("q31", "q15"):
            for plan, im in all_plans(by_variant[v]):
                err = measured_rms_lsb(im)
                for core in CORES.values():
                    with tempfile.TemporaryDirectory(prefix="recgen-goal-") as tmp:
                        c = measure_filter(im, prefix, sha, core, Path(tmp), "-O2")
                    if not c.bit_exact:
                        raise RuntimeError(f"{prefix} {v} {plan} on {core.name}: not bit-exact")
                    out[(core.name, prefix, v, plan)] = (c.process, c.text_bytes, err)
        print(f"goal plans: {prefix} done")
    return out


GOAL_HEADER = (
    "| core | filter | variant | CMSIS kernel | CMSIS build | CMSIS instr | CMSIS cycles "
    "| CMSIS error | CMSIS kernel + table bytes | recgen default instr | cycles | error | bytes "
    "| cheapest recgen plan at <= CMSIS error | instr | cycles | error | bytes "
    "| recgen plan instr / CMSIS instr |",
    "|---|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|---:|",
)


def goal_table_lines(rows: dict, errors: dict, impls: dict, plans: dict) -> list[str]:
    """Per core, filter, variant, CMSIS kernel and CMSIS build: recgen beside CMSIS.

    recgen's default plan (strict -O2) and the cheapest plan on that core whose measured RMS
    error (exact model, the first table's input) is no larger than the kernel's; ``plans``
    from :func:`plan_costs`, ``rows`` from :func:`cortexm_lines`, ``errors`` as for
    :func:`goal_lines`.
    """
    from recgen.fixedpoint.plans import plan_of

    lines = [
        "## Goal table: recgen against every CMSIS-DSP kernel and build, on every core",
        "",
        "One line per core, filter, variant, CMSIS kernel and CMSIS build (as shipped, and "
        "rebuilt with recgen's strict flags at -O2 and -O3). Instructions and estimated cycles "
        "per sample inside a block (`process`, emulated as in the Cortex-M table); errors: RMS "
        "against the float64 design on the first table's input (recgen: the exact model, "
        "bit-exact on every core; CMSIS: this build's own output on this emulated core, the "
        "wheel's words for the integer kernels, its own for each float build). recgen at "
        "strict -O2: its default plan, and the cheapest precision plan on that core "
        "(`benchmarks/results_plans.md` explains the plans; a `[precision]` budget in the "
        "drive file chooses one) whose error is no larger than this build's ('none' when no "
        "plan is that accurate). Code bytes: recgen's filter object (code and table, "
        "without the CRC self-test); CMSIS's "
        "kernel and init function, shared by every filter, plus this filter's coefficient "
        "table.",
        "",
        *GOAL_HEADER,
    ]
    for core in CORES.values():
        for prefix, by_variant in impls.items():
            for v in core.variants:
                impl = by_variant[v]
                r = rows[(core.name, prefix, f"recgen {v}", "strict -O2")]
                table = 5 * len(impl.sections) * (2 if v == "q15" else 4)
                for name in CMSIS_FOR[v]:
                    err, _, lsb = errors[(prefix, v, name)]
                    for build in BUILDS:
                        c = rows[(core.name, prefix, f"`{name}`", build)]
                        cerr = c.error_pu
                        best = "-", None
                        if impl.is_fixed:
                            ok = [
                                (cost.instructions, plan, cost, size, e)
                                for (cn, p, vv, plan), (cost, size, e) in plans.items()
                                if (cn, p, vv) == (core.name, prefix, v) and e * lsb <= cerr
                            ]
                            best = ("none", None) if not ok else (" + ".join(min(ok)[1]), min(ok))
                        cells = [
                            core.name, prefix, v, f"`{name}`", build,
                            f"{c.process.instructions:.1f}", f"{c.process.cycles:.1f}",
                            _unit(cerr, lsb), f"{c.code_bytes} + {table}",
                            f"{r.process.instructions:.1f}", f"{r.process.cycles:.1f}",
                            _unit(err, lsb), str(r.code_bytes),
                        ]  # fmt: skip
                        if best[1] is None:
                            cells += [best[0], "-", "-", "-", "-", "-"]
                        else:
                            _, plan, cost, size, e = best[1]
                            tag = " (default)" if plan == plan_of(impl) else ""
                            cells += [
                                best[0] + tag, f"{cost.instructions:.1f}", f"{cost.cycles:.1f}",
                                f"{e:.3g} LSB", str(size),
                                _ratio(cost.instructions, c.process.instructions),
                            ]  # fmt: skip
                        lines.append("| " + " | ".join(cells) + " |")
    return lines


__all__ += ["GOAL_HEADER", "goal_table_lines", "plan_costs"]
