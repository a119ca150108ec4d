"""``q15``: int16 words in and out, the same int32 DF1 kernel inside (``x32 = x16 * 65536``).

Its only 16-bit rounding is the output stage's, so the frequency response is
checked with the wider :data:`response_tolerance` of a 16-bit output.
"""

from __future__ import annotations

from recgen.core.formats.helpers import df1_helpers
from recgen.core.formats.model import NumberFormat

__all__ = ["Q15"]

Q15 = NumberFormat(
    name="q15",
    arithmetic="df1",
    c_type="int16_t",
    dtype="int16",
    coeff_c_type="int32_t",
    table_dtype="<i4",
    word_bits=16,
    mantissa_bits=None,
    format_code=4,
    vectors_per_line=12,
    response_tolerance=(0.5, 3.0),
    marker="v",
    runtime=df1_helpers("q15"),
    cmsis_baselines=("arm_biquad_cascade_df1_q15",),
)
