"""``recgen identify TRACE.csv ...``: from a measured PRBS test to the drive file.

Reads the trace (:mod:`recgen.identify.traces`), estimates both FRFs
(:mod:`recgen.identify.frf`), fits the two-inertia + torque regulator +
delay model for both regulator orders (:mod:`recgen.identify.fit`) and
writes the drive TOML (``-o``, default ``TRACE.toml`` beside the trace),
``<out>.identify.json``, ``<out>.identify.svg`` and ``<out>.identify.csv``
(the FRFs with coherence, band and model) beside it. The TOML is
loaded back through the config validator before anything is written, so
``recgen build`` accepts it as is; ``--build`` continues straight into the
build. Exit 2 for bad data (named column and line), 1 when no model can be
fitted or the data do not support the fit (:mod:`recgen.identify.adequacy`:
then the report, plot and CSV are written, no drive file, and the message
says what to measure again; ``--force`` writes the drive file with a header
saying why it was refused).

``--output-kind`` says what the motion column holds (speed, acceleration,
position); ``--sample-time`` stands in for a missing time column. A trace
with no shaft torque (``--torque`` not given, no ``shaft_torque`` column) is
fitted from the speed response alone: when the modes are supported but the
inertia, torque regulator or delay are not, the modes report is written
with no drive file and a sentence why, exit 0.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from recgen.core.errors import EXIT_OK, DesignError, InputError

if TYPE_CHECKING:
    from recgen.core.drive import Drive
    from recgen.identify.adequacy import Adequacy
    from recgen.identify.frf import Frf
    from recgen.identify.traces import Trace

__all__ = ["register", "run"]

_TOML_MARK = "# recgen drive file identified by recgen identify"
_CSV_HEADER = "w_rad_s,torque_db,torque_deg,torque_coherence"
_CSV_MARKS = (_CSV_HEADER, "w_rad_s,speed_db,speed_deg,speed_coherence")  # speed alone


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``identify`` sub-parser."""
    p = subparsers.add_parser(
        "identify",
        help="identify the drive (resonance, inertia, torque lag, delay) from a PRBS trace",
        description="Estimate the torque-reference -> shaft-torque and -> motor-speed "
        "frequency responses of a PRBS test, fit the two-inertia + torque regulator + delay "
        "model, and write a drive file recgen build accepts, a JSON report and a plot.",
    )
    p.add_argument("trace", metavar="TRACE.csv", help="the measured trace (CSV with a header)")
    p.add_argument("--time", metavar="COL", help="time column, optionally 'name [unit]'")
    p.add_argument("--input", metavar="COL", help="torque reference column")
    p.add_argument("--torque", metavar="COL", help="shaft torque column")
    p.add_argument(
        "--speed",
        metavar="COL",
        help="motor speed column (the acceleration or position column with --output-kind)",
    )
    p.add_argument(
        "--output-kind",
        dest="output_kind",
        choices=("speed", "acceleration", "position"),
        default="speed",
        help="what the motor-side motion column holds (default speed; default column "
        "motor_acceleration or motor_position for the others)",
    )
    p.add_argument(
        "--sample-time",
        dest="sample_time",
        metavar="TIME",
        help="seconds between samples ('1 ms', or a number in s) for a trace without a time "
        "column; a time column present must agree",
    )
    p.add_argument(
        "--closed-loop",
        metavar="CONFIG",
        dest="closed_loop",
        help="drive file whose speed regulator ran during the test (its mechanics are ignored)",
    )
    p.add_argument(
        "-o", "--output", metavar="DRIVE.toml", help="drive file to write (default TRACE.toml)"
    )
    p.add_argument("--json", action="store_true", help="print the JSON report on stdout")
    p.add_argument("--build", action="store_true", help="then run recgen build on the drive file")
    p.add_argument(
        "--force",
        action="store_true",
        help="write the drive file even when the data do not support the fit (its header "
        "says why it was refused)",
    )
    from recgen.io.progress import add_quiet_argument

    add_quiet_argument(p)  # its own progress line (the fit), and --build's
    p.set_defaults(func=run)


def _owned(mark: str | tuple[str, ...]) -> Callable[[Path], bool]:
    marks = (mark,) if isinstance(mark, str) else mark

    def owned(path: Path) -> bool:
        try:
            head = path.read_text(encoding="utf-8", errors="replace")[:4000]
        except OSError:
            return False
        return any(m in head for m in marks)

    return owned


def _sample_time(text: str | None) -> float | None:
    """``--sample-time``: a time with its unit, or a plain number of seconds."""
    if text is None:
        return None
    from recgen.core.units import QuantityError, convert

    try:
        value = float(text)
    except ValueError:
        try:
            value = convert(text, "time")
        except QuantityError as exc:
            raise InputError(f"--sample-time {text!r}: {exc}") from None
    if not (value > 0.0 and value < float("inf")):
        raise InputError(f"--sample-time {text!r}: give a positive time such as '1 ms'")
    return value


def _check_loads(text: str) -> None:
    """Load the drive text through the config validator; DesignError if it refuses it.

    Only a fit gone wrong (an anti-resonance above the resonance) can do that.
    """
    from recgen.config import load_config
    from recgen.io import swap

    scratch = Path(tempfile.gettempdir())
    swap.sweep_scratch(scratch, "identify")  # what killed runs left
    with (
        swap.scratch_errors(scratch, "the identified drive file"),
        tempfile.TemporaryDirectory(prefix=swap.scratch_prefix("identify")) as tmp,
    ):
        path = Path(tmp) / "identified.toml"
        path.write_text(text, encoding="utf-8")
        try:
            load_config(path)
        except InputError as exc:
            detail = str(exc).replace(str(path), "the identified drive")
            raise DesignError(
                f"{detail}; the fitted model is no valid drive: check the column mapping, "
                "or record a longer or stronger PRBS test"
            ) from None


def run(args: argparse.Namespace) -> int:
    """Identify, write the three files, print the report, build on request."""
    from recgen import __version__
    from recgen.commands.common import load_drive
    from recgen.identify.adequacy import judge
    from recgen.identify.fit import identify
    from recgen.identify.plots import identification_svg
    from recgen.identify.report import drive_name_for, drive_toml, frf_csv, report_dict
    from recgen.identify.traces import read_trace
    from recgen.io.atomic import write_file

    trace_path = Path(args.trace)
    closed = None
    if args.closed_loop:
        try:
            closed = load_drive(args.closed_loop)
        except InputError as exc:  # say which of the two paths it is
            raise InputError(f"--closed-loop {exc}") from None
    bases = {}
    if closed is not None:
        bases = {"torque_base": closed.torque_base, "speed_base": closed.speed_base}
    columns = {"time": args.time, "input": args.input, "torque": args.torque, "speed": args.speed}
    out, json_path, svg_path, csv_path = _output_paths(args.output, trace_path)
    from recgen.io.progress import Progress

    # one stage line, for the fit (the slow part); a trace the reader or the FRF refuses
    # ends in its one error line, as every bad input does
    progress = Progress(total=1, command="identify", quiet=getattr(args, "quiet", False))
    trace = read_trace(trace_path, columns, bases, args.output_kind, _sample_time(args.sample_time))
    frf = _estimate(trace, closed, trace_path)
    with progress.stage("fit the drive model and judge it"):
        ident = identify(frf, trace)
        verdict = judge(ident, trace)
    write_drive = verdict.adequate or args.force
    # no shaft torque: the modes may stand where the inertia or the regulator do not
    modes_only = not trace.has_torque and not write_drive and verdict.modes_adequate
    name = closed.name if closed is not None else drive_name_for(trace_path.stem)
    toml_text = drive_toml(ident, trace, name, args.closed_loop, __version__, adequacy=verdict)
    if not modes_only:
        _check_loads(toml_text)
    report = report_dict(ident, trace, args.closed_loop, adequacy=verdict)
    report["drive_file"] = str(out) if write_drive else None
    why_not = _no_drive_file(verdict) if modes_only else None
    report["no_drive_file_reason"] = why_not
    report_text = json.dumps(report, sort_keys=True, indent=2, allow_nan=False) + "\n"
    svg = identification_svg(ident)
    if write_drive:
        write_file(out, toml_text, _owned(_TOML_MARK))
    elif out.is_file() and _owned(_TOML_MARK)(out):
        out.unlink()  # an earlier run's drive file must not pass for this run's
    write_file(json_path, report_text, _owned('"frf_method"'))
    write_file(svg_path, svg, _owned('aria-label="identify"'))
    write_file(csv_path, frf_csv(ident), _owned(_CSV_MARKS))
    if args.json:
        sys.stdout.write(report_text)
    else:
        sys.stdout.write(_summary(report, out if write_drive else None))
    if modes_only:
        sys.stderr.write(f"recgen identify: {trace_path}: {why_not}\n")
        return EXIT_OK
    if not verdict.adequate:
        if not args.force:
            raise DesignError(f"{trace_path}: {verdict.sentence()}")
        sys.stderr.write(
            f"recgen identify: warning: {trace_path}: written because of --force: "
            f"{verdict.sentence()}\n"
        )
    if not args.build:
        return EXIT_OK
    return _build_identified(args, out)


def _output_paths(output: str | None, trace_path: Path) -> tuple[Path, Path, Path, Path]:
    """The drive file, JSON report, plot and FRF table, each checked to be ours to replace
    before any work (a file recgen did not write is never overwritten)."""
    from recgen.io.atomic import check_file_target

    out = Path(output) if output else trace_path.with_suffix(".toml")
    if out.suffix != ".toml":
        raise InputError(f"-o {out}: give a drive file name ending in .toml")
    json_path = out.with_name(out.stem + ".identify.json")
    svg_path = out.with_name(out.stem + ".identify.svg")
    csv_path = out.with_name(out.stem + ".identify.csv")
    targets = (
        (out, _TOML_MARK),
        (json_path, '"frf_method"'),
        (svg_path, 'aria-label="identify"'),
        (csv_path, _CSV_MARKS),
    )
    for path, mark in targets:
        check_file_target(path, _owned(mark))
    return out, json_path, svg_path, csv_path


def _estimate(trace: Trace, closed: Drive | None, trace_path: Path) -> Frf:
    """The trace's FRF; a trace no period repeats in because the drive held the reference
    out of step with the log is refused with what to change in the test."""
    from recgen.identify.frf import estimate_frf
    from recgen.identify.traces import torque_hold

    try:
        return estimate_frf(trace, closed)
    except InputError:
        hold = torque_hold(trace)
        if hold is None:
            raise
        # the drive resampled the PRBS at its own rate: no period repeats in the log
        raise DesignError(
            f"{trace_path}: {hold.sentence()}; log in step with the drive's task that sets "
            f"the torque reference (about {hold.rate_hz:.4g} Hz) and inject the PRBS in that "
            "task (docs/identify.md)"
        ) from None


def _build_identified(args: argparse.Namespace, out: Path) -> int:
    """``--build``: recgen build of the drive file just written (stdout kept for --json)."""
    from recgen.commands import build

    stream = sys.stderr if args.json else sys.stdout
    with contextlib.redirect_stdout(stream):
        # every option build.run reads (its own parser's defaults), -q passed on
        ns = argparse.Namespace(
            config=str(out),
            output=None,
            variant=None,
            core=None,
            json=False,
            compare=False,
            jobs=None,
            quiet=args.quiet,
        )
        return build.run(ns)


def _no_drive_file(verdict: Adequacy) -> str:
    """Why a speed-only trace gave the modes and no drive file."""
    return (
        "modes fitted, no drive file written: without a shaft torque the drive file's other "
        "values rest on the motor speed response alone, and it does not support them: "
        + "; ".join(verdict.drive_only)
        + ". The modes in the report stand. "
        + (verdict.advice + " " if verdict.advice else "")
        + "Log the shaft torque, or give --force to write the drive file anyway."
    )


#: Fit parameter -> report key, to mark the values the adequacy check names.
_VALUE_KEY = {
    "resonance": "resonance_rad_s",
    "antiresonance": "antiresonance_rad_s",
    "inertia": "inertia_pu_s",
    "damping_ratio": "damping_ratio",
    "bandwidth": "torque_bandwidth_rad_s",
    "regulator_damping": "torque_regulator_damping",
    "delay": "delay_s",
}


def _summary(r: dict[str, Any], out: Path | None) -> str:
    """A few readable lines: the identified values with their standard errors."""

    unsupported = {_VALUE_KEY.get(n, n) for n in r["adequacy"].get("unsupported_values", ())}

    def pm(key: str, scale: float = 1.0, digits: int = 4) -> str:
        return f"{r[key] * scale:.{digits}g} +/- {r[key + '_stderr'] * scale:.2g}"

    def mark(*keys: str) -> str:
        return "  (not supported by the data)" if unsupported & set(keys) else ""

    lines = [
        f"recgen identify: {r['trace']} ({r['frf_method']}, {r['frf_averages']} averages, "
        f"{r['fitted_bins']} bins, coherence >= {r['coherence_min']:.2f})",
        f"  resonance       {pm('resonance_rad_s')} rad/s{mark('resonance_rad_s')}",
        f"  anti-resonance  {pm('antiresonance_rad_s')} rad/s{mark('antiresonance_rad_s')}",
        f"  inertia         {pm('inertia_pu_s')} s (pu){mark('inertia_pu_s')}",
        f"  damping ratio   {pm('damping_ratio')}{mark('damping_ratio')}",
        f"  torque lag      order {r['torque_regulator_order']}, "
        f"{pm('torque_bandwidth_rad_s')} rad/s"
        + (
            f", damping {pm('torque_regulator_damping')}"
            if r["torque_regulator_order"] == 2
            else ""
        )
        + mark("torque_bandwidth_rad_s", "torque_regulator_damping"),
        f"  delay           {pm('delay_s', 1e3)} ms (sequential sec. 5.1.3: "
        f"{1e3 * r['delay_sequential_s']:.4g} ms){mark('delay_s')}",
        f"  fit             {r['fit_rms_db']:.3g} dB / {r['fit_rms_deg']:.3g} deg rms",
        f"  trade-off       order 1 needs "
        f"{1e3 * r['trade_off']['extra_delay_of_first_order_s']:.3g} ms more delay than order 2",
        f"  adequacy        {r['adequacy']['verdict']} (chi-square/dof "
        f"{r['adequacy']['chi2_dof']:.3g}, whiteness p {r['adequacy']['whiteness_p_value']:.2g}, "
        f"max |correlation| {r['adequacy']['max_abs_correlation']:.3f})",
        *(f"  note            {note}" for note in r["adequacy"]["notes"]),
        f"  drive file      {out if out is not None else _none(r)}",
    ]
    return "\n".join(lines) + "\n"


def _none(r: dict[str, Any]) -> str:
    return "none (modes only, see below)" if r.get("no_drive_file_reason") else "none (refused)"
