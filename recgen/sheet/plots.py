"""Deterministic inline SVG plots for the coefficient sheet.

matplotlib's SVG backend is used with a fixed hash salt and no date in the
metadata, so the same data always gives the same bytes (the sheet is part of a
reproducible build). Every figure comes back as an ``<svg>`` element without
the XML prolog, its ids prefixed with a per-plot name so that several plots
can sit in one HTML document without id clashes.
"""

from __future__ import annotations

import io
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from types import ModuleType
from typing import TYPE_CHECKING, Any

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
from cycler import cycler

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "Curve",
    "bode_svg",
    "zplane_svg",
    "time_svg",
    "locus_svg",
    "sweep_svg",
    "svg_from_figure",
    "fit_margins",
    "styled_pyplot",
]

#: Figure size (inches) that fits an A4 / Letter column at full width.
_WIDE = (7.0, 3.2)
_TALL = (7.0, 4.6)
_SQUARE = (3.4, 3.4)

_STYLE = {
    "svg.hashsalt": "recgen",
    # text as <text> (the page's font), not one <path> per glyph: a third of the
    # rendering time, smaller files, and the labels stay selectable in the PDF
    "svg.fonttype": "none",
    "font.size": 8.0,
    "axes.grid": True,
    "grid.alpha": 0.35,
    "grid.linewidth": 0.5,
    "lines.linewidth": 1.2,
    "legend.fontsize": 7.0,
    "legend.framealpha": 0.9,
    "axes.prop_cycle": None,  # set below (matplotlib cycler)
    "figure.dpi": 72.0,
    "savefig.bbox": None,
}

#: Colour-blind friendly line colours, in use order (Okabe-Ito).
COLOURS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000")


@dataclass(frozen=True)
class Curve:
    """One labelled data series; ``style`` is a matplotlib format ("-", "--", "o")."""

    label: str
    x: np.ndarray
    y: np.ndarray
    style: str = "-"
    extra: dict[str, Any] = field(default_factory=dict, compare=False)  # matplotlib keywords


def styled_pyplot() -> tuple[ModuleType, dict[str, Any]]:
    """pyplot on the Agg backend (no display needed), and the sheet's rc."""
    matplotlib.use("Agg", force=True)

    style = dict(_STYLE)
    style["axes.prop_cycle"] = cycler(color=list(COLOURS))
    style.pop("savefig.bbox")
    return plt, style


#: Room (inches) the fixed layout of :func:`fit_margins` leaves around the axes.
_TICKS_Y = 0.52  # y tick labels ("-1000") and their pad
_LABEL = 0.2  # one axis label line (8 pt)
_TICKS_X = 0.3  # x tick labels and their pad
_TITLE = 0.2  # an axes title (8-9 pt)
_SUPTITLE = 0.25
_EDGE = 0.12


def fit_margins(fig: Figure) -> None:
    """Place the axes with fixed margins (inches) sized for what they show.

    The cheap stand-in for ``fig.tight_layout()``: that one lays out every
    tick label and title with a second renderer before the SVG one does it
    again, a third of the sheet's rendering time. Here the room is fixed per
    element present (tick labels, axis labels, titles, a suptitle), which fits
    the sheet's figures: fonts and sizes are fixed in ``_STYLE``.
    """
    specs = {
        ax: spec
        for ax in fig.axes
        if ax.get_visible() and (spec := ax.get_subplotspec()) is not None
    }
    axes = list(specs)
    if not axes:
        return
    nrows, ncols = specs[axes[0]].get_gridspec().get_geometry()
    w, h = fig.get_size_inches()

    def spans(ax: Axes) -> tuple[int, int, bool]:
        ss = specs[ax]
        return ss.rowspan.start, ss.colspan.start, ss.rowspan.stop == nrows

    left = _EDGE + _TICKS_Y + _LABEL
    right = _EDGE + 0.02
    bottom = _EDGE + _TICKS_X + (_LABEL if any(ax.get_xlabel() for ax in axes) else 0.0)
    titled = any(ax.get_title() for ax in axes if spans(ax)[0] == 0)
    # matplotlib 3.7 (the floor) has no get_suptitle; every version keeps it in _suptitle
    suptitle = fig._suptitle  # type: ignore[attr-defined]
    top = _EDGE + (_TITLE if titled else 0.0) + (_SUPTITLE if suptitle else 0.0)
    inner = [ax for ax in axes if spans(ax)[1] > 0]
    wgap = 0.15 + _TICKS_Y + (_LABEL if any(ax.get_ylabel() for ax in inner) else 0.0)
    upper = [ax for ax in axes if not spans(ax)[2]]
    lower = [ax for ax in axes if spans(ax)[0] > 0]
    hgap = 0.1
    if any(ax.get_xlabel() for ax in upper):
        hgap += _TICKS_X + _LABEL
    if any(ax.get_title() for ax in lower):
        hgap += _TITLE
    ax_w = (w - left - right - (ncols - 1) * wgap) / ncols
    ax_h = (h - bottom - top - (nrows - 1) * hgap) / nrows
    fig.subplots_adjust(
        left=left / w,
        right=1.0 - right / w,
        bottom=bottom / h,
        top=1.0 - top / h,
        wspace=wgap / ax_w,
        hspace=hgap / ax_h,
    )


_ID = re.compile(r'id="([^"]+)"')


def svg_from_figure(fig: Figure, name: str) -> str:
    """Serialise ``fig`` to an inline ``<svg>`` with ids prefixed by ``name``."""
    buf = io.StringIO()
    fig.savefig(buf, format="svg", metadata={"Date": None, "Creator": None})
    plt.close(fig)
    text = buf.getvalue()
    start = text.index("<svg")
    text = text[start:]
    text = re.sub(r"\s*<metadata>.*?</metadata>", "", text, count=1, flags=re.S)
    ids = sorted(set(_ID.findall(text)), key=len, reverse=True)
    for old in ids:
        new = f"{name}-{old}"
        text = text.replace(f'id="{old}"', f'id="{new}"')
        text = text.replace(f'"#{old}"', f'"#{new}"')
        text = text.replace(f"url(#{old})", f"url(#{new})")
    # Let CSS size the plot: keep the viewBox, drop the fixed pt size.
    text = re.sub(r'<svg([^>]*?) width="[^"]+" height="[^"]+"', r"<svg\1", text, count=1)
    text = text.replace("<svg", f'<svg class="plot" role="img" aria-label="{name}"', 1)
    return text.rstrip() + "\n"


def _finish(ax: Axes, title: str | None) -> None:
    if title:
        ax.set_title(title, fontsize=9)
    handles, _labels = ax.get_legend_handles_labels()
    if handles:
        ax.legend(loc="best")


def bode_svg(
    name: str,
    w: np.ndarray,
    responses: Sequence[tuple[str, np.ndarray, str]],
    *,
    title: str | None = None,
    marks: Sequence[tuple[str, float]] = (),
    nyquist_hz: float | None = None,
) -> str:
    """Magnitude (dB) and phase (deg) against frequency (Hz) of complex responses.

    ``responses`` holds ``(label, H(jw) complex array, style)``; ``w`` in rad/s.
    ``marks`` are vertical lines (label, rad/s), e.g. the resonance.
    """
    plt, style = styled_pyplot()
    f = np.asarray(w, dtype=float) / (2.0 * np.pi)
    with plt.rc_context(style):
        fig, (ax_m, ax_p) = plt.subplots(2, 1, figsize=_TALL, sharex=True)
        for label, h, fmt in responses:
            h = np.asarray(h, dtype=complex)
            mag = 20.0 * np.log10(np.maximum(np.abs(h), 1e-15))
            phase = np.degrees(np.unwrap(np.angle(h)))
            ax_m.semilogx(f, mag, fmt, label=label, markersize=2.5)
            ax_p.semilogx(f, phase, fmt, label=label, markersize=2.5)
        for label, wm in marks:
            for ax in (ax_m, ax_p):
                ax.axvline(wm / (2 * np.pi), color="0.4", linestyle=":", linewidth=0.8)
            ax_m.annotate(
                label,
                (wm / (2 * np.pi), 1.0),
                xycoords=("data", "axes fraction"),
                xytext=(2, -10),
                textcoords="offset points",
                fontsize=7,
                color="0.3",
            )
        if nyquist_hz is not None and nyquist_hz <= f[-1] * 1.001:
            for ax in (ax_m, ax_p):
                ax.axvline(nyquist_hz, color="0.2", linestyle="-.", linewidth=0.8)
        ax_m.set_ylabel("magnitude (dB)")
        ax_p.set_ylabel("phase (deg)")
        ax_p.set_xlabel("frequency (Hz)")
        ax_p.set_xlim(f[0], f[-1])
        _finish(ax_m, title)
        fit_margins(fig)
        return svg_from_figure(fig, name)


def _plot_roots(
    ax: Axes,
    roots: tuple[Sequence[complex], Sequence[complex]],
    colour: str,
    sizes: tuple[float, float, float],
    which: str,
    pole_marker: str,
) -> None:
    """Zeros as open circles and poles as ``pole_marker`` of one pole-zero set.

    ``sizes`` are the zeros' marker size, the poles' size and their line width.
    """
    zeros, poles = roots
    zero_size, pole_size, pole_width = sizes
    ax.plot(
        np.real(zeros),
        np.imag(zeros),
        "o",
        mfc="none",
        mec=colour,
        ms=zero_size,
        label=f"zeros, {which}",
    )
    ax.plot(
        np.real(poles),
        np.imag(poles),
        pole_marker,
        color=colour,
        ms=pole_size,
        mew=pole_width,
        label=f"poles, {which}",
    )


def zplane_svg(
    name: str,
    designed: tuple[Sequence[complex], Sequence[complex]],
    quantised: tuple[Sequence[complex], Sequence[complex]] | None = None,
    *,
    title: str | None = None,
    zoom: tuple[complex, float] | None = None,
) -> str:
    """Poles (x) and zeros (o) in the z-plane: designed (filled) vs quantised (open).

    ``designed`` and ``quantised`` are ``(zeros, poles)``. ``zoom`` adds a
    second panel around ``centre`` with half-width ``radius`` (poles near
    z = 1 are where quantisation bites).
    """
    plt, style = styled_pyplot()
    with plt.rc_context(style):
        ncols = 2 if zoom else 1
        fig, axes = plt.subplots(1, ncols, figsize=(7.0, 3.4) if zoom else _SQUARE)
        axes = np.atleast_1d(axes)
        t = np.linspace(0.0, 2.0 * np.pi, 721)
        for k, ax in enumerate(axes):
            ax.plot(np.cos(t), np.sin(t), color="0.5", linewidth=0.7)
            _plot_roots(ax, designed, COLOURS[0], (7, 7, 1.5), "designed", "x")
            if quantised is not None:
                _plot_roots(ax, quantised, COLOURS[1], (4, 6, 1.2), "quantised", "+")
            ax.set_aspect("equal", adjustable="box")
            ax.set_xlabel("Re z")
            ax.set_ylabel("Im z")
            if k == 0:
                ax.set_xlim(-1.15, 1.15)
                ax.set_ylim(-1.15, 1.15)
                ax.set_title(title or "z-plane", fontsize=9)
            elif zoom is not None:  # the zoom panel
                centre, radius = zoom
                ax.set_xlim(centre.real - radius, centre.real + radius)
                ax.set_ylim(centre.imag - radius, centre.imag + radius)
                ax.set_title("zoom near the poles", fontsize=9)
        axes[-1].legend(loc="lower left", fontsize=6)
        fit_margins(fig)
        return svg_from_figure(fig, name)


def time_svg(
    name: str,
    curves: Sequence[Curve],
    *,
    title: str | None = None,
    xlabel: str = "time (s)",
    ylabel: str = "",
    logx: bool = False,
) -> str:
    """Time responses (or any y-against-x lines) on one axis; ``logx`` for frequency axes."""
    plt, style = styled_pyplot()
    with plt.rc_context(style):
        fig, ax = plt.subplots(figsize=_WIDE)
        for c in curves:
            ax.plot(c.x, c.y, c.style, label=c.label, **c.extra)
        if logx:
            ax.set_xscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        _finish(ax, title)
        fit_margins(fig)
        return svg_from_figure(fig, name)


def locus_svg(
    name: str,
    branches: Sequence[tuple[str, np.ndarray, np.ndarray]],
    *,
    title: str | None = None,
    damping_lines: Sequence[float] = (0.1, 0.2, 0.3),
    limits: Sequence[tuple[tuple[float, float], tuple[float, float]]] | None = None,
) -> str:
    """Root loci in the s-plane (rad/s).

    ``branches`` holds ``(label, roots (n_gain, n_poles) complex, closed-loop
    poles at the chosen gain)``: the locus as thin lines, the operating point
    as squares, the open-loop poles as x. Lines of constant damping are drawn.
    """
    plt, style = styled_pyplot()
    with plt.rc_context(style):
        n = len(branches)
        fig, axes = plt.subplots(1, n, figsize=(7.0, 3.0), squeeze=False)
        for k, (ax, (label, roots, chosen)) in enumerate(zip(axes[0], branches, strict=False)):
            colour = COLOURS[0]
            roots = np.asarray(roots, dtype=complex)
            for j in range(roots.shape[1]):
                ax.plot(roots[:, j].real, roots[:, j].imag, "-", color=colour, linewidth=0.8)
            ax.plot(roots[0].real, roots[0].imag, "x", color="0.2", ms=5)
            chosen = np.asarray(chosen, dtype=complex)
            ax.plot(chosen.real, chosen.imag, "s", mfc="none", mec=COLOURS[1], ms=4)
            (lo_x, hi_x), (lo_y, hi_y) = limits[k] if limits else (ax.get_xlim(), ax.get_ylim())
            reach = max(abs(lo_x), abs(hi_x), abs(lo_y), abs(hi_y))
            for zeta in damping_lines:
                ang = np.arccos(zeta)
                r = np.array([0.0, reach * 2])
                for sgn in (1, -1):
                    ax.plot(
                        -r * np.cos(ang), sgn * r * np.sin(ang), ":", color="0.55", linewidth=0.6
                    )
            ax.axvline(0.0, color="0.3", linewidth=0.6)
            ax.set_xlim(lo_x, hi_x)
            ax.set_ylim(lo_y, hi_y)
            ax.set_title(label, fontsize=8)
            ax.set_xlabel("Re s (rad/s)")
        axes[0][0].set_ylabel("Im s (rad/s)")
        if title:
            fig.suptitle(title, fontsize=9)
        fit_margins(fig)
        return svg_from_figure(fig, name)


def sweep_svg(
    name: str,
    panels: Sequence[tuple[str, str, Sequence[Curve]]],
    *,
    floor: float | None = None,
    title: str | None = None,
) -> str:
    """Small multiples: one panel per swept parameter, resonant damping on y.

    ``panels`` holds ``(panel title, x label, curves)``; ``floor`` draws the
    acceptable-damping line.
    """
    plt, style = styled_pyplot()
    with plt.rc_context(style):
        n = max(1, len(panels))
        cols = min(n, 2)
        rows = (n + cols - 1) // cols
        fig, axes = plt.subplots(rows, cols, figsize=(7.0, 2.3 * rows), squeeze=False)
        for k, ax in enumerate(axes.flat):
            if k >= len(panels):
                ax.set_visible(False)
                continue
            ptitle, xlabel, curves = panels[k]
            for c in curves:
                ax.plot(c.x, c.y, c.style, label=c.label, markersize=3, **c.extra)
            if floor is not None:
                ax.axhline(
                    floor, color=COLOURS[1], linestyle="--", linewidth=0.8, label=f"floor {floor:g}"
                )
            ax.set_title(ptitle, fontsize=8)
            ax.set_xlabel(xlabel)
            ax.set_ylabel("min resonant damping")
            ax.legend(loc="best", fontsize=6)
        if title:
            fig.suptitle(title, fontsize=9)
        fit_margins(fig)
        return svg_from_figure(fig, name)
