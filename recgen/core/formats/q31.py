"""``q31``: int32 words, recgen's integer DF1 kernel (int64 accumulator, round half up)."""

from __future__ import annotations

from recgen.core.formats.helpers import df1_helpers
from recgen.core.formats.model import NumberFormat

__all__ = ["Q31"]

Q31 = NumberFormat(
    name="q31",
    arithmetic="df1",
    c_type="int32_t",
    dtype="int32",
    coeff_c_type="int32_t",
    table_dtype="<i4",
    word_bits=32,
    mantissa_bits=None,
    format_code=3,
    vectors_per_line=8,
    marker="^",
    runtime=df1_helpers("q31"),
    cmsis_baselines=("arm_biquad_cascade_df1_q31", "arm_biquad_cas_df1_32x64_q31"),
)
