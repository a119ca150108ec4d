"""The ``--json`` records of ``recgen generate`` and ``recgen build`` (schemas in docs/commands.md).

``recgen verify --json`` prints the verify report and ``recgen check
--json`` the drift report (:mod:`recgen.stages.drift`); these two complete the
set. Every record is one JSON object with sorted keys on stdout, and
``command`` names the command that wrote it.
"""

from __future__ import annotations

import hashlib
import json
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from recgen.core.names import MANIFEST

if TYPE_CHECKING:
    from recgen.core.drive import Drive

__all__ = ["print_json", "generate_record", "build_record"]


def print_json(record: Mapping[str, Any]) -> None:
    """One sorted, indented JSON object and a newline on stdout."""
    sys.stdout.write(json.dumps(record, indent=2, sort_keys=True) + "\n")


def generate_record(
    drive: Drive, variants: Iterable[str], path: Path, files: Mapping[str, str]
) -> dict[str, Any]:
    """What ``recgen generate`` wrote: folder, variants, CRC-32 per filter, sha256 per file."""
    filters: list[dict[str, Any]] = []
    manifests = {n: t for n, t in files.items() if n.endswith(MANIFEST)}
    for _name, text in sorted(manifests.items()):
        m = json.loads(text)
        for f in m["filters"]:
            filters.append(
                {
                    "name": f["name"],
                    "variant": m["variant"],
                    "crc32": f"0x{f['crc32']:08X}",
                    "sample_time_s": f["sample_time_s"],
                }
            )
    return {
        "command": "generate",
        "drive": drive.name,
        "directory": str(path),
        "variants": list(variants),
        "design_sha256": json.loads(next(iter(manifests.values())))["design_sha256"],
        "filters": filters,
        "files": {
            n: hashlib.sha256(t.encode("utf-8")).hexdigest() for n, t in sorted(files.items())
        },
    }


def build_record(record: Mapping[str, Any], path: Path) -> dict[str, Any]:
    """build.json's record plus where it went (``directory``, ``sheet``)."""
    return {**record, "directory": str(path), "sheet": str(path / "sheet.html")}
