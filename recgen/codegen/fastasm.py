"""Thumb-2 assembly of the cost-first plan's stage loops (:mod:`recgen.fixedpoint.costfirst`).

On a core with the DSP extension (``__ARM_FEATURE_DSP``, Thumb-2: Cortex-M4,
M7) a cost-first filter's ``_process`` runs the CMSIS-DSP stage loop: each
section over the whole block in turn, in a function of file-scope assembly
in the generated ``.c``, its five coefficients and four state words in
registers. The instructions of a pass are decided in
:mod:`recgen.fixedpoint.stageloop`; this module wraps them into functions
(AAPCS: r0 the state, r1 the coefficients, r2 x, r3 y, the pass count on the
stack) and writes the C that calls them. Each function computes exactly what
``recgen_df1_i32_step`` (or ``_nosat``) computes for its section, sample by
sample; the portable C (``<prefix>_sample``) is what every other core runs
and what the host build checks bit for bit. On the Cortex-M4F the portable C
costs about twice the instructions per sample (benchmarks/results_costfirst.md).
"""

from __future__ import annotations

from recgen.fixedpoint.stageloop import (
    CNT,
    PY,
    SectionLoop,
    load_word,
    pass_body,
)

__all__ = ["asm_source", "declarations", "process_body"]


def _function(loop: SectionLoop) -> list[str]:
    """Assembly lines of one stage loop (AAPCS: r0 state, r1 coefficients, r2 x, r3 y, pairs)."""
    label = f".L{loop.name}_pass"
    lines = [
        f'.pushsection .text.{loop.name},"ax",%progbits',
        ".p2align 2",
        f".global {loop.name}",
        f".type {loop.name}, %function",
        ".thumb_func",
        f"{loop.name}:",
        "push {r0, r4-r11, lr}",
        f"ldr {CNT}, [sp, #40]",
        "ldm r1, {r4-r8}",
        "rsb r7, r7, #0",
        "rsb r8, r8, #0",
        "ldm r0, {r9-r12}",
    ]
    if loop.in_place and loop.clamp is not None:
        lines += load_word(PY, loop.clamp)
    lines.append(f"{label}:")
    lines += pass_body(loop)  # two samples, the second with the roles swapped: no moves
    lines += [
        f"subs {CNT}, {CNT}, #1",
        f"bne {label}",
        "ldr r0, [sp]",
        "stm r0, {r9-r12}",
        "pop {r0, r4-r11, pc}",
        f".size {loop.name}, .-{loop.name}",
        ".popsection",
    ]
    return lines


def declarations(loops: list[SectionLoop]) -> list[str]:
    """C prototypes of the stage loops."""
    return [
        f"void {lp.name}(recgen_df1_i32_t *s, const int32_t *c, const {lp.c_in} *x, "
        f"{lp.c_out} *y, size_t pairs);"
        for lp in loops
    ]


def process_body(loops: list[SectionLoop], prefix: str, chunk: int) -> list[str]:
    """C lines of ``_process``'s stage-loop path (pairs through the loops, the odd sample in C)."""

    def call(lp: SectionLoop, src: str, dst: str, pairs: str) -> str:
        return (
            f"{lp.name}(&s->s{lp.index}, &{prefix}_coeff[{6 * lp.index}u], {src}, {dst}, {pairs});"
        )

    q15_multi = loops[0].in16 and len(loops) > 1
    if not q15_multi:  # q31: the sections run in y in place; q15 one section: x16 -> y16
        lines = ["if (n >= 2u) {", "    size_t pairs = n / 2u;"]
        for lp in loops:
            lines.append("    " + call(lp, "x" if lp.index == 0 else "y", "y", "pairs"))
        lines += ["}", "if (n % 2u != 0u) {"]
        lines += [f"    y[n - 1u] = {prefix}_sample(s, x[n - 1u]);", "}"]
        return lines
    lines = [
        f"int32_t buf[{chunk}];",
        "size_t i = 0u;",
        "while (n - i >= 2u) {",
        f"    size_t m = n - i > {chunk}u ? {chunk}u : (n - i) & ~(size_t)1u;",
    ]
    for lp in loops:
        src = "x + i" if lp.index == 0 else "buf"
        dst = "y + i" if lp.last else "buf"
        lines.append("    " + call(lp, src, dst, "m / 2u"))
    lines += ["    i += m;", "}", "if (i < n) {", f"    y[i] = {prefix}_sample(s, x[i]);", "}"]
    return lines


def asm_source(loops: list[SectionLoop]) -> list[str]:
    """C lines: one file-scope ``__asm__`` of every stage loop (inside the template's guard)."""
    out = ["__asm__("]
    text = [".syntax unified", ".thumb"]
    for loop in loops:
        text += _function(loop)
    out += ['    "' + line.replace('"', '\\"') + '\\n"' for line in text]
    out.append(");")
    return out
