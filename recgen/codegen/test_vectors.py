"""Golden-vector C test programs: the Python reference's answers, checked by C alone.

Firmware CI often has no Python. :func:`render_test_program` writes one C
file (``test_vectors.c``, from ``templates/test_vectors.c.j2``) holding, per
filter and stimulus kind, the input samples and the outputs the Python
reference of the emitted arithmetic computed for them. The program runs each
filter through ``<prefix>_step`` and through ``<prefix>_process`` in blocks,
compares, prints one line per case and exits non-zero on any mismatch, so
CTest (on the host, under sanitizers or valgrind, or under qemu on a
Cortex-M) needs nothing but a C compiler.

Fixed-point variants must match bit for bit (tolerance 0). Float variants
are compared within an absolute tolerance: :func:`float_tolerance` states the
default (``2**-16`` of the largest reference output for f32, ``2**-40`` for
f64). With ``-ffp-contract=off`` and SSE or a single-precision FPU the
results are usually exact, but a compiler that fuses multiply-adds, or x87
arithmetic, may differ in the last places, amplified by the filter's poles.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TypedDict

import numpy as np

from recgen import __version__, stimuli
from recgen.codegen.emit import environment
from recgen.core.errors import InputError
from recgen.core.formats import format_of
from recgen.core.names import VARIANTS
from recgen.fixedpoint.bounds import analyse_bounds
from recgen.fixedpoint.formats import Implementation
from recgen.fixedpoint.reference import simulate

__all__ = [
    "DEFAULT_SAMPLES",
    "PROGRAM_NAME",
    "GoldenCase",
    "GoldenFilter",
    "float_tolerance",
    "golden_filter",
    "golden_for_implementation",
    "render_test_program",
]

#: Samples per stimulus kind: a few thousand keeps the tables small enough for
#: a Cortex-M's flash and a qemu run of a second or two.
DEFAULT_SAMPLES = 4096

#: File name of the rendered program inside a variant directory (CMake looks for it).
PROGRAM_NAME = "test_vectors.c"

_TEMPLATE = "test_vectors.c.j2"
_BLOCK = 97  # process() block length: prime, so blocks straddle every period in the stimuli
_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


@dataclass(frozen=True)
class GoldenCase:
    """One stimulus: input samples and the reference's output, in the C type's units."""

    stimulus: str
    x: np.ndarray
    y: np.ndarray


@dataclass(frozen=True)
class GoldenFilter:
    """One generated filter and its cases; ``tolerance`` 0 means bit for bit."""

    prefix: str
    header: str
    cases: tuple[GoldenCase, ...]
    tolerance: float = 0.0


def float_tolerance(variant: str, y_peak: float) -> float:
    """Default absolute tolerance of a float variant, scaled to its largest output."""
    rel = format_of(variant).vector_tolerance
    if not rel:
        raise InputError(f"variant {variant!r} is fixed point: it is compared bit for bit")
    return rel * max(float(y_peak), 1e-300)


def golden_filter(
    prefix: str,
    header: str,
    variant: str,
    inputs: Mapping[str, np.ndarray],
    model: Callable[[np.ndarray], np.ndarray],
    tolerance: float | None = None,
) -> GoldenFilter:
    """Run the Python reference ``model`` on each named input and keep both as a filter's cases.

    ``inputs`` maps a stimulus kind to samples already in the variant's C
    type (integer codes for q31/q15); ``model`` maps such an array to the
    output the emitted C must produce from a zero state. ``tolerance`` None
    takes 0 for fixed point and :func:`float_tolerance` for floats.
    """
    _check_variant(variant)
    cases = []
    for kind, x in inputs.items():
        x = np.asarray(x)
        y = np.asarray(model(x))
        if y.shape != x.shape:
            raise InputError(
                f"golden vectors for {prefix}/{kind}: the reference returned shape {y.shape} "
                f"for an input of shape {x.shape}"
            )
        cases.append(GoldenCase(kind, x, y))
    if tolerance is None:
        if format_of(variant).is_fixed:
            tolerance = 0.0
        else:
            peak = max((float(np.max(np.abs(c.y))) for c in cases if c.y.size), default=0.0)
            tolerance = float_tolerance(variant, peak)
    return GoldenFilter(prefix, header, tuple(cases), float(tolerance))


def golden_for_implementation(
    impl: Implementation,
    prefix: str,
    header: str | None = None,
    n: int = DEFAULT_SAMPLES,
    tolerance: float | None = None,
) -> GoldenFilter:
    """Golden cases of one implemented filter: recgen's stimuli through its exact model.

    Stimuli (:mod:`recgen.stimuli`, fixed seed) are random, steps,
    impulses and a chirp at full input scale, plus the bound analysis'
    worst-case sign sequences: one driving the node with the least headroom
    (``worst_case``) and, where the output can exceed full scale, one driving
    the output into saturation (``saturation``). Expected outputs come from
    :func:`recgen.fixedpoint.reference.simulate`, the model of the emitted C.
    """
    if n < 1:
        raise InputError(f"golden vectors: n = {n}: need at least one sample per stimulus")
    ts = impl.sample_time
    inputs = {
        kind: impl.to_word(stimuli.stimulus(kind, n, ts) * impl.input_full_scale)
        for kind in ("random", "steps", "impulses", "chirp")
    }
    bounds = analyse_bounds(impl)
    nodes = {"worst_case": bounds.critical_node}
    if bounds.output_saturation_possible and bounds.critical_node != "out":
        nodes["saturation"] = "out"
    for kind, node in nodes.items():
        if impl.is_fixed:
            inputs[kind] = bounds.worst_case_words(node, n)
        else:
            signs = bounds.worst_case_input(node, n).astype(np.float64)
            inputs[kind] = impl.to_word(signs * impl.input_full_scale)

    def model(x: np.ndarray) -> np.ndarray:
        return simulate(impl, x)

    return golden_filter(prefix, header or f"{prefix}.h", impl.variant, inputs, model, tolerance)


def render_test_program(
    variant: str,
    filters: Sequence[GoldenFilter],
    *,
    design_sha256: str = "",
) -> str:
    """Render the C golden-vector test of one variant directory (all its filters in one program).

    Returns the text of ``test_vectors.c``; integers are written exactly,
    floats as C99 hexadecimal literals (exact, no decimal rounding).
    Deterministic: no timestamp, so the same design renders the same bytes.
    """
    _check_variant(variant)
    if not filters:
        raise InputError("golden vectors: no filters given; pass at least one GoldenFilter")
    seen: set[str] = set()
    rendered = []
    max_n = 1
    samples = []
    for f in filters:
        _check_filter(f, variant, seen)
        seen.add(f.prefix)
        cases = [_case(f, c, variant) for c in f.cases]
        for case in cases:
            max_n = max(max_n, case["n"])
            samples.append(case["n"])
        rendered.append(
            {
                "prefix": f.prefix,
                "header": f.header,
                "cases": cases,
                "tolerance": _hex(float(f.tolerance)),
            }
        )
    pass_rule, unit = _pass_rule(variant, filters)
    text = (
        environment()
        .get_template(_TEMPLATE)
        .render(
            variant=variant,
            ctype=format_of(variant).c_type,
            filters=rendered,
            max_n=max_n,
            block=_BLOCK,
            unit=unit,
            pass_rule=pass_rule,
            samples_note=_samples_note(samples),
            recgen_version=__version__,
            design_sha256=design_sha256,
        )
    )
    return text.replace(" \n", "\n")


def _check_filter(f: GoldenFilter, variant: str, seen: set[str]) -> None:
    """Refuse a filter the C program could not hold: a bad or repeated prefix, no cases, a
    tolerance on a bit-exact variant or a tolerance that is not a finite size."""
    if not _IDENT.match(f.prefix):
        raise InputError(f"golden vectors: filter prefix {f.prefix!r} is not a C identifier")
    if f.prefix in seen:
        raise InputError(f"golden vectors: filter {f.prefix!r} given twice")
    if not f.cases:
        raise InputError(f"golden vectors for {f.prefix}: no stimulus cases")
    if format_of(variant).is_fixed and f.tolerance != 0.0:
        raise InputError(
            f"golden vectors for {f.prefix}: variant {variant} is fixed point and is "
            f"compared bit for bit; tolerance must be 0, not {f.tolerance}"
        )
    if not (math.isfinite(f.tolerance) and f.tolerance >= 0.0):
        raise InputError(f"golden vectors for {f.prefix}: tolerance must be finite and >= 0")


class _Case(TypedDict):
    """The template's view of one stimulus case."""

    stimulus: str
    symbol: str
    n: int
    x_lines: list[str]
    y_lines: list[str]


def _case(f: GoldenFilter, c: GoldenCase, variant: str) -> _Case:
    """The template's view of one stimulus case, its vectors as exact C literals."""
    if not _IDENT.match(c.stimulus):
        raise InputError(
            f"golden vectors for {f.prefix}: stimulus name {c.stimulus!r} is not a C identifier"
        )
    x, y = np.ravel(c.x), np.ravel(c.y)
    if x.size == 0 or x.size != y.size:
        raise InputError(
            f"golden vectors for {f.prefix}/{c.stimulus}: need equal, non-empty x "
            f"and y (got {x.size} and {y.size} samples)"
        )
    return {
        "stimulus": c.stimulus,
        "symbol": f"{f.prefix}_{c.stimulus}",
        "n": x.size,
        "x_lines": _lines(x, variant, f"{f.prefix}/{c.stimulus} input"),
        "y_lines": _lines(y, variant, f"{f.prefix}/{c.stimulus} output"),
    }


def _pass_rule(variant: str, filters: Sequence[GoldenFilter]) -> tuple[str, str]:
    """The program's pass rule in words, and the unit of its errors."""
    if format_of(variant).is_fixed:
        return "every sample bit for bit (tolerance 0 LSB)", "LSB"
    tols = ", ".join(f"{f.prefix} {f.tolerance:.3g}" for f in filters)
    rel = format_of(variant).vector_tolerance
    pass_rule = (
        f"|C - reference| <= tolerance on every sample ({tols}; default "
        f"2^{int(math.log2(rel))} of the largest reference output)"
    )
    return pass_rule, ""


def _samples_note(counts: list[int]) -> str:
    if len(set(counts)) == 1:
        return f"{counts[0]} samples per case"
    return f"{min(counts)} to {max(counts)} samples per case"


def _check_variant(variant: str) -> None:
    if variant not in VARIANTS:
        raise InputError(f"variant {variant!r} is unknown; use one of {', '.join(VARIANTS)}")


def _hex(value: float) -> str:
    """Shortest C99 hexadecimal literal of a double (exact by construction)."""
    mantissa, exponent = float(value).hex().split("p")
    mantissa = mantissa.rstrip("0").rstrip(".")
    return f"{mantissa}p{exponent}"


def _lines(values: np.ndarray, variant: str, what: str) -> list[str]:
    """C initialiser lines for ``values`` of ``variant``'s type, exact."""
    fmt = format_of(variant)
    if fmt.is_fixed:
        lo, hi = fmt.word_range
        ints = np.asarray(values)
        if not np.issubdtype(ints.dtype, np.integer):
            rounded = np.rint(ints)
            if not np.array_equal(rounded, ints):
                raise InputError(f"golden vectors {what}: {variant} samples must be integers")
            ints = rounded
        items = []
        for v in ints.tolist():
            v = int(v)
            if not lo <= v <= hi:
                raise InputError(f"golden vectors {what}: {v} is outside the {variant} range")
            # The most negative value is not a C literal: write it as an expression.
            items.append(f"({lo + 1} - 1)" if v == lo else str(v))
    else:
        dtype = np.dtype(fmt.dtype)
        floats = np.asarray(values, dtype=np.float64)
        if not np.all(np.isfinite(floats)):
            raise InputError(f"golden vectors {what}: samples must be finite")
        cast = floats.astype(dtype).astype(np.float64)
        if not np.array_equal(cast, floats):
            raise InputError(f"golden vectors {what}: samples are not exact {fmt.c_type}s")
        suffix = fmt.literal_suffix
        items = [_hex(v) + suffix for v in floats.tolist()]
    per = fmt.vectors_per_line
    return [", ".join(items[i : i + per]) + "," for i in range(0, len(items), per)]
