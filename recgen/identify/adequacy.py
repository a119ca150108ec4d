"""Is the fit supported by the data? The verdict ``recgen identify`` writes a drive file on.

The fit's residuals are judged against the FRF's own noise (the spread of the
PRBS periods or Welch segments, :mod:`recgen.identify.frf`):

* **chi-square per degree of freedom**: about 1 where the model explains the
  data to their noise; over :data:`CHI2_DOF_LIMIT` it misses them;
* **whiteness across frequency**: the normalised residuals, bin after bin,
  must look like noise (Ljung-Box on the first :data:`WHITENESS_LAGS` lags of
  each channel's log-magnitude and phase sequence, Bonferroni over the four);
  a pattern means dynamics the model lacks (a second mode, a held torque
  reference) even where the chi-square is small;
* **relative standard errors** of the values the design uses against
  :data:`STDERR_LIMIT` (the issue's accuracy over 1.96: the 95 % interval
  must lie inside it), and no parameter at a search bound;
* **parameter correlation**: two parameters the data cannot tell apart
  (|correlation| over :data:`CORRELATION_LIMIT`) have no meaning apart;
* **resolution**: a Welch (Hann) estimate, not a periodic PRBS, must have at
  least :data:`WELCH_PEAK_BINS` bins across the resonance's half-power band;
* **the log in step with the drive**: a torque reference held over several
  log samples and out of step with the log
  (:func:`recgen.identify.traces.torque_hold`) is refused even when the fit
  looks good (its images are left out of the fit, which a ``--force`` run
  keeps, and said so in the notes).

Reasons that concern only the drive values (inertia, torque regulator,
delay) and not the modes are also listed in ``drive_only``: a trace without
a shaft torque whose modes are supported but whose inertia or regulator is
not gives the modes report and no drive file (exit 0, ``recgen identify``).

Every failed check adds a reason; the advice says what to change, counted
in what the user gave (periods recorded, amplitude, log rate, the noisier
signal).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.special import gammaincc

from recgen.identify.fit import Fit, Identification
from recgen.identify.frf import Frf
from recgen.identify.traces import Hold, Trace, prbs_amplitude, torque_hold

__all__ = [
    "CHI2_DOF_LIMIT",
    "WHITENESS_P_LIMIT",
    "WHITENESS_LAGS",
    "STDERR_LIMIT",
    "CORRELATION_LIMIT",
    "Adequacy",
    "judge",
    "ljung_box",
]

#: Chi-square per degree of freedom above which the model misses the data (with noise
#: weights from 4-8 periods pooled over 5 bins, a right model gives 1.0-1.3).
CHI2_DOF_LIMIT = 2.0
#: Whiteness p-value below which the residuals have a pattern across frequency.
WHITENESS_P_LIMIT = 1e-3
#: Lags of the Ljung-Box test (a missed mode spans a few bins; 10 lags see it).
WHITENESS_LAGS = 10
#: Largest standard error, relative (delay: absolute, s), of each value the design uses:
#: the issue's accuracy (resonance 1 %, anti-resonance 2 %, inertia 5 %, torque
#: bandwidth 10 %, delay 0.5 ms) over 1.96; the damping ratio to 25 % or
#: :data:`DAMPING_STDERR_FLOOR`, whichever is larger (an undamped shaft's 0.0002 +/- 0.0003
#: says "below 0.001", which is all a REC needs).
STDERR_LIMIT = {
    "resonance": 0.01 / 1.96,
    "antiresonance": 0.02 / 1.96,
    "inertia": 0.05 / 1.96,
    "damping_ratio": 0.25,
    "bandwidth": 0.10 / 1.96,
    "delay": 0.5e-3 / 1.96,
}
DAMPING_STDERR_FLOOR = 0.001
#: Fewest Welch bins across the resonance's half-power band (2 zeta w0): a Hann window
#: spreads a peak over about 1.5 bins, so a narrower one comes out too well damped.
WELCH_PEAK_BINS = 6
#: |correlation| above which two parameters cannot be told apart.
CORRELATION_LIMIT = 0.995
_LABEL = {
    "resonance": "resonance",
    "antiresonance": "anti-resonance",
    "inertia": "inertia",
    "damping_ratio": "damping ratio",
    "bandwidth": "torque regulator bandwidth",
    "regulator_damping": "torque regulator damping",
    "delay": "delay",
    "speed_delay": "speed sensor delay",
}
_ABSOLUTE = ("delay", "speed_delay")
#: The values of the drive file beyond the modes: a reason about these alone leaves the
#: modes report standing.
_DRIVE_VALUES = ("inertia", "bandwidth", "regulator_damping", "delay", "speed_delay")


def _label(name: str) -> str:
    """Words for a parameter; a further mode's (``resonance_2``) with its number."""
    base, _, k = name.rpartition("_")
    if k.isdigit():
        return f"{_LABEL[base]} of mode {k}"
    return _LABEL[name]


@dataclass(frozen=True)
class Adequacy:
    """The verdict on the chosen fit, its measures, and what to change when refused."""

    chi2_dof: float
    whiteness_p_value: float
    relative_stderr: dict[str, float]
    max_abs_correlation: float
    correlated: tuple[str, str]
    reasons: tuple[str, ...]
    advice: str
    worst_rad_s: float
    notes: tuple[str, ...] = field(default=())
    #: the reasons that concern only the drive values, not the modes (:data:`_DRIVE_VALUES`)
    drive_only: tuple[str, ...] = field(default=())
    #: the values a reason names (error bar, bound, correlation): not to be shown as found
    unsupported: tuple[str, ...] = field(default=())

    @property
    def verdict(self) -> str:
        return "inadequate" if self.reasons else "adequate"

    @property
    def adequate(self) -> bool:
        return not self.reasons

    @property
    def modes_adequate(self) -> bool:
        """The modes (resonance, anti-resonance, damping) are supported, whatever the rest."""
        return len(self.reasons) == len(self.drive_only)

    def as_dict(self) -> dict[str, Any]:
        """The JSON ``adequacy`` object."""
        return {
            "verdict": self.verdict,
            "chi2_dof": self.chi2_dof,
            "chi2_dof_limit": CHI2_DOF_LIMIT,
            "whiteness_p_value": self.whiteness_p_value,
            "whiteness_p_limit": WHITENESS_P_LIMIT,
            "relative_stderr": dict(sorted(self.relative_stderr.items())),
            "max_abs_correlation": self.max_abs_correlation,
            "max_abs_correlation_between": list(self.correlated),
            "correlation_limit": CORRELATION_LIMIT,
            "worst_residual_rad_s": self.worst_rad_s,
            "reasons": list(self.reasons),
            "modes_verdict": "adequate" if self.modes_adequate else "inadequate",
            "unsupported_values": list(self.unsupported),
            "advice": self.advice,
            "notes": list(self.notes),
        }

    def sentence(self) -> str:
        """One line for the console: the reasons, then what to change."""
        advice = f" {self.advice}" if self.advice else ""
        return (
            "the data do not support the fit: "
            + "; ".join(self.reasons)
            + "."
            + advice
            + " Give --force to write the drive file anyway."
        )


def ljung_box(x: NDArray[np.float64], lags: int) -> float:
    """Ljung-Box p-value that ``x`` (a sequence) is white, its first ``lags`` lags."""
    x = np.asarray(x, dtype=float)
    n = x.size
    lags = min(lags, n // 4)
    if lags < 1:
        return 1.0
    x = x - x.mean()
    denom = float(np.dot(x, x))
    if denom <= 0.0:
        return 1.0
    r = np.array([np.dot(x[:-k], x[k:]) / denom for k in range(1, lags + 1)])
    q = n * (n + 2.0) * float(np.sum(r * r / (n - np.arange(1, lags + 1))))
    return float(gammaincc(lags / 2.0, q / 2.0))


def _whiteness(ident: Identification) -> float:
    fit, frf = ident.fit, ident.frf
    step = 1 if frf.window == "boxcar" else 3  # Hann: neighbouring bins correlate (-2/3, 1/6)
    ps: list[float] = []
    for res in fit.residuals:
        seq = res[::step]
        if seq.size >= 12:
            ps += [ljung_box(seq.real, WHITENESS_LAGS), ljung_box(seq.imag, WHITENESS_LAGS)]
    return min(1.0, len(ps) * min(ps)) if ps else 1.0


def _worst(ident: Identification) -> float:
    """The frequency (rad/s) where the normalised residuals are largest, 5 bins smoothed."""
    fit, frf = ident.fit, ident.frf
    w_all = frf.w
    best, at = -1.0, float("nan")
    for res, band in zip(fit.residuals, ident.band, strict=True):
        if res.size < 5:
            continue
        e = np.convolve(np.abs(res) ** 2, np.ones(5) / 5.0, mode="same")
        k = int(np.argmax(e))
        if e[k] > best:
            best, at = float(e[k]), float(w_all[band][k])
    return at


def _fmt(x: float) -> str:
    return f"{x:.3g}"


def _noisier(ident: Identification) -> str:
    """Which response lost more of its band to noise, in words with the counts."""
    frf = ident.frf
    excited = frf.band & (frf.w <= 0.5 * np.pi / frf.sample_time)
    total = int(excited.sum())
    kept = {name: int(b.sum()) for name, b in zip(("shaft torque", "motor speed"), ident.band,
                                                   strict=True)}  # fmt: skip
    if not frf.has_torque:
        kept.pop("shaft torque")
    name = min(kept, key=lambda n: kept[n])
    return f"the {name} signal is the noisier ({kept[name]} of {total} excited bins coherent)"


def _advice(
    ident: Identification, trace: Trace, factor: float, reasons_kind: set[str], hold: Hold | None
) -> str:
    """What to change, in what the user gave: periods, seconds, amplitude, log rate
    (``hold``: the torque reference's, :func:`~recgen.identify.traces.torque_hold`)."""
    frf = ident.frf
    dt = frf.sample_time
    parts: list[str] = []
    if "noise" in reasons_kind:
        gain = max(factor, 1.05)
        source = trace.excitation if trace.excitation is not None else trace.input
        amplitude = prbs_amplitude(source)
        if frf.period_samples:
            have = trace.time.size // frf.period_samples
            need = math.ceil(1 + (have - 1) * gain * gain)
            seconds = need * frf.period_samples * dt
            parts.append(
                f"{have} PRBS periods recorded; about {need} are needed for these error bars: "
                f"record {math.ceil(seconds)} s, or raise the PRBS amplitude from "
                f"{_fmt(amplitude)} to {_fmt(amplitude * gain)} pu if the drive tolerates it"
            )
        else:
            seconds = trace.duration * gain * gain
            parts.append(
                f"{_fmt(trace.duration)} s recorded without a periodic excitation; record "
                f"{math.ceil(seconds)} s, inject a periodic PRBS (recgen prbs), or raise the "
                f"excitation from {_fmt(amplitude)} to {_fmt(amplitude * gain)} pu"
            )
        parts.append(_noisier(ident))
    if "model" in reasons_kind:
        worst = _worst(ident)
        parts.append(
            f"the misfit is worst near {_fmt(worst)} rad/s ({_fmt(worst / (2 * np.pi))} Hz): "
            "a second mode, a torque reference held over several log samples, or a "
            "nonlinearity (backlash, a limit) the model lacks; look at the residual panel of "
            "the plot, log in step with the drive's regulators "
            f"(now every {_fmt(dt * 1e3)} ms), and check the columns"
        )
    if "log" in reasons_kind and hold is not None:  # "log" is found for a hold only
        parts.append(
            f"log in step with the drive's task that sets the torque reference: at its own rate "
            f"(about {_fmt(hold.rate_hz)} Hz, every {_fmt(1e3 / hold.rate_hz)} ms) or a whole "
            "multiple of it, triggered by that task (docs/identify.md: SINAMICS, TwinCAT, "
            "Rockwell traces), and inject the PRBS in that task"
        )
    if "bound" in reasons_kind:
        parts.append(
            "a value ran to its search bound: the band does not show it; excite higher "
            f"frequencies (--divider 1) or log faster than every {_fmt(dt * 1e3)} ms"
        )
    text = "; ".join(parts)
    return text[:1].upper() + text[1:] + "." if text else ""


def judge(ident: Identification, trace: Trace) -> Adequacy:
    """The verdict on ``ident``'s chosen fit (see the module text)."""
    fit = ident.fit
    v, e = fit.values, fit.stderr
    rel: dict[str, float] = {}
    for name in STDERR_LIMIT:
        rel[name] = float(e[name] if name in _ABSOLUTE else e[name] / abs(v[name]))
    found = _Findings()
    hold = torque_hold(trace)
    if hold is not None:
        found.reasons.append(hold.sentence())
        found.kinds.add("log")
    notes = list(ident.notes)
    _bound_reasons(fit, found, notes)
    factor = _stderr_reasons(fit, rel, found)
    _window_reason(ident.frf, v, found)
    chi2 = fit.reduced_chi2
    if chi2 > CHI2_DOF_LIMIT:
        found.reasons.append(
            f"the model misses the data by {_fmt(math.sqrt(chi2))} times their noise "
            f"(chi-square per degree of freedom {_fmt(chi2)}, at most {_fmt(CHI2_DOF_LIMIT)})"
        )
        found.kinds.add("model")
    white = _whiteness(ident)
    if white < WHITENESS_P_LIMIT and chi2 > 1.0:
        found.reasons.append(
            f"the residuals follow a pattern across frequency (Ljung-Box p = {white:.2g}, "
            f"at least {WHITENESS_P_LIMIT:g})"
        )
        found.kinds.add("model")
    max_corr, pair = _correlation_reason(fit, found)
    return Adequacy(
        chi2_dof=float(chi2),
        whiteness_p_value=float(white),
        relative_stderr=rel,
        max_abs_correlation=max_corr,
        correlated=pair,
        reasons=tuple(found.reasons),
        advice=_advice(ident, trace, factor, found.kinds, hold),
        worst_rad_s=_worst(ident),
        notes=tuple(notes),
        drive_only=tuple(found.drive_only),
        unsupported=tuple(dict.fromkeys(found.unsupported)),
    )


@dataclass
class _Findings:
    """What :func:`judge` found so far: the reasons, their kinds (for the advice), the
    values they leave unsupported, and the reasons about the drive's own values."""

    reasons: list[str] = field(default_factory=list)
    kinds: set[str] = field(default_factory=set)
    unsupported: list[str] = field(default_factory=list)
    drive_only: list[str] = field(default_factory=list)


def _bound_reasons(fit: Fit, found: _Findings, notes: list[str]) -> None:
    """A value at its search bound is unsupported, but for an undamped shaft's damping:
    there the floor is the answer, kept as a note."""
    v = fit.values
    for name in fit.at_bound:
        if name.startswith("damping_ratio") and v[name] < 1e-4:
            # an undamped shaft: the floor is the answer ("below 1e-5"), not a failure
            notes.append(f"the {_label(name)} is below {_fmt(v[name])} (undamped, as measured)")
            continue
        found.reasons.append(f"the {_label(name)} ran to its search bound ({_fmt(v[name])})")
        found.kinds.add("bound")
        found.unsupported.append(name)
        if name in _DRIVE_VALUES:
            found.drive_only.append(found.reasons[-1])


def _stderr_reasons(fit: Fit, rel: dict[str, float], found: _Findings) -> float:
    """Each value whose standard error is over its limit; returns how much more data would
    bring the worst within it (the advice's factor, 1 when none is over)."""
    v, e = fit.values, fit.stderr
    factor = 1.0
    for name, limit in STDERR_LIMIT.items():
        if name in fit.at_bound:
            continue
        if name == "damping_ratio":
            limit = max(limit, DAMPING_STDERR_FLOOR / max(abs(v[name]), 1e-12))
        if not math.isfinite(rel[name]) or rel[name] > limit:
            if name in _ABSOLUTE:
                found.reasons.append(
                    f"the {_LABEL[name]} is {_fmt(v[name] * 1e3)} +/- {_fmt(e[name] * 1e3)} ms "
                    f"(at most +/- {_fmt(limit * 1e3)} ms)"
                )
            else:
                found.reasons.append(
                    f"the {_LABEL[name]} is {_fmt(v[name])} +/- {_fmt(100 * rel[name])} % "
                    f"(at most +/- {_fmt(100 * limit)} %)"
                )
            found.kinds.add("noise")
            found.unsupported.append(name)
            factor = max(factor, rel[name] / limit if math.isfinite(rel[name]) else 10.0)
            if name in _DRIVE_VALUES:
                found.drive_only.append(found.reasons[-1])
    return factor


def _window_reason(frf: Frf, v: Mapping[str, float], found: _Findings) -> None:
    """A Hann-windowed estimate too coarse for the resonance's width biases its damping."""
    spacing = float(frf.w[1] - frf.w[0]) if frf.w.size > 1 else float(frf.w[0])
    width = 2.0 * v["damping_ratio"] * v["resonance"]  # half-power bandwidth, rad/s
    if frf.window == "hann" and width < WELCH_PEAK_BINS * spacing:
        found.reasons.append(
            f"the resonance is {width / spacing:.2g} bins of {_fmt(spacing / (2 * np.pi))} Hz "
            f"wide (at least {WELCH_PEAK_BINS} are needed): the Welch (Hann) estimate widens "
            "so sharp a peak and biases its damping beyond the error bars; inject a periodic "
            "PRBS (recgen prbs), whose periods need no window"
        )


def _correlation_reason(fit: Fit, found: _Findings) -> tuple[float, tuple[str, str]]:
    """The most correlated pair of values and its correlation; two main values that far
    alike cannot be told apart."""
    corr = np.abs(fit.correlation - np.diag(np.diag(fit.correlation)))
    if corr.size:
        i, j = np.unravel_index(int(np.argmax(corr)), corr.shape)
        max_corr, pair = float(corr[i, j]), (fit.names[i], fit.names[j])
    else:
        max_corr, pair = 0.0, ("", "")
    main = set(STDERR_LIMIT)
    if max_corr > CORRELATION_LIMIT and (pair[0] in main and pair[1] in main):
        found.reasons.append(
            f"the {_LABEL[pair[0]]} and the {_LABEL[pair[1]]} cannot be told apart "
            f"(correlation {max_corr:.4f})"
        )
        found.kinds.add("noise")
        found.unsupported.extend(pair)
        if pair[0] in _DRIVE_VALUES and pair[1] in _DRIVE_VALUES:
            found.drive_only.append(found.reasons[-1])
    return max_corr, pair
