"""Plots of a simulate session: one SVG per scenario, compensations side by side.

Rows: shaft torque, speeds (reference, motor, load), torque reference and
applied torque, and the clamp / backlash flags; a ramp also gets a
spectrogram of the shaft torque (the ripple harmonics sweeping through the
resonance). Same style and deterministic SVG output as the sheet's plots
(:mod:`recgen.sheet.plots`).
"""

from __future__ import annotations

import numpy as np

from recgen.sheet.plots import fit_margins, styled_pyplot, svg_from_figure

__all__ = ["scenario_plots"]

#: Most points per plotted line (the traces are decimated evenly for the SVG).
_MAX_POINTS = 4000


def _thin(x: np.ndarray) -> np.ndarray:
    step = max(x.size // _MAX_POINTS, 1)
    return x[::step]


def _scenario_svg(name: str, runs: list) -> str:
    plt, style = styled_pyplot()
    with plt.rc_context(style):
        cols = len(runs)
        fig, axes = plt.subplots(4, cols, figsize=(3.2 * cols, 7.0), sharex=True, squeeze=False)
        for j, (comp, tr) in enumerate(runs):
            c = tr.columns
            t = _thin(c["time_s"])
            ax = axes[0][j]
            ax.plot(t, _thin(c["shaft_torque_pu"]), label="shaft torque")
            ax.set_title(f"{name}: {comp}", fontsize=9)
            ax.set_ylabel("pu")
            ax.legend(loc="best")
            ax = axes[1][j]
            ax.plot(t, _thin(c["speed_reference_pu"]), "--", label="reference")
            ax.plot(t, _thin(c["motor_speed_pu"]), label="motor")
            ax.plot(t, _thin(c["load_speed_pu"]), label="load")
            ax.set_ylabel("speed pu")
            ax.legend(loc="best")
            ax = axes[2][j]
            ax.plot(t, _thin(c["torque_reference_pu"]), label="torque reference")
            ax.plot(t, _thin(c["applied_torque_pu"]), label="applied")
            ax.plot(t, _thin(c["load_torque_pu"]), ":", label="load")
            ax.set_ylabel("torque pu")
            ax.legend(loc="best")
            ax = axes[3][j]
            for k, flag in enumerate(("rate_clamp", "torque_limit", "dac_clamp", "backlash_gap")):
                ax.step(t, _thin(c[flag]) * 0.8 + k, where="post", label=flag.replace("_", " "))
            ax.set_yticks([])
            ax.set_xlabel("time (s)")
            ax.legend(loc="upper right", fontsize=6)
        fit_margins(fig)
        return svg_from_figure(fig, f"sim-{name}")


def _spectrogram_svg(name: str, runs: list) -> str:
    plt, style = styled_pyplot()
    with plt.rc_context(style):
        fig, axes = plt.subplots(1, len(runs), figsize=(3.2 * len(runs), 3.0), squeeze=False)
        for j, (comp, tr) in enumerate(runs):
            c = tr.columns
            fs = 1.0 / tr.step
            x = c["shaft_torque_pu"] - np.mean(c["shaft_torque_pu"])
            # about 0.25 s windows, at least 8 of them on a short run
            nfft = int(2 ** min(np.ceil(np.log2(fs * 0.25)), np.floor(np.log2(x.size / 8))))
            ax = axes[0][j]
            with np.errstate(divide="ignore"):  # an exactly zero bin is -inf dB: drawn blank
                ax.specgram(x, NFFT=nfft, Fs=fs, noverlap=nfft // 2, scale="dB", rasterized=True)
            ax.set_ylim(0.0, 200.0)
            ax.set_title(f"{name}: {comp}", fontsize=9)
            ax.set_xlabel("time (s)")
            ax.set_ylabel("Hz")
        fit_margins(fig)
        return svg_from_figure(fig, f"sim-{name}-spectrogram")


def _noise_svg(name: str, runs: list) -> str:
    """Welch spectra of the torque reference and shaft torque in steady state, per compensation.

    The same stretch as the noise figures (:func:`recgen.simulate.metrics.noise_window`),
    detrended: the sensor noise as the loop and the compensator shape it.
    """
    from scipy import signal

    from recgen.simulate.metrics import noise_window

    plt, style = styled_pyplot()
    with plt.rc_context(style):
        fig, axes = plt.subplots(1, 2, figsize=(7.0, 3.0), squeeze=False)
        for comp, sc, tr in runs:
            t = tr.columns["time_s"]
            lo, hi = noise_window(sc)
            mask = (t >= lo) & (t < hi)
            for ax, col in zip(axes[0], ("torque_reference_pu", "shaft_torque_pu"), strict=True):
                x = tr.columns[col][mask]
                nper = min(x.size, int(2 ** np.floor(np.log2(max(x.size / 4, 16)))))
                f, p = signal.welch(x, fs=1.0 / tr.step, nperseg=nper, detrend="linear")
                with np.errstate(divide="ignore"):
                    ax.semilogx(f[1:], 10.0 * np.log10(p[1:]), label=comp)
        for ax, title in zip(axes[0], ("torque reference", "shaft torque"), strict=True):
            ax.set_title(f"{name}: {title} noise", fontsize=9)
            ax.set_xlabel("Hz")
            ax.set_ylabel("dB(pu^2/Hz)")
            ax.legend(loc="best")
        fit_margins(fig)
        return svg_from_figure(fig, f"sim-{name}-noise")


def scenario_plots(session) -> dict[str, str]:
    """``{<scenario>.svg: text}`` (``<scenario>_spectrogram.svg`` for ramps,
    ``<scenario>_noise.svg`` when a run carries sensor noise)."""
    by_scenario: dict[str, list] = {}
    ramps = set()
    noisy: dict[str, list] = {}
    noise = {
        (r["scenario"], r["compensation"]): r.get("torque_reference_noise_rms_pu") or 0.0
        for r in session.runs
    }
    for sc, comp, tr in session.traces.values():
        by_scenario.setdefault(sc.name, []).append((comp, tr))
        noisy.setdefault(sc.name, []).append((comp, sc, tr))
        if sc.ramp_to is not None:
            ramps.add(sc.name)
    out = {}
    for name, runs in by_scenario.items():
        out[f"{name}.svg"] = _scenario_svg(name, runs)
        if name in ramps:
            out[f"{name}_spectrogram.svg"] = _spectrogram_svg(name, runs)
        if any(noise.get((name, comp), 0.0) > 1e-9 for comp, _ in runs):
            out[f"{name}_noise.svg"] = _noise_svg(name, noisy[name])
    return out
