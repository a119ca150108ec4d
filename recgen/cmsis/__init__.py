"""CMSIS-DSP output: recgen's filters as coefficients for CMSIS-DSP's own biquad kernels.

Variants ``cmsis_q31``, ``cmsis_q15``, ``cmsis_f32`` (opt-in: ``--variant``;
``all`` stays recgen's four), each an entry of :mod:`recgen.core.formats` that
names its kernel (:data:`KERNELS` is read from there). The narrow interface
the registry's ``cmsis`` family is served by:

- :func:`realise` (cascade -> :class:`CmsisFilter`: words, postShift, scales, proof),
- :func:`recgen.cmsis.arith.run` (the exact model of the kernel's words),
- :func:`emit_cmsis_variant` (Build -> the folder's files),
- :func:`error_figures` (the sheet's error beside recgen's own kernel).

docs/cmsis.md is the user's page.
"""

from recgen.cmsis.accuracy import error_figures
from recgen.cmsis.emit import cmsis_entry, cmsis_name, emit_cmsis_variant, render_cmsis
from recgen.cmsis.realise import KERNELS, CmsisFilter, realise

__all__ = [
    "KERNELS",
    "CmsisFilter",
    "realise",
    "cmsis_entry",
    "cmsis_name",
    "emit_cmsis_variant",
    "render_cmsis",
    "error_figures",
]
