"""The ordered registry: every number format once, looked up by name.

A new format is one module beside these and one line in :data:`FORMATS`
(docs/extending.md has the checklist).
"""

from __future__ import annotations

from recgen.core.errors import InputError
from recgen.core.formats.cmsis_f32 import CMSIS_F32
from recgen.core.formats.cmsis_q15 import CMSIS_Q15
from recgen.core.formats.cmsis_q31 import CMSIS_Q31
from recgen.core.formats.f32 import F32
from recgen.core.formats.f64 import F64
from recgen.core.formats.model import NumberFormat
from recgen.core.formats.q15 import Q15
from recgen.core.formats.q31 import Q31

__all__ = ["FORMATS", "OWN_FORMATS", "CMSIS_FORMATS", "format_of", "is_fixed"]

#: Every format in canonical order: recgen's own, then CMSIS-DSP's.
FORMATS: tuple[NumberFormat, ...] = (F64, F32, Q31, Q15, CMSIS_Q31, CMSIS_Q15, CMSIS_F32)
#: recgen's own kernels (``--variant all``), in canonical order.
OWN_FORMATS = tuple(f for f in FORMATS if not f.is_cmsis)
#: Coefficients for CMSIS-DSP's kernels (opt-in), in canonical order.
CMSIS_FORMATS = tuple(f for f in FORMATS if f.is_cmsis)

_BY_NAME = {f.name: f for f in FORMATS}
if len(_BY_NAME) != len(FORMATS) or len({f.format_code for f in FORMATS}) != len(FORMATS):
    raise AssertionError("number formats need distinct names and CRC format codes")


def format_of(name: str) -> NumberFormat:
    """The registered format called ``name``; InputError naming the known ones otherwise."""
    try:
        return _BY_NAME[name]
    except KeyError:
        known = ", ".join(_BY_NAME)
        raise InputError(f"number format {name!r} is unknown: expected one of {known}") from None


def is_fixed(name: str) -> bool:
    """Whether the format called ``name`` has integer interface words (False if unknown)."""
    fmt = _BY_NAME.get(name)
    return fmt is not None and fmt.is_fixed
