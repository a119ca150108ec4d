"""``f32``: IEEE-754 single, DF2T per section, per unit in and out."""

from __future__ import annotations

from recgen.core.formats.helpers import df2t_helpers
from recgen.core.formats.model import NumberFormat

__all__ = ["F32"]

F32 = NumberFormat(
    name="f32",
    arithmetic="df2t",
    c_type="float",
    dtype="float32",
    coeff_c_type="float",
    table_dtype="<f4",
    word_bits=None,
    mantissa_bits=23,
    format_code=2,
    literal_suffix="f",
    vectors_per_line=6,
    vector_tolerance=2.0**-16,
    marker="s",
    float_hardware="single",
    runtime=df2t_helpers("f32", "float"),
    runtime_guard="RECGEN_NO_FLOAT",
    cmsis_baselines=("arm_biquad_cascade_df2T_f32",),
)
