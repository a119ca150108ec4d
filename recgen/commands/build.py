"""``recgen build [CONFIG] [-o DIR] [--variant V ...] [--compare]``: drive file to C and sheet.

One command for the whole pipeline (recgen.pipeline's stages): load, design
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
:func:`build_drive` is one drive's whole build, the same for both.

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
from dataclasses import dataclass
from pathlib import Path

from recgen import swap
from recgen.atomic import BUILD_MARKER, check_target
from recgen.commands.common import load_drive
from recgen.commands.verify import add_core_argument, add_core_results, core_option
from recgen.errors import EXIT_DESIGN, EXIT_OK, DesignError
from recgen.progress import Progress, add_quiet_argument

__all__ = ["register", "run", "build_drive", "BuiltDrive"]


def register(subparsers: argparse._SubParsersAction) -> None:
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


def _summary_rec(rec) -> tuple[tuple[str, str], ...]:
    from recgen.sheet.render import fmt

    if getattr(rec, "design", "continuous") == "discrete":
        m = rec.discrete_model
        how = (
            f"discrete: LQR/LQE on the exact ZOH plant at {fmt(m['sample_time_s'] * 1e3, 4)} ms, "
            f"delay {fmt(m['delay_s'] * 1e3, 4)} ms ({m['delay_source']}) = "
            f"{m['whole_samples']} samples + {fmt(m['fraction_s'] * 1e3, 4)} ms; sections from "
            "the discrete zpk (no bilinear transform); " + m["continuous_view"]
        )
    else:
        how = "continuous: Pade model, bilinear transform to sections (thesis ch. 6-7)"
    return (
        ("Design", how),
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


def _verify(variant_files: dict[str, dict[str, str]], cores: tuple[str, ...] = ()) -> dict:
    """Write the variants to a scratch folder, compile and verify them; the JSON report.

    With ``cores`` the filters also run on those emulated Cortex-M cores (``--core``).
    """
    from recgen.verify.run import verify_directory

    scratch = Path(tempfile.gettempdir())
    swap.sweep_scratch(scratch, "build")  # what killed builds left
    with (
        swap.scratch_errors(scratch, "the verification build"),
        tempfile.TemporaryDirectory(prefix=swap.scratch_prefix("build")) as tmp,
    ):
        for v, files in variant_files.items():
            for name, text in files.items():
                path = Path(tmp) / v / name
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text(text)
        report = verify_directory(tmp)
        if cores:
            add_core_results(report, cores, tmp)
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


def _measured(report: dict | None) -> dict[str, dict]:
    """prefix -> variant -> (f_hz, complex H) measured from the compiled C of each filter."""
    from recgen.verify.checks import measured_response

    out: dict[str, dict] = {}
    for f in (report or {}).get("filters", []):
        if f.get("fr_measured"):
            out.setdefault(f["name"], {})[f["variant"]] = measured_response(f["fr_measured"])
    return out


def _generate(build, variants, failures: list[str]) -> dict[str, dict[str, str]]:
    """{variant: {file: text}} of every variant that can be emitted; the others are failures."""
    from recgen.pipeline import emit_variant

    variant_files: dict[str, dict[str, str]] = {}
    for v in variants:
        try:
            variant_files[v] = emit_variant(build, v, test_vectors=True)
        except DesignError as exc:
            failures.append(f"generate {v}: {exc}")
    return variant_files


def _verification_failures(report: dict) -> list[str]:
    """The failure sentences of every filter that did not pass verification."""
    out = []
    for f in report["filters"]:
        if not f["passed"]:
            out.extend(
                f.get("failures") or [f"{f['name']} [{f['variant']}]: a verification check failed"]
            )
    return out


def _build_record(build, variants, failures: list[str], files: dict[str, str]) -> dict:
    """build.json: what was built, whether it passed, and the sha256 of every file."""
    from recgen import __version__
    from recgen.advice import advice_dicts

    return {
        "recgen_version": __version__,
        "command": "recgen build",
        "drive": build.drive.name,
        "design_sha256": build.drive_sha256,
        "variants": list(variants),
        "passed": not failures,
        "failures": [str(f) for f in failures],
        "advice": advice_dicts(failures),
        "files": {
            n: hashlib.sha256(t if isinstance(t, bytes) else t.encode("utf-8")).hexdigest()
            for n, t in sorted(files.items())
        },
    }


def _say_outcome(args, record: dict, path: Path, n_files: int, warnings) -> int:
    """Print where the build went (or build.json as JSON); the exit status."""
    failures = record["failures"]
    status = EXIT_OK if not failures else EXIT_DESIGN
    if args.json:
        from recgen.jsonout import build_record, print_json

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


def _with_comparison(build):
    """The build with its design's ``compare`` (:func:`recgen.compare.compare_designs`).

    Asked with ``--compare``, and always for a discrete design: the engineer who
    signs a discrete REC sees it beside the thesis' continuous one.
    """
    import dataclasses

    from recgen.compare import compare_designs

    design = dataclasses.replace(build.design, compare=compare_designs(build))
    return dataclasses.replace(build, design=design)


@dataclass(frozen=True)
class BuiltDrive:
    """What :func:`build_drive` wrote: build.json's record, the folder, its files, warnings."""

    record: dict
    path: Path
    files: dict[str, str]
    warnings: tuple[str, ...]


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


def _cmsis_rows(build, variants: tuple[str, ...]) -> tuple[dict[str, str], ...]:
    """The sheet's CMSIS table: each CMSIS variant's error beside recgen's own kernel."""
    if not variants:
        return ()
    from recgen.sheet.cmsis import cmsis_rows

    return cmsis_rows(build, variants)


def _cmsis(build, variants, failures: list[str]) -> dict[str, dict[str, str]]:
    """{variant: {file: text}} of the CMSIS-DSP variants asked for (recgen.cmsis)."""
    from recgen import __version__
    from recgen.cmsis import emit_cmsis_variant
    from recgen.names import CMSIS_VARIANTS

    out = {}
    for v in variants:
        if v in CMSIS_VARIANTS:
            try:
                out[v] = emit_cmsis_variant(build, v, __version__)
            except DesignError as exc:
                failures.append(f"generate {v}: {exc}")
    return out


def build_for_fleet(config: str, output: str, variants, cores, compare: bool) -> dict:
    """A fleet's worker: build one drive quietly; its summary row (an error is a row too)."""
    from recgen.commands.fleet import fleet_row
    from recgen.errors import RecgenError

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
    from recgen.pipeline import default_output_dir

    progress = Progress(total=8, quiet=quiet)
    with progress.stage("load and validate the drive"):
        drive = load_drive(config)
        from recgen.stats import drive_statistics

        stats = drive_statistics(drive)
    target = Path(output) if output is not None else default_output_dir(drive)
    check_target(target)  # a bad -o DIR fails now, not after the work
    from recgen.names import VARIANTS

    own_variants = tuple(v for v in variants if v in VARIANTS)  # the CMSIS ones ride along
    build, design = _design_stages(drive, own_variants, compare, progress)
    failures = list(design.failures)
    with progress.stage(f"generate C ({', '.join(variants)})"):
        variant_files = _generate(build, own_variants, failures)
        cmsis_files = _cmsis(build, variants, failures)
    report = None
    reason = ""
    with progress.stage("compile and verify the C"):
        if variant_files:
            report = _verify(variant_files, cores)
            build = build.with_verification(report)
            failures += _verification_failures(report) + report.get("cortex_m_failures", [])
        else:
            reason = "no variant could be generated"
    simulation = _simulation_stage(build, drive, progress)
    failures += simulation.failures
    sweep_files = _sweep_stage(build, drive, progress)
    with progress.stage("coefficient sheet and plots"):
        from recgen.sheet.assemble import SheetInputs, filter_builds, sheet_files

        summaries = {"rec": _summary_rec(design.rec), "notch": _summary_notch(design.notch)}
        config_name, config_sha = _config_identity(drive, config is None)
        inputs = SheetInputs.of(
            build,
            filters=filter_builds(build, tuple(variant_files), summaries, _measured(report)),
            statistics=stats,
            config_name=config_name,
            config_sha256=config_sha,
            verification_reason=reason,
            failures=tuple(failures),
            warnings=tuple(design.warnings) + build.warnings + tuple(simulation.findings),
            simulation=simulation,
            cmsis=_cmsis_rows(build, tuple(cmsis_files)),
        )
        files = sheet_files(inputs)
    with progress.stage("write the output folder"):
        from recgen.atomic import write_tree

        _add_outputs(files, build, design, variant_files, cmsis_files, report, reason)
        from recgen.simulate.outputs import simulation_json

        files["simulation.json"] = simulation_json(simulation)
        files.update(sweep_files)
        record = _build_record(build, variants, failures, files)
        files[BUILD_MARKER] = json.dumps(record, indent=2, sort_keys=True) + "\n"
        path = write_tree(target, files)
    return BuiltDrive(record, path, files, tuple(design.warnings) + build.warnings)


def _design_stages(drive, own_variants: tuple[str, ...], compare: bool, progress: Progress):
    """(build, design): designed, discretised and vetted, a failing design's fixes tried.

    A design that cannot be made at all raises with the advice of what to change.
    """
    from recgen.pipeline import make_build

    with progress.stage("design and vet (REC, notch, loops)"):
        from recgen.design import design_drive

        try:
            design = design_drive(drive, chart_stability="sampled")  # make_build samples it
        except DesignError as exc:
            from recgen.advise import advise_error

            raise advise_error(drive, exc) from None
    with progress.stage("discretise, quantise and vet what runs"):
        build = make_build(drive, own_variants, design=design)  # the one record of this run
        if compare or drive.rec.design == "discrete":
            build = _with_comparison(build)
    design = build.design
    if design.failures:
        import dataclasses

        from recgen.advise import advise

        progress.total += 1  # a stage only a failing design has
        with progress.stage("try the fixes of each failure on the drive file"):
            design = dataclasses.replace(design, failures=advise(drive, design.failures))
    return build, design


def _simulation_stage(build, drive, progress: Progress):
    """The default scenarios' simulation; each failure carries its fixes as data, tried on
    the drive file."""
    with progress.stage("time simulation (default scenarios)"):
        from recgen.simulate.verdict import simulate_for_build  # rule: recgen.simulate.verdict

        simulation = simulate_for_build(build)
    if simulation.failures:
        from recgen.advise import advise
        from recgen.simulate.verdict import run_figure

        progress.total += 1
        with progress.stage("try the fixes of each simulation failure on the drive file"):
            tried = advise(drive, simulation.failures, figures={"simulation": run_figure})
            simulation.failures = list(tried)
    return simulation


def _sweep_stage(build, drive, progress: Progress) -> dict[str, str]:
    """The in-build Monte Carlo sweep's files ([sweep] build_draws; none without it)."""
    sweep_files: dict[str, str] = {}
    sweep = drive.sweep
    if sweep is not None and sweep.build_draws > 0:  # [sweep] build_draws
        progress.total += 1
        with progress.stage(f"Monte Carlo sweep ({sweep.build_draws} draws)"):
            from recgen.sweep.in_build import build_sweep

            sweep_files = build_sweep(build, sweep)
    return sweep_files


def _add_outputs(
    files: dict[str, str],
    build,
    design,
    variant_files: dict[str, dict[str, str]],
    cmsis_files: dict[str, dict[str, str]],
    report: dict | None,
    reason: str,
) -> None:
    """Add the generated C (per variant folder), the FMUs, design.json and verify.json."""
    from recgen.verify.report import to_json

    for v, vf in (variant_files | cmsis_files).items():
        for name, text in vf.items():
            files[f"{v}/{name}"] = text
    from recgen.fmu import build_fmus  # fmu/fmi2/, fmu/fmi3/: source FMUs (docs/fmu.md)
    from recgen.simulate.fmu import DRIVE_VARIANT, drive_fmus

    files.update(build_fmus(variant_files))
    files.update(drive_fmus(build, variant_files.get(DRIVE_VARIANT, {})))
    files["design.json"] = design.to_json()
    files["verify.json"] = to_json(report if report is not None else {"reason": reason})
