"""What a CMSIS variant costs in accuracy, beside recgen's own kernel of the same width.

Both on the input of :func:`recgen.fixedpoint.plans.bench_input` (fixed-seed
white noise, the float64 output at 90 % of its limit; the input of
benchmarks/bench_cmsis.py) and against the same float64 design, in recgen's
output LSB (its variant's ``lsb_pu``), so the two figures compare directly.
CMSIS's output is its model's words (:mod:`recgen.cmsis.arith`) read at the
variant's ``output_scale``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from scipy import signal

from recgen.cmsis import arith
from recgen.cmsis.realise import CmsisFilter
from recgen.fixedpoint.plans import bench_input
from recgen.fixedpoint.reference import simulate

if TYPE_CHECKING:
    from recgen.fixedpoint.formats import Implementation

__all__ = ["ErrorFigures", "error_figures", "cmsis_output_pu"]

#: Samples of the comparison (the benchmark's length).
SAMPLES = 12000


@dataclass(frozen=True)
class ErrorFigures:
    """RMS and largest error (recgen output LSB) of the CMSIS variant and of recgen's own."""

    cmsis_rms_lsb: float
    cmsis_max_lsb: float
    recgen_rms_lsb: float
    recgen_max_lsb: float


def cmsis_output_pu(cf: CmsisFilter, x_words: np.ndarray) -> NDArray[np.float64]:
    """The CMSIS kernel's output on input words ``x_words`` (recgen's input format), in pu."""
    y = arith.run(cf.kernel.function, np.asarray(cf.coefficients), cf.post_shift, x_words)
    if cf.kernel.bits == 0:
        return y.astype(np.float64) * cf.output_scale
    return y.astype(np.float64) / 2.0 ** (cf.kernel.bits - 1) * cf.output_scale


def error_figures(cf: CmsisFilter, impl: Implementation, n: int = SAMPLES) -> ErrorFigures:
    """Errors of ``cf`` and of recgen's ``impl`` (the variant of the same width) on one input.

    The CMSIS kernel takes recgen's input words unchanged: its ``input_scale``
    is recgen's input full scale (fixed point), or pu (float32).
    """
    x = bench_input(impl, n)
    ref = signal.sosfilt(impl.design_sos(), impl.input_from_word(x))
    lsb = impl.lsb_pu
    e_cmsis = (cmsis_output_pu(cf, x) - ref) / lsb
    e_recgen = (impl.from_word(simulate(impl, x)) - ref) / lsb
    return ErrorFigures(
        cmsis_rms_lsb=float(np.sqrt(np.mean(e_cmsis**2))),
        cmsis_max_lsb=float(np.max(np.abs(e_cmsis))),
        recgen_rms_lsb=float(np.sqrt(np.mean(e_recgen**2))),
        recgen_max_lsb=float(np.max(np.abs(e_recgen))),
    )
