"""``recgen check CONFIG DIR [--json]``: does the committed C still match the drive file?

For CI and pre-commit: regenerate in memory what ``recgen generate`` would
write for CONFIG (the variants and ``--test-vectors`` choice read from DIR's
manifests), compare with DIR and write nothing. Exit 0 identical, 1 drift
(files, changed lines, coefficients, old and new CRC-32), 2 bad input.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from recgen.core.errors import EXIT_DESIGN, EXIT_OK

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``check`` sub-parser."""
    p = subparsers.add_parser(
        "check",
        help="compare a committed firmware folder with what the drive file generates now (CI)",
        description="Regenerate in memory what 'recgen generate' writes for CONFIG (same "
        "variants and test-vector choice as DIR's manifests) and compare it with DIR. "
        "Exit 0 when identical, 1 on drift, 2 for bad input. Writes nothing.",
    )
    p.add_argument("config", metavar="CONFIG", help="drive file (.toml)")
    p.add_argument("directory", metavar="DIR", help="committed folder written by recgen generate")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    from recgen.io.progress import add_quiet_argument

    add_quiet_argument(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Compare; print the text or JSON report; 0 identical, 1 drift."""
    from recgen.commands.common import load_drive
    from recgen.io.progress import Progress
    from recgen.stages.drift import check_folder, committed_layout, to_text

    committed_layout(Path(args.directory))  # a bad DIR: exit 2 before any work
    progress = Progress(total=2, command="check", quiet=getattr(args, "quiet", False))
    with progress.stage("load and validate the drive"):
        drive = load_drive(args.config)
    with progress.stage("regenerate the C and compare it with the folder"):
        drift = check_folder(drive, args.directory)
    if args.json:
        from recgen.io.jsonout import print_json

        print_json(drift.to_dict())
    else:
        sys.stdout.write(to_text(drift))
    return EXIT_OK if drift.identical else EXIT_DESIGN
