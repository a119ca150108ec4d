"""The drive file's optional ``[precision]`` section: the accuracy/cost dial per filter.

A fixed-point filter (q31, q15) can treat each section's rounding three ways
(:mod:`recgen.fixedpoint.plans`); recgen's default carries every residue on,
the most accurate and the dearest. This section lets the firmware engineer
trade: per filter, either an error budget (the cheapest plan whose predicted
RMS rounding error stays within it) or a cost budget (the most accurate plan
that needs at most that many Cortex-M4F instructions per sample), never both.
:func:`recgen.fixedpoint.dial.apply_budget` makes the choice; this module only
validates the keys (registered in :mod:`recgen.config` like ``[simulation]``).
"""

from __future__ import annotations

from typing import Annotated

from pydantic import ValidationInfo, field_validator
from pydantic_core import PydanticCustomError

from recgen.config.fields import N, _Section

__all__ = ["PrecisionSection", "ROLES_WITH_DIAL"]

#: Filters the dial applies to (the drive's two filter roles).
ROLES_WITH_DIAL = ("rec", "notch")


class PrecisionSection(_Section):
    """The ``[precision]`` section: one budget per filter, error or cost."""

    rec_error_lsb: Annotated[float | None, *N("RMS rounding error in output LSB, e.g. 1.0", gt=0.0)]
    rec_cost: Annotated[float | None, *N("Cortex-M4F instructions per sample, e.g. 120", gt=0.0)]
    notch_error_lsb: Annotated[
        float | None, *N("RMS rounding error in output LSB, e.g. 1.0", gt=0.0)
    ]
    notch_cost: Annotated[float | None, *N("Cortex-M4F instructions per sample, e.g. 60", gt=0.0)]

    @field_validator("rec_cost", "notch_cost", mode="after")
    @classmethod
    def _one_budget_per_filter(cls, value: float | None, info: ValidationInfo) -> float | None:
        role = (info.field_name or "").removesuffix("_cost")
        if value is not None and info.data.get(f"{role}_error_lsb") is not None:
            raise PydanticCustomError(
                "recgen",
                "{message}",
                {
                    "message": f"{role}_error_lsb is given too: keep one budget for the {role} "
                    "filter (an error budget or a cost budget)"
                },
            )
        return value
