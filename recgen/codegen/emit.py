"""Render an :class:`~recgen.fixedpoint.Implementation` to C through the Jinja templates.

One shared Jinja environment (:func:`environment`: ``StrictUndefined``,
``trim_blocks``, ``lstrip_blocks``, ``keep_trailing_newline``) and one
manifest (:func:`manifest`: template -> output file). Every decision is
made here in Python; the templates only render prepared strings: numbers
arrive formatted (decimal integers, float literals that round-trip exactly:
``repr`` of the double, for float32 the double ``repr`` of the float32 value
plus ``f``), and the variant's differences arrive as the names of runtime
helpers, never as template logic. Output is deterministic: no timestamp, the
banner carries the recgen version and the sha256 of the design input.
"""

from __future__ import annotations

import re
from functools import lru_cache
from typing import TypedDict

import jinja2
import numpy as np

from recgen.codegen import fastasm
from recgen.core.errors import InputError
from recgen.core.formats import OWN_FORMATS, NumberFormat, RuntimeHelpers
from recgen.core.names import RUNTIME_ABI, check_c_identifier
from recgen.fixedpoint.formats import SECTION_WORDS, Implementation, is_folded
from recgen.fixedpoint.inrange import saturation_proof
from recgen.fixedpoint.stageloop import section_loops
from recgen.io.resources import c_runtime_dir, templates_dir

__all__ = [
    "RUNTIME_FILES",
    "environment",
    "manifest",
    "render_filter",
    "runtime_files",
    "c_literal",
]

#: Hand-written runtime files copied beside the generated ones.
RUNTIME_FILES = ("recgen_runtime.h",)

#: Samples per pass of a float filter's ``_process`` block loop (then one at a time: the
#: template always emits the unrolled loop and its tail).
PROCESS_UNROLL = 4
#: The same for fixed point: two samples per pass let the compiler rename the delay-line
#: registers instead of moving them (Cortex-M4F: lab notch q31 plain 33 -> 24.5 instructions
#: per sample, lab REC q15 56 -> 47; four per pass gains nothing more; benchmarks/results.md),
#: behind the runtime's RECGEN_PROCESS_PAIRS (0 by default on ARMv6-M, where it does not pay).
PROCESS_UNROLL_FIXED = 2

#: Runtime helpers of a residue-feedback section (every fixed-point format's: one int32 kernel).
_WIDE = RuntimeHelpers(
    state="recgen_df1w_i32_t", work="int32_t", section="recgen_df1w_i32_step",
    steady="recgen_df1w_i32_steady", reset="recgen_df1w_i32_reset", input="", output="", clamp="",
)  # fmt: skip
#: A residue-feedback section that also takes the previous section's residue (input_residue).
_WIDE_CARRY = RuntimeHelpers(
    state="recgen_df1wr_i32_t", work="int32_t", section="recgen_df1wr_i32_step",
    steady="recgen_df1wr_i32_steady", reset="recgen_df1wr_i32_reset", input="", output="",
    clamp="",
)  # fmt: skip


def _runtime(impl: Implementation) -> RuntimeHelpers:
    """The variant's runtime helpers, from its registry entry (:mod:`recgen.core.formats`)."""
    helpers = impl.number_format.runtime
    if helpers is None:
        raise InputError(f"variant {impl.variant!r} has no recgen runtime helpers to render")
    return helpers


#: C type -> the first recgen format whose samples have it (how its literals are written).
_C_TYPES: dict[str, NumberFormat] = {f.c_type: f for f in reversed(OWN_FORMATS)}


@lru_cache(maxsize=1)
def environment() -> jinja2.Environment:
    """The one Jinja environment for every emitted file."""
    return jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(templates_dir())),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
        autoescape=False,
    )


def manifest(prefix: str) -> list[tuple[str, str]]:
    """(template, output file) for one filter, in emission order."""
    return [("filter.h.j2", f"{prefix}.h"), ("filter.c.j2", f"{prefix}.c")]


def runtime_files() -> dict[str, str]:
    """{file name: text} of the hand-written C runtime to copy beside the generated files."""
    out = {}
    for name in RUNTIME_FILES:
        text = (c_runtime_dir() / name).read_text(encoding="utf-8")
        m = re.search(r"#define RECGEN_RUNTIME_ABI (\d+)", text)
        if not m or int(m.group(1)) != RUNTIME_ABI:
            raise RuntimeError(f"{name}: RECGEN_RUNTIME_ABI does not match recgen ({RUNTIME_ABI})")
        out[name] = text
    return out


def c_literal(value: int | float, ctype: str) -> str:
    """C literal of ``value`` for ``ctype`` that every C99 compiler reads back exactly.

    Floats are hexadecimal: C99 6.4.4.2 lets a decimal constant round to
    either neighbour of the nearest value (implementation-defined), while a
    hexadecimal one is exact whenever the value is representable.
    """
    fmt = _C_TYPES.get(ctype)
    if fmt is None:
        raise ValueError(ctype)
    if fmt.is_fixed:
        v = int(value)
        if v == -(2**31):
            return "(-2147483647 - 1)"
        return str(v)
    x, suffix = float(np.dtype(fmt.dtype).type(value)), fmt.literal_suffix
    if not np.isfinite(float(value)):
        raise InputError(f"cannot emit the non-finite coefficient {value!r}")
    mantissa, exponent = x.hex().split("p")
    mantissa = mantissa.rstrip("0").rstrip(".") if "." in mantissa else mantissa
    return f"{mantissa}p{exponent}{suffix}"


def _decimal_literal(value: float) -> str:
    """Readable double literal for the informational macros (sample time, full scales)."""
    text = repr(float(value))
    if not np.isfinite(float(value)):
        raise InputError(f"cannot emit the non-finite value {value!r}")
    if "." not in text and "e" not in text:
        text += ".0"
    return text


def _comment(text: str) -> str:
    """Keep comment text from closing the comment."""
    return text.replace("*/", "* /")


class SectionCall(TypedDict):
    """What the templates render for one section: its state member and runtime calls."""

    member: str
    state_t: str
    step: str
    proved: bool
    steady: str
    reset: str
    offset: int
    layout: str
    args: list[str]


def _section_calls(impl: Implementation, rt: RuntimeHelpers) -> list[SectionCall]:
    """Per section: state member and type, runtime helpers, table offset and extra arguments.

    An input-residue section's step and steady helpers also take the previous
    section's residue (its state member ``e1``, just updated) and fraction bits.
    A fixed-point section whose rounded output the bound analysis proves inside
    int32 (:func:`~recgen.fixedpoint.inrange.saturation_proof`) steps with the
    helper without the saturation test (``_nosat``), same words for every input.
    """
    out: list[SectionCall] = []
    nosat = saturation_proof(impl).sections if impl.is_fixed else (False,) * len(impl.sections)
    for i, sec in enumerate(impl.sections):
        h = _WIDE_CARRY if sec.input_residue else _WIDE if sec.feedback else rt
        one = "1" if impl.first_order(i) else ""  # b2 = a2 = 0: recgen_df2t_*_step1
        args = [f"s->s{i - 1}.e1", f"{impl.sections[i - 1].q}u"] if sec.input_residue else []
        out.append(
            {
                "member": f"s{i}",
                "state_t": h.state,
                "step": h.section + one + ("_nosat" if nosat[i] else ""),
                "proved": nosat[i],
                "steady": h.steady + one,
                "reset": h.reset,
                "offset": SECTION_WORDS * i,
                "layout": " ".join(impl.section_state_layout(i)),
                "args": args,
            }
        )
    return out


def _nosat_comment(sections: list[SectionCall]) -> list[str]:
    """Comment lines naming the sections stepped without a saturation test, and why."""
    names = [sec["member"] for sec in sections if sec["proved"]]
    if not names:
        return []
    which = (
        "Section " + names[0] + " steps"
        if len(names) == 1
        else ("Sections " + ", ".join(names) + " step")
    )
    return [
        f"{which} without a saturation test (_nosat): the bound analysis proves the",
        "rounded output inside int32 for every input within full scale, also after",
        "init_steady, so the test could never act (docs/arithmetic.md).",
    ]


def render_filter(
    impl: Implementation,
    prefix: str,
    *,
    recgen_version: str,
    design_sha256: str,
    sample_time_s: float | None = None,
) -> dict[str, str]:
    """{file name: text} of ``<prefix>.h`` and ``<prefix>.c`` for ``impl``."""
    check_c_identifier(prefix, "prefix")
    if not re.fullmatch(r"[0-9a-f]{64}", design_sha256):
        raise InputError(f"design_sha256 = {design_sha256!r}: expected 64 lowercase hex digits")
    rt = _runtime(impl)
    ts = impl.sample_time if sample_time_s is None else float(sample_time_s)
    ctype = impl.ctype
    coeffs = [
        {"literal": c_literal(v, impl.coeff_ctype), "comment": _comment(text)}
        for v, text in impl.coefficient_table()
    ]
    clamp_literal, clamp_comment = _clamp(impl)
    if impl.is_fixed:
        io = f"{ctype} words, {impl.input_scale!r} per pu in, {impl.output_scale!r} per pu out"
        words = "b0 b1 b2 a1 a2 (Q(31-shift)) and shift"
    else:
        io = "per-unit values in and out"
        words = "b0 b1 b2 a1 a2 and the DC gain used by init_steady"
    n = len(impl.sections)
    coeff_bytes = np.dtype(impl.number_format.table_dtype).itemsize
    ctx: dict[str, object] = {
        "prefix": prefix,
        "PREFIX": prefix.upper(),
        "guard": f"{prefix.upper()}_H",
        "recgen_version": recgen_version,
        "design_sha256": design_sha256,
        "description": _comment(_description(impl)),
        "runtime_abi": RUNTIME_ABI,
        "sample_time_literal": _decimal_literal(ts),
        "input_full_scale_literal": _decimal_literal(impl.input_full_scale),
        "output_full_scale_literal": _decimal_literal(impl.output_full_scale),
        "crc32_literal": f"0x{impl.crc32:08X}UL",
        "header_literal": f"0x{impl.table_header:08X}UL",
        "format_code": impl.number_format.format_code,
        "variant": impl.variant,
        "coeff_is_float": not impl.is_fixed,
        "crc_bits_ctype": f"uint{8 * coeff_bytes}_t",
        "coeff_bytes": coeff_bytes,
        "num_sections": n,
        "clamp_literal": clamp_literal,
        # _process unrolled (Cortex-M4F: floats, the loop overhead is a tenth of a
        # sample's instructions; fixed point, the delay-line moves; benchmarks/results.md)
        "unroll": PROCESS_UNROLL_FIXED if impl.is_fixed else PROCESS_UNROLL,
        # fixed point: the runtime's switch, off by default on ARMv6-M (recgen_runtime.h)
        "unroll_guard": "RECGEN_PROCESS_PAIRS" if impl.is_fixed else "",
        "clamp_comment": clamp_comment,
        "ctype": ctype,
        "coeff_ctype": impl.coeff_ctype,
        "work_ctype": rt.work,
        "io_comment": io,
        "section_words_comment": words,
        "coeffs": coeffs,
        "coeff_count": len(coeffs),
        "output_word_index": impl.output_word_index,
        "rt": rt,
    }
    assert len(coeffs) == SECTION_WORDS * n + impl.number_format.output_words
    sections = _section_calls(impl, rt)
    ctx["sections"] = sections
    ctx["nosat_comment"] = _nosat_comment(sections)
    ctx["output_helper"], ctx["output_args"] = _output_stage(impl, rt, sections)
    ctx["stage"] = _stage_loops(impl, prefix, sections)
    env = environment()
    return {out: env.get_template(tpl).render(**ctx) for tpl, out in manifest(prefix)}


#: Samples per chunk of a multi-section q15 stage loop (its int32 buffer on the stack).
STAGE_CHUNK = 32


def _clamp(impl: Implementation) -> tuple[str, str]:
    """The output clamp's C literal and its comment (both empty without a clamp)."""
    if impl.clamp_word is None:
        return "", ""
    return c_literal(impl.clamp_word, impl.ctype), f"+-{impl.output_clamp!r} pu"


def _description(impl: Implementation) -> str:
    """The file comment's one-line account of the filter's structure."""
    n = len(impl.sections)
    nfb = sum(sec.feedback for sec in impl.sections)
    ncarry = sum(sec.input_residue for sec in impl.sections) + int(impl.output_residue)
    return (
        f"Filter {impl.role}, variant {impl.variant}, {impl.structure.upper()}, "
        f"{n} section{'s' if n != 1 else ''}, {impl.norm.upper()} scaling"
        + (f", residue feedback in {nfb} of them" if nfb else "")
        + (f", {ncarry} residue{'s' if ncarry != 1 else ''} carried on." if ncarry else ".")
    )


def _output_stage(
    impl: Implementation, rt: RuntimeHelpers, sections: list[SectionCall]
) -> tuple[str, list[str]]:
    """The output stage's runtime helper and its extra arguments: with an output residue,
    the last section's carried error and shift."""
    if impl.is_fixed and impl.output_residue:
        last = sections[-1]["member"]
        return rt.output_residue, [f"s->{last}.e1", f"{impl.sections[-1].q}u"]
    return rt.output, []


def _stage_loops(
    impl: Implementation, prefix: str, sections: list[SectionCall]
) -> dict[str, list[str]] | None:
    """The cost-first plan's assembly stage loops and their C (None for every other plan)."""
    if not is_folded(impl):
        return None
    loops = section_loops(impl, prefix, tuple(sec["proved"] for sec in sections))
    return {
        "decls": fastasm.declarations(loops),
        "asm": fastasm.asm_source(loops),
        "body": fastasm.process_body(loops, prefix, STAGE_CHUNK),
    }
