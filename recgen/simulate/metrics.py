"""Numbers of one run: peak shaft torque, TAF, settling, damping, droop, clamp times.

Definitions (the event is the scenario's load step, else its speed step,
else the start of its ramp; everything is measured after it):

* ``peak_shaft_torque_pu``: max |shaft torque| after the event;
* ``taf_events``: per load change of the scenario (the rise at
  ``load_step_time``, the drop at ``load_drop_time``) the largest shaft-torque
  change over the plateau that follows it (until the next change or the end
  of the run), measured from the shaft torque just before the change (its mean
  over the resonance period before), in the direction of the change, divided
  by the load change, and when it peaks; ``taf`` is the largest of them (None
  when the scenario changes no load: a speed step, a ramp);
* the *oscillation* is the shaft torque minus its running mean over one
  period of the drive's resonance (a moving-average high pass that removes
  the rigid-body response and keeps the torsional ringing);
  ``settle_s``: time from the event until |oscillation| stays under 10 % of
  its first (largest) peak, ``settle_cycles`` the same in oscillation
  periods (resonance frequency of the design model); None when it never
  settles within the run;
* ``effective_damping``: from the log decrement of the successive positive
  peaks of the oscillation while they stay above 10 % of the first,
  ``zeta = ln(p_1 / p_(n+1)) / (2 pi n)``;
* ``resonant_damping``, ``resonant_frequency_rad_s``: the least damped
  oscillatory mode of the shaft torque after the event, found by a modal
  fit (matrix pencil) of the trace read once per frame (the common period
  of the speed regulator, tach and filter: there the sampled loop is time
  invariant and its response a sum of the closed-loop modes): of the modes
  in the band ``2 outer .. 3 w0`` (the sampled vetting's) whose amplitude is
  at least :data:`MODE_SHARE` of the largest, the least damped. This is the
  figure comparable with the sampled vetting's least resonant damping, which
  ``effective_damping`` is not when two modes ring together. None when the
  response is not a free one (torque ripple, a clamp or the backlash gap
  active in the window, the load still rising) or too short to fit;
* ``speed_droop_pu``: max |speed reference - motor speed|; ``recovery_s``:
  time until that error stays within 10 % of the droop (or 1e-4 pu);
* ``*_s`` flags: total time spent in the rate clamp, torque limit, D/A
  clamp and backlash gap over the whole run;
* a speed step's response (None otherwise), the motor speed's change over
  the step: ``speed_overshoot_pct`` (its largest value over the step, less
  100 %), ``rise_time_s`` (10 % to 90 %), ``t63_s`` (from the step to 63.2 %);
* ``torque_reference_noise_rms_pu`` and ``shaft_torque_noise_rms_pu``: rms of
  the signal about its straight-line trend in steady state (``noise_window_s``:
  the last 80 % of the time before the event, else the last 20 % of the run),
  the sensors' noise as the loop and the compensator pass it on.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from recgen.core.scenarios import Scenario
    from recgen.simulate.loop import Traces

__all__ = [
    "event_time",
    "load_events",
    "oscillation",
    "run_metrics",
    "taf_events",
    "step_response",
    "noise_window",
    "noise_rms",
    "SETTLE_FRACTION",
]

FloatArray = NDArray[np.float64]

#: Oscillation under this fraction of its first peak counts as settled.
SETTLE_FRACTION = 0.1
#: A mode smaller than this share of the largest in-band mode is not reported as resonant.
MODE_SHARE = 0.05
#: Singular values of the pencil under this share of the largest are noise.
PENCIL_RANK = 1e-7
#: Most frame samples a modal fit reads (the SVD is quadratic in it).
PENCIL_SAMPLES = 400


def event_time(sc: Scenario) -> float:
    """When the scenario's disturbance starts (s)."""
    if sc.load_step != 0.0:
        return sc.load_step_time
    if sc.speed_step != 0.0:
        return sc.speed_step_time
    if sc.ramp_to is not None:
        return sc.ramp_start
    return 0.0


def load_events(sc: Scenario) -> list[tuple[float, float, float]]:
    """``(start, load change, end of the plateau)`` of each load change of the scenario."""
    if sc.load_step == 0.0 or sc.load_step_time >= sc.duration:
        return []
    drop = sc.load_drop_time
    if drop is not None and drop >= sc.duration:
        drop = None
    events = [(sc.load_step_time, sc.load_step, sc.duration if drop is None else drop)]
    if drop is not None:
        events.append((drop, -sc.load_step, sc.duration))
    return events


def taf_events(traces: Traces, scenario: Scenario, resonance: float) -> list[dict[str, Any]]:
    """Per load change: the shaft torque's peak change over its plateau over the change."""
    c = traces.columns
    t, tau = c["time_s"], c["shaft_torque_pu"]
    period = max(int(round(2.0 * math.pi / resonance / traces.step)), 1)
    out = []
    for start, change, end in load_events(scenario):
        i0 = int(np.searchsorted(t, start - 1e-12))
        i1 = int(np.searchsorted(t, end - 1e-12))
        if i1 <= i0:
            continue
        before = tau[max(i0 - period, 0) : i0]
        base = float(np.mean(before)) if before.size else float(tau[i0])
        rel = (tau[i0:i1] - base) / change
        k = int(np.argmax(rel))
        out.append(
            {
                "time_s": float(start),
                "load_change_pu": float(change),
                "peak_change_pu": float(rel[k] * change),
                "peak_time_s": float(t[i0 + k]),
                "taf": float(rel[k]),
            }
        )
    return out


def step_response(traces: Traces, scenario: Scenario) -> dict[str, Any]:
    """Overshoot, 10-90 % rise time and t63 of the motor speed over a speed step (else None)."""
    none = {"speed_overshoot_pct": None, "rise_time_s": None, "t63_s": None}
    if scenario.speed_step == 0.0:
        return none
    c = traces.columns
    t, w = c["time_s"], c["motor_speed_pu"]
    i0 = int(np.searchsorted(t, scenario.speed_step_time - 1e-12))
    if i0 >= t.size:
        return none
    w0 = float(w[i0 - 1]) if i0 > 0 else float(w[0])
    y = (w[i0:] - w0) / scenario.speed_step
    tt = t[i0:] - scenario.speed_step_time

    def first(level: float) -> float | None:
        idx = np.nonzero(y >= level)[0]
        return float(tt[idx[0]]) if idx.size else None

    t10, t90, t63 = first(0.1), first(0.9), first(1.0 - math.exp(-1.0))
    return {
        "speed_overshoot_pct": float(100.0 * (np.max(y) - 1.0)),
        "rise_time_s": None if t10 is None or t90 is None else t90 - t10,
        "t63_s": t63,
    }


def noise_window(scenario: Scenario) -> tuple[float, float]:
    """The steady-state stretch (s) noise is measured over: before the event, else the end."""
    te = event_time(scenario)
    if te >= 0.1:
        return 0.2 * te, te
    return 0.8 * scenario.duration, scenario.duration


def noise_rms(traces: Traces, scenario: Scenario, column: str) -> float | None:
    """rms of ``column`` about its straight-line trend over :func:`noise_window`."""
    lo, hi = noise_window(scenario)
    t = traces.columns["time_s"]
    mask = (t >= lo) & (t < hi)
    if np.count_nonzero(mask) < 8:
        return None
    x, y = t[mask], traces.columns[column][mask]
    slope, offset = np.polyfit(x - x[0], y, 1)
    return float(np.sqrt(np.mean((y - offset - slope * (x - x[0])) ** 2)))


def oscillation(torque: FloatArray, step: float, resonance: float) -> FloatArray:
    """Shaft torque minus its centred running mean over one resonance period."""
    n = max(int(round(2.0 * math.pi / resonance / step)), 1)
    if n >= torque.size:
        whole: FloatArray = torque - torque.mean()
        return whole
    c = np.concatenate([[0.0], np.cumsum(torque)])
    half = n // 2
    lo = np.clip(np.arange(torque.size) - half, 0, torque.size)
    hi = np.clip(lo + n, 0, torque.size)
    lo = hi - n
    lo = np.clip(lo, 0, torque.size)
    mean = (c[hi] - c[lo]) / np.maximum(hi - lo, 1)
    osc: FloatArray = torque - mean
    return osc


def _last_above(x: FloatArray, level: float) -> int | None:
    idx = np.nonzero(x > level)[0]
    return int(idx[-1]) if idx.size else None


def run_metrics(
    traces: Traces, scenario: Scenario, resonance: float, band: tuple[float, float] | None = None
) -> dict[str, Any]:
    """The metric keys of ``recgen simulate --json`` (plus ripple numbers for ramps).

    ``band`` (rad/s): where a mode counts as resonant; default ``w0/3 .. 3 w0``
    (the sampled vetting's is ``2 outer .. 3 w0``).
    """
    c = traces.columns
    h = traces.step
    t = c["time_s"]
    te = event_time(scenario)
    i0 = int(np.searchsorted(t, te - 1e-12))
    tau = c["shaft_torque_pu"]
    after = tau[i0:]
    peak = float(np.max(np.abs(after))) if after.size else 0.0
    events = taf_events(traces, scenario, resonance)
    taf = max((e["taf"] for e in events), default=None)
    osc = oscillation(tau, h, resonance)[i0:]
    # the last resonance period of the run is biased by the window edge: ignore it
    edge = max(int(round(2.0 * math.pi / resonance / h)), 1)
    body = osc[: max(osc.size - edge, 1)]
    first = float(np.max(np.abs(body))) if body.size else 0.0
    settle_s = settle_cycles = zeta = None
    if first > 1e-6:
        last = _last_above(np.abs(body), SETTLE_FRACTION * first)
        if last is not None and last < body.size - 1:
            settle_s = (last + 1) * h
            settle_cycles = settle_s * resonance / (2.0 * math.pi)
        zeta = _log_decrement(body, first, edge)
    err = np.abs(c["speed_reference_pu"] - c["motor_speed_pu"])[i0:]
    droop = float(np.max(err)) if err.size else 0.0
    recovery = None
    if droop > 0.0:
        last = _last_above(err, max(SETTLE_FRACTION * droop, 1e-4))
        if last is None:
            recovery = 0.0
        elif last < err.size - 1:
            recovery = (last + 1) * h
    out = {
        "peak_shaft_torque_pu": peak,
        "taf": taf,
        "settle_cycles": settle_cycles,
        "settle_s": settle_s,
        "effective_damping": zeta,
        **_resonant_keys(traces, scenario, resonance, band or (resonance / 3.0, 3.0 * resonance)),
        "speed_droop_pu": droop,
        "recovery_s": recovery,
        "rate_clamp_s": float(np.sum(c["rate_clamp"]) * h),
        "torque_limit_s": float(np.sum(c["torque_limit"]) * h),
        "dac_clamp_s": float(np.sum(c["dac_clamp"]) * h),
        "backlash_s": float(np.sum(c["backlash_gap"]) * h),
        "taf_events": events,
        **step_response(traces, scenario),
        "torque_reference_noise_rms_pu": noise_rms(traces, scenario, "torque_reference_pu"),
        "shaft_torque_noise_rms_pu": noise_rms(traces, scenario, "shaft_torque_pu"),
        "noise_window_s": list(noise_window(scenario)),
    }
    return out


def ripple_metrics(traces: Traces, scenario: Scenario, resonance: float) -> dict[str, Any]:
    """Largest torsional ripple during a ramp and the motor speed where it occurs."""
    c = traces.columns
    osc = np.abs(oscillation(c["shaft_torque_pu"], traces.step, resonance))
    t = c["time_s"]
    if scenario.ramp_to is None:
        return {"ripple_peak_pu": None, "ripple_peak_speed_pu": None}
    mask = (t >= scenario.ramp_start) & (t <= scenario.ramp_start + scenario.ramp_duration)
    if not np.any(mask):
        return {"ripple_peak_pu": None, "ripple_peak_speed_pu": None}
    i = int(np.argmax(np.where(mask, osc, -1.0)))
    return {"ripple_peak_pu": float(osc[i]), "ripple_peak_speed_pu": float(c["motor_speed_pu"][i])}


def _log_decrement(osc: FloatArray, first: float, period: int) -> float | None:
    """zeta from the per-period peaks (one maximum per resonance period from the first
    large one) while they stay above SETTLE_FRACTION of the first peak."""
    big = np.nonzero(osc >= 0.5 * first)[0]
    if not big.size or period < 2:
        return None
    start = max(int(big[0]) - period // 2, 0)
    chunks = (osc.size - start) // period
    if chunks < 2:
        return None
    peaks = osc[start : start + chunks * period].reshape(chunks, period).max(axis=1)
    below = np.nonzero(peaks < SETTLE_FRACTION * first)[0]
    if below.size:
        peaks = peaks[: below[0] + 1]
    if peaks.size < 2 or peaks[-1] <= 0.0:
        return None
    return float(math.log(peaks[0] / peaks[-1]) / (2.0 * math.pi * (peaks.size - 1)))


def _free_window(traces: Traces, scenario: Scenario) -> tuple[int, int] | None:
    """Plant-step range after the event where the loop runs free and linear (None: none)."""
    c = traces.columns
    t = c["time_s"]
    if scenario.ripple:
        return None
    start = event_time(scenario)
    if scenario.load_step != 0.0:
        start += scenario.load_rise_time
    elif scenario.speed_step == 0.0 and scenario.ramp_to is not None:
        start = scenario.ramp_start + scenario.ramp_duration
    end = t[-1] + traces.step
    if scenario.load_drop_time is not None and scenario.load_drop_time > start:
        end = scenario.load_drop_time
    i0 = int(np.searchsorted(t, start - 1e-12)) + traces.frame_steps
    i1 = int(np.searchsorted(t, end - 1e-12))
    if i1 - i0 < 2:
        return None
    for flag in ("rate_clamp", "torque_limit", "dac_clamp", "backlash_gap"):
        if np.any(c[flag][i0:i1]):
            return None
    return i0, i1


def _amplitudes(z: NDArray[np.complex128], y: FloatArray) -> NDArray[np.complex128]:
    """Least-squares ``c`` of ``y_k = c_0 + sum_i c_i z_i^k`` (``c_0`` first)."""
    k = np.arange(y.size)
    basis = np.column_stack([np.ones(y.size), *(zi**k for zi in z)])
    fit = np.linalg.lstsq(basis, np.asarray(y, dtype=complex), rcond=None)
    coef: NDArray[np.complex128] = fit[0]
    return coef


def resonant_modes(
    y: FloatArray, period: float, shifted: tuple[FloatArray, ...] = ()
) -> list[tuple[complex, float]]:
    """(s-plane pole, amplitude) of each mode of the free response ``y`` read every ``period``.

    Matrix pencil on the first differences (the constant steady value drops
    out): the rank of the Hankel matrix (singular values above
    :data:`PENCIL_RANK` of the largest) is the number of modes; their ``z``
    are the eigenvalues of the shifted pencil, their amplitudes (peak, pu) a
    least-squares fit of ``y = c0 + sum c_i z_i^k``. Poles as ``log(z) / period``;
    ``shifted`` (the same response read at instants evenly spread over one
    period, the last one a period later than ``y``) picks each pole's branch
    from the phase its amplitude turns over the period (a long frame folds
    a resonance otherwise).
    """
    d = np.diff(np.asarray(y, dtype=float))
    if d.size < 8 or not np.any(d):
        return []
    depth = d.size // 3
    hankel = np.lib.stride_tricks.sliding_window_view(d, depth + 1)
    _, sv, vh = np.linalg.svd(hankel, full_matrices=False)
    rank = int(np.sum(sv > PENCIL_RANK * sv[0]))
    v = vh[:rank].conj().T
    z = np.linalg.eigvals(np.linalg.pinv(v[:-1]) @ v[1:])
    z = z[np.abs(z) > 1e-9]
    coef = _amplitudes(z, y)
    poles = np.log(z.astype(complex)) / period
    if shifted:
        n = min(s.size for s in shifted)
        turn = np.zeros(z.size)
        prev = coef[1:]
        for s in shifted:
            now = _amplitudes(z, s[:n])[1:]
            turn += np.angle(now * prev.conj())
            prev = now
        poles = poles + 2j * math.pi * np.round((turn - np.angle(z)) / (2.0 * math.pi)) / period
    return [(complex(p), float(2.0 * abs(c))) for p, c in zip(poles, coef[1:], strict=True)]


def _resonant_keys(
    traces: Traces, scenario: Scenario, resonance: float, band: tuple[float, float]
) -> dict[str, Any]:
    """``resonant_damping`` and ``resonant_frequency_rad_s`` of the run (None: not measurable)."""
    window = _free_window(traces, scenario)
    if window is None:
        return {"resonant_damping": None, "resonant_frequency_rad_s": None}
    i0, i1 = window
    tau = traces.columns["shaft_torque_pu"][i0:i1]
    return modal_keys(tau, traces.frame_steps, traces.step, resonance, band)


def modal_stride(frame_steps: int, step: float, resonance: float) -> int:
    """Plant steps between the samples a modal fit reads: whole frames, a few per resonance."""
    frame = max(int(frame_steps), 1)
    # a frame much shorter than the resonance needs: read every few frames
    return frame * max(1, int(0.5 / (resonance * step * frame)))


def modal_keys(
    tau: FloatArray, frame_steps: int, step: float, resonance: float, band: tuple[float, float]
) -> dict[str, Any]:
    """The least damped in-band mode of the free response ``tau`` (from the free window's
    start; only its first ``(PENCIL_SAMPLES + 1)`` strides are read)."""
    none = {"resonant_damping": None, "resonant_frequency_rad_s": None}
    stride = modal_stride(frame_steps, step, resonance)
    y = tau[::stride][:PENCIL_SAMPLES]
    # the same response at instants spread over a frame, a few per band-top period
    sub = max(1, min(stride, int(0.25 / (band[1] * step))))
    offsets = [*range(sub, stride, sub), stride]
    shifted = tuple(tau[o::stride][: y.size] for o in offsets)
    modes = [
        (p, amp)
        for p, amp in resonant_modes(y, stride * step, shifted)
        if p.imag > 0.0 and band[0] <= abs(p) <= band[1]
    ]
    if not modes:
        return none
    biggest = max(amp for _, amp in modes)
    seen = [(-p.real / abs(p), abs(p)) for p, amp in modes if amp >= MODE_SHARE * biggest]
    zeta, wn = min(seen)
    return {"resonant_damping": float(zeta), "resonant_frequency_rad_s": float(wn)}
