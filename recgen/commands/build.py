"""``recgen build [CONFIG] [-o DIR] [--variant V ...] [--compare]``: drive file to C and sheet.

One command for the whole pipeline (:func:`recgen.stages.run_build`): load, design
and vet, discretise and quantise, emit every variant, compile and verify it,
write the coefficient sheet. The output folder (default ``out/<drive>/``)
holds one sub-folder of C per variant, ``design.json``, ``verify.json``,
``coefficients.csv``, ``coefficients.json``, ``sheet.html``, ``sheet.md`` and
``build.json`` (what was built, with the sha256 of every file), and ``fmu/``
with the FMI 2.0 and 3.0 source FMUs of every filter and of the closed-loop
drive; it is written atomically, after everything has been computed.

With ``[sweep] build_draws`` the build also runs that many Monte Carlo draws
(:mod:`recgen.sweep.in_build`: ``sweep.json``, ``sweep_draws.csv``). Several
drive files, or a folder of them, are a fleet (:mod:`recgen.commands.fleet`);
:func:`build_drive` loads the drive and hands it to :func:`recgen.stages.run_build`,
which runs every stage, the same for both;
this module parses the arguments and prints.

Exit status: 0 designed and verified; 1 a design or verification check
failed (the folder and the sheet are still written and say what failed);
2 bad input (nothing written). A line per stage with its time goes to
stderr, and a simple progress bar while a stage runs longer than a second
when stderr is a terminal.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from recgen.commands.common import load_drive
from recgen.commands.verify import add_core_argument, core_option
from recgen.core.errors import EXIT_DESIGN, EXIT_OK
from recgen.io.atomic import check_target
from recgen.io.progress import Progress, add_quiet_argument

if TYPE_CHECKING:
    from recgen.stages import BuiltDrive

__all__ = ["register", "run", "build_drive", "build_for_fleet"]


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``build`` sub-parser."""
    p = subparsers.add_parser(
        "build",
        help="design, vet, generate, verify and write the coefficient sheet in one go",
        description="Design and vet the drive's REC and notch, emit C for every variant, "
        "compile and verify it, and write design.json, verify.json, coefficients.csv/.json, "
        "sheet.html and sheet.md. Without CONFIG the bundled lab drive is built.",
    )
    p.add_argument(
        "config",
        nargs="*",
        metavar="CONFIG",
        help="drive file (.toml); default: the bundled example examples/lab_15hp.toml. "
        "Several files, or a folder of them, are a fleet: each drive is built into "
        "-o DIR/<drive>/, in parallel, with one summary table (fleet.json, fleet.csv)",
    )
    p.add_argument(
        "-o",
        "--output",
        metavar="DIR",
        default=None,
        help="output folder (default: out/<drive>/; a fleet: out/fleet/)",
    )
    p.add_argument(
        "-j",
        "--jobs",
        type=int,
        default=None,
        metavar="N",
        help="a fleet: drives built at once, each in its own process (default: the cores)",
    )
    p.add_argument(
        "--variant",
        action="append",
        metavar="V",
        help="f64, f32, q31, q15 or all (repeatable; default: all four); add cmsis_q31, "
        "cmsis_q15, cmsis_f32 or cmsis for CMSIS-DSP coefficient folders (docs/cmsis.md)",
    )
    p.add_argument(
        "--compare",
        action="store_true",
        help="also design the REC the other way ([rec] design continuous <-> discrete) and "
        'compare both on the sheet (always done for design = "discrete")',
    )
    add_core_argument(p)
    add_quiet_argument(p)
    p.add_argument("--json", action="store_true", help="print build.json (and where) as JSON")
    p.set_defaults(func=run)


def _say_outcome(
    args: argparse.Namespace,
    record: dict[str, Any],
    path: Path,
    n_files: int,
    warnings: tuple[str, ...],
) -> int:
    """Print where the build went (or build.json as JSON); the exit status."""
    failures = record["failures"]
    status = EXIT_OK if not failures else EXIT_DESIGN
    if args.json:
        from recgen.io.jsonout import build_record, print_json

        print_json(build_record(record, path))
        return status
    verdict = "PASS" if not failures else "FAIL"
    print(f"recgen build: {verdict}: drive {record['drive']}, {n_files} files in {path}")
    print(f"  sheet: {path / 'sheet.html'}")
    advice = {a["failure"]: a for a in record.get("advice", [])}
    for f in failures:
        print(f"recgen build: FAILED: {f}", file=sys.stderr)
        for fix in advice.get(f, {}).get("fixes", []):
            fig = advice[f]["figure"]
            print(
                f"recgen build:   fix: set {fix['field']} = {json.dumps(fix['value'])}: "
                f"{fig['name']} {fig['value']:.3g} -> {fix['figure_after']:.3g}"
                + (" (passes)" if fix["meets_limit"] else "")
                + (f"; but then {fix['side_effects'][0]}" if fix.get("side_effects") else ""),
                file=sys.stderr,
            )
    for w in warnings:
        print(f"recgen build: warning: {w}", file=sys.stderr)
    return status


def run(args: argparse.Namespace) -> int:
    """Build everything, write the folder, print where; exit 0, 1 (a check failed) or 2.

    Several drive files (or a folder of them) are a fleet: :mod:`recgen.commands.fleet`.
    """
    configs = args.config if isinstance(args.config, list) else [args.config]
    configs = [c for c in configs if c is not None]
    if len(configs) > 1 or (configs and Path(configs[0]).is_dir()):
        from recgen.commands.fleet import run_fleet

        return run_fleet(args, configs, build_for_fleet)
    from recgen.pipeline import parse_variants, require_own_variant
    from recgen.verify.build import usable_compilers

    variants = require_own_variant(parse_variants(args.variant or ["all"], cmsis=True))
    usable_compilers(("gcc", "clang"))  # no compiler: exit 2 now, not a FAIL sheet later
    cores = core_option(args)
    if args.output is not None:
        check_target(Path(args.output))  # a folder recgen did not write: refused before any work
    built = build_drive(
        configs[0] if configs else None,
        args.output,
        variants=variants,
        cores=cores,
        compare=getattr(args, "compare", False),
        quiet=getattr(args, "quiet", False),
    )
    return _say_outcome(args, built.record, built.path, len(built.files), built.warnings)


def build_for_fleet(
    config: str, output: str, variants: tuple[str, ...], cores: tuple[str, ...], compare: bool
) -> dict[str, Any]:
    """A fleet's worker: build one drive quietly; its summary row (an error is a row too)."""
    from recgen.commands.fleet import fleet_row
    from recgen.core.errors import RecgenError

    try:
        built = build_drive(
            config, output, variants=variants, cores=cores, compare=compare, quiet=True
        )
    except RecgenError as exc:
        return {"verdict": "ERROR", "failures": [f"{type(exc).__name__}: {exc}"]}
    return fleet_row(built.record, built.files)


def build_drive(
    config: str | None,
    output: str | None,
    *,
    variants: tuple[str, ...],
    cores: tuple[str, ...] = (),
    compare: bool = False,
    quiet: bool = False,
) -> BuiltDrive:
    """One drive's whole build into ``output`` (None: ``out/<drive>/``), written atomically.

    ``config`` None builds the bundled lab drive. Bad input raises InputError
    before anything is written; a failed check is in the record, not raised.
    """
    from recgen.stages import run_build

    progress = Progress(total=8, quiet=quiet)
    with progress.stage("load and validate the drive"):
        drive = load_drive(config)
    return run_build(
        drive,
        output,
        variants=variants,
        cores=cores,
        compare=compare,
        bundled=config is None,
        progress=progress,
    )
