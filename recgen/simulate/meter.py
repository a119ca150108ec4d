"""The metrics of :mod:`recgen.simulate.metrics`, measured chunk by chunk as a run streams.

A long run is never held whole: :class:`RunMeter` takes its columns a chunk
at a time and keeps only what each figure reads, and gives the figures
:func:`~recgen.simulate.metrics.run_metrics` and
:func:`~recgen.simulate.metrics.ripple_metrics` give on the whole trace, to
the bit (tests/simulate/test_simulate_stream.py):

* maxima, first crossings and flag times are running reductions (a sum of
  0/1 flags is exact in any grouping); the oscillation's running mean comes
  from the same sequential cumulative sum, carried over the chunks;
* the short windows (the shaft torque before each load change, the modal
  fit's samples, the noise window) are kept at the plant rate;
* the figures that need a maximum over the whole run before they can look
  again (settling, recovery, the log decrement) spill their signal to a
  scratch file at the plant rate and read it back in blocks at the end.

The one departure: a noise window longer than :data:`NOISE_WINDOW_STEPS`
plant steps (today's runs have at most about a third of it) is cut to its
last :data:`NOISE_WINDOW_STEPS` steps, and ``noise_window_s`` says so.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field
from typing import IO, TYPE_CHECKING, Any

import numpy as np

from recgen.simulate.metrics import (
    PENCIL_SAMPLES,
    SETTLE_FRACTION,
    _last_above,
    _log_decrement,
    event_time,
    load_events,
    modal_keys,
    modal_stride,
    noise_window,
    oscillation,
)

if TYPE_CHECKING:
    from recgen.core.drive import Drive
    from recgen.core.scenarios import Scenario

__all__ = ["RunMeter", "NOISE_WINDOW_STEPS", "SPILL_BLOCK", "first_at", "noise_band"]

#: Most plant steps the noise figures' window keeps (its last ones); 2^21 = 116 s at 18 kHz.
NOISE_WINDOW_STEPS = 1 << 21
#: Samples read back from a spill at a time (8 MB).
SPILL_BLOCK = 1 << 20
_FLAG_KEYS = {
    "rate_clamp": "rate_clamp_s",
    "torque_limit": "torque_limit_s",
    "dac_clamp": "dac_clamp_s",
    "backlash_gap": "backlash_s",
}
_FLAGS = tuple(_FLAG_KEYS)


def first_at(x: float, step: float, steps: int, after: bool = False) -> int:
    """``np.searchsorted(np.arange(steps) * step, x)`` without the array: the first step whose
    time is >= ``x`` (``after``: > ``x``, ``side="right"``), ``steps`` when there is none."""
    if math.isnan(x) or x == math.inf:
        return steps
    if x < 0.0:
        return 0

    def hit(k: int) -> bool:
        return k * step > x if after else k * step >= x

    k = min(int(x // step), steps)
    while k > 0 and hit(k - 1):
        k -= 1
    while k < steps and not hit(k):
        k += 1
    return k


class _Spill:
    """A float64 signal written to a scratch file as it comes, read back in blocks."""

    def __init__(self, folder: str | None) -> None:
        self._file: IO[bytes] = tempfile.TemporaryFile(dir=folder)
        self.size = 0

    def add(self, values: np.ndarray) -> None:
        self._file.write(np.ascontiguousarray(values, dtype=np.float64).tobytes())
        self.size += values.size

    def read(self, start: int, stop: int) -> np.ndarray:
        self._file.seek(start * 8)
        return np.frombuffer(self._file.read((stop - start) * 8), dtype=np.float64)

    def whole(self) -> np.ndarray:
        return self.read(0, self.size)

    def last_above(self, level: float, absolute: bool) -> int | None:
        """:func:`~recgen.simulate.metrics._last_above` of the signal, read from the end."""
        stop = self.size
        while stop > 0:
            start = max(stop - SPILL_BLOCK, 0)
            block = self.read(start, stop)
            hit = _last_above(np.abs(block) if absolute else block, level)
            if hit is not None:
                return start + hit
            stop = start
        return None

    def close(self) -> None:
        self._file.close()


def _log_decrement_spilled(spill: _Spill, first: float, period: int) -> float | None:
    """:func:`~recgen.simulate.metrics._log_decrement` over a spilled oscillation, in blocks."""
    if spill.size <= SPILL_BLOCK:
        return _log_decrement(spill.whole(), first, period)
    big0 = None
    for start in range(0, spill.size, SPILL_BLOCK):
        idx = np.nonzero(spill.read(start, min(start + SPILL_BLOCK, spill.size)) >= 0.5 * first)[0]
        if idx.size:
            big0 = start + int(idx[0])
            break
    if big0 is None or period < 2:
        return None
    begin = max(big0 - period // 2, 0)
    chunks = (spill.size - begin) // period
    if chunks < 2:
        return None
    peaks: list[np.ndarray] = []
    per_block = max(SPILL_BLOCK // period, 1)
    for c0 in range(0, chunks, per_block):
        c1 = min(c0 + per_block, chunks)
        block = spill.read(begin + c0 * period, begin + c1 * period)
        got = block.reshape(c1 - c0, period).max(axis=1)
        below = np.nonzero(got < SETTLE_FRACTION * first)[0]
        if below.size:
            peaks.append(got[: below[0] + 1])
            break
        peaks.append(got)
    p = np.concatenate(peaks)
    if p.size < 2 or p[-1] <= 0.0:
        return None
    return float(math.log(p[0] / p[-1]) / (2.0 * math.pi * (p.size - 1)))


@dataclass
class _Window:
    """Plant steps ``start .. stop`` of some columns, gathered as the chunks pass."""

    start: int
    stop: int
    names: tuple[str, ...]
    parts: dict[str, list[np.ndarray]] = field(default_factory=dict)

    def feed(self, k0: int, cols: dict[str, np.ndarray]) -> None:
        n = next(iter(cols.values())).size
        a, b = max(self.start, k0), min(self.stop, k0 + n)
        if a < b:
            for name in self.names:
                self.parts.setdefault(name, []).append(cols[name][a - k0 : b - k0])

    def get(self, name: str) -> np.ndarray:
        got = self.parts.get(name)
        return np.concatenate(got) if got else np.zeros(0)


class _Oscillation:
    """:func:`~recgen.simulate.metrics.oscillation` of a streamed torque, emitted in order.

    The centred running mean reads one resonance period ahead, so each chunk's
    oscillation is given once the next half period has arrived; the cumulative
    sum is the whole trace's (the same sequential additions, carried).
    """

    def __init__(self, steps: int, period: int) -> None:
        self.steps, self.period, self.half = steps, period, period // 2
        self.done = 0  # first step not emitted yet
        self.c_base = 0  # step index of c[0] in the buffer
        self.c = np.zeros(1)  # the cumulative sum from c_base up to the last step received
        self.held: dict[str, np.ndarray] = {}  # per name: values from step ``done`` on

    def feed(self, cols: dict[str, np.ndarray]) -> tuple[int, np.ndarray, dict[str, np.ndarray]]:
        """(first step, oscillation, the held columns at those steps) that can be given now."""
        tau = cols["shaft_torque_pu"]
        c_new = np.cumsum(np.concatenate([self.c[-1:], tau]))
        self.c = np.concatenate([self.c, c_new[1:]])
        for name, v in cols.items():
            self.held[name] = np.concatenate([self.held[name], v]) if name in self.held else v
        received = self.c_base + self.c.size - 1
        n, N = self.period, self.steps
        if received >= N:
            upto = N
        else:
            upto = received - n + self.half + 1 if received >= n else 0
        upto = max(upto, self.done)
        k = np.arange(self.done, upto)
        lo = np.clip(k - self.half, 0, N)
        hi = np.clip(lo + n, 0, N)
        lo = np.clip(hi - n, 0, N)
        mean = (self.c[hi - self.c_base] - self.c[lo - self.c_base]) / np.maximum(hi - lo, 1)
        used = upto - self.done
        osc = self.held["shaft_torque_pu"][:used] - mean
        given = {name: v[:used] for name, v in self.held.items()}
        first = self.done
        self.done = upto
        self.held = {name: v[used:] for name, v in self.held.items()}
        keep = max(self.done - n, 0)
        self.c = self.c[keep - self.c_base :]
        self.c_base = keep
        return first, osc, given


@dataclass
class _Best:
    """A running first-occurrence argmax (``np.argmax``'s tie rule) and values at it."""

    value: float = -math.inf
    index: int = -1
    extra: tuple[float, ...] = ()

    def feed(self, k0: int, values: np.ndarray, *at: np.ndarray) -> None:
        if values.size == 0:
            return
        i = int(np.argmax(values))
        if self.index < 0 or values[i] > self.value:
            self.value, self.index = float(values[i]), k0 + i
            self.extra = tuple(float(a[i]) for a in at)


@dataclass
class _Taf:
    """One load change: the shaft torque's base before it and its peak over the plateau."""

    start_s: float
    change: float
    i0: int
    i1: int
    before: _Window
    best: _Best = field(default_factory=_Best)
    base: float | None = None

    def feed(self, k0: int, cols: dict[str, np.ndarray]) -> None:
        self.before.feed(k0, cols)
        n = cols["shaft_torque_pu"].size
        a, b = max(self.i0, k0), min(self.i1, k0 + n)
        if a >= b:
            return
        if self.base is None:
            before = self.before.get("shaft_torque_pu")
            self.base = (
                float(np.mean(before)) if before.size else float(cols["shaft_torque_pu"][a - k0])
            )
        rel = (cols["shaft_torque_pu"][a - k0 : b - k0] - self.base) / self.change
        self.best.feed(a, rel, cols["time_s"][a - k0 : b - k0])

    def result(self) -> dict[str, Any] | None:
        if self.i1 <= self.i0 or self.best.index < 0:
            return None
        return {
            "time_s": float(self.start_s),
            "load_change_pu": float(self.change),
            "peak_change_pu": float(np.float64(self.best.value) * self.change),
            "peak_time_s": self.best.extra[0],
            "taf": self.best.value,
        }


class _StepResponse:
    """:func:`~recgen.simulate.metrics.step_response`, fed chunk by chunk."""

    LEVELS = (0.1, 0.9, 1.0 - math.exp(-1.0))

    def __init__(self, sc: Scenario, steps: int, step: float) -> None:
        self.sc = sc
        self.i0 = first_at(sc.speed_step_time - 1e-12, step, steps)
        self.active = sc.speed_step != 0.0 and self.i0 < steps
        self.w0: float | None = None
        self.top = -math.inf
        self.crossed: list[float | None] = [None] * len(self.LEVELS)

    def feed(self, k0: int, cols: dict[str, np.ndarray]) -> None:
        w = cols["motor_speed_pu"]
        if not self.active or k0 + w.size <= self.i0 - 1:
            return
        if self.w0 is None:
            self.w0 = float(w[self.i0 - 1 - k0]) if self.i0 > 0 else float(w[0])
        a = max(self.i0 - k0, 0)
        if a >= w.size:
            return
        y = (w[a:] - self.w0) / self.sc.speed_step
        tt = cols["time_s"][a:] - self.sc.speed_step_time
        self.top = max(self.top, float(np.max(y)))
        for j, level in enumerate(self.LEVELS):
            if self.crossed[j] is None:
                idx = np.nonzero(y >= level)[0]
                self.crossed[j] = float(tt[idx[0]]) if idx.size else None

    def result(self) -> dict[str, Any]:
        if not self.active:
            return {"speed_overshoot_pct": None, "rise_time_s": None, "t63_s": None}
        t10, t90, t63 = self.crossed
        return {
            "speed_overshoot_pct": float(100.0 * (np.float64(self.top) - 1.0)),
            "rise_time_s": None if t10 is None or t90 is None else t90 - t10,
            "t63_s": t63,
        }


def noise_band(drive: Drive) -> tuple[float, float]:
    """The band (rad/s) a run's noise figures read: the sampled vetting's, from twice the
    outer speed-loop bandwidth to three times the resonance."""
    return (2.0 * drive.speed_regulator.outer, 3.0 * drive.mechanics.resonance)


def rms_about_trend(x: np.ndarray, y: np.ndarray) -> float | None:
    """:func:`~recgen.simulate.metrics.noise_rms` on the window's times and values."""
    if x.size < 8:
        return None
    slope, offset = np.polyfit(x - x[0], y, 1)
    return float(np.sqrt(np.mean((y - offset - slope * (x - x[0])) ** 2)))


class RunMeter:
    """Every figure of :func:`run_metrics` and :func:`ripple_metrics` of one run, streamed.

    Feed it the run's chunks in order (:meth:`feed`), then read :meth:`metrics` and
    :meth:`ripple`; ``scratch`` is the folder its spills go to (None: TMPDIR).
    """

    def __init__(
        self,
        scenario: Scenario,
        steps: int,
        step: float,
        frame_steps: int,
        resonance: float,
        band: tuple[float, float] | None = None,
        scratch: str | None = None,
    ) -> None:
        self.sc, self.steps, self.h = scenario, steps, step
        self.frame, self.resonance = frame_steps, resonance
        self.band = band or (resonance / 3.0, 3.0 * resonance)
        self.period = max(int(round(2.0 * math.pi / resonance / step)), 1)
        self.i0 = first_at(event_time(scenario) - 1e-12, step, steps)
        self.bend = min(self.i0 + max(steps - self.i0 - self.period, 1), steps)
        self.peak = 0.0
        self.flags = dict.fromkeys(_FLAGS, 0.0)
        self.tafs = [self._taf(*e) for e in load_events(scenario)]
        self.response = _StepResponse(scenario, steps, step)
        self.noise = self._noise_window()
        self.free_span, self.free = self._free_window()
        self.free_flagged = False
        self.first = 0.0
        self.droop = 0.0
        self.body = _Spill(scratch)
        self.err = _Spill(scratch)
        self.ripple_best = _Best()
        self.ramp = self._ramp_window()
        self.osc = _Oscillation(steps, self.period) if self.period < steps else None
        held = ("shaft_torque_pu", "motor_speed_pu")
        self.whole = _Window(0, steps, held) if self.osc is None else None
        self.finished = False

    def _taf(self, start: float, change: float, end: float) -> _Taf:
        i0 = first_at(start - 1e-12, self.h, self.steps)
        i1 = first_at(end - 1e-12, self.h, self.steps)
        before = _Window(max(i0 - self.period, 0), i0, ("shaft_torque_pu",))
        return _Taf(start, change, i0, i1, before)

    def _noise_window(self) -> _Window:
        lo, hi = noise_window(self.sc)
        a = first_at(lo, self.h, self.steps)
        b = first_at(hi, self.h, self.steps)
        a = max(a, b - NOISE_WINDOW_STEPS)
        return _Window(a, b, ("time_s", "torque_reference_pu", "shaft_torque_pu"))

    def _free_window(self) -> tuple[tuple[int, int] | None, _Window | None]:
        """The modal fit's free window (its flags are checked over all of it) and the
        shaft torque it reads (its first strides only)."""
        sc = self.sc
        if sc.ripple:
            return None, None
        start = event_time(sc)
        if sc.load_step != 0.0:
            start += sc.load_rise_time
        elif sc.speed_step == 0.0 and sc.ramp_to is not None:
            start = sc.ramp_start + sc.ramp_duration
        end = (self.steps - 1) * self.h + self.h
        if sc.load_drop_time is not None and sc.load_drop_time > start:
            end = sc.load_drop_time
        i0 = first_at(start - 1e-12, self.h, self.steps) + self.frame
        i1 = first_at(end - 1e-12, self.h, self.steps)
        if i1 - i0 < 2:
            return None, None
        read = PENCIL_SAMPLES * modal_stride(self.frame, self.h, self.resonance) + 1
        return (i0, i1), _Window(i0, min(i1, i0 + read), ("shaft_torque_pu",))

    def _ramp_window(self) -> tuple[int, int] | None:
        sc = self.sc
        if sc.ramp_to is None:
            return None
        a = first_at(sc.ramp_start, self.h, self.steps)
        b = first_at(sc.ramp_start + sc.ramp_duration, self.h, self.steps, after=True)
        return (a, b) if a < b else None

    def feed(self, k0: int, cols: dict[str, np.ndarray]) -> None:
        """The columns of steps ``k0 ..`` (every chunk in order, each once)."""
        n = cols["time_s"].size
        tau = cols["shaft_torque_pu"]
        a = max(self.i0 - k0, 0)
        if a < n:
            self.peak = max(self.peak, float(np.max(np.abs(tau[a:]))))
            err = np.abs(cols["speed_reference_pu"][a:] - cols["motor_speed_pu"][a:])
            self.droop = max(self.droop, float(np.max(err)))
            self.err.add(err)
        for flag in _FLAGS:
            self.flags[flag] += float(np.sum(cols[flag]))
        for taf in self.tafs:
            taf.feed(k0, cols)
        self.response.feed(k0, cols)
        self.noise.feed(k0, cols)
        if self.free is not None and self.free_span is not None:
            self.free.feed(k0, cols)
            lo, hi = max(self.free_span[0], k0), min(self.free_span[1], k0 + n)
            if lo < hi and not self.free_flagged:
                self.free_flagged = any(bool(np.any(cols[f][lo - k0 : hi - k0])) for f in _FLAGS)
        sub = {"shaft_torque_pu": tau, "motor_speed_pu": cols["motor_speed_pu"]}
        if self.osc is not None:
            self._oscillation(*self.osc.feed(sub))
        elif self.whole is not None:
            self.whole.feed(k0, sub)

    def _oscillation(self, k: int, osc: np.ndarray, held: dict[str, np.ndarray]) -> None:
        """Steps ``k ..`` of the oscillation into the settling, damping and ripple figures."""
        m = osc.size
        lo, hi = max(self.i0, k), min(self.bend, k + m)
        if lo < hi:
            body = osc[lo - k : hi - k]
            self.first = max(self.first, float(np.max(np.abs(body))))
            self.body.add(body)
        if self.ramp is not None:
            lo, hi = max(self.ramp[0], k), min(self.ramp[1], k + m)
            if lo < hi:
                speed = held["motor_speed_pu"][lo - k : hi - k]
                self.ripple_best.feed(lo, np.abs(osc[lo - k : hi - k]), speed)

    def _finish(self) -> None:
        if self.finished:
            return
        self.finished = True
        if self.whole is not None:  # a run shorter than one resonance period
            tau = self.whole.get("shaft_torque_pu")
            osc = oscillation(tau, self.h, self.resonance)
            self._oscillation(0, osc, {"motor_speed_pu": self.whole.get("motor_speed_pu")})

    def _settling(self) -> dict[str, Any]:
        settle_s = settle_cycles = zeta = None
        if self.first > 1e-6:
            last = self.body.last_above(SETTLE_FRACTION * self.first, absolute=True)
            if last is not None and last < self.body.size - 1:
                settle_s = (last + 1) * self.h
                settle_cycles = settle_s * self.resonance / (2.0 * math.pi)
            zeta = _log_decrement_spilled(self.body, self.first, self.period)
        return {"settle_cycles": settle_cycles, "settle_s": settle_s, "effective_damping": zeta}

    def _recovery(self) -> float | None:
        if not self.droop > 0.0:
            return None
        last = self.err.last_above(max(SETTLE_FRACTION * self.droop, 1e-4), absolute=False)
        if last is None:
            return 0.0
        return (last + 1) * self.h if last < self.err.size - 1 else None

    def _resonant(self) -> dict[str, Any]:
        if self.free is None or self.free_flagged:
            return {"resonant_damping": None, "resonant_frequency_rad_s": None}
        tau = self.free.get("shaft_torque_pu")
        return modal_keys(tau, self.frame, self.h, self.resonance, self.band)

    def noise_columns(self) -> dict[str, np.ndarray]:
        """The noise window's time, torque reference and shaft torque (the noise plot's)."""
        return {name: self.noise.get(name) for name in self.noise.names}

    def noise_window_s(self) -> list[float]:
        lo, hi = noise_window(self.sc)
        if self.noise.start > first_at(lo, self.h, self.steps):  # cut to its last steps
            return [float(self.noise.start * self.h), hi]
        return [lo, hi]

    def metrics(self) -> dict[str, Any]:
        """:func:`~recgen.simulate.metrics.run_metrics` of the whole run."""
        self._finish()
        events = [r for r in (t.result() for t in self.tafs) if r is not None]
        noise = self.noise_columns()
        return {
            "peak_shaft_torque_pu": self.peak,
            "taf": max((e["taf"] for e in events), default=None),
            **self._settling(),
            **self._resonant(),
            "speed_droop_pu": self.droop,
            "recovery_s": self._recovery(),
            **{
                f"{flag.replace('_gap', '')}_s": float(self.flags[flag] * self.h) for flag in _FLAGS
            },
            "taf_events": events,
            **self.response.result(),
            "torque_reference_noise_rms_pu": rms_about_trend(
                noise["time_s"], noise["torque_reference_pu"]
            ),
            "shaft_torque_noise_rms_pu": rms_about_trend(noise["time_s"], noise["shaft_torque_pu"]),
            "noise_window_s": self.noise_window_s(),
        }

    def ripple(self) -> dict[str, Any]:
        """:func:`~recgen.simulate.metrics.ripple_metrics` of the whole run."""
        self._finish()
        if self.ramp is None or self.ripple_best.index < 0:
            return {"ripple_peak_pu": None, "ripple_peak_speed_pu": None}
        speed = self.ripple_best.extra[0]
        return {"ripple_peak_pu": self.ripple_best.value, "ripple_peak_speed_pu": speed}

    def close(self) -> None:
        """Remove the spills."""
        self.body.close()
        self.err.close()
