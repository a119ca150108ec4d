"""``recgen simulate [CONFIG] [--scenario NAME ...] [--compensation off|notch|rec ...]
[--variant V] [--ideal] [-o DIR] [--json]``: closed-loop time simulation (recgen.simulate)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from recgen.commands.common import add_config_argument, load_drive
from recgen.core.errors import EXIT_OK, InputError
from recgen.core.names import MANIFEST

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``simulate`` sub-parser."""
    p = subparsers.add_parser(
        "simulate",
        help="time simulation of the drive with the compiled generated filter in the loop",
        description="Simulate scenarios (load_step, speed_step, ramp, backlash_step, and the "
        "drive file's [[simulation.scenario]] tables) with compensation off, the notch and the "
        "REC, the generated C of one variant compiled into the loop; write trace CSV/.npz per "
        "run, metrics.json and plots. --ideal runs the continuous linear model recgen design "
        "vets instead.",
    )
    add_config_argument(p)
    p.add_argument(
        "--scenario",
        action="append",
        metavar="NAME",
        help="scenario to run (repeatable; default: all built-in and configured ones)",
    )
    p.add_argument(
        "--compensation",
        action="append",
        metavar="C",
        help="off, notch or rec (repeatable; default: all three)",
    )
    p.add_argument(
        "--variant",
        default="f64",
        metavar="V",
        help="filter number format in the loop: f64, f32, q31 or q15 (default f64)",
    )
    p.add_argument(
        "--ideal",
        action="store_true",
        help="run the continuous linear model (exact delay, continuous regulator and filters, "
        "no nonlinearity or sensor effect): the reference for the full simulation",
    )
    p.add_argument(
        "-o",
        "--output",
        metavar="DIR",
        default=None,
        help="output folder (default: out/<drive>_simulation/)",
    )
    p.add_argument("--json", action="store_true", help='print {"runs": [...]} as JSON')
    p.add_argument(
        "--no-plots", action="store_true", help="skip the SVG plots (faster; traces still written)"
    )
    from recgen.io.progress import add_quiet_argument

    add_quiet_argument(p)
    p.set_defaults(func=run)


def _choices(values: list[str] | None, allowed: tuple[str, ...], flag: str) -> tuple[str, ...]:
    if not values:
        return allowed
    chosen = []
    for value in values:
        for v in value.split(","):
            v = v.strip()
            if v not in allowed:
                raise InputError(f"{flag} {v!r} is unknown: use one of {', '.join(allowed)}")
            if v not in chosen:
                chosen.append(v)
    return tuple(c for c in allowed if c in chosen)


def run(args: argparse.Namespace) -> int:
    """Simulate, write the files atomically, print the metrics (progress on stderr)."""
    from recgen.core.names import VARIANTS
    from recgen.core.scenarios import COMPENSATIONS, scenario_by_name
    from recgen.io.atomic import check_target, write_tree
    from recgen.io.progress import Progress
    from recgen.simulate.session import simulate_runs

    if args.variant not in VARIANTS:
        raise InputError(f"--variant {args.variant!r} is unknown: use one of {', '.join(VARIANTS)}")
    comps = _choices(args.compensation, COMPENSATIONS, "--compensation")
    progress = Progress(command="simulate", quiet=getattr(args, "quiet", False))
    with progress.stage("load and validate the drive"):
        drive = load_drive(args.config)
    from recgen.core.scenarios import settings_of

    settings = settings_of(drive)
    scenarios: tuple[str, ...] | None = None
    if args.scenario:
        names: list[str] = []
        for value in args.scenario:
            for name in value.split(","):
                name = name.strip()
                scenario_by_name(settings, name)  # unknown names fail before any work
                if name not in names:
                    names.append(name)
        scenarios = tuple(names)
    target = (
        Path(args.output) if args.output is not None else Path("out") / f"{drive.name}_simulation"
    )
    check_target(target)
    session = simulate_runs(
        drive,
        scenarios,
        comps,
        args.variant,
        args.ideal,
        trace_dir=str(target),
        stage=progress.stage,
    )
    try:  # the runs' streamed files are moved from the session's scratch folder
        files = dict(session.files)
        if not args.no_plots:
            from recgen.simulate.plots import scenario_plots

            with progress.stage("plots"):
                files.update(scenario_plots(session))
            from recgen.simulate.session import folder_manifest

            others = {k: v for k, v in files.items() if k != MANIFEST}
            files[MANIFEST] = folder_manifest(drive, others)
        path = write_tree(target, files)
    finally:
        session.close()
    if args.json:
        print(json.dumps({"runs": session.runs}, indent=2, sort_keys=True, allow_nan=False))
        return EXIT_OK
    print(f"recgen simulate: {len(session.runs)} runs of drive {drive.name} written to {path}")
    for r in session.runs:
        settle = "never" if r["settle_cycles"] is None else f"{r['settle_cycles']:.1f} cycles"
        print(
            f"  {r['scenario']:14s} {r['compensation']:5s} {r['variant']:10s} "
            f"peak {r['peak_shaft_torque_pu']:.3f} pu, settles {settle}, "
            f"droop {r['speed_droop_pu']:.4f} pu"
        )
    return EXIT_OK
