"""``cmsis_f32``: coefficients for CMSIS-DSP's ``arm_biquad_cascade_df1_f32`` (recgen.cmsis)."""

from __future__ import annotations

from recgen.core.formats.model import CmsisKernel, NumberFormat

__all__ = ["CMSIS_F32"]

CMSIS_F32 = NumberFormat(
    name="cmsis_f32",
    arithmetic="cmsis",
    c_type="float32_t",
    dtype="float32",
    coeff_c_type="float32_t",
    table_dtype="<f4",
    word_bits=None,
    mantissa_bits=23,
    format_code=7,
    literal_suffix="f",
    float_hardware="single",
    counterpart="f32",
    cmsis=CmsisKernel(
        "arm_biquad_cascade_df1_f32",
        "arm_biquad_cascade_df1_init_f32",
        "arm_biquad_casd_df1_inst_f32",
        "float32_t",
        0,
        5,
    ),  # fmt: skip
)
