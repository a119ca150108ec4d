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

import numpy as np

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

#: Oscillation under this fraction of its first peak counts as settled.
SETTLE_FRACTION = 0.1


def event_time(sc) -> float:
    """When the scenario's disturbance starts (s)."""
    if sc.load_step != 0.0:
        return sc.load_step_time
    if sc.speed_step != 0.0:
        return sc.speed_step_time
    if sc.ramp_to is not None:
        return sc.ramp_start
    return 0.0


def load_events(sc) -> list[tuple[float, float, float]]:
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


def taf_events(traces, scenario, resonance: float) -> list[dict]:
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


def step_response(traces, scenario) -> dict:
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


def noise_window(scenario) -> tuple[float, float]:
    """The steady-state stretch (s) noise is measured over: before the event, else the end."""
    te = event_time(scenario)
    if te >= 0.1:
        return 0.2 * te, te
    return 0.8 * scenario.duration, scenario.duration


def noise_rms(traces, scenario, column: str) -> float | None:
    """rms of ``column`` about its straight-line trend over :func:`noise_window`."""
    lo, hi = noise_window(scenario)
    t = traces.columns["time_s"]
    mask = (t >= lo) & (t < hi)
    if np.count_nonzero(mask) < 8:
        return None
    x, y = t[mask], traces.columns[column][mask]
    slope, offset = np.polyfit(x - x[0], y, 1)
    return float(np.sqrt(np.mean((y - offset - slope * (x - x[0])) ** 2)))


def oscillation(torque: np.ndarray, step: float, resonance: float) -> np.ndarray:
    """Shaft torque minus its centred running mean over one resonance period."""
    n = max(int(round(2.0 * math.pi / resonance / step)), 1)
    if n >= torque.size:
        return torque - torque.mean()
    c = np.concatenate([[0.0], np.cumsum(torque)])
    half = n // 2
    lo = np.clip(np.arange(torque.size) - half, 0, torque.size)
    hi = np.clip(lo + n, 0, torque.size)
    lo = hi - n
    lo = np.clip(lo, 0, torque.size)
    mean = (c[hi] - c[lo]) / np.maximum(hi - lo, 1)
    return torque - mean


def _last_above(x: np.ndarray, level: float) -> int | None:
    idx = np.nonzero(x > level)[0]
    return int(idx[-1]) if idx.size else None


def run_metrics(traces, scenario, resonance: float) -> dict:
    """The metric keys of ``recgen simulate --json`` (plus ripple numbers for ramps)."""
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


def ripple_metrics(traces, scenario, resonance: float) -> dict:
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


def _log_decrement(osc: np.ndarray, first: float, period: int) -> float | None:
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
