"""``recgen generate CONFIG --variant V [-o DIR]``: emit the C of every filter, atomically."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from recgen.commands.common import add_config_argument, load_drive
from recgen.core.errors import EXIT_OK
from recgen.io.progress import Progress, add_quiet_argument

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``generate`` sub-parser."""
    p = subparsers.add_parser(
        "generate",
        help="emit the REC and notch as C (f64, f32, q31, q15) with a manifest",
        description="Design, discretise and quantise the drive's REC and notch and write "
        "<drive>_rec.{h,c}, <drive>_notch.{h,c}, the C runtime header and manifest.json. "
        "With several variants each gets its own sub-folder. An existing output folder "
        "written by recgen is replaced atomically; on failure nothing is written.",
    )
    add_config_argument(p)
    p.add_argument(
        "--variant",
        action="append",
        metavar="V",
        help="f64, f32, q31, q15 or all; cmsis_q31, cmsis_q15, cmsis_f32 or cmsis for "
        "CMSIS-DSP's kernels (docs/cmsis.md) (repeatable; required)",
    )
    p.add_argument(
        "-o",
        "--output",
        metavar="DIR",
        default=None,
        help="output folder (default: out/<drive>/)",
    )
    p.add_argument(
        "--test-vectors",
        action="store_true",
        help="also write test_vectors.c, a golden-vector C test of every filter (for CMake)",
    )
    p.add_argument("--json", action="store_true", help="print what was written as JSON")
    add_quiet_argument(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Generate and write the files; print what was written."""
    from recgen.io.atomic import check_target, write_tree
    from recgen.pipeline import default_output_dir, emit_files, make_build, parse_variants

    variants = parse_variants(args.variant, cmsis=True)
    progress = Progress(total=3, command="generate", quiet=getattr(args, "quiet", False))
    with progress.stage("load and validate the drive"):
        drive = load_drive(args.config)
    target = Path(args.output) if args.output is not None else default_output_dir(drive)
    check_target(target)  # a bad -o DIR fails now, not after the work
    with progress.stage(f"design and emit C ({', '.join(variants)})"):
        # the filters only, not the loop vetting: see docs/commands.md (recgen build vets)
        build = make_build(drive, variants, vet=False)
        files = emit_files(build, test_vectors=args.test_vectors)
    with progress.stage("write the output folder"):
        path = write_tree(target, files)
    for w in build.warnings:  # e.g. a [precision] budget no plan meets
        print(f"recgen generate: warning: {w}", file=sys.stderr)
    if args.json:
        from recgen.io.jsonout import generate_record, print_json

        print_json(generate_record(drive, variants, path, files))
        return EXIT_OK
    print(
        f"recgen generate: wrote {len(files)} files ({', '.join(variants)}) for drive "
        f"{drive.name} to {path}"
    )
    for name in sorted(files):  # every file written, so the count and the list agree
        print(f"  {name}")
    return EXIT_OK
