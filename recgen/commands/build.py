"""``recgen build [CONFIG] [-o DIR] [--variant V ...]``: drive file to verified C and sheet.

One command for the whole pipeline (recgen.pipeline's stages): load, design
and vet, discretise and quantise, emit every variant, compile and verify it,
write the coefficient sheet. The output folder (default ``out/<drive>/``)
holds one sub-folder of C per variant, ``design.json``, ``verify.json``,
``coefficients.csv``, ``coefficients.json``, ``sheet.html``, ``sheet.md`` and
``build.json`` (what was built, with the sha256 of every file); it is written
atomically, after everything has been computed.

Exit status: 0 designed and verified; 1 a design or verification check
failed (the folder and the sheet are still written and say what failed);
2 bad input (nothing written). A line per stage with its time goes to
stderr, and a simple progress bar while a stage runs longer than a second
when stderr is a terminal.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
from pathlib import Path

from recgen import swap
from recgen.atomic import BUILD_MARKER, check_target
from recgen.commands.common import add_config_argument, load_drive
from recgen.errors import EXIT_DESIGN, EXIT_OK, DesignError
from recgen.progress import Progress, add_quiet_argument

__all__ = ["register", "run", "Progress", "BUILD_MARKER"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``build`` sub-parser."""
    p = subparsers.add_parser(
        "build",
        help="design, vet, generate, verify and write the coefficient sheet in one go",
        description="Design and vet the drive's REC and notch, emit C for every variant, "
        "compile and verify it, and write design.json, verify.json, coefficients.csv/.json, "
        "sheet.html and sheet.md. Without CONFIG the bundled lab drive is built.",
    )
    add_config_argument(p)
    p.add_argument(
        "-o", "--output", metavar="DIR", default=None, help="output folder (default: out/<drive>/)"
    )
    p.add_argument(
        "--variant",
        action="append",
        metavar="V",
        help="f64, f32, q31, q15 or all (repeatable; default: all four)",
    )
    add_quiet_argument(p)
    p.add_argument("--json", action="store_true", help="print build.json (and where) as JSON")
    p.set_defaults(func=run)


def _summary_rec(rec) -> tuple[tuple[str, str], ...]:
    from recgen.sheet.render import fmt

    return (
        ("Dynamics", rec.dynamics),
        ("Output gain k", fmt(rec.output_gain, 6)),
        ("DC block", "none" if rec.dc_block is None else f"{fmt(rec.dc_block, 5)} rad/s"),
        ("LQR weight q_r", fmt(rec.lqr_weight, 6)),
        (
            "State-feedback damping",
            f"{fmt(rec.achieved_damping, 4)} (target {fmt(rec.target_damping, 3)})",
        ),
        ("LTR q", fmt(rec.ltr_q, 6) + (" (automatic)" if rec.ltr_q_auto else "")),
        ("1 - R2(0)", f"{fmt(rec.one_minus_r2_dc, 4)} ({fmt(rec.derating_db, 3)} dB)"),
        ("Inner speed gain derating", fmt(rec.derate_inner, 4)),
        ("Output offset per 1 pu load torque", f"{fmt(rec.load_offset, 4)} pu"),
        ("Noise gain", f"{fmt(rec.noise_gain, 4)} ({rec.noise_gain_definition})"),
    )


def _summary_notch(notch) -> tuple[tuple[str, str], ...]:
    from recgen.sheet.render import fmt

    rows = [("Kind", notch.kind + (f" (preset {notch.preset})" if notch.preset else ""))]
    if notch.depth_db is not None:
        rows.append(("Depth |C(jw)|", f"{fmt(notch.depth_db, 4)} dB"))
    rows.append(
        (
            "Departure angle",
            f"{fmt(notch.departure_angle_deg, 4)} deg (without the filter "
            f"{fmt(notch.departure_angle_unfiltered_deg, 4)} deg)",
        )
    )
    return tuple(rows)


def _verify(variant_files: dict[str, dict[str, str]]) -> dict:
    """Write the variants to a scratch folder, compile and verify them; the JSON report."""
    from recgen.verify.run import verify_directory

    swap.sweep_scratch(Path(tempfile.gettempdir()), "build")  # what killed builds left
    with tempfile.TemporaryDirectory(prefix=swap.scratch_prefix("build")) as tmp:
        for v, files in variant_files.items():
            for name, text in files.items():
                path = Path(tmp) / v / name
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text(text)
        report = verify_directory(tmp)
    report["directory"] = "."  # the scratch path would make verify.json non-reproducible
    for entry in report.get("variants", []):
        entry["path"] = entry["variant"]
    return report


def _config_identity(drive, bundled: bool) -> tuple[str, str]:
    """Config file name (no folder, so the sheet is the same wherever it sits) and text sha256."""
    path = Path(drive.config_path)
    try:
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        digest = ""
    return path.name + (" (bundled example)" if bundled else ""), digest


def _measured(report: dict | None, prefix: str) -> dict:
    """variant -> (f_hz, complex H) measured from the compiled C of filter ``prefix``."""
    from recgen.verify.checks import measured_response

    out = {}
    for f in (report or {}).get("filters", []):
        if f.get("name") == prefix and f.get("fr_measured"):
            out[f["variant"]] = measured_response(f["fr_measured"])
    return out


def run(args: argparse.Namespace) -> int:
    """Build everything, write the folder, print where; exit 0, 1 (a check failed) or 2."""
    from recgen import __version__
    from recgen.pipeline import (
        FilterStages,
        Stages,
        default_output_dir,
        design_sha256,
        discretise,
        emit_variant,
        parse_variants,
    )
    from recgen.verify.build import usable_compilers

    variants = parse_variants(args.variant or ["all"])
    usable_compilers(("gcc", "clang"))  # no compiler: exit 2 now, not a FAIL sheet later
    progress = Progress(total=8, quiet=getattr(args, "quiet", False))
    with progress.stage("load and validate the drive"):
        drive = load_drive(args.config)
        from recgen.stats import drive_statistics

        stats = drive_statistics(drive)
    target = Path(args.output) if args.output is not None else default_output_dir(drive)
    check_target(target)  # a bad -o DIR fails now, not after the work
    with progress.stage("design and vet (REC, notch, loops)"):
        from recgen.design import design_drive
        from recgen.vetting import vet_what_runs

        design = vet_what_runs(design_drive(drive))
    failures = list(design.failures)
    with progress.stage("discretise and quantise"):
        sha = design_sha256(drive)
        filt = {"rec": design.rec.filter, "notch": design.notch.filter}
        stages = []
        for role, cf in filt.items():
            df, cascade = discretise(cf)
            stages.append(FilterStages(f"{drive.name}_{role}", role, cf, df, cascade))
        stages = Stages(drive, sha, tuple(stages))
    variant_files: dict[str, dict[str, str]] = {}
    with progress.stage(f"generate C ({', '.join(variants)})"):
        for v in variants:
            try:
                variant_files[v] = emit_variant(stages, v, test_vectors=True)
            except DesignError as exc:
                failures.append(f"generate {v}: {exc}")
    report = None
    reason = ""
    with progress.stage("compile and verify the C"):
        if variant_files:
            report = _verify(variant_files)
            for f in report["filters"]:
                if not f["passed"]:
                    failures.extend(
                        f.get("failures")
                        or [f"{f['name']} [{f['variant']}]: a verification check failed"]
                    )
        else:
            reason = "no variant could be generated"
    with progress.stage("time simulation (default scenarios)"):
        from recgen.simulate.verdict import simulate_for_build  # rule: recgen.simulate.verdict

        simulation = simulate_for_build(drive, stages, design.rec.derate_inner)
        failures += simulation.failures
    with progress.stage("coefficient sheet and plots"):
        from recgen.fixedpoint import implement
        from recgen.fixedpoint.dial import apply_budget
        from recgen.sheet.assemble import FilterBuild, SheetInputs, sheet_files

        builds = []
        for fs in stages.filters:
            impls = []
            for v in variants:
                if v in variant_files:
                    impls.append(apply_budget(implement(fs.cascade, v), drive, fs.role))
            summary = _summary_rec(design.rec) if fs.role == "rec" else _summary_notch(design.notch)
            builds.append(
                FilterBuild(
                    fs.prefix,
                    fs.continuous,
                    tuple(impls),
                    summary,
                    measured=_measured(report, fs.prefix),
                )
            )
        config_name, config_sha = _config_identity(drive, args.config is None)
        inputs = SheetInputs(
            drive=drive,
            config_name=config_name,
            config_sha256=config_sha,
            design_sha256=sha,
            variants=tuple(variants),
            statistics=stats,
            filters=tuple(builds),
            loops=tuple(design.loops) + tuple(design.vetting),
            robustness=design.robustness,
            rec_derate=design.rec.derate_inner,
            verification=report,
            verification_reason=reason,
            failures=tuple(failures),
            warnings=tuple(design.warnings) + tuple(simulation.findings),
            loci=design.loci,
            torque=design.torque,
            design=design,
            simulation=simulation,
        )
        files = sheet_files(inputs)
    with progress.stage("write the output folder"):
        from recgen.simulate.outputs import simulation_json
        from recgen.verify.report import to_json

        for v, vf in variant_files.items():
            for name, text in vf.items():
                files[f"{v}/{name}"] = text
        files["design.json"] = design.to_json()
        files["verify.json"] = to_json(report if report is not None else {"reason": reason})
        files["simulation.json"] = simulation_json(simulation)
        record = {
            "recgen_version": __version__,
            "command": "recgen build",
            "drive": drive.name,
            "design_sha256": sha,
            "variants": list(variants),
            "passed": not failures,
            "failures": failures,
            "files": {
                n: hashlib.sha256(t.encode("utf-8")).hexdigest() for n, t in sorted(files.items())
            },
        }
        files[BUILD_MARKER] = json.dumps(record, indent=2, sort_keys=True) + "\n"
        from recgen.atomic import write_tree

        path = write_tree(target, files)
    if args.json:
        from recgen.jsonout import build_record, print_json

        print_json(build_record(record, path))
        return EXIT_OK if not failures else EXIT_DESIGN
    status = "PASS" if not failures else "FAIL"
    print(f"recgen build: {status}: drive {drive.name}, {len(files)} files in {path}")
    print(f"  sheet: {path / 'sheet.html'}")
    for f in failures:
        print(f"recgen build: FAILED: {f}", file=sys.stderr)
    for w in design.warnings:
        print(f"recgen build: warning: {w}", file=sys.stderr)
    return EXIT_OK if not failures else EXIT_DESIGN
