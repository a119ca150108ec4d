"""``recgen verify DIR [--json] [--core CORE]``: compile generated C, run every check.

Exit 0 iff all pass. ``--core`` also runs every filter on an emulated
Cortex-M core (:mod:`recgen.cortexm.oncore`): bit-exact against the reference
model there, with its instructions and cycles per sample.
"""

from __future__ import annotations

import argparse
import sys

from recgen.core.errors import EXIT_DESIGN, EXIT_OK, InputError
from recgen.io.progress import Progress, add_quiet_argument

__all__ = ["register", "run", "MAX_SAMPLES", "add_core_argument", "core_option"]

#: Most samples per stimulus kind (10x the default; more would take minutes and GBs).
MAX_SAMPLES = 1_000_000


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``verify`` sub-parser."""
    p = subparsers.add_parser(
        "verify",
        help="compile generated filters with gcc and clang and check them against the reference",
        description="Compile the C in DIR (a variant folder written by 'recgen generate', or "
        "its parent holding several) under strict flags, check it bit for bit against the "
        "integer model and against the float64 design, and print a report. Exit 0 only "
        "when every check passes.",
    )
    p.add_argument("directory", metavar="DIR", help="folder written by recgen generate")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument(
        "--cc",
        action="append",
        choices=("gcc", "clang"),
        help="compiler to use (repeatable; default: gcc and clang, those installed)",
    )
    p.add_argument(
        "--samples",
        type=int,
        default=None,
        help="samples per stimulus kind (default 100000)",
    )
    add_core_argument(p)
    add_quiet_argument(p)
    p.set_defaults(func=run)


def add_core_argument(p: argparse.ArgumentParser) -> None:
    """``--core CORE`` (repeatable): also run the filters on an emulated Cortex-M core."""
    from recgen.cortexm.cores import CORES

    p.add_argument(
        "--core",
        action="append",
        choices=tuple(CORES),
        metavar="CORE",
        help="also cross-compile every filter for this Cortex-M core and run it in the "
        "emulator: bit-exact against the reference model, instructions and cycles per "
        f"sample; CORE is {', '.join(CORES)} (repeatable; needs arm-none-eabi-gcc and unicorn)",
    )


def core_option(args: argparse.Namespace) -> tuple[str, ...]:
    """The ``--core`` names given (each once), their tools checked: exit 2 before any work."""
    cores = tuple(dict.fromkeys(getattr(args, "core", None) or ()))
    if cores:
        from recgen.cortexm.oncore import require_tools

        require_tools(cores)
    return cores


def run(args: argparse.Namespace) -> int:
    """Verify ``args.directory``; print the text or JSON report."""
    from recgen.stages import verify_folder

    samples = args.samples
    if samples is not None and samples < 1000:
        raise InputError(f"--samples {samples} is too few: give at least 1000")
    if samples is not None and samples > MAX_SAMPLES:
        raise InputError(f"--samples {samples} is too many: give at most {MAX_SAMPLES}")
    cores = core_option(args)
    quiet = getattr(args, "quiet", False)
    report = verify_folder(
        args.directory,
        compilers=tuple(dict.fromkeys(args.cc)) if args.cc else ("gcc", "clang"),
        samples=samples,
        every_compiler=bool(args.cc),
        cores=cores,
        progress=Progress(total=1 + bool(cores), command="verify", quiet=quiet),
    )
    sys.stdout.write(report.to_json() if args.json else report.to_text())
    for msg in report.failures:
        print(f"recgen verify: FAILED: {msg}", file=sys.stderr)
    return EXIT_OK if report.passed else EXIT_DESIGN
