"""Instructions and estimated cycles per sample of a generated filter on a Cortex-M core.

A filter's generated ``<prefix>.c`` is cross-compiled for the core, its
``_init``, ``_step`` and ``_process`` are called in the emulator on a
fixed-seed stimulus, and the outputs of both calls are compared bit for bit
with the host build (gcc, the strict flags, loaded through
:func:`recgen.verify.build.compile_filters`). Per sample:

* ``_process``: the difference between two block lengths (:data:`BLOCKS`),
  so the call and loop set-up cancel and the figure is what one more sample
  costs inside the block loop;
* ``_step``: the whole call, prologue and epilogue included (what a control
  loop pays per interrupt), averaged over the samples of the shorter block.

The headline input (``"linear"``) is the start of the error figures' input
(:func:`recgen.fixedpoint.plans.bench_input`: the float64 output peaks at 90 %
of its limit, no sample clamped), what a drive feeds the filter in its linear
range. ``"clamped"``, white noise over 90 % of the input full scale, drives the
REC into its output clamp on most samples, which skips the output rounding and
the clamp compares: the second, labelled row of the tables.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from recgen import __version__
from recgen.codegen.emit import render_filter, runtime_files
from recgen.cortexm.cores import Core
from recgen.cortexm.cycles import estimate_cycles
from recgen.cortexm.emulator import Machine
from recgen.cortexm.firmware import build_firmware, object_size
from recgen.fixedpoint.plans import bench_input
from recgen.verify.build import STRICT_FLAGS, FilterApi, compile_filters

if TYPE_CHECKING:
    from recgen.fixedpoint.formats import Implementation

__all__ = [
    "BLOCKS", "INPUTS", "Cost", "measure_filter", "outputs_match", "stimulus", "write_filter",
]  # fmt: skip

#: Two block lengths; per-sample figures of ``_process`` are their difference over 128.
BLOCKS = (32, 160)
SEED = 20010615
#: Leaves the CRC self-test out of the measured object: the tables count the filter itself.
NO_CRC = "-DRECGEN_NO_COEFF_CRC"
STATE_BYTES = 4096  # upper bound on any filter state; the host build's sizeof is checked


@dataclass(frozen=True)
class Cost:
    """Cost of one routine on one core: per-sample instructions and estimated cycles."""

    instructions: float
    cycles: float


@dataclass(frozen=True)
class FilterCost:
    """One filter variant on one core at one optimisation level."""

    core: str
    opt: str
    step: Cost
    process: Cost
    text_bytes: int  # code plus coefficient table of the filter's object, without the CRC
    bit_exact: bool


#: The measured inputs: name -> what the tables call it (the first is the headline).
INPUTS = {
    "linear": "linear (output peak 90 % of its limit)",
    "clamped": "clamped (noise at 90 % of input full scale)",
}


def stimulus(impl: Implementation, n: int, kind: str = "linear") -> np.ndarray:
    """``n`` input words of the measured input ``kind`` (:data:`INPUTS`), in the C type.

    ``"linear"``: the first ``n`` samples of the error figures' input
    (:func:`~recgen.fixedpoint.plans.bench_input`, 12000 samples, its scale
    set over all of them); ``"clamped"``: the same seed's white noise over
    90 % of the input full scale.
    """
    if kind == "linear":
        return bench_input(impl, max(n, 12000), SEED)[:n]
    if kind != "clamped":
        raise ValueError(f"input kind {kind!r}: one of {sorted(INPUTS)}")
    rng = np.random.default_rng(SEED)
    return impl.to_word(0.9 * impl.input_full_scale * rng.uniform(-1.0, 1.0, n))


def write_filter(impl: Implementation, prefix: str, design_sha256: str, directory: Path) -> Path:
    """Render ``impl`` and the runtime into ``directory``; returns the ``.c`` path."""
    directory.mkdir(parents=True, exist_ok=True)
    files = {
        **runtime_files(),
        **render_filter(impl, prefix, recgen_version=__version__, design_sha256=design_sha256),
    }
    for name, text in files.items():
        (directory / name).write_text(text)
    return directory / f"{prefix}.c"


def _host_outputs(src: Path, prefix: str, variant: str, x: np.ndarray) -> np.ndarray:
    api = FilterApi(prefix, variant, f"{prefix}.h", f"{prefix}.c")
    built = compile_filters(src.parent, [api], src.parent / "host")
    f = built.filters[prefix]
    if f.state_size > STATE_BYTES:
        raise RuntimeError(f"{prefix}: state of {f.state_size} bytes > {STATE_BYTES}")
    return f.run(x)


def _step_all(m: Machine, prefix: str, core: Core, x: np.ndarray) -> tuple[np.ndarray, int, int]:
    """Outputs, instructions and cycles of ``_step`` called once per sample from a zero state."""
    state = m.alloc(STATE_BYTES)
    m.call(f"{prefix}_init", state)
    out, instr, cyc = [], 0, 0
    is_float = x.dtype == np.float32
    for v in x.tolist():
        if is_float and core.hard_float:
            y, trace = m.counted(f"{prefix}_step", state, float_arg=v, float_result=True)
        elif is_float:
            bits = int(np.float32(v).view(np.uint32))
            y, trace = m.counted(f"{prefix}_step", state, bits)
        else:
            y, trace = m.counted(f"{prefix}_step", state, int(v))
        out.append(y)
        instr += len(trace)
        cyc += estimate_cycles(m.firmware, trace)
    if is_float and core.hard_float:
        y_arr = np.array(out, dtype=np.float32)
    else:
        words = np.array([int(o) & 0xFFFF_FFFF for o in out], dtype=np.uint32)
        y_arr = words.view(np.float32) if is_float else words.view(np.int32).astype(x.dtype)
    return y_arr, instr, cyc


def _process(m: Machine, prefix: str, x: np.ndarray) -> tuple[np.ndarray, int, int]:
    """Outputs, instructions and cycles of one ``_process`` call over ``x`` from a zero state."""
    state = m.alloc(STATE_BYTES)
    m.call(f"{prefix}_init", state)
    px, py = m.put(x), m.alloc(x.nbytes)
    _, trace = m.counted(f"{prefix}_process", state, px, py, len(x))
    return m.get(py, x.dtype, len(x)), len(trace), estimate_cycles(m.firmware, trace)


def run_recgen(
    src: Path,
    prefix: str,
    x: np.ndarray,
    core: Core,
    work: Path,
    opt: str,
    extra: dict[str, np.ndarray] | None = None,
) -> tuple[FilterCost, dict[str, np.ndarray]]:
    """Cost of the filter in ``src`` on ``core`` at ``opt`` and the emulated outputs.

    ``extra`` ({name: input words}): more inputs run through ``_process`` from a
    zero state (not counted); their outputs come back under the same names.
    """
    flags = (opt, *STRICT_FLAGS)
    fw = build_firmware(
        [src], core, work, entry=[f"{prefix}_{f}" for f in ("init", "step", "process")],
        flags=flags, include_dirs=(src.parent,),
    )  # fmt: skip
    m = Machine(fw)
    short, long_ = BLOCKS
    y_short, i_short, c_short = _process(m, prefix, x[:short])
    y_long, i_long, c_long = _process(m, prefix, x[:long_])
    y_step, i_step, c_step = _step_all(m, prefix, core, x[:short])
    d = long_ - short
    cost = FilterCost(
        core=core.name,
        opt=opt,
        step=Cost(i_step / short, c_step / short),
        process=Cost((i_long - i_short) / d, (c_long - c_short) / d),
        # the filter itself: the CRC self-test (<prefix>_coeff_crc32) is left out of the count
        text_bytes=object_size(
            src, core, work / "obj", flags=(*flags, NO_CRC), include_dirs=(src.parent,)
        ),
        bit_exact=False,
    )
    ys = {"process": y_long, "process_short": y_short, "step": y_step}
    for name, xe in (extra or {}).items():
        ys[name] = _process(m, prefix, xe)[0]
    return cost, ys


def outputs_match(ys: dict[str, np.ndarray], ref: np.ndarray) -> bool:
    """``_process`` over both blocks and ``_step`` sample by sample give exactly ``ref``'s words.

    ``ref``: the expected output of the longer block (:data:`BLOCKS`) from a zero state.
    """
    n = BLOCKS[0]

    def same(a: np.ndarray, b: np.ndarray) -> bool:
        return np.array_equal(np.asarray(a, dtype=b.dtype).view(np.uint8), b.view(np.uint8))

    return (
        same(ys["process"], ref)
        and same(ys["process_short"], ref[:n])
        and same(ys["step"], ref[:n])
    )


def measure_filter(
    impl: Implementation,
    prefix: str,
    design_sha256: str,
    core: Core,
    work: Path,
    opt: str = "-O2",
    kind: str = "linear",
) -> FilterCost:
    """Emulated cost of one generated filter on input ``kind``, checked against the host build.

    ``bit_exact`` is True when ``_process`` over both blocks and ``_step``
    sample by sample give exactly the host build's words.
    """
    src = write_filter(impl, prefix, design_sha256, work / "src")
    x = stimulus(impl, BLOCKS[1], kind)
    cost, ys = run_recgen(src, prefix, x, core, work / f"{core.name}{opt}", opt)
    host = _host_outputs(src, prefix, impl.variant, x)
    return FilterCost(**{**cost.__dict__, "bit_exact": outputs_match(ys, host)})
