"""Sheet sections of what runs: sampled loops per variant, chapter 7 margins, control chart.

The rows come from :mod:`recgen.core.whatruns_tables` (the same ones the text
summary of ``recgen design`` prints); this module adds the control chart's
scatter with its 95 % ellipses as an inline SVG (:mod:`recgen.sheet.plots`'s
matplotlib setup, deterministic output).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from recgen.core.whatruns_tables import (
    CHART_HEAD,
    CHART_STABILITY_HEAD,
    COMPARE_FILTER_HEAD,
    COMPARE_LOOP_HEAD,
    SAFE_HEAD,
    SAMPLED_HEAD,
    SENSOR_HEAD,
    chapter7_rows,
    chart_caption,
    chart_rows,
    chart_stability_rows,
    compare_filter_rows,
    compare_loop_rows,
    compare_title,
    rates_text,
    safe_range_rows,
    sampled_plant_notes,
    sampled_rows,
    sensor_rows,
)
from recgen.sheet import plots

if TYPE_CHECKING:
    from recgen.design import Design
    from recgen.design.control_chart import ControlChart

__all__ = ["whatruns_context", "control_chart_svg"]

#: At most this many draws per compensation are drawn (all of them enter the ellipse).
MAX_DRAWN = 400


def control_chart_svg(name: str, chart: ControlChart) -> str:
    """Scatter (speed peak, torque peak) per compensation, its ellipse and measured points.

    Stable draws are dots; unstable ones are crosses (their "peak" is no gain,
    it only shows where the draw fell); the nominal plant is a star, left out
    and named in the legend when its loop is unstable.
    """
    plt, style = plots.styled_pyplot()
    with plt.rc_context(style):
        fig, ax = plt.subplots(figsize=(7.0, 3.6))
        t = np.linspace(0.0, 2.0 * math.pi, 181)
        for k, (comp, ch) in enumerate(chart.charts.items()):
            colour = plots.COLOURS[k % len(plots.COLOURS)]
            n = min(ch.speed_db.size, MAX_DRAWN)
            ok = np.ones(n, dtype=bool) if ch.stable is None else ch.stable[:n]
            sx, sy = ch.speed_db[:n], ch.torque_db[:n]
            ax.plot(sx[ok], sy[ok], ".", color=colour, markersize=2, alpha=0.5)
            if ch.stable is not None and not np.all(ok):
                ax.plot(
                    sx[~ok],
                    sy[~ok],
                    "x",
                    color=colour,
                    markersize=3,
                    alpha=0.6,
                    label=f"{comp}: unstable draws ({ch.unstable_draws} of {ch.stable.size})",
                )
            e = ch.ellipse
            if e is not None:
                a = math.radians(e.angle_deg)
                x = e.axes[0] * np.cos(t)
                y = e.axes[1] * np.sin(t)
                ax.plot(
                    e.center[0] + x * math.cos(a) - y * math.sin(a),
                    e.center[1] + x * math.sin(a) + y * math.cos(a),
                    "-",
                    color=colour,
                    linewidth=1.2,
                    label=f"{comp} (95 % ellipse of the stable draws)",
                )
            if ch.nominal_stable is not False:  # an unstable nominal has no peak to mark
                ax.plot(
                    [ch.speed_peak_db.nominal],
                    [ch.torque_peak_db.nominal],
                    "*",
                    color=colour,
                    markersize=9,
                )
        for comp, speed_db, torque_db in chart.measured:
            k = list(chart.charts).index(comp)
            ax.plot(
                [speed_db],
                [torque_db],
                "x",
                color=plots.COLOURS[k % len(plots.COLOURS)],
                markersize=7,
            )
        unstable = [c for c, ch in chart.charts.items() if ch.nominal_stable is False]
        if unstable:
            ax.plot([], [], " ", label=f"nominal loop unstable: {', '.join(unstable)}")
        ax.set_xlabel("speed reference -> speed, peak (dB)")
        ax.set_ylabel("torque reference -> shaft torque, peak (dB)")
        ax.grid(True, linewidth=0.3)
        ax.legend(loc="best", fontsize=7)
        plots.fit_margins(fig)
        return plots.svg_from_figure(fig, name)


def whatruns_context(design: Design | None) -> dict[str, Any]:
    """Template context of the included sections (``available`` False without a design)."""
    if design is None or not design.sampled:
        return {"available": False}
    out: dict[str, Any] = {
        "available": True,
        "sampled_head": list(SAMPLED_HEAD),
        "sampled": [list(r) for r in sampled_rows(design)],
        "sensors_head": list(SENSOR_HEAD),
        "sensors": [list(r) for r in sensor_rows(design)],
        "rates": rates_text(design.drive),
        "sampled_notes": sampled_plant_notes(design),
        "chapter7": None,
        "chart": None,
        "compare": None,
    }
    if design.compare is not None:
        out["compare"] = {
            "title": compare_title(design.compare),
            "filter_head": list(COMPARE_FILTER_HEAD),
            "filters": [list(r) for r in compare_filter_rows(design.compare)],
            "loop_head": list(COMPARE_LOOP_HEAD),
            "loops": [list(r) for r in compare_loop_rows(design.compare)],
        }
    if design.chapter7 is not None:
        c = chapter7_rows(design)
        out["chapter7"] = {
            "margin": c["margin"],
            "thesis_lag": c["thesis_lag"],
            "lag_head": ["lag (rad/s)", "x w0", "eq. 7.17 margin (dB)", "damping", "exact"],
            "lag": [list(r) for r in c["lag"]],
            "gain_head": ["gain x", "output gain", "damping", "exact"],
            "gain": [list(r) for r in c["gain"]],
            "safe_head": list(SAFE_HEAD),
            "safe": [list(r) for r in safe_range_rows(design)],
            "floor": f"{design.chapter7.damping_floor:g}",
        }
    cc = design.control_chart
    if cc is not None:
        out["chart"] = {
            "draws": cc.draws,
            "seed": cc.seed,
            "variance": f"{cc.variance:g}",
            "stability": chart_caption(cc),
            "head": list(CHART_HEAD),
            "rows": [list(r) for r in chart_rows(design)],
            "stability_head": list(CHART_STABILITY_HEAD),
            "stability_rows": [list(r) for r in chart_stability_rows(design)],
            "svg": control_chart_svg("control-chart", cc),
        }
    return out
