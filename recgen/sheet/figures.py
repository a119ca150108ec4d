"""The sheet's plots: data computed from the pipeline's objects, drawn by :mod:`.plots`.

* filter Bode: continuous design, discrete design, quantised coefficients and
  (when given) the response measured from the compiled C;
* z-plane: designed vs quantised poles and zeros;
* closed-loop torque reference -> shaft torque, with and without
  compensation, exact delay (what a ripple torque sees);
* successive root loci (REC loop gain, inner speed gain, outer speed gain),
  Pade model as the thesis' loci;
* robustness sweeps (resonant damping along each parameter).

The loci and closed-loop responses are computed by the design stage
(:mod:`recgen.design.curves`, from the same loop assembly the vetting uses);
this module only draws them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, TypeAlias

import numpy as np
from numpy.typing import NDArray
from scipy import signal

from recgen.core.filters import ContinuousFilter
from recgen.core.formats import format_of
from recgen.core.names import VARIANTS
from recgen.sheet import plots

if TYPE_CHECKING:
    from recgen.design.curves import RootLoci, TorqueResponses
    from recgen.design.robustness import Robustness
    from recgen.fixedpoint.formats import Implementation

__all__ = [
    "filter_bode",
    "measured_deviation",
    "filter_zplane",
    "torque_response_plot",
    "root_loci_plot",
    "robustness_plot",
    "section_roots",
]


#: A Bode series: H(jw) on the plot's grid (a line), or (w rad/s, H) of its own (markers).
_Series: TypeAlias = NDArray[np.complex128] | tuple[NDArray[np.float64], NDArray[np.complex128]]


def _grid(sample_time: float, n: int = 400) -> NDArray[np.float64]:
    """0.5 Hz to 0.49 fs in rad/s (the discrete response is periodic beyond)."""
    return 2.0 * math.pi * np.geomspace(0.5, 0.49 / sample_time, n)


def _marker(variant: str) -> str:
    """The variant's open marker (its registry entry's; one shape each), "o" if unknown."""
    return format_of(variant).marker if variant in VARIANTS else "o"


def filter_bode(
    name: str,
    filt: ContinuousFilter,
    impls: Sequence[Implementation],
    measured: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
    marks: Sequence[tuple[str, float]] = (),
) -> str:
    """Bode plot: continuous, discrete design, quantised and measured-from-C responses.

    ``measured`` maps a variant to ``(frequencies Hz, complex response)``; each
    is drawn as open markers of its own shape, its phase put on the branch of
    the discrete curve (a sine fit only knows the phase modulo 360 deg).
    """
    w = _grid(filt.sample_time)
    wt = w * filt.sample_time
    in_z = filt.designed_discrete is not None
    first = "continuous view (inverse bilinear)" if in_z else "continuous design"
    curves: list[tuple[str, _Series, str]] = [(first, filt.frequency_response(w), "-")]
    if impls:
        _, hd = signal.sosfreqz(impls[0].design_sos(), worN=wt)
        curves.append(("discrete design" if in_z else "discrete design (bilinear)", hd, "--"))
    for impl in impls:
        if impl.is_fixed:
            _, hq = signal.sosfreqz(impl.quantised_sos(), worN=wt)
            curves.append((f"{impl.variant} stored coefficients", hq, ":"))
            break
    order = list(VARIANTS)
    for variant in sorted(measured or {}, key=lambda v: (order.index(v) if v in order else 9, v)):
        f_hz, h = (measured or {})[variant]
        wm = 2.0 * math.pi * np.asarray(f_hz, dtype=float)
        idx = np.argsort(wm)
        curves.append(
            (
                f"measured from the C ({variant})",
                (wm[idx], np.asarray(h, dtype=complex)[idx]),
                _marker(variant),
            )
        )
    return _bode_with_points(name, w, curves, marks, 0.5 / filt.sample_time)


def measured_deviation(
    impl: Implementation, f_hz: np.ndarray, h: np.ndarray, floor: float = 1e-3
) -> tuple[float, float, int]:
    """Max |dB| and |deg| of measured points off ``impl``'s discrete design curve.

    Only points where the design gain is at least ``floor`` of its peak count
    (at a notch's null dB and phase mean nothing); also returns how many did.
    """
    wt = 2.0 * math.pi * np.asarray(f_hz, dtype=float) * float(impl.sample_time)
    _, hd = signal.sosfreqz(impl.design_sos(), worN=wt)
    h = np.asarray(h, dtype=complex)
    use = np.abs(hd) >= floor * float(np.max(np.abs(hd)))
    if not np.any(use):
        return 0.0, 0.0, 0
    ratio = h[use] / hd[use]
    with np.errstate(divide="ignore"):
        db = np.abs(20.0 * np.log10(np.abs(ratio)))
    deg = np.abs(np.degrees(np.angle(ratio)))
    return float(np.max(db)), float(np.max(deg)), int(np.count_nonzero(use))


def _bode_with_points(
    name: str,
    w: NDArray[np.float64],
    curves: Sequence[tuple[str, _Series, str]],
    marks: Sequence[tuple[str, float]],
    nyquist_hz: float,
) -> str:
    """bode_svg for lines on ``w`` plus marker series on their own frequencies."""
    plt, style = plots.styled_pyplot()
    f = w / (2.0 * math.pi)
    branch = None  # (f, phase) of the discrete (else continuous) curve as drawn
    with plt.rc_context(style):
        fig, (ax_m, ax_p) = plt.subplots(2, 1, figsize=(7.0, 4.6), sharex=True)
        n_lines = sum(1 for c in curves if not isinstance(c[1], tuple))
        ylim = None
        for k, (label, h, fmt) in enumerate(curves):
            if isinstance(h, tuple):
                x, h = h[0] / (2.0 * math.pi), h[1]
            else:
                x = f
            h = np.asarray(h, dtype=complex)
            mag = 20.0 * np.log10(np.maximum(np.abs(h), 1e-15))
            if not isinstance(curves[k][1], tuple):
                ph = np.degrees(np.unwrap(np.angle(h)))
                # keep the phase near the continuous curve's branch
                ph -= 360.0 * np.round(ph[0] / 360.0)
                if branch is None or "discrete" in label:
                    branch = (x, ph)
                ax_m.semilogx(x, mag, fmt, label=label)
                ax_p.semilogx(x, ph, fmt, label=label)
            else:
                if ylim is None:  # the lines set the scale; a null's fit may sit far below
                    ylim = ax_m.get_ylim()
                ph = np.degrees(np.angle(h))
                if branch is not None:
                    ref = np.interp(np.log(x), np.log(branch[0]), branch[1])
                    ph += 360.0 * np.round((ref - ph) / 360.0)
                colour = plots.COLOURS[(n_lines + k) % len(plots.COLOURS)]
                kw = {"ms": 3.5, "mfc": "none", "mew": 0.8, "color": colour, "linestyle": "none"}
                ax_m.semilogx(x, mag, fmt, label=label, **kw)
                ax_p.semilogx(x, ph, fmt, **kw)
        if ylim is not None:
            ax_m.set_ylim(*ylim)
        for label, wm in marks:
            for ax in (ax_m, ax_p):
                ax.axvline(wm / (2 * math.pi), color="0.4", linestyle=":", linewidth=0.8)
            ax_m.annotate(
                label,
                (wm / (2 * math.pi), 0.02),
                xycoords=("data", "axes fraction"),
                xytext=(2, 2),
                textcoords="offset points",
                fontsize=7,
                color="0.3",
            )
        ax_p.axvline(nyquist_hz, color="0.2", linestyle="-.", linewidth=0.8)
        ax_m.set_ylabel("magnitude (dB)")
        ax_p.set_ylabel("phase (deg)")
        ax_p.set_xlabel("frequency (Hz); dash-dot: Nyquist")
        ax_p.set_xlim(f[0], nyquist_hz * 1.02)
        ax_m.legend(loc="best", ncol=2)
        plots.fit_margins(fig)
        return plots.svg_from_figure(fig, name)


def section_roots(sos: np.ndarray) -> tuple[list[complex], list[complex]]:
    """Zeros and poles of every section of a scipy sos (degenerate sections skipped)."""
    zeros: list[complex] = []
    poles: list[complex] = []
    for row in np.asarray(sos, dtype=float):
        b, a = row[:3], row[3:]
        for coeffs, out in ((b, zeros), (a, poles)):
            c = np.trim_zeros(coeffs, "b")
            if c.size > 1:
                out.extend(complex(r) for r in np.roots(c))
    return zeros, poles


def filter_zplane(name: str, impls: Sequence[Implementation]) -> str:
    """Designed vs quantised poles and zeros, with a zoom on the poles."""
    design = section_roots(impls[0].design_sos())
    fixed = [i for i in impls if i.is_fixed]
    quant = section_roots((fixed or list(impls))[0].quantised_sos())
    poles = np.array(design[1])
    centre = complex(np.mean(poles.real), 0.0)
    spread = max(float(np.max(np.abs(poles - centre))), 0.02)
    label = (fixed or list(impls))[0].variant
    return plots.zplane_svg(
        name,
        design,
        quant,
        title=f"z-plane: designed (x, o) vs {label} stored (+, small o)",
        zoom=(centre, 1.4 * spread),
    )


def torque_response_plot(name: str, resp: TorqueResponses) -> str:
    """Magnitude of torque reference -> shaft torque, open plant and each compensation."""
    w = resp.w
    labels = {"none": "no compensation", "rec": "REC", "notch": "notch"}
    curves = [
        plots.Curve(
            "plant alone (loops open)",
            w / (2 * math.pi),
            20 * np.log10(np.maximum(np.abs(resp.plant_open), 1e-12)),
            ":",
        )
    ]
    for comp, h in resp.closed.items():
        curves.append(
            plots.Curve(
                labels.get(comp, comp),
                w / (2 * math.pi),
                20 * np.log10(np.maximum(np.abs(h), 1e-12)),
                "-" if comp != "none" else "--",
            )
        )
    return plots.time_svg(
        name,
        curves,
        title=f"torque reference -> shaft torque, speed loops {resp.inner_rad_s:g}/"
        f"{resp.outer_rad_s:g} rad/s, exact delay",
        xlabel="frequency (Hz)",
        ylabel="gain (dB)",
        logx=True,
    )


def root_loci_plot(name: str, loci: RootLoci, w0: float) -> str:
    """Successive root loci (the design stage's :class:`recgen.design.curves.RootLoci`).

    ``w0`` (rad/s, the resonance) sets the panels' zoom.
    """
    branches = [(b.label, b.track, b.end) for b in loci.branches]
    title = {"rec": "with the REC", "notch": "with the notch", "none": "no compensation"}
    limits = [
        # the REC loop moves poles far out; the speed loops act near the resonance
        ((-3.2 * w0, 0.25 * w0), (-0.05 * w0, 3.2 * w0))
        if b[0].startswith("1")
        else ((-1.6 * w0, 0.25 * w0), (-0.05 * w0, 1.6 * w0))
        for b in branches
    ]
    return plots.locus_svg(
        name,
        branches,
        title=f"{title[loci.compensation]}, {loci.inner_rad_s:g}/"
        f"{loci.outer_rad_s:g} rad/s, Pade {loci.pade_order}",
        limits=limits,
    )


def robustness_plot(name: str, robustness: Robustness) -> str:
    """One panel per sweep: least resonant damping, REC loop alone and all loops closed."""
    panels = []
    labels = {
        "delay": ("delay", "delay (ms)", 1e3),
        "sensor_lag": ("torque-sensor lag", "sensor bandwidth / resonance", 1.0),
        "torque_bandwidth": ("torque regulator bandwidth", "bandwidth / nominal", 1.0),
        "stiffness": ("stiffness (resonance^2)", "stiffness / nominal", 1.0),
    }
    for sw in robustness.sweeps:
        title, xlabel, scale = labels.get(sw.parameter, (sw.parameter, sw.unit, 1.0))
        use_ratio = sw.parameter != "delay"
        x = np.array([(p.ratio if use_ratio else p.value * scale) for p in sw.points])
        rl = np.array(
            [np.nan if p.rec_loop_damping is None else p.rec_loop_damping for p in sw.points]
        )
        sl = np.array(
            [np.nan if p.speed_loops_damping is None else p.speed_loops_damping for p in sw.points]
        )
        curves = [
            plots.Curve("REC loop only", x, rl, "o-"),
            plots.Curve("speed loops closed", x, sl, "s--"),
        ]
        panels.append((title, xlabel, curves))
    return plots.sweep_svg(
        name,
        panels,
        floor=robustness.damping_floor,
        title="robustness: REC fixed, plant perturbed (Pade model)",
    )
