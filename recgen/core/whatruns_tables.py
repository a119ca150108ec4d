"""Tables of what runs: sampled loops per variant, chapter 7 margins, the control chart.

One set of row builders for both the text summary of ``recgen design``
(:func:`format_what_runs`) and the coefficient sheet
(:mod:`recgen.sheet.whatruns`), so the two cannot drift apart. Cells are
already formatted strings.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from recgen.core.drive import Drive
    from recgen.design import Design
    from recgen.design.control_chart import ControlChart
    from recgen.design.margins_ch7 import Chapter7
    from recgen.design.sampled import SampledLoop

__all__ = [
    "sampled_rows",
    "sampled_plant_notes",
    "sensor_rows",
    "chapter7_rows",
    "safe_range_rows",
    "chart_rows",
    "compare_filter_rows",
    "compare_loop_rows",
    "compare_title",
    "format_what_runs",
    "rates_text",
    "chart_stability_rows",
    "chart_caption",
]

SAMPLED_HEAD = (
    "loop",
    "as",
    "stable",
    "min zeta",
    "GM dB",
    "PM deg",
    "disk GM dB",
    "disk PM deg",
    "delay margin",
    "frame",
)
SENSOR_HEAD = (
    "sensor",
    "per count",
    "gain to torque",
    "torque per count (pu)",
    "clamp (pu)",
    "allowed (pu)",
    "verdict",
)
SAFE_HEAD = (
    "dynamics",
    "delay (floor)",
    "max delay (exact)",
    "torque bandwidth",
    "stiffness",
    "resonance",
    "lag from",
)
CHART_HEAD = (
    "compensation",
    "speed low",
    "speed nominal",
    "speed high",
    "torque low",
    "torque nominal",
    "torque high",
    "torque diff",
    "ellipse axes",
    "angle",
)
CHART_STABILITY_HEAD = ("compensation", "nominal loop", "stable draws", "share", "95 % interval")

#: One table row: already formatted cells.
Row = tuple[str, ...]
#: design.json's ``compare`` object (:func:`recgen.stages.compare.compare_designs`), JSON-shaped.
Comparison = dict[str, Any]


def _n(x: float | None, fmt: str = ".2f", none: str = "-") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return none
    return format(x, fmt)


def _delay_cell(r: SampledLoop) -> str:
    """Delay margin as "2.43 ms (2.4 T)": seconds and samples of the loop's period."""
    d = r.delay_margin_s
    if d is None or not math.isfinite(d):
        return "-"
    return f"{1e3 * d:.2f} ms ({d / r.frame_period_s:.1f} T)"


def sampled_rows(design: Design) -> list[Row]:
    """Continuous vs discrete vs each variant, per configured-rate design-plant loop."""
    rows: list[Row] = []
    for loop, s in zip(design.loops, design.sampled, strict=False):
        label = f"{loop.compensation} {loop.inner_rad_s:g}/{loop.outer_rad_s:g}"
        same = s.continuous_loop(loop)  # on the plant sampled (the chain of a multi-mass drive)
        ok = same.stable and same.stable_exact_delay
        rows.append(
            (
                label,
                "continuous",
                "yes" if ok else "NO",
                _n(same.min_resonant_damping, ".3f"),
                _n(s.continuous_gain_margin_db, ".1f"),
                _n(s.continuous_phase_margin_deg, ".1f"),
                "-",
                "-",
                "-",
                "-",
            )
        )
        for name, r in (("discrete", s.discrete), *s.variants.items()):
            rows.append(
                (
                    label,
                    name,
                    "yes" if r.stable else "NO",
                    _n(r.min_resonant_damping, ".3f"),
                    _n(r.gain_margin_db, ".1f"),
                    _n(r.phase_margin_deg, ".1f"),
                    _n(r.disk_gain_margin_db, ".1f"),
                    _n(r.disk_phase_margin_deg, ".1f"),
                    _delay_cell(r),
                    f"{1e3 * r.frame_period_s:g} ms",
                )
            )
        for v, why in s.errors.items():
            rows.append((label, v, "not implementable", why, *("-",) * (len(SAMPLED_HEAD) - 4)))
    return rows


def sampled_plant_notes(design: Design) -> list[str]:
    """What plant the sampled loops close on, and why their figures differ from the design's.

    A multi-mass drive's REC and notch are designed and vetted (the Loops table, the
    chart, the robustness sweeps) on the two-inertia equivalent; the sampled loops run
    on the full chain, the plant ``recgen simulate`` runs. Per configured loop, the
    three figures side by side, so a reader sees where the equivalent's verdict and the
    drive's part.
    """
    chain = next((s for s in design.sampled if s.continuous is not None), None)
    if chain is None:
        return []
    out = [
        f"sampled on the full multi-mass chain ({chain.plant_note}), the plant "
        "recgen simulate runs; the 'continuous' rows are the chain's continuous loop. The "
        "Loops table, the control chart and the robustness sweeps use the two-inertia "
        "equivalent; the REC is designed on it."
    ]
    for loop, s in zip(design.loops, design.sampled, strict=False):
        if loop.compensation == "none" or not loop.configured or "f64" not in s.variants:
            continue
        chain_damping = s.continuous_loop(loop).min_resonant_damping
        run = s.variants["f64"].min_resonant_damping
        out.append(
            f"{loop.compensation} {loop.inner_rad_s:g}/{loop.outer_rad_s:g}: least resonant "
            f"damping {_n(loop.min_resonant_damping, '.3f')} on the equivalent (continuous), "
            f"{_n(chain_damping, '.3f')} on the chain (continuous), {_n(run, '.3f')} on the chain "
            "as sampled (f64)"
        )
    out.append(
        "why they differ: the equivalent keeps one mode, so the chain's other modes and "
        "its own first-mode shape change the phase the loops see around the resonance; "
        "the sampled loop adds the filters' discrete sections, the speed regulator's "
        "forward-rectangle integrator and the exact hold (the continuous loops carry the "
        "hold as half a sample of delay). recgen simulate closes the sampled chain: in its "
        "linear range (no clamp, ideal sensors) it rings as the sampled rows; clamps and "
        "sensor counts are where it can differ"
    )
    return out


def sensor_rows(design: Design) -> list[Row]:
    """Each sensor of ``[simulation]`` as a torque step at the regulator output (design.sensors)."""
    rows: list[Row] = []
    for s in design.sensors:
        if not s.quantised or s.torque_per_count_pu is None:
            per = "-" if s.per_count is None else f"{s.per_count:.4g}"
            rows.append((s.description, per, "-", "-", "-", "-", s.note))
            continue
        unit = "pu speed" if s.sensor == "tach" else "pu torque"
        verdict = f"CAN SUSTAIN A LIMIT CYCLE: {s.fix}" if s.limit_cycle else "fine"
        rows.append(
            (
                s.description,
                f"{s.per_count:.4g} {unit}",
                f"{s.gain:.4g}",
                f"{s.torque_per_count_pu:.4g}",
                _n(s.clamp_pu, "g"),
                f"{s.allowed_pu:.3g}",
                verdict,
            )
        )
    return rows


def chapter7_rows(design: Design) -> dict[str, Any]:
    """Multiplicative margin, the 300 rad/s lag, lag and output-gain sweeps as cells."""
    c = _chapter7(design)
    return {
        "margin": (
            f"min |1 + 1/G| = {c.multiplicative_margin_min:.3f} "
            f"({20 * math.log10(c.multiplicative_margin_min):.1f} dB) at "
            f"{c.multiplicative_margin_at_rad_s:.1f} rad/s"
        ),
        "thesis_lag": (
            f"{c.thesis_lag.lag_rad_s:.0f} rad/s lag: eq. 7.17 margin "
            f"{c.thesis_lag.margin_db:.1f} dB at "
            f"{c.thesis_lag.at_rad_s:.1f} rad/s; REC loop damping "
            f"{_n(c.thesis_lag.damping, '.3f')}, exact delay "
            f"{'stable' if c.thesis_lag.stable_exact_delay else 'UNSTABLE'}"
        ),
        "lag": [
            (
                f"{p.lag_rad_s:.0f}",
                f"{p.ratio_to_resonance:.2f}",
                f"{p.margin_db:.1f}",
                _n(p.damping, ".3f"),
                "yes" if p.stable_exact_delay else "NO",
            )
            for p in c.lag_sweep
        ],
        "gain": [
            (
                f"{p.factor:.2f}",
                f"{p.output_gain:.3f}",
                _n(p.damping, ".3f"),
                "yes" if p.stable_exact_delay else "NO",
            )
            for p in c.gain_sweep
        ],
    }


def _chapter7(design: Design) -> Chapter7:
    """The design's chapter 7 margins (asked for only of a design that has them)."""
    if design.chapter7 is None:
        raise ValueError("the design has no chapter 7 margins")
    return design.chapter7


def _control_chart(design: Design) -> ControlChart:
    """The design's control chart (asked for only of a design that has one)."""
    if design.control_chart is None:
        raise ValueError("the design has no control chart")
    return design.control_chart


def _range_text(r: tuple[float, float] | None, fmt: str, scale: float = 1.0, unit: str = "") -> str:
    """``"lo .. hi unit"`` of a safe range, scaled for display; ``"none"`` without one."""
    if r is None:
        return "none"
    return f"{format(r[0] * scale, fmt)} .. {format(r[1] * scale, fmt)}{unit}"


def safe_range_rows(design: Design) -> list[Row]:
    """The safe-range table, one row per dynamics choice."""
    rng = _range_text
    rows: list[Row] = []
    for s in _chapter7(design).safe_ranges:
        name = s.dynamics + (" (configured)" if s.designed else "")
        if s.error:
            rows.append((name, f"not designable: {s.error}", "", "", "", "", ""))
            continue
        rows.append(
            (
                name,
                rng(s.delay_s, ".2f", 1e3, " ms"),
                (">= " if s.max_delay_open_ended else "")
                + _n(None if s.max_delay_exact_s is None else 1e3 * s.max_delay_exact_s, ".2f")
                + " ms",
                rng(s.torque_bandwidth_rad_s, ".0f", 1.0, " rad/s"),
                rng(s.stiffness_ratio, ".0f", 100.0, " %"),
                rng(s.resonance_ratio, ".0f", 100.0, " %"),
                "none" if s.min_lag_rad_s is None else f"{s.min_lag_rad_s:.0f} rad/s",
            )
        )
    return rows


def chart_rows(design: Design) -> list[Row]:
    """Low/Nominal/High of both peaks per compensation (tables 17-1/17-2), 17-3's difference,
    and the stable share of the draws with its interval.

    An unstable nominal loop has no peak: its cells say "unstable"; low/high and
    the ellipse are those of the stable draws ("-" with fewer than three).
    """
    cc = _control_chart(design)
    diff = cc.differences_db()
    rows: list[Row] = []
    for comp, ch in cc.charts.items():
        sp, tp, e = ch.speed_peak_db, ch.torque_peak_db, ch.ellipse
        nominal = "unstable" if ch.nominal_stable is False else None
        d = None if comp == "none" else diff[comp]["torque_peak_db"]
        rows.append(
            (
                comp,
                _n(sp.low, ".1f"),
                nominal or _n(sp.nominal, ".1f"),
                _n(sp.high, ".1f"),
                _n(tp.low, ".1f"),
                nominal or _n(tp.nominal, ".1f"),
                _n(tp.high, ".1f"),
                "-" if d is None else f"{d:+.1f}",
                "-" if e is None else f"{e.axes[0]:.2f} x {e.axes[1]:.2f}",
                "-" if e is None else f"{e.angle_deg:.1f}",
            )
        )
    return rows


COMPARE_FILTER_HEAD = (
    "design",
    "order",
    "poles (rad/s)",
    "zeros (rad/s)",
    "gain at w0 dB",
    "phase at w0 deg",
    "least sampled zeta",
    "meets floor",
)
COMPARE_LOOP_HEAD: Row = ("design", "loop", "continuous zeta", "variant", "stable", "min zeta")
COMPARE_LOOP_HEAD += ("GM dB", "PM deg")


def _roots(values: Iterable[tuple[float, float]]) -> str:
    """``a``, ``a +- bj`` for the upper half plane and real roots, as the sheet prints them."""
    out = []
    for re, im in values:
        if im < 0.0:
            continue
        out.append(f"{re:.1f}" if im == 0.0 else f"{re:.1f} +- {im:.1f}j")
    return ", ".join(out) if out else "none"


def compare_title(compare: Comparison) -> str:
    """The sentence above the comparison tables."""
    return (
        f"Continuous against discrete REC design (configured: {compare['configured']}; "
        f"{compare['criterion']}; floor {compare['damping_floor']:g}). Poles and zeros: the "
        "continuous filter, or the discrete design's continuous view (inverse bilinear); "
        "gain and phase at w0: of the discrete filter that runs"
    )


def compare_filter_rows(compare: Comparison) -> list[Row]:
    """One row per design: the filter and its verdict (an undesignable one says why)."""
    rows: list[Row] = []
    for kind, e in compare["designs"].items():
        name = kind + (" (configured)" if kind == compare["configured"] else "")
        if e.get("error"):
            rows.append((name, "-", "not designable", e["error"], "-", "-", "-", "NO"))
            continue
        least = "unstable" if e["unstable_sampled"] else _n(e["least_sampled_damping"], ".3f")
        rows.append(
            (
                name,
                str(e["order"]),
                _roots(e["poles_rad_s"]),
                _roots(e["zeros_rad_s"]),
                _n(e["gain_at_resonance_db"], ".2f"),
                _n(e["phase_at_resonance_deg"], ".1f"),
                least,
                "yes" if e["meets_floor"] else "NO",
            )
        )
    return rows


def chart_stability_rows(design: Design) -> list[Row]:
    """Per compensation: the nominal loop's verdict, the stable draws, their share and interval."""
    cc = _control_chart(design)
    rows: list[Row] = []
    for comp, ch in cc.charts.items():
        if ch.stable_fraction is None or ch.stable_fraction_ci is None:
            rows.append((comp, "not checked", "-", "-", "-"))
            continue
        lo, hi = ch.stable_fraction_ci
        rows.append(
            (
                comp,
                "stable" if ch.nominal_stable else "unstable",
                f"{ch.stable_draws}/{cc.draws}",
                f"{100.0 * ch.stable_fraction:.1f} %",
                f"{100.0 * lo:.1f}-{100.0 * hi:.1f} %",
            )
        )
    return rows


def compare_loop_rows(compare: Comparison) -> list[Row]:
    """Per design, REC loop and variant: the sampled loop's damping and margins."""
    rows: list[Row] = []
    for kind, e in compare["designs"].items():
        for loop in e.get("loops", ()):
            label = f"rec {loop['inner_rad_s']:g}/{loop['outer_rad_s']:g}"
            if loop["configured"]:
                label += " (configured)"
            cont = loop["continuous"]
            z_c = _n(cont["min_resonant_damping"], ".3f") if cont["stable"] else "unstable"
            for v, r in loop["sampled"].items():
                rows.append(
                    (
                        kind,
                        label,
                        z_c,
                        v,
                        "yes" if r["stable"] else "NO",
                        _n(r["min_resonant_damping"], ".3f"),
                        _n(r["gain_margin_db"], ".1f"),
                        _n(r["phase_margin_deg"], ".1f"),
                    )
                )
            for v, why in loop["errors"].items():
                rows.append((kind, label, z_c, v, "not implementable", why, "-", "-"))
    return rows


def chart_caption(cc: ControlChart) -> str:
    """How the draws were checked for stability, for the text summary and the sheet."""
    if cc.stability is None:
        return "stability of the draws not checked"
    return (
        f"each draw's closed loop checked for stability: {cc.stability}; peaks, low/high and "
        f"ellipse over the stable draws only; a compensated loop with more than "
        f"{100.0 * cc.max_unstable:g} % unstable draws ([chart] max_unstable) fails"
    )


def _table(head: Row, rows: list[Row]) -> list[str]:
    widths = [
        max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(head)
    ]
    fmt = "  ".join(f"{{:{w}s}}" for w in widths)
    out = ["  " + fmt.format(*head), "  " + "-" * (sum(widths) + 2 * (len(widths) - 1))]
    out += ["  " + fmt.format(*r) for r in rows]
    return out


def rates_text(drive: Drive) -> str:
    """The sampled loops' rates in words: the speed regulator's (with its source), notch, REC."""
    t = drive.speed_sample_time
    return (
        f"speed regulator every {t * 1e3:.6g} ms ({1.0 / t:.6g} Hz, "
        f"{drive.speed_sample_time_source}), the notch on its output every "
        f"{drive.notch.sample_time * 1e3:.6g} ms, the REC every "
        f"{drive.rec.sample_time * 1e3:.6g} ms"
    )


def format_what_runs(design: Design) -> list[str]:
    """The three sections of the text summary (empty when the design has none of them)."""
    out: list[str] = []
    if design.sampled:
        out += [
            "",
            "Sampled loops as they run (exact ZOH plant, delay as whole samples plus its fraction, "
            "each variant's stored coefficients; margins with the loop broken at the torque "
            "reference; disk margins balanced (skew 0); delay margin: the least extra delay "
            "over all gain crossovers, T the frame period):",
            f"  {rates_text(design.drive)}",
        ]
        out += [f"  {line}" for line in sampled_plant_notes(design)]
        out += _table(SAMPLED_HEAD, sampled_rows(design))
    compare = design.compare
    if compare is not None:
        out += ["", compare_title(compare) + ":"]
        out += _table(COMPARE_FILTER_HEAD, compare_filter_rows(compare))
        out += _table(COMPARE_LOOP_HEAD, compare_loop_rows(compare))
    if design.chapter7 is not None:
        c = chapter7_rows(design)
        out += [
            "",
            "Chapter 7 margins of the REC loop (eq. 7.17, exact delay):",
            f"  {c['margin']}",
        ]
        out.append(f"  {c['thesis_lag']}")
        out += _table(("lag rad/s", "x w0", "margin dB", "zeta", "exact"), c["lag"])
        out += _table(("gain x", "output gain", "zeta", "exact"), c["gain"])
        out += [
            "",
            f"Safe ranges of the REC loop (damping >= {design.chapter7.damping_floor:g}, "
            "both dynamics choices):",
        ]
        out += _table(SAFE_HEAD, safe_range_rows(design))
    if design.control_chart is not None:
        cc = design.control_chart
        out += [
            "",
            f"Control chart (Monte Carlo, {cc.draws} draws, seed {cc.seed}, relative variance "
            f"{cc.variance:g}; peaks in dB, low/high = 95 % ellipse extent; torque diff = "
            f"nominal minus uncompensated; {chart_caption(cc)}):",
        ]
        out += _table(CHART_HEAD, chart_rows(design))
        out += _table(CHART_STABILITY_HEAD, chart_stability_rows(design))
        for comp, x, y in cc.measured:
            ch = cc.charts[comp]
            if ch.ellipse is None or ch.covariance is None:  # the ellipse comes with its cov
                verdict = "no ellipse to judge it by (fewer than 3 stable draws)"
            elif ch.ellipse.contains(x, y, ch.covariance):
                verdict = "inside the 95 % ellipse"
            else:
                verdict = "OUTSIDE the 95 % ellipse"
            out.append(f"  measured {comp}: speed {x:.1f} dB, torque {y:.1f} dB: {verdict}")
    return out
