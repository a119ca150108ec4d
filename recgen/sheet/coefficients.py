"""Filter coefficients as a field engineer enters and checks them.

Two views of each filter:

* the continuous sections in the form drives accept (SINAMICS current-setpoint
  "general second-order filter", ABB's resonance-frequency-elimination
  filter): numerator and denominator natural frequency in Hz and damping,
  unity DC gain, and plainly which section does not fit that form (negative
  gain, a zero at DC, a first-order leftover, a right-half-plane zero);
* the discrete coefficients per section, float and integer with Q format and
  shift, and the CRC-32 of each stored table, written as ``coefficients.csv``
  and ``coefficients.json`` so a commissioning-tool entry or a firmware image
  can be checked against them.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Sequence
from dataclasses import dataclass

__all__ = [
    "CoefficientEntry",
    "CoefficientTable",
    "coefficients_csv",
    "coefficients_json",
    "CSV_COLUMNS",
]


@dataclass(frozen=True)
class CoefficientEntry:
    """One stored coefficient: section, name, real value, integer (fixed point)."""

    section: str  # "s0", "s1", ... or "out" (output stage)
    name: str  # b0, b1, b2, a1, a2, or a shift / gain entry
    value: float  # the real value the integer stands for (quantised)
    designed: float  # the unquantised design value
    integer: int | None  # stored integer; None for float variants
    q_format: str  # e.g. "Q2.29" (integer bits . fraction bits) or "f64"
    frac_bits: int | None
    shift: int | None  # section output shift (fixed point)


@dataclass(frozen=True)
class CoefficientTable:
    """The stored coefficient table of one filter in one variant."""

    filter: str  # C prefix, e.g. lab_15hp_rec
    role: str  # rec | notch
    variant: str  # f64 | f32 | q31 | q15
    crc32: int  # as <PREFIX>_COEFF_CRC32
    sample_time: float  # s
    dc_gain: float
    entries: tuple[CoefficientEntry, ...]


#: Column order of ``coefficients.csv``.
CSV_COLUMNS = (
    "filter",
    "variant",
    "section",
    "name",
    "value",
    "designed",
    "integer",
    "q_format",
    "frac_bits",
    "shift",
    "table_crc32",
    "sample_time_s",
)


def _float(x: float) -> str:
    """Shortest text that round-trips the float (deterministic)."""
    return repr(float(x))


def coefficients_csv(tables: Sequence[CoefficientTable]) -> str:
    """``coefficients.csv``: one row per stored coefficient, CRC repeated per row."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for t in tables:
        for e in t.entries:
            w.writerow(
                [
                    t.filter,
                    t.variant,
                    e.section,
                    e.name,
                    _float(e.value),
                    _float(e.designed),
                    "" if e.integer is None else str(e.integer),
                    e.q_format,
                    "" if e.frac_bits is None else str(e.frac_bits),
                    "" if e.shift is None else str(e.shift),
                    f"0x{t.crc32:08X}",
                    _float(t.sample_time),
                ]
            )
    return buf.getvalue()


def coefficients_json(tables: Sequence[CoefficientTable], **header: object) -> str:
    """``coefficients.json``: per filter and variant, the CRC and the sections."""
    out = []
    for t in tables:
        sections: dict[str, list[dict[str, object]]] = {}
        for e in t.entries:
            sections.setdefault(e.section, []).append(
                {
                    "name": e.name,
                    "value": float(e.value),
                    "designed": float(e.designed),
                    "integer": e.integer,
                    "q_format": e.q_format,
                    "frac_bits": e.frac_bits,
                    "shift": e.shift,
                }
            )
        out.append(
            {
                "filter": t.filter,
                "role": t.role,
                "variant": t.variant,
                "crc32": f"0x{t.crc32:08X}",
                "crc32_int": t.crc32,
                "sample_time_s": float(t.sample_time),
                "dc_gain": float(t.dc_gain),
                "sections": [{"section": k, "coefficients": v} for k, v in sections.items()],
            }
        )
    doc = dict(header)
    doc["tables"] = out
    return json.dumps(doc, sort_keys=True, indent=2, allow_nan=False) + "\n"
