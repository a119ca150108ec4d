"""``recgen design [CONFIG] [--json] [-o design.json] [--compare] [--draws N] [--seed S]``.

Design and vet; ``--compare`` also designs the REC the other way
(``[rec] design`` continuous <-> discrete, :mod:`recgen.stages.compare`).

Prints the readable summary (or, with ``--json``, design.json on stdout);
``-o`` writes design.json atomically (temporary file beside it, then rename)
and only when the design passes its own checks. Exit status 0 when done, 1
when the design fails its own checks (the summary says why), 2 for bad input.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from recgen.commands.common import add_config_argument, load_drive
from recgen.core.errors import DesignError, InputError
from recgen.io.atomic import check_file_target, write_file
from recgen.io.progress import Progress, add_quiet_argument

if TYPE_CHECKING:
    from recgen.design import Design

__all__ = ["register", "run", "check_output", "write_atomically", "chart_options"]


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``design`` sub-command."""
    parser = subparsers.add_parser(
        "design",
        help="design the REC and notch filter and vet them on the speed loops",
        description="Design the REC (LQR/LTR) and the notch filter of a drive, vet them by "
        "successive loop closure (Pade model and exact delay) and sweep the REC's robustness.",
    )
    add_config_argument(parser)
    parser.add_argument(
        "--json", action="store_true", help="print design.json instead of the summary"
    )
    parser.add_argument(
        "-o",
        "--output",
        metavar="FILE",
        default=None,
        help="also write design.json to FILE (atomically; not written if the design fails)",
    )
    parser.add_argument(
        "--compare",
        action="store_true",
        help="also design the REC the other way ([rec] design continuous <-> discrete) and "
        "show both side by side (design.json: compare)",
    )
    add_quiet_argument(parser)
    _add_chart_arguments(parser)
    parser.set_defaults(func=run)


def _add_chart_arguments(parser: argparse.ArgumentParser) -> None:
    """The control chart's Monte Carlo options (recgen.design.control_chart).

    Each overrides the drive file's ``[chart]`` key of the same name; not
    given (None), the file's value or the default applies.
    """
    from recgen.core.chart_defaults import DEFAULT_DRAWS, DEFAULT_SEED, DEFAULT_VARIANCE

    parser.add_argument(
        "--draws",
        metavar="N",
        type=int,
        default=None,
        help="Monte Carlo draws of the control chart (overrides [chart] draws; default "
        f"{DEFAULT_DRAWS}, at least 3)",
    )
    parser.add_argument(
        "--seed",
        metavar="S",
        type=int,
        default=None,
        help="seed of the control chart's draws (overrides [chart] seed; default "
        f"{DEFAULT_SEED}; same seed, same file)",
    )
    parser.add_argument(
        "--variance",
        metavar="V",
        type=float,
        default=None,
        help="relative variance of each perturbed plant parameter (overrides [chart] "
        f"variance; default {DEFAULT_VARIANCE})",
    )
    parser.add_argument(
        "--measured",
        metavar="CSV",
        default=None,
        help="measured peaks to overlay on the control chart "
        "(columns compensation,speed_peak_db,torque_peak_db)",
    )


def chart_options(args: argparse.Namespace) -> dict[str, Any]:
    """``design_drive`` keyword arguments from the chart options (InputError when out of range)."""
    import math

    from recgen.core.chart_defaults import MAX_DRAWS, MAX_VARIANCE, MIN_DRAWS
    from recgen.design.control_chart import read_measured

    draws = getattr(args, "draws", None)
    out: dict[str, Any] = {}
    if draws is not None:
        if draws < MIN_DRAWS or draws > MAX_DRAWS:
            raise InputError(
                f"--draws {draws}: give a whole number from {MIN_DRAWS} to {MAX_DRAWS}"
            )
        out["draws"] = draws
    seed = getattr(args, "seed", None)
    if seed is not None:
        if seed < 0:
            raise InputError(f"--seed {seed}: give a non-negative whole number")
        out["seed"] = seed
    variance = getattr(args, "variance", None)
    if variance is not None:
        if not (math.isfinite(variance) and 0.0 < variance <= MAX_VARIANCE):
            raise InputError(
                f"--variance {variance:g}: give a relative variance above 0 and at most "
                f"{MAX_VARIANCE:g} "
                "(0.01 is the thesis' sigma of 10 %)"
            )
        out["variance"] = variance
    if getattr(args, "measured", None):
        out["measured"] = read_measured(args.measured)
    return out


#: Keys every design.json has; an existing -o FILE without them is the user's, not ours.
_DESIGN_KEYS = frozenset({"drive", "input_sha256", "rec", "notch", "failures"})


def _is_design_json(path: Path) -> bool:
    """Whether ``path`` holds a design.json written by recgen (safe to replace)."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    return isinstance(data, dict) and _DESIGN_KEYS <= data.keys()


def check_output(path: str | os.PathLike[str]) -> Path:
    """Refuse an output path that cannot be written, or a user's file, before any work."""
    return check_file_target(path, _is_design_json)


def write_atomically(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename."""
    return write_file(path, text, _is_design_json)


def _advised(design: Design, progress: Progress) -> Design:
    """``design`` with each failure's candidate fixes tried on the drive file (stages.advise)."""
    import dataclasses

    from recgen.stages.advise import advise

    progress.total += 1  # a stage only a failing design has
    with progress.stage("try the fixes of each failure on the drive file"):
        failures = advise(design.drive, design.failures)
    return dataclasses.replace(design, failures=failures)


def run(args: argparse.Namespace) -> int:
    """Design, print, optionally write; DesignError (exit 1) when a check fails."""
    from recgen.design import design_drive
    from recgen.design.report import format_design
    from recgen.pipeline import make_build

    stages = 3 if getattr(args, "compare", False) else 2
    progress = Progress(total=stages, command="design", quiet=getattr(args, "quiet", False))
    with progress.stage("load and validate the drive"):
        drive = load_drive(args.config)
    if args.output is not None:
        check_output(args.output)
    with progress.stage("design and vet (REC, notch, loops)"):
        # the pipeline's one build record: what runs is vetted with its own implementations
        try:
            # the chart's draws are sampled with the stored sections by make_build's vetting
            designed = design_drive(drive, chart_stability="sampled", **chart_options(args))
            build = make_build(drive, design=designed)
        except DesignError as exc:
            from recgen.stages.advise import advise_error

            raise advise_error(drive, exc) from None
        design = build.design
    assert design is not None  # make_build vets (the default): the design is there
    if getattr(args, "compare", False):
        import dataclasses

        from recgen.stages.compare import compare_designs

        with progress.stage("compare: the REC designed the other way, sampled"):
            design = dataclasses.replace(design, compare=compare_designs(build))
    if design.failures:
        design = _advised(design, progress)
    text = design.to_json()
    sys.stdout.write(text if args.json else format_design(design))
    sys.stdout.flush()
    if design.failures:
        reasons = "; ".join(design.failures)
        extra = f" ({args.output} not written)" if args.output else ""
        raise DesignError(f"the design fails its own checks{extra}: {reasons}")
    if args.output is not None:
        write_atomically(args.output, text)
    return 0
