"""Readable text summary of a :class:`recgen.design.Design`: tables and a verdict per loop.

Where the drive is one of the thesis' own (the lab: w0 about 292 rad/s; the
mill stand: about 114 rad/s, both with 8 ms of delay), the thesis' numbers
are printed beside ours, with where they come from.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

from recgen.core.advice import Failure
from recgen.core.whatruns_tables import format_what_runs
from recgen.design.delay_budget import DelayBudget, delay_budget
from recgen.design.loop_vetting import LoopResult

if TYPE_CHECKING:
    from recgen.core.drive import Drive
    from recgen.design import Design
    from recgen.design.notch import NotchDesign
    from recgen.design.rec import RecDesign
    from recgen.design.robustness import Sweep
    from recgen.design.sensors import SensorResolution

__all__ = ["format_design", "format_delay_budget", "thesis_notes", "sensor_lines"]


def _c(z: complex) -> str:
    if abs(z.imag) < 1e-9 * max(abs(z), 1.0):
        return f"{z.real:.2f}"
    return f"{z.real:.2f} {'+' if z.imag >= 0 else '-'} {abs(z.imag):.2f}j"


def _pole_table(title: str, poles: Sequence[complex]) -> list[str]:
    lines = [f"  {title}:"]
    for p in poles:
        mag = abs(p)
        zeta = -p.real / mag if mag > 0 else 1.0
        lines.append(f"    {_c(p):>24s}   |p| {mag:9.2f} rad/s   damping {zeta:6.3f}")
    if not poles:
        lines.append("    (none)")
    return lines


def _num(x: float | None, fmt: str = ".2f", none: str = "-") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return none
    return format(x, fmt)


def _loop_rows(loops: tuple[LoopResult, ...]) -> list[str]:
    head = (
        f"  {'comp':5s} {'plant':44s} {'rates':>7s} {'Pade':>5s} {'exact':>5s} "
        f"{'min zeta':>8s} {'speed pole':>10s} {'tau pk dB@rad/s':>16s} {'w pk dB@rad/s':>15s}"
    )
    rows = [head, "  " + "-" * (len(head) - 2)]
    for r in loops:
        tp, sp = r.torque_response_peak_exact_delay, r.speed_response_peak_exact_delay
        assert tp is not None and sp is not None  # the design's loops are vetted with responses
        rates = f"{r.inner_rad_s:g}/{r.outer_rad_s:g}"
        pade = "yes" if r.stable else "NO"
        exact = "yes" if r.stable_exact_delay else "NO"
        rows.append(
            f"  {r.compensation:5s} {r.plant[:44]:44s} {rates:>7s} {pade:>5s} {exact:>5s} "
            f"{_num(r.min_resonant_damping, '.3f'):>8s} {_num(r.rigid_body_pole_rad_s):>10s} "
            f"{tp.gain_db:7.1f}@{tp.frequency_rad_s:<8.1f} "
            f"{sp.gain_db:6.1f}@{sp.frequency_rad_s:<8.1f}"
        )
    return rows


def _margin_rows(r: LoopResult) -> list[str]:
    rows: list[str] = []
    for s in r.stages:
        m = s.margins
        if m is None:
            continue
        rows.append(
            f"      {s.name:5s} loop: GM {_num(m.gain_margin_db, '.1f')} dB"
            f" @ {_num(m.phase_crossover_rad_s, '.1f')} rad/s, PM {_num(m.phase_margin_deg, '.1f')}"
            f" deg @ {_num(m.gain_crossover_rad_s, '.1f')} rad/s, delay margin "
            f"{_num(None if m.delay_margin_s is None else 1e3 * m.delay_margin_s, '.2f')} ms, "
            f"min|1+L| {m.modulus_margin:.3f}; closed: Pade {'stable' if s.stable else 'UNSTABLE'},"
            f" exact {'stable' if s.stable_exact_delay else 'UNSTABLE'}"
        )
    return rows


def _bandwidth_line(r: LoopResult) -> str:
    """The speed-loop bandwidth over the first anti-resonance (the autotuners' figure)."""
    wz = _num(r.antiresonance_rad_s)
    if r.speed_bandwidth_rad_s is None:
        why = "loop unstable" if not r.stable_exact_delay else "never under -3 dB"
        return f"speed bandwidth: none ({why}); anti-resonance {wz} rad/s"
    return (
        f"speed bandwidth {r.speed_bandwidth_rad_s:.2f} rad/s (-3 dB, reference -> motor "
        f"speed, exact delay) = {_num(r.bandwidth_over_antiresonance, '.3f')} x the first "
        f"anti-resonance {wz} rad/s"
    )


def sensor_lines(sensors: Sequence[SensorResolution]) -> list[str]:
    """Each sensor's count at the regulator output (recgen.design.sensors), and its verdict."""
    if not sensors:
        return []
    out = ["", "Sensors at the regulator output ([simulation]; one count as a torque step):"]
    for s in sensors:
        if not s.quantised or s.torque_per_count_pu is None:
            at = "" if s.per_count is None else f" {s.per_count:.4g} pu per count;"
            out.append(f"  {s.description}:{at} {s.note}")
            continue
        unit = "pu speed" if s.sensor == "tach" else "pu shaft torque"
        if s.sensor == "tach":
            how = f"x gain {s.gain:.4g} (speed regulator, measured speed -> torque)"
        else:
            how = (
                f"x REC gain {s.gain:.4g} (DC {s.torque_per_count_dc_pu:.3g}, resonance "
                f"{s.torque_per_count_resonance_pu:.3g} pu per count)"
            )
        verdict = "CAN SUSTAIN A LIMIT CYCLE" if s.limit_cycle else "fine"
        note = f" ({s.note})" if s.note else ""
        out.append(
            f"  {s.description}: {s.per_count:.4g} {unit} per count{note} {how} = "
            f"{s.torque_per_count_pu:.4g} pu torque per count; clamp {s.clamp_pu:g} pu, "
            f"shaft kick {s.shaft_kick_pu:.3g} pu, allowed {s.allowed_pu:.3g} pu: {verdict}"
        )
    return out


def _close(a: float, b: float, rel: float = 0.03) -> bool:
    return abs(a - b) <= rel * abs(b)


def thesis_notes(design: Design) -> list[str]:
    """The thesis' numbers for the same case, beside ours (lab and mill stand only)."""
    d = design.drive
    w0 = d.mechanics.resonance
    td = delay_budget(d).loop_delay_s  # the thesis' 8 ms is the delay the loops see
    notes: list[str] = []
    if not _close(td, 8e-3):
        return notes
    for r in design.loops:
        z = r.min_resonant_damping
        pairs = ", ".join(f"{100 * p.damping:.1f} %" for p in r.resonant_pairs if p.damping < 0.5)
        rates = (r.inner_rad_s, r.outer_rad_s)
        if _close(w0, 114.0) and rates == (20.0, 10.0) and r.compensation == "notch":
            nd = design.notch
            if (nd.frequency_rad_s, nd.numerator_damping, nd.denominator_damping) == (
                110.0,
                0.1,
                0.2,
            ):
                tp = r.torque_response_peak_exact_delay
                assert tp is not None  # the design's loops are vetted with responses
                notes.append(
                    f"mill notch 110/0.1/0.2 on 20/10: resonant pairs {pairs} here; thesis 16.1: "
                    "'about 10 % and 15 %' (its model was fuller); shaft-torque gain "
                    f"{tp.gain_db:.1f} dB at {tp.frequency_rad_s:.0f} rad/s here, thesis 12 dB "
                    "at 120 rad/s"
                )
        if _close(w0, 114.0) and r.compensation == "none" and rates == (10.0, 5.0):
            top = max(r.resonant_pairs, key=lambda p: -p.damping, default=None)
            if top is not None:
                notes.append(
                    f"mill uncompensated 10/5: resonance {top.frequency_rad_s / (2 * math.pi):.1f}"
                    f" Hz at {100 * top.damping:.2f} % damping, verdict {r.verdict}; thesis 11.3: "
                    "about 20 Hz, stable with the 1st-order Pade, just unstable with the exact "
                    "delay"
                )
        if _close(w0, 114.0) and r.compensation == "none" and rates == (20.0, 10.0):
            m = r.stages[0].margins
            assert m is not None  # the design's loops have every stage's margins
            notes.append(
                f"mill uncompensated 20/10: {r.verdict}; inner-loop phase crossover "
                f"{_num(m.phase_crossover_rad_s, '.0f')} rad/s here, thesis 11.3: the locus "
                "crosses at about 126 rad/s"
            )
        if _close(w0, 114.0) and r.compensation == "rec" and rates == (20.0, 10.0):
            notes.append(
                f"mill REC on 20/10: resonant damping {pairs} (least {_num(z, '.3f')}), speed "
                f"pole {_num(r.rigid_body_pole_rad_s)} rad/s here; thesis 14.2.1: 20-30 % and "
                "10 rad/s"
            )
        if _close(w0, 292.0) and r.compensation == "rec" and rates == (20.0, 10.0):
            notes.append(
                f"lab REC on 20/10: resonant damping {pairs} (least {_num(z, '.3f')}), speed "
                f"pole {_num(r.rigid_body_pole_rad_s)} rad/s here; thesis 8.3 (estimator "
                "dynamics, k = 0.55): 20-30 % and about 13 rad/s"
            )
    if _close(w0, 114.0) and design.rec.dc_block is None and design.rec.dynamics == "compensator":
        notes.append(f"mill 1 - R2(0): {design.rec.derating_db:.2f} dB here, thesis 14.1.1: -4 dB")
    return notes


def fix_lines(failure: str) -> list[str]:
    """The tried fixes of a failure (recgen.stages.advise), one line each, for a console summary."""
    if not isinstance(failure, Failure):
        return []  # a plain sentence: nothing was tried
    figure = failure.figure
    lines = [
        f"      fix: {fix.sentence()}: {figure.name} {figure.value:.3g} -> {fix.figure_after:.3g}"
        + (" (passes)" if fix.meets_limit else "")
        + (f"; but then {fix.side_effects[0]}" if fix.side_effects else "")
        for fix in failure.fixes
        if figure is not None and fix.figure_after is not None
    ]
    if failure.tried and not lines:
        lines.append(f"      ({failure.tried})")
    return lines


def format_delay_budget(budget: DelayBudget) -> list[str]:
    """The delay budget as console rows: each term and its field, the total, who uses what."""
    width = max(len(t.name) for t in budget.terms)
    out = ["Delay budget (each term once):"]
    for t in budget.terms:
        out.append(f"  {t.name:{width}s} {1e3 * t.seconds:7.3f} ms  {t.source}")
    out += [
        f"  {'total':{width}s} {1e3 * budget.total_s:7.3f} ms",
        f"  REC designed for {1e3 * budget.design_delay_s:.3f} ms ({budget.design_delay_source}"
        + (
            f", {1e3 * budget.design_margin_s:+.3f} ms over the total"
            if budget.design_delay_given
            else ""
        )
        + f"); continuous loops closed through {1e3 * budget.loop_delay_s:.3f} ms; sampled "
        f"check through the plant delay {1e3 * budget.plant_delay_s:.3f} ms with the hold exact",
    ]
    return out


def _drive_lines(d: Drive) -> list[str]:
    """The drive as the design saw it: mechanics, torque path and speed regulator."""
    m = d.mechanics
    tr = d.torque_regulator
    sr = d.speed_regulator
    return [
        f"recgen design: {d.name}",
        f"  resonance w0 {m.resonance:.2f} rad/s ({m.resonance / (2 * math.pi):.2f} Hz), "
        f"anti-resonance {m.antiresonance:.2f} rad/s, J_pu {m.total_inertia:.4g} s, "
        f"J2/JT {m.ripple_gain:.3f}, damping ratio {m.damping_ratio:.4f}",
        f"  torque path: {tr.describe()}, delay {1e3 * tr.delay:g} ms outside the "
        f"compensator (Pade order {tr.pade_order}); speed regulator {sr.kind} "
        f"{sr.inner:g}/{sr.outer:g} rad/s",
    ]


def _rec_lines(rec: RecDesign) -> list[str]:
    """The REC's figures, how it was designed, and its pole and zero tables."""
    out = [
        f"REC: {rec.dynamics} dynamics, order {rec.order} (full {rec.full_order}), "
        f"output gain {rec.output_gain:g}, DC block "
        f"{'none' if rec.dc_block is None else f'{rec.dc_block:g} rad/s'}",
        f"  LQR weight {rec.lqr_weight:.6g} -> resonant damping {rec.achieved_damping:.4f} "
        f"(target {rec.target_damping:g}); LTR q {rec.ltr_q:.6g}"
        f"{' (auto)' if rec.ltr_q_auto else ''}",
        f"  zpk gain {rec.gain:.6g}; DC gain {rec.dc_gain:.4f} (offset {rec.load_offset:.3f} pu "
        f"for 1 pu load, clamp {rec.filter.output_clamp}); noise gain {rec.noise_gain:.4g}",
        f"  1 - R2(0) = {rec.one_minus_r2_dc:.4f} ({rec.derating_db:.2f} dB); inner speed gain "
        f"x {rec.derate_inner:.4f}",
        f"  recovery: max error {rec.recovery.max_error:.3g} at "
        f"{rec.recovery.max_error_frequency_rad_s:.1f} rad/s",
    ]
    dm = rec.discrete_model
    if rec.design == "discrete" and dm is not None:
        out += [
            f"  designed in discrete time at {1e3 * dm['sample_time_s']:g} ms on the exact ZOH "
            f"plant, delay {1e3 * dm['delay_s']:g} ms ({dm['delay_source']}) = "
            f"{dm['whole_samples']} samples + {1e3 * dm['fraction_s']:.4g} ms; sections from "
            "the discrete zpk",
            "  poles and loop figures below: s-plane equivalents log(z)/T; "
            + dm["continuous_view"],
        ]
    out += _pole_table("filter poles", rec.poles)
    out += _pole_table("filter zeros", rec.zeros)
    out += _pole_table("state-feedback poles (A - B Km)", rec.state_feedback_poles)
    out += _pole_table("estimator poles (A - Kf C)", rec.estimator_poles)
    out += _pole_table("compensator poles (A - B Km - Kf C)", rec.compensator_poles)
    return out


def _notch_line(nd: NotchDesign) -> str:
    """The notch (or the lag filter that replaces it) in one line."""
    if nd.kind == "notch":
        return (
            f"notch: w {nd.frequency_rad_s:g} rad/s, zn {nd.numerator_damping:g}, "
            f"z0 {nd.denominator_damping:g}, depth {_num(nd.depth_db, '.1f', '-inf')} dB; "
            f"departure angle {nd.departure_angle_deg:.1f} deg "
            f"(unfiltered {nd.departure_angle_unfiltered_deg:.1f})"
        )
    return (
        f"lag filter: {nd.lag_frequency_rad_s:g} rad/s; departure angle "
        f"{nd.departure_angle_deg:.1f} deg (unfiltered {nd.departure_angle_unfiltered_deg:.1f})"
    )


def _loop_lines(design: Design) -> list[str]:
    """The vetted loops: table, then each loop's verdict, resonant pairs and margins."""
    out = [
        "",
        "Loops (successive closure REC -> inner -> outer; poles from the Pade model, "
        "margins and 'exact' with the exact delay; peaks over the resonant band, exact delay):",
    ]
    out += _loop_rows(design.loops)
    for r in design.loops:
        out.append(f"  {r.verdict_line()}")
        for p in r.resonant_pairs:
            out.append(
                f"      resonant pair {_c(p.pole):>22s}: {p.frequency_rad_s:8.2f} rad/s, "
                f"damping {p.damping:.4f}"
            )
        out += _margin_rows(r)
        out.append(f"      {_bandwidth_line(r)}")
    if design.vetting:
        out += ["", "Vetting on fuller or perturbed plants (configured rates, nominal gains):"]
        out += _loop_rows(design.vetting)
        for r in design.vetting:
            out.append(f"  {r.verdict_line()}")
    return out


def _sweep_lines(sw: Sweep) -> list[str]:
    """One robustness sweep: where the damping stays above the floor, then its points."""

    def rng(r: tuple[float, float | None] | None, unit: str = sw.unit) -> str:
        if r is None:
            return "none (nominal is below the floor)"
        lo, hi = r
        return f"{_fmt(lo, unit)} .. {'no lag' if hi is None else _fmt(hi, unit)}"

    out = [
        f"  {sw.parameter}: REC loop >= floor over {rng(sw.rec_loop_range)}; "
        f"speed loops over {rng(sw.speed_loops_range)}",
        f"    {'value':>12s} {'ratio':>6s} {'REC zeta':>8s} {'exact':>5s} {'GM dB':>6s} "
        f"{'PM deg':>6s} {'min|1+L|':>8s} {'speed zeta':>10s} {'exact':>5s}",
    ]
    for p in sw.points:
        mg = p.rec_loop_margins
        out.append(
            f"    {_fmt(p.value, sw.unit):>12s} {_num(p.ratio, '6.3f'):>6s} "
            f"{_num(p.rec_loop_damping, '.3f'):>8s} "
            f"{'yes' if p.rec_loop_stable_exact_delay else 'NO':>5s} "
            f"{_num(mg.gain_margin_db, '.1f'):>6s} {_num(mg.phase_margin_deg, '.1f'):>6s} "
            f"{mg.modulus_margin:8.3f} {_num(p.speed_loops_damping, '.3f'):>10s} "
            f"{'yes' if p.speed_loops_stable_exact_delay else 'NO':>5s}"
        )
    return out


def _verdict_lines(design: Design) -> list[str]:
    """Warnings, then the failed checks with their fixes, or the all-clear."""
    out: list[str] = []
    if design.warnings:
        out += ["", "Warnings:"] + [f"  - {w}" for w in design.warnings]
    out += [""]
    if design.failures:
        out += ["FAILED its own checks:"]
        for f in design.failures:
            out += [f"  - {f}", *fix_lines(f)]
    else:
        out.append("Design OK: every compensated loop at the configured rates is stable.")
    return out


def format_design(design: Design) -> str:
    """The summary printed by ``recgen design``."""
    d = design.drive
    out = [
        *_drive_lines(d),
        "",
        *format_delay_budget(delay_budget(d)),
        "",
        *_rec_lines(design.rec),
        "",
        _notch_line(design.notch),
    ]
    out += _loop_lines(design)
    rob = design.robustness
    if rob is not None:
        out += [
            "",
            f"Robustness (REC fixed; damping floor {rob.damping_floor:g}; 'REC loop' = REC "
            "alone closed, 'speed loops' = all closed):",
        ]
        for sw in rob.sweeps:
            out += _sweep_lines(sw)
    out += format_what_runs(design)
    out += sensor_lines(design.sensors)
    notes = thesis_notes(design)
    if notes:
        out += ["", "Beside the thesis:"] + [f"  {n}" for n in notes]
    out += _verdict_lines(design)
    return "\n".join(out) + "\n"


def _fmt(value: float, unit: str) -> str:
    if unit == "s":
        return f"{1e3 * value:.2f} ms"
    return f"{value:.4g} {unit}"
