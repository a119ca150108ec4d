"""The number-format registry: one module per format, every other module asks here.

A :class:`NumberFormat` holds what a format is (C and numpy types, word or
mantissa bits, CRC code, runtime helpers, tolerances, how the sheet marks it);
:func:`format_of` looks one up, :data:`FORMATS` lists them in canonical order.
docs/extending.md says what a new format touches.
"""

from recgen.core.formats.model import Arithmetic, CmsisKernel, NumberFormat, RuntimeHelpers
from recgen.core.formats.registry import CMSIS_FORMATS, FORMATS, OWN_FORMATS, format_of, is_fixed

__all__ = [
    "Arithmetic",
    "CMSIS_FORMATS",
    "FORMATS",
    "OWN_FORMATS",
    "CmsisKernel",
    "NumberFormat",
    "RuntimeHelpers",
    "format_of",
    "is_fixed",
]
