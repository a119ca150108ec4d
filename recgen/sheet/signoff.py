"""The technician's one-page summary and the sign-off block of the sheet.

Both are built from the finished sheet context (``glance``: the CRC-32 and
sample time of every coefficient table; ``vendor``: the drive parameter
sets of :mod:`recgen.sheet.vendor`), so they cannot disagree with the pages
behind them. The summary says what to enter where and which CRC to read
back; the sign-off block repeats the drive's identity and the firmware
CRCs, lists every filter parameter with an empty *as found* column and the
design value as *as left*, and ends with date, name and signature lines.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["technician_context"]


def _entries(s: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Flat (block, parameter, value, unit) rows of one filter in one family."""
    rows = [{"block": r["slot"], **p} for r in s["rows"] if r["fits"] for p in r["params"]]
    rows += [{"block": "", **p} for p in s["extra"]]
    return rows


def _entry_text(e: Mapping[str, Any]) -> str:
    """``p1658 = 45.35916 Hz``: the unit only where it is a physical one."""
    unit = f" {e['unit']}" if e["unit"] in ("Hz", "dB") else ""
    return f"{e['name']} = {e['value']}{unit}"


def technician_context(context: Mapping[str, Any]) -> dict[str, Any]:
    """``technician`` and ``signoff`` template data from the sheet context."""
    drive = context["drive"]
    crcs = [
        {
            "filter": g["filter"],
            "read_back": f"{g['filter']}_coeff_crc32()",
            "variant": g["variant"],
            "crc32": g["crc32"],
            "sample_time": g["sample_time"],
        }
        for g in context["glance"]
    ]
    prefixes = list(dict.fromkeys(c["filter"] for c in crcs))
    for f in context.get("filters", []):
        if f["prefix"] not in prefixes:
            prefixes.append(f["prefix"])
    filters = []
    for prefix in prefixes:
        families = []
        for fam in context["vendor"]:
            s = next((x for x in fam["sets"] if x["filter"] == prefix), None)
            if s is not None and s["expressible"]:
                entries = _entries(s)
                families.append(
                    {
                        "title": fam["title"],
                        "where": fam["where"],
                        "entries": entries,
                        "line": "; ".join(_entry_text(e) for e in entries),
                        "note": s["reason"],
                    }
                )
        filters.append(
            {
                "prefix": prefix,
                "families": families,
                "drive_block": bool(families),
            }
        )
    return {
        "drive": drive["name"],
        "status": drive["status"],
        "config_name": drive["config_name"],
        "config_sha256": drive["config_sha256"],
        "design_sha256": drive["design_sha256"],
        "recgen_version": drive["recgen_version"],
        "filters": filters,
        "crcs": crcs,
    }
