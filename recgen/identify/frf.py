"""Frequency responses from a trace: ETFE over PRBS periods, or Welch.

Both outputs (shaft torque, motor speed) are divided by the torque
reference through their cross spectra with the *excitation* r:
``G = S_yr / S_ur`` (the two-FRF ratio). Which signal is r is the choice
:func:`estimate_frf` states in ``method``:

* ``"excitation"``: the trace logs the injected PRBS (column
  ``excitation``). Exact in open and closed loop: r is uncorrelated with the
  noise, so neither FRF is biased by the feedback.
* ``"indirect"``: closed loop, PRBS not logged: r is rebuilt through the
  known speed regulator of the ``--closed-loop`` drive file,
  ``R = U + C(jw) W`` (C from motor speed to torque reference, thesis 3.1.4
  gains on that file's inertia).
* ``"open-loop"``: r = u, the H1 estimate ``S_yu / S_uu`` (no feedback).

A periodic excitation is found by the autocorrelation of r; then each
segment is one period with a rectangular window (no leakage: the ETFE of
thesis 5.1.1, averaged over periods, the first period dropped as the
transient). Otherwise Welch: Hann segments, 50 % overlap, resolution
:data:`LOWEST_FREQUENCY_HZ` (``tests/identify/test_identify.py`` checks the open-loop
estimate against scipy.signal.csd and coherence). Coherence
``|S_yr|^2 / (S_yy S_rr)`` and the 95 % confidence band follow from the
averages (Bendat and Piersol: the relative random error of |G| is ``sqrt((1 - g2) / (2 n g2))``).

The fit weighs each bin by the FRF's *own* noise instead (``noise_*``): the
spread of the per-segment (per-period) estimates about their mean, by the
delta method on ``log G = log S_yr - log S_ur`` (each segment's share
``y r*/S_yr - u r*/S_ur``), its variance over the ``M`` segments divided by
``M`` (the mean's). A sample variance of a few segments is itself noisy (a
bin that happens to look quiet would take a weight it does not merit), so
the absolute variance ``|G|^2 var(log G)`` (a noise spectrum over the
excitation's, smooth in frequency) is pooled over :data:`NOISE_POOL` bins
before it is divided by ``|G|^2`` again.

A motion signal other than the speed (``trace.output_kind``) is turned into
the speed's in each segment's spectrum, before anything else uses it:
divided by ``jw`` (acceleration) or multiplied by it (position), which
leaves coherence and the relative noise as they were. A position's mean
speed (a ramp, which no period repeats) is taken out first: over one PRBS
period exactly, ``(x[n+P] - x[n]) / P`` (the periodic part cancels); Welch
records lose their least-squares line (the Hann window takes the rest). Without a shaft torque
(``trace.torque`` None) the torque channel is NaN with zero coherence, and
no bin of it is fitted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from recgen.core.errors import InputError
from recgen.identify.prbs import TAPS
from recgen.identify.traces import Trace
from recgen.models.speed_regulator import speed_gains

if TYPE_CHECKING:
    from recgen.core.drive import Drive

__all__ = [
    "LOWEST_FREQUENCY_HZ",
    "MIN_AVERAGES",
    "PERIODICITY",
    "NOISE_POOL",
    "Frf",
    "find_period",
    "regulator_response",
    "estimate_frf",
]

#: Resolution of the Welch estimate when the excitation is not periodic.
LOWEST_FREQUENCY_HZ = 0.5
#: Fewest averaged segments (periods after the transient, Welch segments) that give a
#: noise estimate worth weighting by: a PRBS record needs MIN_AVERAGES + 1 periods.
MIN_AVERAGES = 3
#: Normalised autocorrelation above which a lag counts as the excitation's period.
PERIODICITY = 0.8
#: Shortest PRBS period accepted, in samples.
_MIN_PERIOD = 64
#: Bins pooled into one noise-variance estimate (odd: centred).
NOISE_POOL = 5
_Z95 = 1.959963984540054
#: One channel's (FRF, coherence, relative error) per bin.
_Channel = tuple[NDArray[np.complex128], NDArray[np.float64], NDArray[np.float64]]


@dataclass(frozen=True)
class Frf:
    """Torque reference -> shaft torque (``torque``) and -> motor speed (``speed``).

    ``w`` in rad/s; ``coherence_*`` between each output and the excitation;
    ``rel_error_*`` the 1-sigma relative random error of each FRF (also the
    phase error in rad) from the coherence; ``noise_*`` the rms of the complex
    log error ``log(G_meas/G_true)`` of each bin from the segments' spread
    (each of its real and imaginary parts has ``noise / sqrt(2)``); ``band``
    marks the bins the excitation covers.
    """

    w: NDArray[np.float64]
    torque: NDArray[np.complex128]
    speed: NDArray[np.complex128]
    coherence_torque: NDArray[np.float64]
    coherence_speed: NDArray[np.float64]
    rel_error_torque: NDArray[np.float64]
    rel_error_speed: NDArray[np.float64]
    band: NDArray[np.bool_]
    sample_time: float
    method: str
    window: str
    segment_samples: int
    averages: int
    period_samples: int | None
    noise_torque: NDArray[np.float64]
    noise_speed: NDArray[np.float64]
    #: False when the trace logged no shaft torque (the torque channel is NaN, unfitted)
    has_torque: bool = True

    def confidence_db(self, channel: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Lower and upper 95 % magnitude band (dB) of ``channel`` ('torque' or 'speed')."""
        g = getattr(self, channel)
        e = np.minimum(_Z95 * getattr(self, f"rel_error_{channel}"), 0.99)
        mag = 20.0 * np.log10(np.abs(g))
        return mag + 20.0 * np.log10(1.0 - e), mag + 20.0 * np.log10(1.0 + e)


def find_period(x: NDArray[np.float64]) -> int | None:
    """The period (samples) of a periodic excitation, or None.

    The first lag, past the initial fall of the autocorrelation (a held PRBS
    bit stays correlated with itself for the divider's samples), at which
    the normalised autocorrelation peaks above :data:`PERIODICITY`; the
    record must hold two of them (fewer than the fit needs, so that the
    message can count them).
    """
    x = np.asarray(x, dtype=float) - np.mean(x)
    n = x.size
    if n < 2 * _MIN_PERIOD or not np.any(x):
        return None
    spec = np.fft.rfft(x, 2 * n)
    acf = np.fft.irfft(np.abs(spec) ** 2)[: n // 2 + 1]
    acf = acf / (acf[0] * (n - np.arange(acf.size)) / n)
    low = np.flatnonzero(acf < 0.5)
    if not low.size:
        return None
    start = max(int(low[0]), _MIN_PERIOD)
    above = np.flatnonzero(acf[start:] > PERIODICITY)
    if not above.size:
        return None
    lag = start + int(above[0])
    # climb to the local maximum (a held bit makes a plateau a few samples wide)
    while lag + 1 < acf.size and acf[lag + 1] > acf[lag]:
        lag += 1
    return lag


def _two_level(x: NDArray[np.float64]) -> bool:
    """A PRBS (or any binary excitation): two values, each at least a quarter of the time."""
    values, counts = np.unique(np.asarray(x), return_counts=True)
    return values.size == 2 and counts.min() >= 0.25 * x.size


def _register(period: int) -> tuple[int, int] | None:
    """(bits, divider) of a maximum-length PRBS with this period in samples, if any."""
    for bits in sorted(TAPS, reverse=True):  # the longest register: 511 is also 7 x 73
        length = (1 << bits) - 1
        if period % length == 0:
            return bits, period // length
    return None


def _too_few_periods(
    source: str, n: int, period: int | None, dt: float, x: NDArray[np.float64]
) -> str:
    """The message for a PRBS record too short to average: what was recorded, what to do."""
    need = MIN_AVERAGES + 1
    if period is None:
        # no repeat inside the record: under two periods; the bit clock gives the divider
        runs = np.diff(np.flatnonzero(np.diff(np.asarray(x)) != 0))
        divider = int(runs.min()) if runs.size else 1
        return (
            f"{source}: the excitation is a two-level sequence that does not repeat within the "
            f"{n * dt:.4g} s record (under 2 periods); at least {need} PRBS periods are needed "
            f"(the first is dropped as the transient): record {need} periods, or use --bits "
            f"{max(3, int(math.log2(n / (need * divider) + 1)))} --divider {divider} so "
            f"{need} periods fit in {n * dt:.4g} s"
        )
    text = (
        f"{source}: {n / period:.2g} PRBS periods of {period * dt:.4g} s recorded; at least "
        f"{need} are needed (the first is dropped as the transient): record "
        f"{math.ceil(need * period * dt)} s"
    )
    register = _register(period)
    if register is not None:
        bits, divider = register
        fit = int(math.log2(n / (need * divider) + 1))
        if 3 <= fit < bits:
            text += f" or use --bits {fit}"
    return text


def regulator_response(drive: Drive, w: NDArray[np.float64]) -> NDArray[np.complex128]:
    """C(jw): motor speed -> torque reference of the drive's speed regulator (sign: tau = -C w).

    Conventional: ``K3 (1 + K1 (K2 + 1/s))``; work-torque:
    ``K3 (1 + K1/s)`` (its reference lead and feedforward act on the
    constant speed reference only). Gains from the drive file's inertia: the
    rates the drive was commissioned with.
    """
    gains = speed_gains(drive.speed_regulator, drive.mechanics.total_inertia)
    s = np.asarray(w, dtype=np.float64) * np.complex128(1j)  # 1j * w: numpy's stubs lose the dtype
    if gains.kind == "conventional":
        return gains.k3 * (1.0 + gains.k1 * (gains.k2 + 1.0 / s))
    return gains.k3 * (1.0 + gains.k1 / s)


def _segments(x: NDArray[np.float64], nperseg: int, step: int, skip: int) -> NDArray[np.float64]:
    """Detrended segments as rows (a view-based copy), the first ``skip`` samples left out."""
    seg = np.lib.stride_tricks.sliding_window_view(x[skip:], nperseg)[::step]
    detrended: NDArray[np.float64] = seg - seg.mean(axis=1, keepdims=True)
    return detrended


def estimate_frf(trace: Trace, closed_loop: Drive | None = None) -> Frf:
    """Both FRFs with coherence and error bands; see the module text for the method.

    ``closed_loop`` is the :class:`~recgen.core.drive.Drive` whose speed
    regulator ran during the test, or None.
    """
    dt = trace.sample_time
    if trace.excitation is not None and np.ptp(trace.excitation) > 0.0:
        method, reference = "excitation", trace.excitation
    elif closed_loop is not None:
        method, reference = "indirect", trace.input
    else:
        method, reference = "open-loop", trace.input
    period, nperseg, step, skip, window = _segmentation(trace, reference)
    # scipy.signal.get_window's periodic Hann, without importing scipy.signal (slow to load)
    win = np.ones(nperseg) if window == "boxcar" else np.hanning(nperseg + 1)[:-1]
    kind = getattr(trace, "output_kind", "speed")
    motion = _without_ramp(trace.speed, period, dt) if kind == "position" else trace.speed
    torque = trace.torque if trace.torque is not None else np.zeros_like(trace.input)
    spectra = {
        name: np.fft.rfft(_segments(x, nperseg, step, skip) * win, axis=1)
        for name, x in (("u", trace.input), ("t", torque), ("w", motion))
    }
    if method != "open-loop":
        spectra["r"] = np.fft.rfft(_segments(reference, nperseg, step, skip) * win, axis=1)
    averages = spectra["u"].shape[0]
    w = 2.0 * np.pi * np.fft.rfftfreq(nperseg, dt)
    keep = slice(1, None)  # drop DC
    w = w[keep]
    spec = {k: v[:, keep] for k, v in spectra.items()}
    if kind == "acceleration":
        spec["w"] = spec["w"] / (1j * w)
    elif kind == "position":
        spec["w"] = spec["w"] * (1j * w)
    if method == "indirect" and closed_loop is not None:  # indirect: closed_loop given
        spec["r"] = spec["u"] + regulator_response(closed_loop, w) * spec["w"]
    r = spec.get("r", spec["u"])
    s_rr = np.mean(np.abs(r) ** 2, axis=0)
    result, noise = _channels(spec, r, s_rr, method, averages)
    if trace.torque is None:  # no shaft torque sensor: nothing of that channel to fit
        nan = np.full(w.size, np.nan, dtype=complex)
        result["torque"] = (nan, np.zeros(w.size), np.full(w.size, np.inf))
        noise["torque"] = np.full(w.size, np.inf)
    band = s_rr > 1e-3 * np.median(s_rr[: max(8, s_rr.size // 4)])
    band &= np.isfinite(result["speed"][0])
    if trace.torque is not None:
        band &= np.isfinite(result["torque"][0])
    return Frf(
        w=w,
        torque=result["torque"][0],
        speed=result["speed"][0],
        coherence_torque=result["torque"][1],
        coherence_speed=result["speed"][1],
        rel_error_torque=result["torque"][2],
        rel_error_speed=result["speed"][2],
        band=band,
        sample_time=dt,
        method=method,
        window=window,
        segment_samples=nperseg,
        averages=averages,
        period_samples=period,
        noise_torque=noise["torque"],
        noise_speed=noise["speed"],
        has_torque=trace.torque is not None,
    )


def _segmentation(
    trace: Trace, reference: NDArray[np.float64]
) -> tuple[int | None, int, int, int, str]:
    """(period, segment length, step, samples skipped, window): whole periods of a periodic
    reference (boxcar, no leakage), else half-overlapping Hann segments; too short refused."""
    dt = trace.sample_time
    n = trace.time.size
    period = find_period(reference)
    if period is not None:
        count = n // period
        if count < MIN_AVERAGES + 1:
            raise InputError(_too_few_periods(trace.source, n, period, dt, reference))
        return period, period, period, n - (count - 1) * period, "boxcar"
    nperseg = int(2 ** np.ceil(np.log2(1.0 / (LOWEST_FREQUENCY_HZ * dt))))
    if n < 2.5 * nperseg and _two_level(reference):
        raise InputError(_too_few_periods(trace.source, n, None, dt, reference))
    if n < 2.5 * nperseg:
        raise InputError(
            f"{trace.source}: {n * dt:.4g} s of data is too short for "
            f"{LOWEST_FREQUENCY_HZ} Hz resolution without a periodic excitation; record "
            f"at least {2.5 * nperseg * dt:.4g} s or inject a periodic PRBS (recgen prbs)"
        )
    return period, nperseg, nperseg // 2, 0, "hann"


def _channels(
    spec: dict[str, NDArray[np.complex128]],
    r: NDArray[np.complex128],
    s_rr: NDArray[np.float64],
    method: str,
    averages: int,
) -> tuple[dict[str, _Channel], dict[str, NDArray[np.float64]]]:
    """Per channel (torque, speed): (FRF, coherence, relative error) and the log noise,
    each against the reference ``r``."""
    s_ur = np.mean(spec["u"] * r.conj(), axis=0)
    result: dict[str, _Channel] = {}
    noise: dict[str, NDArray[np.float64]] = {}
    with np.errstate(divide="ignore", invalid="ignore"):
        u_share = spec["u"] * r.conj() / s_ur
    for ch, key in (("torque", "t"), ("speed", "w")):
        y = spec[key]
        s_yr = np.mean(y * r.conj(), axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            noise[ch] = _log_noise(y * r.conj() / s_yr - u_share, s_yr / s_ur)
        s_yy = np.mean(np.abs(y) ** 2, axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            g = s_yr / s_ur
            coh = np.abs(s_yr) ** 2 / (s_yy * s_rr)
            if method != "open-loop":  # the ratio of two FRFs: both errors count
                coh_u = np.abs(s_ur) ** 2 / (np.mean(np.abs(spec["u"]) ** 2, axis=0) * s_rr)
                coh = coh * coh_u
        coh = np.clip(np.nan_to_num(coh), 0.0, 1.0)
        result[ch] = (g, coh, _rel_error(coh, averages))
    return result, noise


def _without_ramp(x: NDArray[np.float64], period: int | None, dt: float) -> NDArray[np.float64]:
    """A position less its mean speed times time: over whole periods exactly (the periodic
    part of ``x[n+P] - x[n]`` cancels), else the least-squares line."""
    x = np.asarray(x, dtype=float)
    n = np.arange(x.size)
    if period is not None and x.size > period:
        slope = float(np.mean(x[period:] - x[:-period])) / period
    else:
        slope = float(np.polyfit(n, x, 1)[0])
    return x - slope * n


def _log_noise(share: NDArray[np.complex128], g: NDArray[np.complex128]) -> NDArray[np.float64]:
    """rms error of the averaged log G per bin from each segment's ``share`` (rows).

    The shares average to zero; their variance over the segments, over the number
    of segments, is the mean's. Pooled over :data:`NOISE_POOL` bins as ``|G|^2`` times it.
    """
    m = share.shape[0]
    var = np.sum(np.abs(share) ** 2, axis=0) / (m * max(m - 1, 1))
    var = np.nan_to_num(var, nan=np.inf, posinf=np.inf)
    mag2 = np.nan_to_num(np.abs(g) ** 2)
    absolute = var * mag2
    finite = np.isfinite(absolute)
    kernel = np.ones(NOISE_POOL)
    pad = NOISE_POOL // 2
    vals = np.pad(np.where(finite, absolute, 0.0), pad, mode="edge")
    counts = np.pad(finite.astype(float), pad, mode="edge")
    pooled = np.convolve(vals, kernel, mode="valid") / np.maximum(
        np.convolve(counts, kernel, mode="valid"), 1.0
    )
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.sqrt(pooled / mag2)
    return np.where(np.isfinite(out) & finite, out, np.inf)


def _rel_error(coh: NDArray[np.float64], averages: int) -> NDArray[np.float64]:
    """1-sigma relative error of |G| (and phase error, rad) from coherence and averages."""
    g2 = np.clip(coh, 1e-6, 1.0 - 1e-9)
    return np.sqrt((1.0 - g2) / (2.0 * averages * g2))
