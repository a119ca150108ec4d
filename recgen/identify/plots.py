"""The identification plot: measured FRFs with their 95 % band, the fit, coherence, residuals.

One SVG (deterministic bytes, as the sheet's plots): magnitude of both FRFs
with the confidence band and the fitted model of the chosen order, their
phase, the coherence of both channels, and the fit residual in dB.
"""

from __future__ import annotations

import numpy as np

from recgen.identify.fit import Identification, model_response
from recgen.sheet.plots import styled_pyplot, svg_from_figure

__all__ = ["identification_svg"]


def identification_svg(ident: Identification) -> str:
    """A standalone SVG document of the four panels."""
    plt, style = styled_pyplot()  # the sheet's style: SVG text as text (svg.fonttype none)
    frf, fit = ident.frf, ident.fit
    gt, gs = model_response(fit.values, frf.w, frf.sample_time, fit.order)
    with plt.rc_context(style):
        fig, axes = plt.subplots(4, 1, figsize=(7.0, 9.0), sharex=True)
        fig.subplots_adjust(left=0.11, right=0.98, top=0.95, bottom=0.06, hspace=0.12)
        mag, phase, coh, res = axes
        for label, g, model, ch, band in (
            ("torque ref -> shaft torque", frf.torque, gt, "torque", ident.band[0]),
            ("torque ref -> motor speed", frf.speed, gs, "speed", ident.band[1]),
        ):
            if ch == "torque" and not frf.has_torque:
                continue  # no shaft torque logged
            w = frf.w[band]
            model = model[band]
            lo, hi = frf.confidence_db(ch)
            line = mag.semilogx(w, 20 * np.log10(np.abs(g[band])), ".", ms=2, label=label)[0]
            mag.fill_between(w, lo[band], hi[band], color=line.get_color(), alpha=0.25, lw=0)
            mag.semilogx(w, 20 * np.log10(np.abs(model)), "-", color=line.get_color(), lw=0.8)
            phase.semilogx(w, np.degrees(np.angle(g[band])), ".", ms=2, color=line.get_color())
            phase.semilogx(w, np.degrees(np.angle(model)), "-", color=line.get_color(), lw=0.8)
            coh.semilogx(w, getattr(frf, f"coherence_{ch}")[band], "-", color=line.get_color())
            res.semilogx(
                w, 20 * np.log10(np.abs(model / g[band])), ".", ms=2, color=line.get_color()
            )
        mag.set_ylabel("magnitude (dB)")
        mag.set_title(
            f"ETFE ({frf.method}, {frf.averages} averages) and order-{fit.order} fit: "
            f"w0 {fit.values['resonance']:.1f}, wz {fit.values['antiresonance']:.1f} rad/s, "
            f"Td {1e3 * fit.values['delay']:.2f} ms",
            fontsize=8.0,
        )
        mag.legend(loc="lower left")
        phase.set_ylabel("phase (deg)")
        coh.set_ylabel("coherence")
        coh.set_ylim(0.0, 1.05)
        res.set_ylabel("model / measured (dB)")
        res.set_xlabel("frequency (rad/s)")
        svg = svg_from_figure(fig, "identify")
    return svg  # matplotlib's <svg> carries its xmlns: a valid standalone file
