"""The sheet's CMSIS-DSP section: each CMSIS variant's error beside recgen's own kernel.

Only when a CMSIS variant was asked for (``--variant cmsis_q31`` ...): the
rows come from :func:`recgen.cmsis.error_figures` on the same input and in the
same output LSB, so the engineer sees what choosing CMSIS-DSP's kernel costs.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from recgen.cmsis import realise
from recgen.cmsis.accuracy import error_figures
from recgen.core.errors import DesignError
from recgen.core.formats import format_of

if TYPE_CHECKING:
    from recgen.core.record import Build

__all__ = ["cmsis_rows"]


def _g(x: float) -> str:
    return f"{x:.3g}"


def cmsis_rows(build: Build, variants: tuple[str, ...]) -> tuple[dict[str, str], ...]:
    """One row per filter and CMSIS variant (a variant without a proof says why)."""
    rows = []
    for fr in build.filters:
        for v in variants:
            own = format_of(v).counterpart  # recgen's own variant of the same word width
            base = {"filter": fr.prefix, "variant": v, "own": own}
            try:
                cf = realise(fr.cascade, v, fr.prefix)
            except DesignError as exc:
                rows.append({**base, "kernel": "", "problem": str(exc)})
                continue
            impl = fr.implementations.get(own)
            e = error_figures(cf, impl) if impl is not None else None
            head = cf.headroom_bits
            rows.append(
                {
                    **base,
                    "kernel": cf.kernel.function,
                    "problem": "",
                    "post_shift": str(cf.post_shift) if cf.kernel.bits else "-",
                    "output_scale": f"{cf.output_scale:g} pu"
                    + (f" (2^{cf.output_shift} x full scale)" if cf.output_shift else ""),
                    "headroom": "float32" if head is None else f"{head:.3g} bits",
                    "cmsis_rms": _g(e.cmsis_rms_lsb) if e else "-",
                    "cmsis_max": _g(e.cmsis_max_lsb) if e else "-",
                    "own_rms": _g(e.recgen_rms_lsb) if e else "-",
                    "own_max": _g(e.recgen_max_lsb) if e else "-",
                    "ratio": _g(e.cmsis_rms_lsb / e.recgen_rms_lsb)
                    if e and e.recgen_rms_lsb
                    else "-",
                }
            )
    return tuple(rows)
