"""Turn the pipeline's objects into the sheet's template context (text, decided here).

Each function takes one stage's result (the :class:`~recgen.core.drive.Drive`,
its statistics, the continuous filters and their implementations, the loop
vetting, the verification report) and returns the part of the context that
:mod:`recgen.sheet.render` documents. Numbers are formatted here, once, so
``sheet.html`` and ``sheet.md`` always show the same digits.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from recgen.core.drive import Drive
from recgen.core.drive_form import DriveSection, drive_sections
from recgen.core.filters import ContinuousFilter
from recgen.core.formats import is_fixed
from recgen.core.names import VARIANTS
from recgen.sheet.campbell import HARMONICS, campbell_table
from recgen.sheet.coefficients import CoefficientEntry, CoefficientTable
from recgen.sheet.integer_algorithm import integer_algorithm
from recgen.sheet.precision import precision_rows
from recgen.sheet.render import fmt, fmt_complex, fmt_hex32

if TYPE_CHECKING:
    from recgen.design.delay_budget import DelayBudget
    from recgen.design.delay_margins import Margins
    from recgen.design.loop_vetting import LoopResult
    from recgen.fixedpoint.formats import Implementation
    from recgen.models.stats import DriveStatistics
    from recgen.stages.reports import FilterVerification, LimitCycleResult, VerifyReport

__all__ = [
    "inputs_rows",
    "statistics_rows",
    "delay_budget_context",
    "campbell_context",
    "coefficient_table",
    "difference_equation",
    "filter_context",
    "loop_rows",
    "verification_context",
]

_TWO_PI = 2.0 * math.pi

# config key -> (Drive attribute path, unit shown, scale applied for display)
_FIELDS: dict[str, tuple[str, str, float]] = {
    "drive.torque_base": ("torque_base", "N m", 1.0),
    "drive.speed_base": ("speed_base", "rad/s", 1.0),
    "drive.pole_pairs": ("pole_pairs", "", 1.0),
    "mechanics.motor_inertia": ("mechanics.motor_inertia", "s (J1, pu)", 1.0),
    "mechanics.load_inertia": ("mechanics.load_inertia", "s (J2, pu)", 1.0),
    "mechanics.stiffness": ("mechanics.stiffness", "1/s (K, pu torque/rad)", 1.0),
    "mechanics.damping": ("mechanics.damping", "pu torque/(rad/s) (L)", 1.0),
    "mechanics.resonance": ("mechanics.resonance", "rad/s (w0)", 1.0),
    "mechanics.antiresonance": ("mechanics.antiresonance", "rad/s (wz)", 1.0),
    "mechanics.inertia": ("mechanics.total_inertia", "s (JT, pu)", 1.0),
    "mechanics.damping_ratio": ("mechanics.damping_ratio", "", 1.0),
    "torque_regulator.bandwidth": ("torque_regulator.bandwidth", "rad/s", 1.0),
    "torque_regulator.delay": ("torque_regulator.delay", "ms", 1e3),
    "torque_regulator.pade_order": ("torque_regulator.pade_order", "", 1.0),
    "torque_regulator.order": ("torque_regulator.order", "", 1.0),
    "torque_regulator.damping": ("torque_regulator.damping", "(zr)", 1.0),
    "speed_regulator.type": ("speed_regulator.kind", "", 1.0),
    "speed_regulator.inner": ("speed_regulator.inner", "rad/s", 1.0),
    "speed_regulator.outer": ("speed_regulator.outer", "rad/s", 1.0),
    "speed_regulator.closed_loop": ("speed_regulator.closed_loop", "rad/s", 1.0),
    "speed_regulator.feedforward": ("speed_regulator.feedforward", "rad/s", 1.0),
    "speed_regulator.sample_time": ("speed_regulator.sample_time", "ms", 1e3),
    "simulation.speed_regulator_rate": ("speed_sample_time", "ms (speed regulator period)", 1e3),
    "rec.sample_time": ("rec.sample_time", "ms", 1e3),
    "rec.computation_delay": ("rec.computation_delay", "ms", 1e3),
    "rec.design_delay": ("rec.design_delay", "ms", 1e3),
    "rec.dc_block": ("rec.dc_block", "rad/s", 1.0),
    "rec.sensor_bandwidth": ("rec.sensor_bandwidth", "rad/s", 1.0),
    "rec.output_clamp": ("rec.output_clamp", "pu", 1.0),
    "rec.input_full_scale": ("rec.input_full_scale", "pu", 1.0),
    "rec.output_full_scale": ("rec.output_full_scale", "pu", 1.0),
    "notch.frequency": ("notch.frequency", "rad/s", 1.0),
    "notch.lag_frequency": ("notch.lag_frequency", "rad/s", 1.0),
    "notch.sample_time": ("notch.sample_time", "ms", 1e3),
    "notch.output_clamp": ("notch.output_clamp", "pu", 1.0),
    "notch.input_full_scale": ("notch.input_full_scale", "pu", 1.0),
    "notch.output_full_scale": ("notch.output_full_scale", "pu", 1.0),
}


def _lookup(drive: Drive, path: str) -> object:
    obj: object = drive
    for part in path.split("."):
        obj = getattr(obj, part)
    return obj


def _per_unit_text(drive: Drive, key: str) -> str:
    """The value the design used for config ``key``, with its unit."""
    if key in _FIELDS:
        path, unit, scale = _FIELDS[key]
        value = _lookup(drive, path)
    else:
        section, _, name = key.partition(".")
        holder = {"rec": drive.rec, "notch": drive.notch}.get(section)
        if holder is None or not hasattr(holder, name):
            return "see the statistics" if section == "mechanics" else "-"
        value, unit, scale = getattr(holder, name), "", 1.0
    if value is None:
        return "none"
    if isinstance(value, bool) or isinstance(value, str):
        return str(value)
    if isinstance(value, (int, float)):
        text = fmt(float(value) * scale, 6, unit)
        if key == "drive.speed_base":
            text += f" = {fmt(float(value) * 60.0 / _TWO_PI, 6)} rpm"
        if unit == "rad/s" and key != "drive.speed_base":
            text += f" = {fmt(float(value) / _TWO_PI, 5)} Hz"
        return text
    return str(value)


def inputs_rows(drive: Drive) -> list[dict[str, str]]:
    """One row per config entry: the text as written and the per-unit value used."""
    return [
        {"key": key, "as_written": text, "per_unit": _per_unit_text(drive, key)}
        for key, text in sorted(drive.source.items())
    ]


def statistics_rows(stats: DriveStatistics) -> list[dict[str, str]]:
    """The statistics a drive engineer reads first."""
    hz = 1.0 / _TWO_PI
    rg = stats.resonant_gain
    rows = [
        (
            "Resonance w0",
            f"{fmt(stats.resonance_rad_s, 4)} rad/s = {fmt(stats.resonance_rad_s * hz, 4)} Hz",
            "torque ripple here is amplified",
        ),
        (
            "Anti-resonance wz",
            f"{fmt(stats.antiresonance_rad_s, 4)} rad/s = "
            f"{fmt(stats.antiresonance_rad_s * hz, 4)} Hz",
            "zeros of torque -> motor speed",
        ),
        ("Total inertia JT", fmt(stats.inertia_pu_s, 4, "s"), "time to base speed at 1 pu torque"),
        (
            "Motor / load inertia",
            f"{fmt(stats.motor_inertia_pu_s, 4)} / {fmt(stats.load_inertia_pu_s, 4)} s",
            "J1 / J2, per unit",
        ),
        ("Damping ratio", fmt(stats.damping_ratio, 3), "of the open-loop resonance"),
        (
            "Ripple gain J2/JT",
            fmt(stats.ripple_gain, 3),
            "share of torque ripple reaching the shaft",
        ),
        (
            "Resonant gain",
            "infinite (undamped)"
            if rg is None
            else f"{fmt(rg, 4)} = {fmt(20 * math.log10(rg), 3)} dB",
            "applied torque -> shaft torque at w0",
        ),
        (
            "Torque regulator",
            f"{fmt(stats.torque_bandwidth_rad_s, 4)} rad/s"
            + (
                f", damping {fmt(stats.torque_regulator_damping, 3)}"
                if stats.torque_regulator_order == 2
                else ""
            )
            + f", delay {fmt(stats.delay_s * 1e3, 3)} ms (Pade {stats.pade_order})",
            "lag plus the plant delay (torque path and REC computation; see the delay budget)"
            if stats.torque_regulator_order == 1
            else "second order wr^2/(s^2 + 2 zr wr s + wr^2) plus the plant delay "
            "(see the delay budget)",
        ),
        (
            "Significant time lag",
            fmt(stats.significant_time_lag_s * 1e3, 3, "ms"),
            "departure angle 90 deg (eq. 4.13); keep the lag under half of it",
        ),
        (
            "Departure angle",
            f"{fmt(stats.departure_angle_deg, 4)} deg (no delay "
            f"{fmt(stats.departure_angle_no_delay_deg, 4)} deg)",
            "eq. 4.12: < 90 deg means trouble",
        ),
    ]
    return [{"name": n, "value": v, "note": note} for n, v, note in rows]


def delay_budget_context(budget: DelayBudget | None) -> dict[str, Any]:
    """The delay budget table (None: not shown).

    Each term with the field it comes from, the total, and which delay the REC was
    designed for beside the ones the continuous vetting and the sampled check closed
    their loops through.
    """
    if budget is None:
        return {"available": False, "terms": [], "uses": []}
    terms = [
        {"name": t.name, "source": t.source, "value": fmt(t.seconds * 1e3, 4, "ms")}
        for t in budget.terms
    ]
    over = (
        f", {fmt(budget.design_margin_s * 1e3, 3, 'ms')} over the total on purpose"
        if budget.design_delay_given
        else ""
    )
    uses = [
        {
            "name": "REC designed for",
            "value": fmt(budget.design_delay_s * 1e3, 4, "ms"),
            "note": f"{budget.design_delay_source}{over} (the Pade design model)",
        },
        {
            "name": "Continuous loops vetted at",
            "value": fmt(budget.loop_delay_s * 1e3, 4, "ms"),
            "note": "plant delay plus the hold's half sample, on the whole torque reference",
        },
        {
            "name": "Sampled check vetted at",
            "value": fmt(budget.plant_delay_s * 1e3, 4, "ms"),
            "note": "plant delay; the REC's sampler and hold modelled exactly (counted once)",
        },
    ]
    return {
        "available": True,
        "terms": terms,
        "total": fmt(budget.total_s * 1e3, 4, "ms"),
        "uses": uses,
    }


def _loop_label(loop: LoopResult) -> str:
    comp = {"none": "no compensation", "rec": "REC", "notch": "notch"}.get(
        loop.compensation, loop.compensation
    )
    plant = "" if loop.plant == "two-inertia" else f", {loop.plant}"
    return f"Closed loop, {comp}, {loop.inner_rad_s:g}/{loop.outer_rad_s:g} rad/s{plant}"


def campbell_context(drive: Drive, loops: Sequence[LoopResult] = ()) -> dict[str, Any]:
    """The Campbell table: open-loop resonance, then each vetted loop's least-damped pair."""
    if drive.pole_pairs is None or drive.speed_base is None:
        missing = [
            n
            for n, v in (("pole_pairs", drive.pole_pairs), ("speed_base", drive.speed_base))
            if v is None
        ]
        return {
            "available": False,
            "reason": "the config has no "
            + " and no ".join(f"drive.{m}" for m in missing)
            + "; add it to the [drive] section to get the ripple run speeds",
            "harmonics": [f"x{h}" for h in HARMONICS],
            "base_hz": "-",
            "base_rpm": "-",
            "pole_pairs": "-",
            "lines": [],
        }
    entries = [("Open loop (plant)", drive.mechanics.resonance, drive.mechanics.damping_ratio, "")]
    for loop in loops:
        pairs = list(loop.resonant_pairs)
        if not pairs:
            continue
        pair = min(pairs, key=lambda p: p.damping)
        if not loop.stable:
            note = "loop UNSTABLE"
        elif not loop.stable_exact_delay:
            note = "UNSTABLE with the exact delay"
        else:
            note = ""
        entries.append((_loop_label(loop), pair.frequency_rad_s, pair.damping, note))
    lines = campbell_table(
        [(e[0], e[1], e[2]) for e in entries], drive.pole_pairs, drive.speed_base
    )
    base_rpm = drive.speed_base * 60.0 / _TWO_PI
    out = []
    for line, entry in zip(lines, entries, strict=True):
        cells = []
        for r in line.rows:
            cells.append(
                {
                    "harmonic": r.harmonic,
                    "speed_pu": fmt(r.speed_pu, 3) if r.speed_pu < 10 else fmt(r.speed_pu, 4),
                    "speed_rpm": fmt(r.speed_rpm, 4),
                    "electrical_hz": fmt(r.electrical_hz, 3),
                    "beyond_base": r.speed_pu > 1.0,
                }
            )
        out.append(
            {
                "label": line.label,
                "resonance_hz": fmt(line.resonance_hz, 4),
                "damping": "-" if line.damping is None else fmt(line.damping, 3),
                "note": entry[3],
                "cells": cells,
            }
        )
    return {
        "available": True,
        "reason": "",
        "harmonics": [f"x{h}" for h in HARMONICS],
        "base_hz": fmt(drive.pole_pairs * base_rpm / 60.0, 4),
        "base_rpm": fmt(base_rpm, 5),
        "pole_pairs": str(drive.pole_pairs),
        "lines": out,
    }


def coefficient_table(impl: Implementation, prefix: str, dc_gain: float) -> CoefficientTable:
    """The stored table of one Implementation, word for word in stored order.

    Rows come typed from ``impl.table_rows()`` (section, name, word, real and
    designed value, Q format): the same words, in the same order, as the C's
    table and CRC.
    """
    fixed = impl.is_fixed
    entries = tuple(
        CoefficientEntry(
            section=r.section,
            name=r.name,
            value=r.value,
            designed=r.designed,
            integer=int(r.word) if fixed else None,
            q_format=r.q_format or ("int32" if fixed else impl.variant),
            frac_bits=r.frac_bits,
            shift=r.shift,
        )
        for r in impl.table_rows()
    )
    return CoefficientTable(
        filter=prefix,
        role=impl.role,
        variant=impl.variant,
        crc32=int(impl.crc32),
        sample_time=float(impl.sample_time),
        dc_gain=float(dc_gain),
        entries=entries,
    )


def difference_equation(impls: Sequence[Implementation]) -> list[str]:
    """The arithmetic of each structure present, with its sign convention written out."""
    lines = [
        "Per section: H(z) = (b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2).",
        "Sign convention: a1, a2 are stored as the denominator's own coefficients and are",
        "SUBTRACTED in the recursion (MATLAB/scipy convention; CMSIS-DSP stores -a1, -a2).",
        "A tool whose recursion ADDS its feedback terms (y = ... + A1 y[n-1] + A2 y[n-2])",
        "takes A1 = -a1 and A2 = -a2; b0, b1, b2 are entered as listed.",
        "Sections run in the order listed (s0 first); each section's output feeds the next.",
    ]
    structures = {impl.structure for impl in impls}
    if "df2t" in structures:
        lines += [
            "Float variants (f64, f32), direct form II transposed, per unit in and out:",
            "  y[n] = b0*x[n] + s1;  s1 = b1*x[n] - a1*y[n] + s2;  s2 = b2*x[n] - a2*y[n]",
        ]
        if any(im.first_order(i) for im in impls for i in range(len(im.sections))):
            lines += [
                "  A section with b2 = a2 = 0 runs s1 = b1*x[n] - a1*y[n] (s2 stays 0): the zero",
                "  terms are not computed (docs/arithmetic.md: it differs only in a zero's sign).",
            ]
    if "df1" in structures:
        lines += [
            "Fixed-point variants (q31, q15), direct form I, int32 words, int64 accumulator:",
            "  acc  = b0*x[n] + b1*x[n-1] + b2*x[n-2] - a1*y[n-1] - a2*y[n-2]",
            "  y[n] = sat32(floor((acc + 2^(q-1)) / 2^q)),  q = 31 - shift  (round half up)",
            "  Coefficient word = round(value * 2^q), format Q<shift>.<q> (sign + shift + q bits).",
            "  Words: 2^31 = input full scale at the first section, output full scale at the last.",
            "  q15: x32 = x16 * 65536 in; y16 = sat16(floor((y32 + 2^15) / 2^16)) out.",
            "  This is the plain kernel; q31 sections may run residue feedback and carry",
            "  residues on: the exact integer algorithm of each fixed-point variant, section",
            "  by section, follows its coefficient table.",
        ]
    clamps = sorted(
        {(impl.variant, impl.clamp_word) for impl in impls if impl.clamp_word is not None}
    )
    if clamps:
        lines.append(
            "Output clamp applied last: "
            + ", ".join(f"{v} +-{_exact(c)}" for v, c in clamps)
            + " (output words for q31/q15; pu for f64/f32)."
        )
    return lines


def _exact(x: float | int) -> str:
    """An integer-valued number in full (a word to type), else 8 significant figures."""
    if isinstance(x, bool):
        return str(x)
    if isinstance(x, int) or (math.isfinite(float(x)) and float(x) == round(float(x))):
        return str(int(x))
    return fmt(float(x), 8)


def _zpk_lists(filt: ContinuousFilter) -> dict[str, Any]:
    def shown(roots: Iterable[complex]) -> list[str]:
        return [
            fmt_complex(r, 6)
            for r in sorted(
                (complex(r) for r in roots if complex(r).imag >= 0), key=lambda r: (abs(r), r.imag)
            )
        ]

    def with_conj(roots: Iterable[complex]) -> list[str]:
        return [t if "j" not in t else t.replace(" + ", " \u00b1 ") for t in shown(roots)]

    return {
        "gain": fmt(filt.gain, 8),
        "zeros": with_conj(filt.zeros),
        "poles": with_conj(filt.poles),
    }


def _filter_summary_rows(
    filt: ContinuousFilter, dc: float, summary: Sequence[tuple[str, str]]
) -> list[tuple[str, str]]:
    """The filter's headline facts, in the order the sheet lists them."""
    return [
        ("Order", str(filt.order)),
        (
            "Sample time",
            f"{fmt(filt.sample_time * 1e3, 6)} ms ({fmt(1.0 / filt.sample_time, 6)} Hz)",
        ),
        ("DC gain", fmt(dc, 6) + ("" if dc >= 0 else " (negative: output opposes the input)")),
        (
            ("Discretisation", "none: designed in discrete time, sections from its own zpk")
            if filt.designed_discrete is not None
            else (
                "Bilinear prewarp",
                "none (plain transform)"
                if filt.prewarp is None
                else f"{fmt(filt.prewarp, 6)} rad/s = {fmt(filt.prewarp / _TWO_PI, 5)} Hz",
            )
        ),
        ("Input full scale", fmt(filt.input_full_scale, 6, "pu")),
        ("Output full scale", fmt(filt.output_full_scale, 6, "pu")),
        (
            "Output clamp",
            "none" if filt.output_clamp is None else f"+-{fmt(filt.output_clamp, 6)} pu",
        ),
        *summary,
    ]


def _storage_texts(filt: ContinuousFilter, impl: Implementation) -> tuple[str, str]:
    """How a table's words are stored, and (fixed point) how they scale pu at the interface."""
    if impl.is_fixed:
        stored = (
            "b0 b1 b2 a1 a2 shift per section, then the output gain and its shift. "
            "Enter the Integer column; Q<m>.<n> means value = integer / 2^n, and the "
            "shift is m."
        )
        note = (
            f"Interface: {_exact(impl.input_scale)} words per pu in "
            f"(2^31 / input full scale {fmt(filt.input_full_scale, 6)} pu), "
            f"{_exact(impl.output_scale)} words per pu out "
            f"(2^31 / output full scale {fmt(filt.output_full_scale, 6)} pu)"
            + (
                f"; {impl.variant} samples are the top {impl.word_bits} bits of these words."
                if impl.word_bits != 32
                else "."
            )
        )
    else:
        stored = (
            "b0 b1 b2 a1 a2 dc_gain per section, then the output gain. dc_gain is the "
            "section's DC gain, used only to start the filter in steady state "
            "(init_steady): it is not a coefficient to enter. Signals in pu."
        )
        note = ""
    return stored, note


def _coefficient_rows(table: CoefficientTable) -> list[dict[str, str]]:
    """A coefficient table's entries as the sheet's text cells."""
    return [
        {
            "section": e.section,
            "name": e.name,
            "value": repr(float(e.value)) if e.q_format != "int32" else "-",
            "integer": "-" if e.integer is None else str(e.integer),
            "q_format": e.q_format,
            "shift": "-" if e.shift is None else str(e.shift),
        }
        for e in table.entries
    ]


def _table_context(
    filt: ContinuousFilter,
    impl: Implementation,
    table: CoefficientTable,
    earlier: Sequence[CoefficientTable],
    prefix: str,
    m4f: Mapping[str, Mapping[str, Any]] | None,
) -> dict[str, Any]:
    """One variant's coefficient table; ``same_as`` names an earlier variant with the same words."""
    structure = {"df1": "Direct form I, integer", "df2t": "Direct form II transposed, float"}
    stored, note = _storage_texts(filt, impl)
    same_as = next(
        (u.variant for u in earlier if u.crc32 == table.crc32 and u.entries == table.entries),
        "",
    )
    return {
        "variant": table.variant,
        "same_as": same_as,
        "crc32": fmt_hex32(table.crc32),
        "structure": f"{structure.get(impl.structure, impl.structure)}; "
        f"{len(impl.sections)} section(s), stored as {stored}",
        "note": note,
        "algorithm": integer_algorithm(impl, prefix),
        "precision": precision_rows(impl, (m4f or {}).get(impl.variant)),
        "rows": _coefficient_rows(table),
    }


def _drive_form_context(
    sections: Sequence[DriveSection], gain: float, notes: list[str]
) -> dict[str, Any]:
    """The filter read as drive-parameter sections (Hz and damping per section)."""
    return {
        "sections": [
            {
                "index": s.index,
                "kind": s.kind,
                "fits": s.fits,
                "numerator_hz": fmt(s.numerator_hz, 5),
                "numerator_damping": fmt(s.numerator_damping, 4),
                "denominator_hz": fmt(s.denominator_hz, 5),
                "denominator_damping": fmt(s.denominator_damping, 4),
                "note": s.note,
            }
            for s in sections
        ],
        "gain": fmt(gain, 6),
        "notes": notes,
    }


def filter_context(
    filt: ContinuousFilter,
    impls: Sequence[Implementation],
    prefix: str,
    title: str,
    summary: Sequence[tuple[str, str]] = (),
    plots: Sequence[Mapping[str, str]] = (),
    m4f: Mapping[str, Mapping[str, Any]] | None = None,
) -> tuple[dict[str, Any], list[CoefficientTable]]:
    """One filter's section of the sheet and its coefficient tables (for the CSV/JSON).

    ``m4f``: variant -> this filter's ``--core cortex-m4f`` entry of the verify report.
    """
    sections, gain, notes = drive_sections(filt)
    dc = filt.dc_gain
    rows = _filter_summary_rows(filt, dc, summary)
    tables = [coefficient_table(impl, prefix, dc) for impl in impls]
    table_ctx = [
        _table_context(filt, impl, t, tables[:i], prefix, m4f)
        for i, (impl, t) in enumerate(zip(impls, tables, strict=True))
    ]
    ctx = {
        "title": title,
        "prefix": prefix,
        "role": filt.role,
        "summary": [{"name": n, "value": v} for n, v in rows],
        "zpk": _zpk_lists(filt),
        "drive_form": _drive_form_context(sections, gain, notes),
        "difference_equation": difference_equation(impls),
        "tables": table_ctx,
        "plots": list(plots),
    }
    return ctx, tables


def _margin_text(m: Margins | None, which: str) -> str:
    """A stage's exact-delay margin; "-" where it was not computed (Stage.margins None)."""
    if m is None:
        return "-"
    if which == "gain":
        v = m.gain_margin_db
        return "inf" if v is None else f"{fmt(v, 3)} dB"
    v = m.phase_margin_deg
    return "inf" if v is None else f"{fmt(v, 3)} deg"


def _bandwidth_text(loop: LoopResult) -> str:
    """Speed-loop bandwidth (-3 dB, reference -> speed) and its ratio to the anti-resonance."""
    bw, ratio = loop.speed_bandwidth_rad_s, loop.bandwidth_over_antiresonance
    if bw is None:
        return "-" if loop.stable_exact_delay else "none (unstable)"
    text = f"{fmt(bw, 3)} rad/s"
    return text if ratio is None else f"{text} ({fmt(ratio, 2)} wz)"


def loop_rows(
    loops: Sequence[LoopResult], failed: Sequence[LoopResult] = ()
) -> list[dict[str, Any]]:
    """The closed-loop table: one row per vetted loop, with its one-line verdict."""
    rows = []
    failed_ids = {id(x) for x in failed}
    for loop in loops:
        pairs = (
            "; ".join(
                f"{fmt(p.frequency_rad_s / _TWO_PI, 4)} Hz, {fmt(p.damping, 3)}"
                for p in loop.resonant_pairs
            )
            or "none"
        )
        # the tightest stage margin, all loops closed last
        stage = loop.final
        verdict_text = {
            "stable": "stable",
            "marginal": "MARGINAL (exact-delay margins small)",
            "pade-only": "UNSTABLE with the exact delay",
            "unstable": "UNSTABLE",
        }.get(loop.verdict, loop.verdict)
        z = loop.min_resonant_damping
        if z is not None:
            verdict_text += f"; min damping {fmt(z, 3)}"
        rb = loop.rigid_body_pole_rad_s
        if rb is not None and loop.rigid_body_target_rad_s:
            off = rb / loop.rigid_body_target_rad_s - 1.0
            verdict_text += f"; speed pole {100 * off:+.0f} % off target"
        if not loop.configured:
            verdict_text += " (alternative rates)"
        rows.append(
            {
                "compensation": loop.compensation
                + ("" if loop.plant == "two-inertia" else f" ({loop.plant})"),
                "rates": f"{loop.inner_rad_s:g}/{loop.outer_rad_s:g}",
                "stable": "yes" if loop.stable else "NO",
                "stable_exact": "yes" if loop.stable_exact_delay else "NO",
                "pairs": pairs,
                "rigid_body": fmt(rb, 4),
                "gain_margin": _margin_text(stage.margins, "gain"),
                "phase_margin": _margin_text(stage.margins, "phase"),
                "bandwidth": _bandwidth_text(loop),
                "verdict": verdict_text,
                "ok": id(loop) not in failed_ids and (loop.compensation == "none" or loop.stable),
            }
        )
    return rows


_VARIANT_ORDER = {v: i for i, v in enumerate(VARIANTS)}


def _unchecked_row(f: FilterVerification) -> dict[str, Any]:
    """A filter that produced no samples (it did not compile or run): dashes and its failures."""
    return {
        "filter": f.name,
        "variant": f.variant,
        "bit_exact": "-",
        "samples": "-",
        "max_error": "-",
        "max_lsb": "-",
        "rms_error": "-",
        "rms_lsb": "-",
        "fr_db": "-",
        "fr_deg": "-",
        "overflow": "-",
        "overflow_note": "",
        "headroom": "-",
        "limit_cycle": "-",
        "limit_note": "; ".join(f.failures),
        "ok": f.passed,
    }


def _overflow_texts(f: FilterVerification, fixed: bool) -> tuple[str, str]:
    """The overflow verdict and its headroom note (floats cannot overflow a word)."""
    if not fixed:
        return "n/a (float)", ""
    if f.overflow_free:
        return "proved", f"{fmt(f.headroom_bits, 3)} bits headroom"
    return "NOT PROVED", ""


def _limit_cycle_note(lc: LimitCycleResult | None, fixed: bool, unit: str) -> str:
    """The zero-input tail against its bound: in LSB for integers, in pu for floats."""
    if lc is None:
        return ""
    if fixed:
        return f"{fmt(lc.max_lsb, 2)} {unit}, bound {fmt(lc.bound_lsb, 3)}"
    # floats have no LSB: the tail and its derived bound in pu
    return f"{fmt(lc.max_pu, 2)} pu, bound {fmt(lc.bound_pu, 3)} pu"


def _verified_row(f: FilterVerification) -> dict[str, Any]:
    """A filter that ran: its errors, overflow proof and limit-cycle test as text cells."""
    be = f.bit_exact
    lc = f.limit_cycle
    fixed = is_fixed(f.variant)
    unit = "LSB"
    overflow, overflow_note = _overflow_texts(f, fixed)
    limit = "none" if lc is not None and lc.passed else "FOUND"
    limit_note = _limit_cycle_note(lc, fixed, unit)
    return {
        "filter": f.name,
        "variant": f.variant,
        "bit_exact": "n/a (float)" if be is None else ("yes" if be else "NO"),
        "samples": str(f.samples),
        "max_error": f"{fmt(f.max_abs_error, 3)} pu",
        "max_lsb": f"{fmt(f.max_error_lsb, 3)} {unit}"
        if fixed
        else f"u = {fmt(f.unit_roundoff, 3)}",
        "rms_error": fmt(f.rms_error, 3),
        "rms_lsb": fmt(f.rms_error_lsb, 3) if fixed else "n/a (float)",
        "fr_db": fmt(f.fr_max_db_error, 2),
        "fr_deg": fmt(f.fr_max_deg_error, 2),
        "overflow": overflow,
        "overflow_note": overflow_note,
        "headroom": "-" if f.headroom_bits is None else f"{fmt(f.headroom_bits, 3)} bits",
        "limit_cycle": limit,
        "limit_note": limit_note,
        "ok": f.passed,
    }


def _compiler_notes(report: VerifyReport) -> list[str]:
    """One note per compiler outcome, naming the variants it applies to."""
    by_compiler: dict[str, list[str]] = {}
    for c in report.compilers:
        status = c.get("status")
        key = (
            f"compiled with {c.get('version')}"
            if status == "ok"
            else f"{c.get('compiler')} skipped: {c.get('reason')}"
            if status == "skipped"
            else f"{c.get('compiler')} FAILED to compile"
        )
        by_compiler.setdefault(key, []).append(str(c.get("variant")))
    return [
        f"{key} ({', '.join(sorted(set(vs), key=lambda v: _VARIANT_ORDER.get(v, 9)))})"
        for key, vs in sorted(by_compiler.items())
    ]


def verification_context(report: VerifyReport | None) -> dict[str, Any]:
    """The verification summary from a ``recgen verify`` report (or why there is none)."""
    if report is None or not report.ran:
        return {
            "available": False,
            "reason": (report.reason if report is not None else "") or "verification did not run",
            "rows": [],
            "notes": [],
        }
    rows = [
        _verified_row(f) if f.samples is not None else _unchecked_row(f) for f in report.filters
    ]
    rows.sort(key=lambda r: (r["filter"], _VARIANT_ORDER.get(r["variant"], 9)))
    notes = _compiler_notes(report)
    notes.extend(report.failures)  # sentences that name filter and variant, then the cores'
    cores = list(report.cortex_m or ())
    return {
        "available": True,
        "reason": "",
        "rows": rows,
        "notes": notes,
        "cores": core_rows(cores),
        "core_compiler": next((e["compiler"] for e in cores if "compiler" in e), ""),
    }


def core_rows(entries: list[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """``recgen build --core``: each filter as it ran on an emulated Cortex-M core."""
    rows = []
    order = _VARIANT_ORDER
    for e in sorted(
        entries, key=lambda e: ("skipped" in e, e["core"], e["filter"], order.get(e["variant"], 9))
    ):
        ran = "skipped" not in e and "error" not in e

        def cell(key: str, digits: str = ".1f", e: Mapping[str, Any] = e, ran: bool = ran) -> str:
            return format(e[key], digits) if ran else "-"

        rows.append(
            {
                "core": e["core"],
                "filter": e["filter"],
                "variant": e["variant"],
                "opt": e["opt"],
                "bit_exact": "-" if "skipped" in e else ("yes" if e["bit_exact"] else "NO"),
                "step": cell("step_instructions_per_call"),
                "step_cycles": cell("step_cycles_per_call"),
                "process": cell("process_instructions_per_sample"),
                "process_cycles": cell("process_cycles_per_sample"),
                "code": cell("code_bytes", "d"),
                "note": e.get("skipped") or e.get("error", ""),
                "ok": "skipped" in e or bool(e["bit_exact"]),
            }
        )
    return rows
