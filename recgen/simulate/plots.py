"""Plots of a simulate session: one SVG per scenario, compensations side by side.

Rows: shaft torque, speeds (reference, motor, load), torque reference and
applied torque, and the clamp / backlash flags; a ramp also gets a
spectrogram of the shaft torque (the ripple harmonics sweeping through the
resonance). Same style and deterministic SVG output as the sheet's plots
(:mod:`recgen.sheet.plots`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from scipy import signal

from recgen.sheet.plots import fit_margins, styled_pyplot, svg_from_figure
from recgen.simulate.metrics import noise_window

if TYPE_CHECKING:
    from recgen.core.scenarios import Scenario
    from recgen.simulate.loop import Traces
    from recgen.simulate.session import Session

__all__ = ["scenario_plots", "PlotRun", "PLOTTED", "SPECTRUM_STEPS"]

#: Most points per plotted line (the traces are decimated evenly for the SVG).
_MAX_POINTS = 4000
#: The columns the scenario plot draws.
PLOTTED = (
    "time_s",
    "shaft_torque_pu",
    "speed_reference_pu",
    "motor_speed_pu",
    "load_speed_pu",
    "torque_reference_pu",
    "applied_torque_pu",
    "load_torque_pu",
    "rate_clamp",
    "torque_limit",
    "dac_clamp",
    "backlash_gap",
)
#: Most shaft-torque samples a ramp's spectrogram reads (2^22: 233 s at 18 kHz); a longer
#: run's is averaged over blocks of whole plant steps down to this (a low pass, then
#: every block's mean: the band the plot shows, 0 to 200 Hz, stays).
SPECTRUM_STEPS = 1 << 22


def _thin(x: np.ndarray) -> np.ndarray:
    step = max(x.size // _MAX_POINTS, 1)
    return x[::step]


def thin_step(steps: int) -> int:
    """Plant steps between the points :func:`_thin` keeps of a ``steps``-long column."""
    return max(steps // _MAX_POINTS, 1)


@dataclass
class PlotRun:
    """What the plots read of one run: every plotted column thinned, the shaft torque for a
    ramp's spectrogram (``spectrum_rate`` Hz) and the noise window's columns."""

    scenario: Scenario
    compensation: str
    thinned: dict[str, np.ndarray]
    noise: dict[str, np.ndarray]
    step: float
    spectrum: np.ndarray | None = None
    spectrum_rate: float = 0.0
    noise_rms: float = field(default=0.0)

    @classmethod
    def of(
        cls, scenario: Scenario, compensation: str, traces: Traces, noise_rms: float = 0.0
    ) -> PlotRun:
        """A whole trace's plot data (:class:`~recgen.simulate.loop.Traces`)."""

        c = traces.columns
        lo, hi = noise_window(scenario)
        mask = (c["time_s"] >= lo) & (c["time_s"] < hi)
        noise = {k: c[k][mask] for k in ("time_s", "torque_reference_pu", "shaft_torque_pu")}
        ramp = scenario.ramp_to is not None
        return cls(
            scenario,
            compensation,
            {k: _thin(c[k]) for k in PLOTTED},
            noise,
            traces.step,
            c["shaft_torque_pu"] if ramp else None,
            1.0 / traces.step,
            noise_rms,
        )


def _scenario_svg(name: str, runs: list[PlotRun]) -> str:
    plt, style = styled_pyplot()
    with plt.rc_context(style):
        cols = len(runs)
        fig, axes = plt.subplots(4, cols, figsize=(3.2 * cols, 7.0), sharex=True, squeeze=False)
        for j, run in enumerate(runs):
            comp, c = run.compensation, run.thinned
            t = c["time_s"]
            ax = axes[0][j]
            ax.plot(t, c["shaft_torque_pu"], label="shaft torque")
            ax.set_title(f"{name}: {comp}", fontsize=9)
            ax.set_ylabel("pu")
            ax.legend(loc="best")
            ax = axes[1][j]
            ax.plot(t, c["speed_reference_pu"], "--", label="reference")
            ax.plot(t, c["motor_speed_pu"], label="motor")
            ax.plot(t, c["load_speed_pu"], label="load")
            ax.set_ylabel("speed pu")
            ax.legend(loc="best")
            ax = axes[2][j]
            ax.plot(t, c["torque_reference_pu"], label="torque reference")
            ax.plot(t, c["applied_torque_pu"], label="applied")
            ax.plot(t, c["load_torque_pu"], ":", label="load")
            ax.set_ylabel("torque pu")
            ax.legend(loc="best")
            ax = axes[3][j]
            for k, flag in enumerate(("rate_clamp", "torque_limit", "dac_clamp", "backlash_gap")):
                ax.step(t, c[flag] * 0.8 + k, where="post", label=flag.replace("_", " "))
            ax.set_yticks([])
            ax.set_xlabel("time (s)")
            ax.legend(loc="upper right", fontsize=6)
        fit_margins(fig)
        return svg_from_figure(fig, f"sim-{name}")


def _spectrogram_svg(name: str, runs: list[PlotRun]) -> str:
    plt, style = styled_pyplot()
    with plt.rc_context(style):
        fig, axes = plt.subplots(1, len(runs), figsize=(3.2 * len(runs), 3.0), squeeze=False)
        for j, run in enumerate(runs):
            if run.spectrum is None:  # only a ramp's run keeps its shaft torque
                continue
            comp, fs = run.compensation, run.spectrum_rate
            x = run.spectrum - np.mean(run.spectrum)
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


def _noise_svg(name: str, runs: list[PlotRun]) -> str:
    """Welch spectra of the torque reference and shaft torque in steady state, per compensation.

    The same stretch as the noise figures (:func:`recgen.simulate.metrics.noise_window`),
    detrended: the sensor noise as the loop and the compensator shape it.
    """

    plt, style = styled_pyplot()
    with plt.rc_context(style):
        fig, axes = plt.subplots(1, 2, figsize=(7.0, 3.0), squeeze=False)
        for run in runs:
            comp = run.compensation
            for ax, col in zip(axes[0], ("torque_reference_pu", "shaft_torque_pu"), strict=True):
                x = run.noise[col]
                nper = min(x.size, int(2 ** np.floor(np.log2(max(x.size / 4, 16)))))
                f, p = signal.welch(x, fs=1.0 / run.step, nperseg=nper, detrend="linear")
                with np.errstate(divide="ignore"):
                    ax.semilogx(f[1:], 10.0 * np.log10(p[1:]), label=comp)
        for ax, title in zip(axes[0], ("torque reference", "shaft torque"), strict=True):
            ax.set_title(f"{name}: {title} noise", fontsize=9)
            ax.set_xlabel("Hz")
            ax.set_ylabel("dB(pu^2/Hz)")
            ax.legend(loc="best")
        fit_margins(fig)
        return svg_from_figure(fig, f"sim-{name}-noise")


def scenario_plots(session: Session) -> dict[str, str]:
    """``{<scenario>.svg: text}`` (``<scenario>_spectrogram.svg`` for ramps,
    ``<scenario>_noise.svg`` when a run carries sensor noise)."""
    by_scenario: dict[str, list[PlotRun]] = {}
    for run in session.plots:
        by_scenario.setdefault(run.scenario.name, []).append(run)
    out = {}
    for name, runs in by_scenario.items():
        out[f"{name}.svg"] = _scenario_svg(name, runs)
        if runs[0].scenario.ramp_to is not None:
            out[f"{name}_spectrogram.svg"] = _spectrogram_svg(name, runs)
        if any(run.noise_rms > 1e-9 for run in runs):
            out[f"{name}_noise.svg"] = _noise_svg(name, runs)
    return out


class PlotCollector:
    """A streamed run's :class:`PlotRun`, gathered chunk by chunk (the same thinned points)."""

    def __init__(self, scenario: Scenario, compensation: str, steps: int, step: float) -> None:
        self.scenario, self.compensation, self.step = scenario, compensation, step
        self._every = thin_step(steps)
        self._parts: dict[str, list[np.ndarray]] = {k: [] for k in PLOTTED}
        self._ramp = scenario.ramp_to is not None
        self._block = -(-steps // SPECTRUM_STEPS)  # plant steps averaged per spectrum sample
        self._spectrum: list[np.ndarray] = []
        self._rest = np.zeros(0)

    def feed(self, k0: int, cols: dict[str, np.ndarray]) -> None:
        pick = slice((-k0) % self._every, None, self._every)
        for k in PLOTTED:
            self._parts[k].append(cols[k][pick].copy())
        if self._ramp:
            tau = cols["shaft_torque_pu"]
            if self._block == 1:
                self._spectrum.append(tau.copy())
                return
            tau = np.concatenate([self._rest, tau])
            whole = tau.size // self._block * self._block
            self._spectrum.append(tau[:whole].reshape(-1, self._block).mean(axis=1))
            self._rest = tau[whole:].copy()

    def result(self, noise: dict[str, np.ndarray], noise_rms: float) -> PlotRun:
        thinned = {k: np.concatenate(v) if v else np.zeros(0) for k, v in self._parts.items()}
        spectrum = np.concatenate(self._spectrum) if self._ramp and self._spectrum else None
        rate = 1.0 / self.step if self._block == 1 else 1.0 / (self._block * self.step)
        return PlotRun(
            self.scenario,
            self.compensation,
            thinned,
            noise,
            self.step,
            spectrum,
            rate,
            noise_rms,
        )
