"""``recgen inspect [CONFIG] [--json]``: the per-unit drive and the statistics read first.

Readable tables (the per-unit parameters beside the config text as written,
resonance and anti-resonance in rad/s and Hz, damping, gains, departure
angles, significant time lag, and for a multi-mass drive the modes and the
equivalent two-inertia model), or one JSON object with ``--json``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from recgen.commands.common import add_config_argument, load_drive
from recgen.core.errors import EXIT_OK

if TYPE_CHECKING:  # recgen.models.stats pulls in python-control: imported by run() only
    from recgen.core.drive import Drive
    from recgen.design.sensors import SensorResolution
    from recgen.models.stats import DriveStatistics

__all__ = ["register", "run", "render_text", "render_json"]

#: One table row: already formatted cells.
Row = tuple[str, ...]


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``inspect`` sub-parser."""
    p = subparsers.add_parser(
        "inspect",
        help="print the per-unit drive and its statistics",
        description="Load a drive file, convert it to per unit and print the statistics a "
        "drive engineer reads first: resonance, anti-resonance, inertias, damping, ripple and "
        "resonant gains, departure angles of the resonant poles, significant time lag and, for "
        "a multi-mass drive, its modes and the equivalent two-inertia model.",
    )
    add_config_argument(p)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of tables")
    from recgen.io.progress import add_quiet_argument

    add_quiet_argument(p)  # inspect is quick and prints no progress; accepted on every command
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Load the drive, compute its statistics, print them."""
    from recgen.models.stats import drive_statistics

    drive = load_drive(args.config)
    stats = drive_statistics(drive)
    sensors = drive_sensors(drive)
    sys.stdout.write(
        render_json(drive, stats, sensors) if args.json else render_text(drive, stats, sensors)
    )
    return EXIT_OK


def drive_sensors(drive: Drive) -> tuple[SensorResolution, ...]:
    """The sensors of ``[simulation]`` in loop terms (recgen.design.sensors).

    The A/D's count reaches the torque reference through the REC: the REC is
    designed for it (a few seconds) only when the file gives ``adc_bits``.
    """
    from recgen.design.sensors import sensor_resolutions

    sim = drive.simulation
    rec = None
    if sim is not None and getattr(sim, "adc_bits", None) is not None:
        from recgen.design.rec import design_rec

        rec = design_rec(drive).filter
    return sensor_resolutions(drive, rec)


def render_json(
    drive: Drive, stats: DriveStatistics, sensors: tuple[SensorResolution, ...] = ()
) -> str:
    """One JSON object: the statistics (rad/s, s, deg; infinite values null) and the name."""
    from recgen.design.delay_budget import delay_budget

    data = stats.to_dict()
    data["drive"] = drive.name
    if sensors:
        data["sensors"] = [_finite(s.to_dict()) for s in sensors]
    data["delay_budget"] = delay_budget(drive).to_dict()
    return json.dumps(data, sort_keys=True, indent=2, allow_nan=False) + "\n"


def _finite(d: dict[str, Any]) -> dict[str, Any]:
    """Infinite values (no clamp) as null: JSON has no inf."""
    return {k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in d.items()}


def _num(value: float | None, digits: int = 6) -> str:
    """A number for a table: ``digits`` significant figures; None or inf as 'inf'."""
    if value is None or (isinstance(value, float) and math.isinf(value)):
        return "inf"
    return f"{value:.{digits}g}"


def _fixed(value: float, places: int = 3) -> str:
    """Fixed-point text without a negative zero ("-0.000")."""
    text = f"{value:.{places}f}"
    return text[1:] if text.startswith("-") and float(text) == 0.0 else text


def _table(headers: Row, rows: Sequence[Row], indent: str = "  ") -> list[str]:
    """Left-aligned text columns (first column) and right-aligned numbers (the rest)."""
    widths = [max(len(str(r[i])) for r in [headers, *rows]) for i in range(len(headers))]
    lines = []
    for row in [headers, *rows]:
        cells = [
            str(c).ljust(widths[i]) if i == 0 or not _numeric(str(c)) else str(c).rjust(widths[i])
            for i, c in enumerate(row)
        ]
        lines.append((indent + "  ".join(cells)).rstrip())
    lines.insert(1, indent + "  ".join("-" * w for w in widths))
    return lines


def _numeric(text: str) -> bool:
    """Whether a cell holds a number (right-aligned)."""
    try:
        float(text)
    except ValueError:
        return text == "inf"
    return True


def _written(drive: Drive, *keys: str) -> str:
    """The config text of the first of ``keys`` present in ``drive.source`` ('' if none)."""
    for key in keys:
        if key in drive.source:
            return f"{key.split('.', 1)[-1]} = {drive.source[key]}"
    return ""


def _parameters(drive: Drive) -> list[str]:
    """Per-unit parameters beside the text they came from."""
    mech = "equivalent two-inertia" if drive.multimass is not None else "two-inertia"
    rows: list[Row] = _base_rows(drive) + _mechanics_rows(drive) + _regulator_rows(drive)
    out = [f"Per-unit parameters ({mech} mechanics, motor side)"]
    return out + _table(("quantity", "per unit", "unit", "as written"), rows)


def _base_rows(drive: Drive) -> list[tuple[str, ...]]:
    """The bases and pole pairs, when the drive file gives them (physical units)."""
    rows: list[tuple[str, ...]] = []
    if drive.torque_base is not None:
        rows.append(
            (
                "torque base T_b",
                _num(drive.torque_base),
                "N m",
                _written(drive, "drive.torque_base"),
            )
        )
    if drive.speed_base is not None:
        rows.append(
            ("speed base w_b", _num(drive.speed_base), "rad/s", _written(drive, "drive.speed_base"))
        )
    if drive.pole_pairs is not None:
        rows.append(("pole pairs", str(drive.pole_pairs), "", _written(drive, "drive.pole_pairs")))
    return rows


def _mechanics_rows(drive: Drive) -> list[tuple[str, ...]]:
    """The two-inertia model's inertias, stiffness and damping."""
    m = drive.mechanics
    return [
        (
            "motor inertia J1",
            _num(m.motor_inertia),
            "s",
            _written(drive, "mechanics.motor_inertia", "mechanics.motor_inertia_pu"),
        ),
        (
            "load inertia J2",
            _num(m.load_inertia),
            "s",
            _written(drive, "mechanics.load_inertia", "mechanics.load_inertia_pu"),
        ),
        ("total inertia JT", _num(m.total_inertia), "s", _written(drive, "mechanics.inertia")),
        (
            "stiffness K",
            _num(m.stiffness),
            "1/s",
            _written(drive, "mechanics.stiffness", "mechanics.stiffness_pu"),
        ),
        (
            "damping L",
            _num(m.damping),
            "pu/(rad/s)",
            _written(drive, "mechanics.damping", "mechanics.damping_pu", "mechanics.damping_ratio"),
        ),
    ]


def _regulator_rows(drive: Drive) -> list[tuple[str, ...]]:
    """The torque regulator and delay, then the speed regulator and its sample time."""
    tr = drive.torque_regulator
    sr = drive.speed_regulator
    rows: list[tuple[str, ...]] = [
        (
            "torque lag Tr" if tr.order == 1 else "torque regulator wr (order 2)",
            _num(tr.bandwidth),
            "rad/s",
            _written(drive, "torque_regulator.bandwidth"),
        ),
        *(
            [("  damping zr", _num(tr.damping), "", _written(drive, "torque_regulator.damping"))]
            if tr.order == 2
            else []
        ),
        (
            "delay Td (outside the REC)",
            _num(tr.delay),
            "s",
            _written(drive, "torque_regulator.delay"),
        ),
        (
            "Pade order",
            str(tr.pade_order),
            "",
            _written(drive, "torque_regulator.pade_order"),
        ),
        (f"speed regulator ({sr.kind})", "", "", _written(drive, "speed_regulator.type")),
        ("  inner rate", _num(sr.inner), "rad/s", _written(drive, "speed_regulator.inner")),
        ("  outer rate", _num(sr.outer), "rad/s", _written(drive, "speed_regulator.outer")),
    ]
    if sr.closed_loop is not None:
        rows.append(
            (
                "  closed loop wc",
                _num(sr.closed_loop),
                "rad/s",
                _written(drive, "speed_regulator.closed_loop"),
            )
        )
    if sr.feedforward is not None:
        rows.append(
            (
                "  feedforward Tm",
                _num(sr.feedforward),
                "rad/s",
                _written(drive, "speed_regulator.feedforward"),
            )
        )
    rows.append(  # the one speed-loop rate: the vetting and the simulation use it
        (
            "  sample time",
            _num(drive.speed_sample_time),
            "s",
            _written(drive, "speed_regulator.sample_time", "simulation.speed_regulator_rate")
            or drive.speed_sample_time_source,
        )
    )
    return rows


def _statistics(drive: Drive, st: DriveStatistics) -> list[str]:
    """The statistics table."""
    from recgen.models.stats import DEPARTURE_AGREEMENT_DEG

    rows: list[Row] = [
        (
            "resonance w0",
            _num(st.resonance_rad_s),
            _num(st.resonance_hz),
            _written(drive, "mechanics.resonance"),
        ),
        (
            "anti-resonance wz",
            _num(st.antiresonance_rad_s),
            _num(st.antiresonance_hz),
            _written(drive, "mechanics.antiresonance"),
        ),
    ]
    out = ["Statistics"]
    out += _table(("frequency", "rad/s", "Hz", "as written"), rows)
    drows = [
        ("total inertia J_pu", _num(st.inertia_pu_s), "s"),
        ("motor inertia J1", _num(st.motor_inertia_pu_s), "s"),
        ("load inertia J2", _num(st.load_inertia_pu_s), "s"),
        ("load / motor inertia J2/J1", _num(st.load_inertia_pu_s / st.motor_inertia_pu_s), ""),
        ("damping ratio zeta", _num(st.damping_ratio), ""),
        ("ripple gain J2/JT", _num(st.ripple_gain), ""),
        ("resonant gain to shaft (eq. 3.16)", _num(st.resonant_gain), ""),
        ("departure angle, with delay (eq. 4.12)", _num(st.departure_angle_deg, 4), "deg"),
        ("departure angle, no delay (eq. 4.12)", _num(st.departure_angle_no_delay_deg, 4), "deg"),
        ("departure angle, Pade root locus", _num(st.departure_angle_locus_deg, 4), "deg"),
        (
            "departure angle, root locus, no delay",
            _num(st.departure_angle_locus_no_delay_deg, 4),
            "deg",
        ),
        ("significant time lag (eq. 4.13)", _num(st.significant_time_lag_s * 1e3, 4), "ms"),
        ("plant delay (Td + computation)", _num(st.delay_s * 1e3, 4), "ms"),
    ]
    out.append("")
    out += _table(("quantity", "value", "unit"), drows)
    notes = []
    if st.resonant_gain is None:
        notes.append("undamped: the resonant gain is infinite")
    if st.departure_angles_differ:
        notes.append(
            f"eq. 4.12 (exact delay, zero damping) and the root locus of the order-"
            f"{st.pade_order} Pade plant differ by more than {DEPARTURE_AGREEMENT_DEG:g} deg "
            "(the Pade's phase error at w0): both are shown"
        )
    if st.delay_s > 0.5 * st.significant_time_lag_s:
        notes.append(
            f"the delay is {st.delay_s / st.significant_time_lag_s:.2g} x the significant time "
            "lag (keep it under 0.5 x): closing the speed loop alone will not damp the resonance"
        )
    if st.departure_angle_deg < 90.0:
        notes.append(
            "departure angle below 90 deg: closing the inner speed loop takes damping away"
        )
    out += ["", *(f"  note: {n}" for n in notes)] if notes else []
    return out


def _delay_budget(drive: Drive) -> list[str]:
    """The delay budget: each term, its field, the total, and which analysis uses what."""
    from recgen.design.delay_budget import delay_budget

    b = delay_budget(drive)
    rows: list[Row] = [(t.name, _num(t.seconds * 1e3, 4), "ms", t.source) for t in b.terms]
    rows.append(("total", _num(b.total_s * 1e3, 4), "ms", ""))
    rows.append(("REC designed for", _num(b.design_delay_s * 1e3, 4), "ms", b.design_delay_source))
    rows.append(
        ("continuous loops closed through", _num(b.loop_delay_s * 1e3, 4), "ms", "plant + hold")
    )
    rows.append(("sampled check: plant delay", _num(b.plant_delay_s * 1e3, 4), "ms", "hold exact"))
    out = ["Delay budget (each term once)"]
    return out + _table(("term", "value", "unit", "from"), rows)


def _multimass(drive: Drive, st: DriveStatistics) -> list[str]:
    """Natural frequencies, mode shapes per inertia and per shaft, the equivalent model."""
    mm = st.multimass
    assert mm is not None and drive.multimass is not None
    src = drive.multimass
    out = ["Inertias (per unit, reflected to the motor)"]
    rows: list[Row] = []
    for i, name in enumerate(mm.inertia_names):
        rows.append(
            (
                name,
                _num(src.inertias[i]),
                _num(src.gear_ratios[i]),
                _num(src.load_split[i]),
                _written(
                    drive, f"mechanics.inertia[{i}].inertia", f"mechanics.inertia[{i}].inertia_pu"
                ),
            )
        )
    out += _table(("inertia", "J (s)", "GR", "load share", "as written"), rows)
    out += ["", "Shafts"]
    rows = []
    for k, (name, spring) in enumerate(zip(mm.shaft_names, src.springs, strict=True)):
        rows.append(
            (
                name + (" (sensor)" if k == src.sensor_spring else ""),
                f"{mm.inertia_names[spring.a]}-{mm.inertia_names[spring.b]}",
                _num(spring.stiffness),
                _num(spring.damping),
                _written(
                    drive,
                    f"mechanics.spring[{k}].stiffness",
                    f"mechanics.spring[{k}].stiffness_pu",
                ),
            )
        )
    out += _table(("shaft", "between", "K (1/s)", "L (pu)", "as written"), rows)
    out += ["", "Natural frequencies (undamped; * = the mode the equivalent model matches)"]
    rows = []
    for i, f in enumerate(mm.natural_frequencies_hz):
        rows.append(
            (
                f"{i}{'*' if i == mm.selected_mode else ''}",
                f"{f:.2f}",
                f"{2.0 * math.pi * f:.2f}",
                f"{100.0 * mm.motor_share[i]:.3g}" if mm.motor_share[i] > 1e-12 else "0",
                "yes" if mm.visible[i] or i == 0 else "no",
                _num(mm.modal_damping_ratios[i], 3),
            )
        )
    out += _table(("mode", "Hz", "rad/s", "motor share %", "seen at motor", "zeta"), rows)
    modes = range(len(mm.natural_frequencies_hz))
    head = ("inertia", *(f"{i}:{mm.natural_frequencies_hz[i]:.1f}Hz" for i in modes))
    out += ["", "Mode shapes per inertia (largest amplitude 1)"]
    rows = [
        (name, *(_fixed(mm.mode_shapes[i][j]) for i in modes))
        for j, name in enumerate(mm.inertia_names)
    ]
    out += _table(head, rows)
    out += ["", "Modal twist per shaft (difference of the shapes across it)"]
    rows = [
        (name, *(_fixed(mm.shaft_twists[i][k]) for i in modes))
        for k, name in enumerate(mm.shaft_names)
    ]
    out += _table(("shaft", *head[1:]), rows)
    eq = mm.equivalent
    out += ["", f"Equivalent two-inertia model of mode {mm.selected_mode}"]
    rows = [
        ("resonance w0", _num(eq.resonance), "rad/s"),
        ("anti-resonance wz", _num(eq.antiresonance), "rad/s"),
        ("motor inertia J1", _num(eq.motor_inertia), "s"),
        ("load inertia J2", _num(eq.load_inertia), "s"),
        ("stiffness K", _num(eq.stiffness), "1/s"),
        ("damping L", _num(eq.damping), "pu/(rad/s)"),
        ("ripple gain J2/JT", _num(eq.ripple_gain), ""),
    ]
    out += _table(("quantity", "value", "unit"), rows)
    return out


def _sensors(sensors: tuple[SensorResolution, ...]) -> list[str]:
    """Each sensor's count at the regulator output, and a warning naming the fix."""
    from recgen.design.report import sensor_lines

    lines = sensor_lines(sensors)[2:]
    if not lines:
        return []
    out = ["Sensors at the regulator output ([simulation]; one count as a torque step)"]
    out += lines
    out += [f"  warning: {s.sentence()}" for s in sensors if s.limit_cycle]
    return out


def render_text(
    drive: Drive, stats: DriveStatistics, sensors: tuple[SensorResolution, ...] = ()
) -> str:
    """The readable report."""
    where = f" ({drive.config_path})" if drive.config_path else ""
    lines = [f"recgen inspect: drive {drive.name}{where}", ""]
    lines += _parameters(drive)
    lines.append("")
    lines += _statistics(drive, stats)
    lines.append("")
    lines += _delay_budget(drive)
    if stats.multimass is not None:
        lines.append("")
        lines += _multimass(drive, stats)
    if sensors:
        lines.append("")
        lines += _sensors(sensors)
    return "\n".join(lines) + "\n"
