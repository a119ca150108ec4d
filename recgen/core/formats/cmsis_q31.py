"""``cmsis_q31``: coefficients for CMSIS-DSP's ``arm_biquad_cascade_df1_q31`` (recgen.cmsis)."""

from __future__ import annotations

from recgen.core.formats.model import CmsisKernel, NumberFormat

__all__ = ["CMSIS_Q31"]

CMSIS_Q31 = NumberFormat(
    name="cmsis_q31",
    arithmetic="cmsis",
    c_type="q31_t",
    dtype="int32",
    coeff_c_type="q31_t",
    table_dtype="<i4",
    word_bits=32,
    mantissa_bits=None,
    format_code=5,
    counterpart="q31",
    cmsis=CmsisKernel(
        "arm_biquad_cascade_df1_q31",
        "arm_biquad_cascade_df1_init_q31",
        "arm_biquad_casd_df1_inst_q31",
        "q31_t",
        32,
        5,
    ),  # fmt: skip
)
