"""Tables of what runs: sampled loops per variant, chapter 7 margins, the control chart.

One set of row builders for both the text summary of ``recgen design``
(:func:`format_what_runs`) and the coefficient sheet
(:mod:`recgen.sheet.whatruns`), so the two cannot drift apart. Cells are
already formatted strings.
"""

from __future__ import annotations

import math

__all__ = [
    "sampled_rows",
    "chapter7_rows",
    "safe_range_rows",
    "chart_rows",
    "chart_stability_rows",
    "chart_caption",
    "format_what_runs",
]

SAMPLED_HEAD = ("loop", "as", "stable", "min zeta", "GM dB", "PM deg", "frame")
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


def _n(x, fmt: str = ".2f", none: str = "-") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return none
    return format(x, fmt)


def sampled_rows(design) -> list[tuple[str, ...]]:
    """Continuous vs discrete vs each variant, per configured-rate design-plant loop."""
    rows = []
    for loop, s in zip(design.loops, design.sampled, strict=False):
        label = f"{loop.compensation} {loop.inner_rad_s:g}/{loop.outer_rad_s:g}"
        ok = loop.stable and loop.stable_exact_delay
        rows.append(
            (
                label,
                "continuous",
                "yes" if ok else "NO",
                _n(loop.min_resonant_damping, ".3f"),
                _n(s.continuous_gain_margin_db, ".1f"),
                _n(s.continuous_phase_margin_deg, ".1f"),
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
                    f"{1e3 * r.frame_period_s:g} ms",
                )
            )
        for v, why in s.errors.items():
            rows.append((label, v, "not implementable", why, "-", "-", "-"))
    return rows


def chapter7_rows(design) -> dict:
    """Multiplicative margin, the 300 rad/s lag, lag and output-gain sweeps as cells."""
    c = design.chapter7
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


def safe_range_rows(design) -> list[tuple[str, ...]]:
    """The safe-range table, one row per dynamics choice."""

    def rng(r, fmt, scale=1.0, unit=""):
        if r is None:
            return "none"
        return f"{format(r[0] * scale, fmt)} .. {format(r[1] * scale, fmt)}{unit}"

    rows = []
    for s in design.chapter7.safe_ranges:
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


def chart_rows(design) -> list[tuple[str, ...]]:
    """Low/Nominal/High of both peaks per compensation (tables 17-1/17-2), 17-3's difference,
    and the stable share of the draws with its interval.

    An unstable nominal loop has no peak: its cells say "unstable"; low/high and
    the ellipse are those of the stable draws ("-" with fewer than three).
    """
    cc = design.control_chart
    diff = cc.differences_db()
    rows = []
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


def chart_stability_rows(design) -> list[tuple[str, ...]]:
    """Per compensation: the nominal loop's verdict, the stable draws, their share and interval."""
    cc = design.control_chart
    rows = []
    for comp, ch in cc.charts.items():
        if ch.stable_fraction is None:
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


def chart_caption(cc) -> str:
    """How the draws were checked for stability, for the text summary and the sheet."""
    if cc.stability is None:
        return "stability of the draws not checked"
    return (
        f"each draw's closed loop checked for stability: {cc.stability}; peaks, low/high and "
        f"ellipse over the stable draws only; a compensated loop with more than "
        f"{100.0 * cc.max_unstable:g} % unstable draws ([chart] max_unstable) fails"
    )


def _table(head: tuple[str, ...], rows: list[tuple[str, ...]]) -> list[str]:
    widths = [
        max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(head)
    ]
    fmt = "  ".join(f"{{:{w}s}}" for w in widths)
    out = ["  " + fmt.format(*head), "  " + "-" * (sum(widths) + 2 * (len(widths) - 1))]
    out += ["  " + fmt.format(*r) for r in rows]
    return out


def format_what_runs(design) -> list[str]:
    """The three sections of the text summary (empty when the design has none of them)."""
    out: list[str] = []
    if design.sampled:
        out += [
            "",
            "Sampled loops as they run (exact ZOH plant, delay as whole samples plus its fraction, "
            "speed regulator at notch.sample_time, each variant's stored coefficients; margins "
            "with the loop broken at the torque reference):",
        ]
        out += _table(SAMPLED_HEAD, sampled_rows(design))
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
            if ch.ellipse is None:
                verdict = "no ellipse to judge it by (fewer than 3 stable draws)"
            elif ch.ellipse.contains(x, y, ch.covariance):
                verdict = "inside the 95 % ellipse"
            else:
                verdict = "OUTSIDE the 95 % ellipse"
            out.append(f"  measured {comp}: speed {x:.1f} dB, torque {y:.1f} dB: {verdict}")
    return out
