"""The Cortex-M cost table of benchmarks/results.md: rows computed, lines formatted.

:func:`recgen_rows` measures recgen's variants (strict flags at ``-O2`` and
``-O3``) and :func:`cmsis_rows` CMSIS-DSP's kernels (as the PyPI wheel builds them, and with
recgen's strict flags at ``-O2`` and ``-O3``; :data:`HEADER_BUILDS`: with another
``cmsis_compiler.h``) on the same sections, one core at a time, each on the inputs
asked for (:data:`~recgen.cortexm.measure.INPUTS`: ``linear``, the headline, and
``clamped``); :func:`format_row` turns a row into its Markdown line. The
benchmark writes every line; the test suite recomputes a subset and finds
each of its lines in the committed file, so the table cannot go stale.
"""

from __future__ import annotations

import functools
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from recgen.config import load_config
from recgen.core.formats import OWN_FORMATS
from recgen.cortexm.cmsis import SHIPPED_FLAGS, extract_sources
from recgen.cortexm.cmsis_measure import build_kernels, kernel_output, measure_kernel
from recgen.cortexm.cores import CORES, Core
from recgen.cortexm.firmware import Firmware
from recgen.cortexm.measure import BLOCKS, Cost, measure_filter, stimulus
from recgen.fixedpoint.plans import (
    all_plans,
    measured_rms_lsb,
    plan_of,
    predicted_rms_lsb,
    rms_error,
)
from recgen.io.resources import example_config
from recgen.pipeline import make_build
from recgen.verify.build import STRICT_FLAGS

if TYPE_CHECKING:
    from recgen.fixedpoint.formats import Implementation

__all__ = [
    "BUILDS",
    "CMSIS_FOR",
    "HEADER",
    "HEADER_BUILDS",
    "PLAN_HEADER",
    "Row",
    "cmsis_rows",
    "format_row",
    "lab_implementations",
    "plan_line",
    "plan_rows",
    "recgen_rows",
    "size_line",
]

#: recgen variant -> the CMSIS-DSP kernels that do the same job (each format's cmsis_baselines)
CMSIS_FOR = {f.name: f.cmsis_baselines for f in OWN_FORMATS if f.cmsis_baselines}


def _strict(opt: str) -> tuple[str, ...]:
    """recgen's strict flags at ``opt`` (without -Werror for CMSIS: its warnings are its own)."""
    return (opt, *(f for f in STRICT_FLAGS if f != "-Werror"), "-DARM_MATH_LOOPUNROLL")


#: build label -> compiler flags of a CMSIS build (label names it in the table)
BUILDS = {
    "shipped -O3": SHIPPED_FLAGS,
    "strict -O2": _strict("-O2"),
    "strict -O3": _strict("-O3"),
}

#: Builds with another ``cmsis_compiler.h`` (recgen.cortexm.cmsis.COMPILER_HEADERS):
#: label -> (the BUILDS entry whose flags it uses, header name). CMSIS-Core is not in the
#: sdist, so which header a firmware project has moves CMSIS's q15 counts; every other
#: CMSIS row uses the stand-in.
HEADER_BUILDS = {
    f"{base}, {header} header": (base, header)
    for base in ("strict -O2", "shipped -O3")
    for header in ("CMSIS-Core 5 style", "CMSIS 6 style")
}

HEADER = (
    "| core | filter | sections | implementation | build | input | process instr/sample "
    "| per section | process cycles/sample | step instr/call | step cycles/call "
    "| code bytes | matches host |",
    "|---|---|---:|---|---|---|---:|---:|---:|---:|---:|---:|---|",
)


@dataclass(frozen=True)
class Row:
    """One line of the table."""

    core: str
    filter: str
    sections: int
    implementation: str  # "recgen q31" or a CMSIS function name
    build: str
    process: Cost
    step: Cost
    code_bytes: int
    matches_host: str
    #: the measured input (recgen.cortexm.measure.INPUTS): "linear" (headline) or "clamped"
    input: str = "linear"
    #: CMSIS rows with ``error_inputs``: RMS error (pu) of this build's own output on that
    #: input against the float64 design (recgen.fixedpoint.plans.rms_error)
    error_pu: float | None = None


def format_row(r: Row) -> str:
    """The Markdown line of row ``r``."""
    return (
        f"| {r.core} | {r.filter} | {r.sections} | {r.implementation} | {r.build} | {r.input} "
        f"| {r.process.instructions:.1f} | {r.process.instructions / r.sections:.1f} "
        f"| {r.process.cycles:.1f} | {r.step.instructions:.1f} | {r.step.cycles:.1f} "
        f"| {r.code_bytes} | {r.matches_host} |"
    )


def recgen_rows(
    impls: dict[str, dict[str, Implementation]],
    sha: str,
    core: Core,
    opts: tuple[str, ...] = ("-O2", "-O3"),
    variants: tuple[str, ...] | None = None,
    inputs: tuple[str, ...] = ("linear",),
) -> list[Row]:
    """Rows of recgen's variants on ``core``; ``impls`` is {prefix: {variant: Implementation}}.

    One row per input of ``inputs`` (:data:`~recgen.cortexm.measure.INPUTS`), in that order.
    """
    rows = []
    for prefix, by_variant in impls.items():
        for v in variants or core.variants:
            impl = by_variant[v]
            for opt in opts:
                for kind in inputs:
                    with tempfile.TemporaryDirectory(prefix="recgen-cm-") as tmp:
                        c = measure_filter(impl, prefix, sha, core, Path(tmp), opt, kind)
                    rows.append(
                        Row(core.name, prefix, len(impl.sections), f"recgen {v}", f"strict {opt}",
                            c.process, c.step, c.text_bytes,
                            "bit-exact" if c.bit_exact else "DIFFERS", input=kind)
                    )  # fmt: skip
    return rows


def cmsis_rows(
    impls: dict[str, dict[str, Implementation]],
    sdist: Path,
    core: Core,
    builds: tuple[str, ...] | list[str] | None = None,
    host_outputs: dict[tuple[str, str, str], np.ndarray] | None = None,
    variants: tuple[str, ...] | None = None,
    error_inputs: dict[str, dict[str, np.ndarray]] | None = None,
    inputs: tuple[str, ...] = ("linear",),
) -> list[Row]:
    """Rows of CMSIS-DSP's kernels on ``core`` for every build in ``builds`` (default BUILDS).

    ``builds``: labels of :data:`BUILDS` or :data:`HEADER_BUILDS`. ``host_outputs`` maps
    (prefix, kernel, input kind) to the PyPI wheel's output words for the same stimulus;
    the row says whether the emulated kernel gives them. ``error_inputs`` ({prefix:
    {variant: input words}}): each row also gives the RMS error of this build's own output
    on that input (``error_pu``). One row per input of ``inputs``, in that order.
    """
    rows = []
    with tempfile.TemporaryDirectory(prefix="recgen-cmsis-") as tmp:
        roots: dict[str, Path] = {}
        for label in builds or BUILDS:
            flags, header = _build_spec(label)
            if header not in roots:
                roots[header] = extract_sources(sdist, Path(tmp) / f"src{len(roots)}", header)
            work = Path(tmp) / label.replace(" ", "_").replace(",", "")
            fw = build_kernels(roots[header], core, work, flags)
            for prefix, by_variant in impls.items():
                for v in variants or core.variants:
                    for name in CMSIS_FOR[v]:
                        rows += _kernel_rows(
                            fw, core, label, prefix, by_variant[v], name, inputs,
                            host_outputs, error_inputs[prefix][v] if error_inputs else None,
                        )  # fmt: skip
    return rows


def _build_spec(label: str) -> tuple[tuple[str, ...], str]:
    """(compiler flags, cmsis_compiler.h name) of build ``label``."""
    if label in BUILDS:
        return BUILDS[label], "stand-in"
    base, header = HEADER_BUILDS[label]
    return BUILDS[base], header


def _kernel_rows(
    fw: Firmware,
    core: Core,
    label: str,
    prefix: str,
    impl: Implementation,
    name: str,
    inputs: tuple[str, ...],
    host_outputs: dict[tuple[str, str, str], np.ndarray] | None,
    xe: np.ndarray | None,
) -> list[Row]:
    """One kernel of one build on one filter: a row per input kind."""
    err = None if xe is None else rms_error(impl, xe, kernel_output(fw, name, impl, xe))
    rows = []
    for kind in inputs:
        kc = measure_kernel(fw, name, impl, stimulus(impl, BLOCKS[1], kind))
        match = "-"
        if host_outputs is not None:
            ref = host_outputs[(prefix, name, kind)]
            same = ref.tobytes() == kc.output.astype(ref.dtype).tobytes()
            match = "bit-exact" if same else "differs"
        if not kc.step_matches_block:
            match += "; blockSize 1 differs"
        rows.append(
            Row(core.name, prefix, len(impl.sections), f"`{name}`", label,
                kc.process, kc.step, kc.kernel_bytes, match, input=kind, error_pu=err)
        )  # fmt: skip
    return rows


@functools.lru_cache(maxsize=4)
def lab_implementations(
    variants: tuple[str, ...] = ("f32", "q31", "q15"),
) -> tuple[str, dict[str, dict[str, Implementation]]]:
    """(design sha256, {prefix: {variant: Implementation}}) of the bundled lab drive's filters.

    Cached: the lab design takes seconds and every caller only reads it.
    """
    build = make_build(load_config(example_config("lab_15hp")), tuple(variants), vet=False)
    out = {fr.prefix: {v: fr.implementation(v) for v in variants} for fr in build.filters}
    return build.drive_sha256, out


PLAN_HEADER = (
    "| filter | plan (per section) | default | predicted RMS (LSB) | measured RMS (LSB) "
    "| process instr/sample | process cycles/sample | step instr/call | code bytes "
    "| matches host |",
    "|---|---|---|---:|---:|---:|---:|---:|---:|---|",
)


def plan_rows(prefix: str, impl: Implementation, sha: str) -> list[dict[str, Any]]:
    """Per realisable precision plan of fixed-point ``impl``: errors beside the M4F cost."""
    default = plan_of(impl)
    rows = []
    for plan, im in all_plans(impl):
        with tempfile.TemporaryDirectory(prefix="recgen-plan-") as tmp:
            c = measure_filter(im, prefix, sha, CORES["cortex-m4f"], Path(tmp), "-O2")
        rows.append(
            {
                "filter": prefix,
                "plan": plan,
                "default": plan == default,
                "predicted": predicted_rms_lsb(im),
                "measured": measured_rms_lsb(im),
                "cost": c,
            }
        )
    return rows


def plan_line(r: dict[str, Any]) -> str:
    """The Markdown line of one :func:`plan_rows` row."""
    c = r["cost"]
    return (
        f"| {r['filter']} | {' + '.join(r['plan'])} | {'yes' if r['default'] else ''} "
        f"| {r['predicted']:.3f} | {r['measured']:.3f} "
        f"| {c.process.instructions:.1f} | {c.process.cycles:.1f} "
        f"| {c.step.instructions:.1f} | {c.text_bytes} "
        f"| {'bit-exact' if c.bit_exact else 'DIFFERS'} |"
    )


def size_line(core: str, variant: str, obj: dict[str, Any]) -> str:
    """results.md's size-and-stack line of one object of a CMake ``recgen_sizes_<v>.json``."""
    stack = obj["stack"]
    step = stack.get(f"{obj['filter']}_step", {}).get("bytes")
    process = stack.get(f"{obj['filter']}_process", {}).get("bytes")
    return (
        f"| {core} | {variant} | {obj['filter']} | {obj['text']} | {obj['data']} | "
        f"{obj['bss']} | {step} | {process} |"
    )
