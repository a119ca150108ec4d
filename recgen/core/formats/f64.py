"""``f64``: IEEE-754 double, DF2T per section, per unit in and out."""

from __future__ import annotations

from recgen.core.formats.helpers import df2t_helpers
from recgen.core.formats.model import NumberFormat

__all__ = ["F64"]

F64 = NumberFormat(
    name="f64",
    arithmetic="df2t",
    c_type="double",
    dtype="float64",
    coeff_c_type="double",
    table_dtype="<f8",
    word_bits=None,
    mantissa_bits=52,
    format_code=1,
    vectors_per_line=4,
    vector_tolerance=2.0**-40,
    settle_tolerance=1e-13,
    marker="o",
    float_hardware="double",
    runtime=df2t_helpers("f64", "double"),
    runtime_guard="RECGEN_NO_DOUBLE",
)
