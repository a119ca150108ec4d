"""Sheet context and CSV files of the vendor parameter sets (:mod:`recgen.vendor`).

One table per filter and drive family (what to enter in which block, or
why the family cannot hold the filter) and one ``vendor_<family>.csv`` per
family, from the continuous filters of the build.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from recgen.vendor import DIGITS, FAMILIES, family_csv, family_set, roundtrip

if TYPE_CHECKING:
    from recgen.sheet.assemble import FilterBuild

__all__ = ["vendor_context", "vendor_files"]


def _value(v: float) -> str:
    return f"{v:.{DIGITS}g}"


def vendor_context(filters: Sequence[FilterBuild]) -> list[dict[str, Any]]:
    """Per family: title, ranges and per filter the rows to enter."""
    out = []
    for fam in FAMILIES:
        sets = []
        for fb in filters:
            fs = family_set(fb.continuous, fam, fb.prefix)
            check = ""
            if fs.expressible:
                db, deg = roundtrip(fs, fb.continuous, discrete=fb.discrete)
                check = f"round trip of the printed values: {db:.2g} dB / {deg:.2g} deg"
            rows = [
                {
                    "section": r.section,
                    "slot": r.slot,
                    "fits": r.fits,
                    "reason": r.reason,
                    "params": [
                        {"name": p.name, "value": _value(p.value), "unit": p.unit} for p in r.params
                    ],
                }
                for r in fs.rows
            ]
            sets.append(
                {
                    "filter": fs.filter,
                    "expressible": fs.expressible,
                    "reason": fs.reason,
                    "check": check,
                    "rows": rows,
                    "extra": [
                        {"name": p.name, "value": _value(p.value), "unit": p.unit} for p in fs.extra
                    ],
                    "shannon_hz": _value(0.5 / fs.sample_time),
                }
            )
        ranges = [
            f"{k} {'(' if r.low_open else '['}{r.low:g}, {r.high:g}]"
            + (" (assumed)" if r.assumed else "")
            for k, r in fam.ranges.items()
        ]
        out.append(
            {
                "name": fam.name,
                "title": fam.title,
                "where": fam.where,
                "slots": ", ".join(fam.slots),
                "ranges": ranges,
                "sets": sets,
            }
        )
    return out


def vendor_files(filters: Sequence[FilterBuild]) -> dict[str, str]:
    """``vendor_<family>.csv`` for every family."""
    return {
        f"vendor_{fam.name}.csv": family_csv(
            [family_set(fb.continuous, fam, fb.prefix) for fb in filters]
        )
        for fam in FAMILIES
    }
