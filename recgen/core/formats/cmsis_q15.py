"""``cmsis_q15``: coefficients for CMSIS-DSP's ``arm_biquad_cascade_df1_q15`` (recgen.cmsis).

CMSIS's q15 layout pads each stage to six words (``b0 0 b1 b2 a1 a2``).
"""

from __future__ import annotations

from recgen.core.formats.model import CmsisKernel, NumberFormat

__all__ = ["CMSIS_Q15"]

CMSIS_Q15 = NumberFormat(
    name="cmsis_q15",
    arithmetic="cmsis",
    c_type="q15_t",
    dtype="int16",
    coeff_c_type="q15_t",
    table_dtype="<i4",
    word_bits=16,
    mantissa_bits=None,
    format_code=6,
    counterpart="q15",
    cmsis=CmsisKernel(
        "arm_biquad_cascade_df1_q15",
        "arm_biquad_cascade_df1_init_q15",
        "arm_biquad_casd_df1_inst_q15",
        "q15_t",
        16,
        6,
    ),  # fmt: skip
)
