"""The cost-first plan on the emulated Cortex-M4F beside CMSIS-DSP (results_costfirst.md).

Per lab filter and variant: the cost-first plan (:mod:`recgen.fixedpoint.costfirst`)
built with recgen's strict flags at ``-O2``, its stage loops in assembly
(``__ARM_FEATURE_DSP``) and, as a second row, the same C with
``-DRECGEN_NO_STAGE_ASM`` (the portable C every other core runs); both are
checked word for word against the reference model on the linear-range input
and on a full-scale one (the last section saturates, the clamp acts). Beside
them CMSIS-DSP's kernel for the same job (q31: ``arm_biquad_cascade_df1_q31``,
q15: ``arm_biquad_cascade_df1_q15``), built from its sources with the same
flags, on the same sections and the same input. Errors are RMS against float64
``sosfilt`` of the design on :func:`~recgen.fixedpoint.plans.bench_input`.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from recgen.core.formats import OWN_FORMATS
from recgen.cortexm.cmsis import extract_sources
from recgen.cortexm.cmsis_measure import build_kernels, kernel_output, measure_kernel
from recgen.cortexm.cores import CORES
from recgen.cortexm.measure import BLOCKS, Cost, run_recgen, write_filter
from recgen.cortexm.table import BUILDS
from recgen.fixedpoint.plans import bench_input, measured_rms_lsb, rms_error
from recgen.fixedpoint.reference import simulate

if TYPE_CHECKING:
    from recgen.fixedpoint.formats import Implementation

__all__ = [
    "ACCURACY_KERNEL",
    "CMSIS_KERNEL",
    "FilterRow",
    "KernelRow",
    "full_scale_input",
    "measure_cmsis",
    "measure_cost_first",
]

#: The CMSIS-DSP kernel each fixed-point variant is compared with (its first cmsis_baselines).
CMSIS_KERNEL = {f.name: f.cmsis_baselines[0] for f in OWN_FORMATS if f.is_fixed}
#: Samples of the full-scale input that exercises saturation and clamp on the core.
OVERLOAD_SAMPLES = 401


@dataclass(frozen=True)
class FilterRow:
    """One cost-first filter on the emulated Cortex-M4F (strict -O2)."""

    filter: str
    variant: str
    build: str  # "stage loops" or "portable C"
    process: Cost
    step: Cost
    text_bytes: int
    matches_reference: bool  # both inputs, _process over two lengths and _step
    rms_lsb: float


@dataclass(frozen=True)
class KernelRow:
    """The CMSIS-DSP kernel on the same sections."""

    filter: str
    kernel: str
    process: Cost
    step: Cost
    rms_lsb: float
    accuracy_rms_lsb: float | None  # q31: arm_biquad_cas_df1_32x64_q31's error


def full_scale_input(impl: Implementation, n: int = OVERLOAD_SAMPLES) -> np.ndarray:
    """Fixed-seed white noise over the whole input range: the REC clamps most samples."""
    rng = np.random.default_rng(20011)
    return impl.to_word(impl.input_full_scale * rng.uniform(-1.0, 1.0, n))


def measure_cost_first(impl: Implementation, prefix: str, sha: str, asm: bool = True) -> FilterRow:
    """Emulated cost of cost-first ``impl`` and its agreement with the reference model."""
    x = bench_input(impl)
    big = full_scale_input(impl)
    with tempfile.TemporaryDirectory(prefix="recgen-costfirst-") as tmp:
        src = write_filter(impl, prefix, sha, Path(tmp) / "src")
        if not asm:  # the same file, the assembly switched off
            wrap = src.parent / f"{prefix}_portable.c"
            wrap.write_text(f'#define RECGEN_NO_STAGE_ASM 1\n#include "{prefix}.c"\n')
            src = wrap
        cost, ys = run_recgen(
            src, prefix, x[: BLOCKS[1]], CORES["cortex-m4f"], Path(tmp) / "m4f", "-O2",
            extra={"full": big},
        )  # fmt: skip
    ref = simulate(impl, x[: BLOCKS[1]])
    same = (
        np.array_equal(ys["process"], ref)
        and np.array_equal(ys["process_short"], ref[: BLOCKS[0]])
        and np.array_equal(ys["step"], ref[: BLOCKS[0]])
        and np.array_equal(ys["full"], simulate(impl, big))
    )
    return FilterRow(
        prefix, impl.variant, "stage loops" if asm else "portable C",
        cost.process, cost.step, cost.text_bytes, bool(same), measured_rms_lsb(impl),
    )  # fmt: skip


#: The kernel whose error a q31 cost-first filter must not exceed (issue 25).
ACCURACY_KERNEL = "arm_biquad_cas_df1_32x64_q31"


def measure_cmsis(
    items: list[tuple[Implementation, str]], sdist: Path
) -> dict[tuple[str, str], KernelRow]:
    """CMSIS-DSP's kernels on each ``(impl, prefix)``'s sections: emulated cost and error.

    {(prefix, variant): row of the variant's :data:`CMSIS_KERNEL`}; q31 rows also
    carry the error of :data:`ACCURACY_KERNEL` (``accuracy_rms_lsb``).
    """
    out = {}
    with tempfile.TemporaryDirectory(prefix="recgen-cmsis-") as tmp:
        root = extract_sources(sdist, Path(tmp))
        fw = build_kernels(root, CORES["cortex-m4f"], Path(tmp) / "b", BUILDS["strict -O2"])
        for impl, prefix in items:
            name = CMSIS_KERNEL[impl.variant]
            x = bench_input(impl)
            kc = measure_kernel(fw, name, impl, x[: BLOCKS[1]])

            def err(kernel: str, impl: Implementation = impl, x: np.ndarray = x) -> float:
                return rms_error(impl, x, kernel_output(fw, kernel, impl, x)) / impl.lsb_pu

            baselines = impl.number_format.cmsis_baselines
            acc = err(ACCURACY_KERNEL) if ACCURACY_KERNEL in baselines else None
            out[(prefix, impl.variant)] = KernelRow(
                prefix, name, kc.process, kc.step, err(name), acc
            )
    return out
