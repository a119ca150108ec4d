"""The closed loop, step by step: what :mod:`recgen.simulate.kernel` runs in C, here in Python.

One plant step ``h`` (index k, time ``k h``) does, in this order:

1. sensors read the plant at ``k h``: shaft torque (sensor shaft, through the
   optional sensor lag state), motor speed, motor angle;
2. the tach updates every ``n_tach`` steps (ideal: the speed; simple: angle
   difference over its period; pulse: floored pulse counts, thesis
   fig. 3-10/3-11);
3. the speed regulator runs every ``n_speed`` steps (forward-rectangular
   integrator, thesis 3.2; output clamped to the torque limit with the
   integrator frozen while clamped; the work-torque feedforward
   ``s J / (1 + s/Tm)`` discretised exactly); the ``torque_limit`` flag is
   set while that clamp holds, as well as when step 5's clamp acts;
4. the notch (at the inner regulator's output) and the REC (on the torque
   A/D: noise, dropouts, spikes, then ``adc_bits`` over ``adc_full_scale``)
   run every ``n_notch`` / ``n_rec`` steps as the filter step function
   (generated C, or its Python reference), each holding its output;
5. torque reference = notch/inner output + feedforward + REC output +
   injection, clamped to the torque limit (and its increment to the rate
   limit in ``reference`` mode), pushed into the exact delay buffer;
6. the plant advances one exact ZOH step in the regime of its backlash
   twists (:mod:`recgen.simulate.plant`); in ``in_loop`` mode the applied
   torque's increment is clamped to ``rate_limit h`` (the torque lag as a
   clamped integrator loop, thesis 3.2).

Every value is per unit. :func:`run_python` is the reference the C kernel is
checked against (1e-12 pu with the f64 filter).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np
from numpy.typing import NDArray

from recgen.core.errors import DesignError

if TYPE_CHECKING:
    from recgen.simulate.plant import PlantModel

__all__ = [
    "LoopInputs",
    "SpeedLoop",
    "Traces",
    "RUNAWAY_PU",
    "run_python",
    "PythonRun",
    "TRACE_COLUMNS",
]

#: A state beyond this (pu) counts as a runaway: the simulation stops and says where.
RUNAWAY_PU = 1e3

FloatArray = NDArray[np.float64]
#: One backlash regime as plain lists: phi, g_old, g_new, gam, c_tau, tau_offset, offsets.
_RegimeTable = tuple[
    list[list[float]], list[float], list[float], list[list[float]], list[float], float, list[float]
]


class StepFilter(Protocol):
    """A filter in the loop: one sample in, one out, its state kept (the notch or the REC)."""

    steady_output: float  # the output at rest with the steady input it was started with

    def step(self, x_pu: float) -> float: ...


def _unfiltered(x_pu: float) -> float:
    raise ValueError("a run with compensation needs its filter (filt)")


#: CSV columns of a trace, in order (the issue's contract).
TRACE_COLUMNS = (
    "time_s",
    "speed_reference_pu",
    "motor_speed_pu",
    "load_speed_pu",
    "shaft_torque_pu",
    "torque_reference_pu",
    "applied_torque_pu",
    "load_torque_pu",
)
#: Further per-step signals kept in the .npz (flags are 0/1; ``sensed_torque_pu`` is the
#: torque sensor's output before the A/D: the shaft torque through the sensor's lag;
#: ``injection_pu`` the signal added to the torque reference, e.g. a PRBS).
EXTRA_COLUMNS = (
    "measured_speed_pu",
    "measured_torque_pu",
    "rec_output_pu",
    "rate_clamp",
    "torque_limit",
    "dac_clamp",
    "backlash_gap",
    "sensed_torque_pu",
    "injection_pu",
)


@dataclass(frozen=True)
class SpeedLoop:
    """The discrete speed regulator of one run (gains already derated)."""

    kind: str  # "conventional" or "work_torque"
    k1: float
    k2: float
    k3: float
    outer: bool
    ff_gain: float  # J Tm (0: no feedforward)
    ff_rate: float  # Tm
    period: float  # s


@dataclass
class LoopInputs:
    """Everything one run needs, precomputed: plant, rates, references, noise."""

    plant: PlantModel
    steps: int
    speed_ref: np.ndarray  # per step
    load: np.ndarray  # per step
    injection: np.ndarray  # per step, added to the torque reference
    speed: SpeedLoop
    n_speed: int
    n_tach: int
    tach: str  # ideal, simple, pulse
    pulses_per_pu_s: float  # pulses per pu angle (pu speed x s)
    compensation: str  # off, notch, rec
    n_filter: int
    adc_bits: int | None
    adc_full_scale: float
    adc_noise: np.ndarray  # per filter tick, added to the reading
    adc_dropout: np.ndarray  # per filter tick, 1 = reading lost (reads 0)
    torque_limit: float  # inf: none
    rate_limit: float  # pu/s, inf: none
    rate_in_loop: bool
    ripple: tuple[tuple[float, float], ...]  # (electrical rad/s per pu speed x harmonic, amp)
    dac_clamp: float  # REC output clamp (inf: none)
    x0: np.ndarray
    v0: float  # steady torque reference
    integrator0: float
    ff_state0: float
    filter_input0: float  # steady filter input (pu)
    #: Global index of the first step the per-step arrays hold (a chunk of a long run), and
    #: of the first filter tick ``adc_noise`` / ``adc_dropout`` hold.
    first_step: int = 0
    first_tick: int = 0


@dataclass
class Traces:
    """Per-step signals of one run: ``columns[name]`` arrays of equal length."""

    columns: dict[str, np.ndarray]
    step: float
    #: Plant steps per frame (the common period of the speed regulator, tach and
    #: filter): the trace read every frame is the sampled loop's own response.
    frame_steps: int = 1

    @property
    def time(self) -> np.ndarray:
        return self.columns["time_s"]


def adc(value: float, bits: int | None, full_scale: float) -> float:
    """Torque A/D: clip to +/- full scale and round to ``bits`` (None: ideal)."""
    if bits is None:
        return value
    lsb = full_scale / float(1 << (bits - 1))
    top = float((1 << (bits - 1)) - 1)
    c = value / lsb
    c = -top - 1.0 if c < -top - 1.0 else (top if c > top else c)
    return float(np.rint(c)) * lsb


def _bounds(p: PlantModel) -> list[float]:
    """Each state's runaway bound: :data:`RUNAWAY_PU`, none for the motor angle (it grows with
    the run: a speed of 1 pu for an hour is 3600 pu), which only must stay finite."""
    return [math.inf if i == p.i_theta else RUNAWAY_PU for i in range(p.n)]


def _diverged(
    t: float, names: Sequence[str], x: Sequence[float], bounds: Sequence[float]
) -> DesignError:
    bad = next(
        (i for i, v in enumerate(x) if not math.isfinite(v) or abs(v) > bounds[i]),
        0,
    )
    return DesignError(
        f"the simulation diverged at t = {t:.6g} s: {names[bad]} = {x[bad]:.6g} "
        f"(non-finite or beyond {RUNAWAY_PU:g} pu); the loop is unstable with these "
        "settings: lower the speed-loop rates or check the filter and the clamps"
    )


#: The columns recorded each step in this order before the plant step (``rate_clamp``
#: is recorded after it: the in-loop rate clamp acts on the plant step).
_STEP_COLUMNS = (
    "time_s",
    "speed_reference_pu",
    "motor_speed_pu",
    "load_speed_pu",
    "shaft_torque_pu",
    "torque_reference_pu",
    "applied_torque_pu",
    "load_torque_pu",
    "measured_speed_pu",
    "measured_torque_pu",
    "rec_output_pu",
    "torque_limit",
    "dac_clamp",
    "backlash_gap",
    "sensed_torque_pu",
    "injection_pu",
)


def _regime_tables(
    p: PlantModel,
) -> tuple[dict[tuple[int, ...], _RegimeTable], list[int], list[float]]:
    """The plant's regimes as plain lists: the step loop indexes Python floats, not arrays."""
    regimes = {
        k: (
            r.phi.tolist(),
            r.g_old.tolist(),
            r.g_new.tolist(),
            r.gam.tolist(),
            r.c_tau.tolist(),
            r.tau_offset,
            r.offsets.tolist(),
        )
        for k, r in p.regimes.items()
    }
    shafts = [p.i_twist + s for s in p.backlash_shafts]
    return regimes, shafts, list(p.half_gaps)


def _tach_start(inp: LoopInputs, x: Sequence[float], h: float) -> float:
    """The tach's previous reading, as if the loop had run steadily one tach period before."""
    if inp.tach == "simple":
        return x[inp.plant.i_theta] - x[inp.plant.i_speed] * inp.n_tach * h
    if inp.tach == "pulse":
        theta, w = x[inp.plant.i_theta], x[inp.plant.i_speed]
        return math.floor((theta - w * inp.n_tach * h) * inp.pulses_per_pu_s)
    return 0.0


def _filter_start(inp: LoopInputs, filt: StepFilter | None) -> tuple[float, float, float, float]:
    """Steady (inner_out, tau_sr, filt_out, rec_out): the held outputs before the first tick."""
    if inp.compensation == "rec":
        rec0 = filt.steady_output if filt is not None else 0.0
        return 0.0, inp.v0 - rec0, 0.0, rec0
    filt_out = inp.v0 if inp.compensation == "notch" else 0.0
    return inp.v0, inp.v0, filt_out, 0.0


def _backlash_key(
    x: Sequence[float], shafts: Sequence[int], gaps: Sequence[float]
) -> tuple[int, ...]:
    """Each backlash shaft's regime: +1 / -1 in contact that way, 0 in the gap."""
    return tuple(
        (1 if x[j] > g else (-1 if x[j] < -g else 0)) for j, g in zip(shafts, gaps, strict=True)
    )


def _read_tach(
    inp: LoopInputs, w: float, theta: float, tach_prev: float, h: float
) -> tuple[float, float]:
    """Step 2: the measured speed and the tach's new previous reading."""
    if inp.tach == "ideal":
        return w, tach_prev
    if inp.tach == "simple":
        return (theta - tach_prev) / (inp.n_tach * h), theta
    cnt = math.floor(theta * inp.pulses_per_pu_s)
    return (cnt - tach_prev) / (inp.pulses_per_pu_s * inp.n_tach * h), cnt


def _speed_regulator(
    sp: SpeedLoop,
    w_ref: float,
    w_meas: float,
    integ: float,
    ff_out: float,
    ff_x: float,
    tlim: float,
    a_ff: float,
) -> tuple[float, bool, float, float, float]:
    """Step 3: (tau_sr, clamped, integ, ff_out, ff_x) after one regulator update."""
    e = w_ref - w_meas
    if not sp.outer:
        u_o = w_ref
    elif sp.kind == "conventional":
        u_o = sp.k1 * (integ + sp.k2 * e)
    else:
        u_o = sp.k1 * integ + sp.k2 * w_ref
    raw = sp.k3 * (u_o - w_meas)
    clamped = raw > tlim or raw < -tlim
    tau_sr = tlim if raw > tlim else (-tlim if raw < -tlim else raw)
    if sp.outer and not (clamped and (e > 0.0) == (raw > 0.0)):
        integ += sp.period * e
    if sp.ff_gain:
        ff_out = sp.ff_gain * (w_ref - sp.ff_rate * ff_x)
        ff_x = a_ff * ff_x + (1.0 - a_ff) / sp.ff_rate * w_ref
    return tau_sr, clamped, integ, ff_out, ff_x


def _clamp_reference(
    v: float, v_prev: float, reg_clamped: bool, tlim: float, rate_lim: float, rate_in_loop: bool
) -> tuple[float, float, float]:
    """Step 5's clamps: (v, torque_limit flag, rate_clamp flag)."""
    tl = 1.0 if reg_clamped else 0.0  # the regulator's own clamp counts too
    if v > tlim:
        v, tl = tlim, 1.0
    elif v < -tlim:
        v, tl = -tlim, 1.0
    rc = 0.0
    if not rate_in_loop and math.isfinite(rate_lim):
        if v - v_prev > rate_lim:
            v, rc = v_prev + rate_lim, 1.0
        elif v - v_prev < -rate_lim:
            v, rc = v_prev - rate_lim, 1.0
    return v, tl, rc


def _ripple(
    ripple: Sequence[tuple[float, float]], phases: list[float], h: float, w: float
) -> float:
    """The torque ripple at k h; advances each harmonic's phase by one step at speed ``w``."""
    rip = 0.0
    for i, (wh, amp) in enumerate(ripple):
        rip += amp * math.sin(phases[i])
        phases[i] += h * wh * w
    return rip


def _plant_step(
    n: int,
    phi: list[list[float]],
    g_old: list[float],
    g_new: list[float],
    gam: list[list[float]],
    offs: list[float],
    x: Sequence[float],
    u_old: float,
    u_new: float,
    load: float,
    rip: float,
) -> list[float]:
    """Step 6: the exact ZOH step, summed term by term in the C kernel's order."""
    xn = []
    for i in range(n):
        row = phi[i]
        gr = gam[i]
        acc = 0.0
        for j in range(n):
            acc += row[j] * x[j]
        acc += g_old[i] * u_old + g_new[i] * u_new + gr[1] * load + gr[2] * rip
        for j, o in enumerate(offs):
            acc += gr[3 + j] * o
        xn.append(acc)
    return xn


def _clamp_rate_in_loop(
    n: int,
    xn: list[float],
    x: Sequence[float],
    ita: int,
    gam: list[list[float]],
    rate_lim: float,
) -> bool:
    """``in_loop`` rate limit: clamp the applied torque's increment in ``xn``; True if it acted."""
    delta = xn[ita] - x[ita]
    corr = 0.0
    if delta > rate_lim:
        corr = rate_lim - delta
    elif delta < -rate_lim:
        corr = -rate_lim - delta
    if corr == 0.0:
        return False
    for i in range(n):
        xn[i] += gam[i][2] * corr * 0.5
    xn[ita] += corr
    return True


@dataclass
class _Carried:
    """What the Python loop carries from one chunk to the next (the C kernel's ``ds``/``is``)."""

    x: list[float]
    buf: list[float]
    w_meas: float
    integ: float
    ff_x: float
    tach_prev: float
    tau_sr: float
    filt_out: float
    rec_out: float
    ff_out: float
    measured_torque: float
    v_prev: float
    phases: list[float]
    tick_f: int
    reg_clamped: bool


def _start(inp: LoopInputs, filt: StepFilter | None) -> _Carried:
    """The loop at rest at t = 0."""
    x = [float(v) for v in inp.x0]
    _inner, tau_sr, filt_out, rec_out = _filter_start(inp, filt)
    return _Carried(
        x=x,
        buf=[inp.v0] * (inp.plant.delay_steps + 2),  # ring: buf[k % len] = v_k
        w_meas=x[inp.plant.i_speed],
        integ=inp.integrator0,
        ff_x=inp.ff_state0,
        tach_prev=_tach_start(inp, x, inp.plant.step),
        tau_sr=tau_sr,
        filt_out=filt_out,
        rec_out=rec_out,
        ff_out=0.0,
        measured_torque=0.0,
        v_prev=inp.v0,
        phases=[0.0] * len(inp.ripple),
        tick_f=0,
        reg_clamped=False,  # the clamp flag is held with the regulator's output
    )


class PythonRun:
    """One run in Python, chunk after chunk: the reference the C ``KernelRun`` is held to.

    ``filt`` steps the notch or REC (``step(x_pu) -> y_pu``) and keeps its own state.
    """

    def __init__(self, inp: LoopInputs, filt: StepFilter | None = None) -> None:
        self._filt = filt
        self._state = _start(inp, filt)

    def run(self, inp: LoopInputs) -> dict[str, FloatArray]:
        """The columns of steps ``first_step .. first_step + steps`` (DesignError if diverged)."""
        out: dict[str, FloatArray] = {c: np.zeros(inp.steps) for c in TRACE_COLUMNS + EXTRA_COLUMNS}
        _run_steps(inp, self._filt, self._state, out)
        return out


def run_python(inp: LoopInputs, filt: StepFilter | None = None) -> Traces:
    """Run the loop in Python; ``filt`` steps the notch or REC (``step(x_pu) -> y_pu``).

    Raises DesignError at the first non-finite or runaway state (exit 1).
    """
    return Traces(PythonRun(inp, filt).run(inp), inp.plant.step)


def _rec_tick(
    inp: LoopInputs, step_filter: Callable[[float], float], sensed: float, tick: int
) -> tuple[float, float]:
    """Step 4's REC tick: (the A/D's reading of the sensed torque, the REC's output)."""
    reading = 0.0 if inp.adc_dropout[tick] else sensed + inp.adc_noise[tick]
    measured = adc(reading, inp.adc_bits, inp.adc_full_scale)
    return measured, step_filter(measured)


def _run_steps(
    inp: LoopInputs, filt: StepFilter | None, cs: _Carried, out: dict[str, FloatArray]
) -> None:
    """Steps ``first_step ..`` of the loop into ``out`` (indexed from 0), carrying ``cs``."""
    p, sp = inp.plant, inp.speed
    h, n = p.step, p.n
    regimes, shafts, gaps = _regime_tables(p)
    bounds = _bounds(p)
    x = cs.x
    ita, iw, ith, ise = p.i_tau_a, p.i_speed, p.i_theta, p.i_sensor
    iload = iw + p.mech.load_inertia
    n_del, frac = p.delay_steps, p.delay_fraction > 0.0
    buf, nb = cs.buf, len(cs.buf)
    recorded = [out[c] for c in _STEP_COLUMNS]
    w_meas, integ, ff_x, tach_prev = cs.w_meas, cs.integ, cs.ff_x, cs.tach_prev
    a_ff = math.exp(-sp.ff_rate * sp.period) if sp.ff_gain else 0.0
    tau_sr, filt_out, rec_out = cs.tau_sr, cs.filt_out, cs.rec_out
    ff_out, measured_torque = cs.ff_out, cs.measured_torque
    v_prev, phases = cs.v_prev, cs.phases
    rate_lim = inp.rate_limit * h
    rate_after = inp.rate_in_loop and math.isfinite(rate_lim)
    tlim = inp.torque_limit
    tick_f, reg_clamped = cs.tick_f, cs.reg_clamped
    k0, t0 = inp.first_step, inp.first_tick
    step_filter = filt.step if filt is not None else _unfiltered
    for k in range(k0, k0 + inp.steps):
        i = k - k0
        key = _backlash_key(x, shafts, gaps)
        phi, g_old, g_new, gam, c_tau, t_off, offs = regimes[key]
        tau_s = sum(c * v for c, v in zip(c_tau, x, strict=True)) + t_off
        sensed = x[ise] if ise is not None else tau_s
        w_ref = float(inp.speed_ref[i])
        if k % inp.n_tach == 0:  # 2. tach
            w_meas, tach_prev = _read_tach(inp, x[iw], x[ith], tach_prev, h)
        if k % inp.n_speed == 0:  # 3. speed regulator
            tau_sr, reg_clamped, integ, ff_out, ff_x = _speed_regulator(
                sp, w_ref, w_meas, integ, ff_out, ff_x, tlim, a_ff
            )
        # 4. filters
        dac = 0.0
        if inp.compensation == "notch":
            if k % inp.n_filter == 0:
                filt_out = step_filter(tau_sr)
                tick_f += 1
            inner_out = filt_out
        else:
            inner_out = tau_sr
            if inp.compensation == "rec":
                if k % inp.n_filter == 0:
                    measured_torque, rec_out = _rec_tick(inp, step_filter, sensed, tick_f - t0)
                    tick_f += 1
                dac = 1.0 if abs(rec_out) >= inp.dac_clamp else 0.0
        # 5. torque reference
        v = inner_out + ff_out + rec_out + float(inp.injection[i])
        v, tl, rc = _clamp_reference(v, v_prev, reg_clamped, tlim, rate_lim, inp.rate_in_loop)
        v_prev = v
        buf[k % nb] = v
        u_new = buf[(k - n_del) % nb]
        u_old = buf[(k - n_del - 1) % nb] if frac else 0.0
        rip = _ripple(inp.ripple, phases, h, x[iw])  # ripple and load at k h
        load = float(inp.load[i])
        gap = 1.0 if any(c == 0 for c in key) else 0.0
        row: tuple[float, ...] = (k * h, w_ref, x[iw], x[iload], tau_s, v, x[ita] + rip, load)
        row += (w_meas,)
        row += (measured_torque, rec_out, tl, dac, gap, sensed, inp.injection[i])
        for column, value in zip(recorded, row, strict=True):  # record at k h
            column[i] = value
        xn = _plant_step(n, phi, g_old, g_new, gam, offs, x, u_old, u_new, load, rip)  # 6.
        if rate_after and _clamp_rate_in_loop(n, xn, x, ita, gam, rate_lim):
            rc = 1.0
        out["rate_clamp"][i] = rc
        x = xn
        if not all(math.isfinite(v) and abs(v) <= b for v, b in zip(x, bounds, strict=True)):
            raise _diverged((k + 1) * h, p.state_names, x, bounds)
    cs.x, cs.w_meas, cs.integ, cs.ff_x, cs.tach_prev = x, w_meas, integ, ff_x, tach_prev
    cs.tau_sr, cs.filt_out, cs.rec_out, cs.ff_out = tau_sr, filt_out, rec_out, ff_out
    cs.measured_torque, cs.v_prev, cs.tick_f = measured_torque, v_prev, tick_f
    cs.reg_clamped = reg_clamped
