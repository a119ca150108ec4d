"""The runtime helpers recgen's formats name by one pattern (``recgen_df2t_f32_step``...)."""

from __future__ import annotations

from recgen.core.formats.model import RuntimeHelpers

__all__ = ["df1_helpers", "df2t_helpers"]


def df2t_helpers(suffix: str, c_type: str) -> RuntimeHelpers:
    """The DF2T helpers of ``recgen_runtime.h``'s block for one float type."""
    return RuntimeHelpers(
        state=f"recgen_df2t_{suffix}_t",
        work=c_type,
        section=f"recgen_df2t_{suffix}_step",
        steady=f"recgen_df2t_{suffix}_steady",
        reset=f"recgen_df2t_{suffix}_reset",
        input=f"recgen_in_{suffix}",
        output=f"recgen_out_{suffix}",
        clamp=f"recgen_clamp_{suffix}",
    )


def df1_helpers(suffix: str) -> RuntimeHelpers:
    """The integer DF1 helpers (one int32 kernel for every word width)."""
    return RuntimeHelpers(
        state="recgen_df1_i32_t",
        work="int32_t",
        section="recgen_df1_i32_step",
        steady="recgen_df1_i32_steady",
        reset="recgen_df1_i32_reset",
        input=f"recgen_in_{suffix}",
        output=f"recgen_out_{suffix}",
        clamp=f"recgen_clamp_{suffix}",
        output_residue=f"recgen_out_res_{suffix}",
    )
