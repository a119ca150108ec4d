"""Build one run (drive x settings x scenario x compensation) and execute it.

:func:`prepare` turns the drive, the ``[simulation]`` settings and a
scenario into :class:`~recgen.simulate.loop.LoopInputs` (plant matrices,
regulator gains, reference and load profiles, drawn sensor noise);
:func:`run_scenario` runs it with the compiled generated C
(:mod:`recgen.simulate.kernel`) or the Python reference
(:mod:`recgen.simulate.loop`) and returns the traces.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from recgen.core.drive import Drive
from recgen.core.errors import InputError
from recgen.core.names import VARIANTS
from recgen.core.scenarios import (
    COMPENSATIONS,
    DEFAULT_RIPPLE,
    MAX_DURATION_S,
    Scenario,
    SimSettings,
    scenario_by_name,
    settings_of,
)
from recgen.identify.prbs import PrbsSpec, prbs_sequence
from recgen.models.speed_regulator import speed_gains
from recgen.pipeline import make_build
from recgen.simulate.filters import ReferenceFilter
from recgen.simulate.kernel import KernelRun, run_c
from recgen.simulate.loop import LoopInputs, PythonRun, SpeedLoop, Traces, adc, run_python
from recgen.simulate.meter import NOISE_WINDOW_STEPS
from recgen.simulate.outputs import CSV_RATE_HZ
from recgen.simulate.plant import build_plant, mechanics_of, steady_state
from recgen.simulate.plots import SPECTRUM_STEPS

if TYPE_CHECKING:
    from recgen.core.record import Build, FilterRecord
    from recgen.fixedpoint.formats import Implementation
    from recgen.simulate.kernel import KernelRun
    from recgen.simulate.plant import PlantModel

__all__ = [
    "DesignedFilters",
    "check_filter_rates",
    "design_filters",
    "prepare",
    "run_scenario",
    "speed_period",
    "frame_steps",
    "ticks",
    "log_step",
    "prbs_injection",
    "MAX_SESSION_BYTES",
    "session_bytes",
    "check_budget",
    "check_session_memory",
    "check_session_time",
    "NPZ_FULL_STEPS",
    "streamed_bytes",
    "prepare_plan",
    "run_chunks",
    "chunk_length",
    "StepSource",
    "NoiseStream",
    "CHUNK_STEPS",
]

#: Most memory a simulate session may take (bytes); more is refused before the first step,
#: with the figure: the estimate of a streamed session (:func:`streamed_bytes`), or of the
#: whole traces a Python-API run or ``--ideal`` holds (:func:`session_bytes`).
MAX_SESSION_BYTES = 2.0e9
#: Plant steps per second the C kernel runs, measured (benchmarks/bench_simulate_memory.py:
#: 64.8e6 steps of the lab drive in 21 s on a 2-core x86-64); the time estimate's rate.
KERNEL_STEPS_PER_S = 3.0e6
#: The same for ``--ideal``'s continuous model, which steps in Python (measured: 10 s of the
#: lab at 18 kHz, 1.8e5 steps, about 2 s past start-up).
IDEAL_STEPS_PER_S = 8.0e4
#: A session estimated to run longer than this (at :data:`KERNEL_STEPS_PER_S`, or
#: :data:`IDEAL_STEPS_PER_S` for ``--ideal``) is refused
#: before any work: one hour of wall time.
MAX_SESSION_WALL_S = 3600.0
#: Bytes per plant step a run holds: its 17 float64 trace columns, their .npz (deflate does
#: not shrink noise: counted whole) and the per-step inputs (references, load, injection, time).
_STEP_BYTES = 8 * 17 * 2 + 8 * 5
#: Bytes per CSV row held as text (8 columns of up to 16 characters, rendered then copied).
_CSV_ROW_BYTES = 8 * 16 * 2


def ticks(period: float, step: float, field: str) -> int:
    """Plant steps per ``period``; InputError unless it is a whole number (to 1e-6)."""
    ratio = period / step
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-6 * max(n, 1):
        raise InputError(
            f"{field}: a sample time of {period:.9g} s is not a whole multiple of the plant step "
            f"{step:.9g} s ({ratio:.6g} steps): change it, or [simulation] plant_rate so that "
            "every rate divides it"
        )
    return n


def log_step(settings: SimSettings) -> int:
    """Plant steps per log sample (InputError unless the log rate divides the plant rate)."""
    return ticks(1.0 / settings.log_rate_hz, settings.plant_step, "[simulation] log_rate")


def prbs_injection(scenario: Scenario, settings: SimSettings, steps: int) -> NDArray[np.float64]:
    """A PRBS scenario's injection per plant step: identify's generator (``recgen prbs``),
    one value per log sample held ``log_step`` plant steps, repeated if the run is longer."""

    spec = PrbsSpec(
        bits=scenario.prbs_bits,
        divider=scenario.prbs_divider,
        amplitude=scenario.prbs_amplitude,
        periods=scenario.prbs_periods,
    )
    per_log = np.repeat(prbs_sequence(spec), log_step(settings))
    if steps <= 0:  # one period, for a StepSource to index
        return np.ascontiguousarray(per_log)
    return np.ascontiguousarray(np.resize(per_log, steps))


def speed_period(drive: Drive, settings: SimSettings) -> tuple[float, str]:
    """The speed regulator's period (s) in a run and the field it comes from.

    The drive's one speed-loop rate (what the design vets), unless a Python
    caller overrides it with ``settings.speed_regulator_rate_hz``.
    """
    if settings.speed_regulator_rate_hz is not None:
        return 1.0 / settings.speed_regulator_rate_hz, "speed_regulator_rate_hz (override)"
    return drive.speed_sample_time, drive.speed_sample_time_source.replace("default: ", "")


def session_bytes(
    settings: SimSettings, scenarios: Sequence[Scenario], compensations: Sequence[str]
) -> tuple[float, float]:
    """(bytes, simulated seconds) the runs of ``scenarios`` x ``compensations`` hold at once."""

    total = seconds = 0.0
    for sc in scenarios:
        steps = sc.duration * settings.plant_rate_hz
        rows = min(steps, sc.duration * CSV_RATE_HZ)
        total += len(compensations) * (steps * _STEP_BYTES + rows * _CSV_ROW_BYTES)
        seconds += len(compensations) * sc.duration
    return total, seconds


def _check_steps(settings: SimSettings, scenarios: Sequence[Scenario]) -> None:
    """A plant rate in range and every scenario at least one plant step long (InputError)."""
    rate = settings.plant_rate_hz
    if not (math.isfinite(rate) and 0.0 < rate <= 1e6):
        raise InputError(
            f"[simulation] plant_rate: {rate!r} Hz; give a rate above 0 and at most 1 MHz, "
            "e.g. 18 kHz"
        )
    for sc in scenarios:
        if sc.duration * settings.plant_rate_hz < 1.0:
            raise InputError(
                f"[[simulation.scenario]] {sc.name} duration: {sc.duration:g} s is shorter "
                f"than one plant step ({settings.plant_step:.6g} s at [simulation] plant_rate "
                f"{settings.plant_rate_hz:g} Hz); give a longer duration or a higher plant_rate"
            )


def check_session_time(
    settings: SimSettings,
    scenarios: Sequence[Scenario],
    compensations: Sequence[str],
    ideal: bool = False,
) -> None:
    """Refuse (InputError) a session whose plant steps would take the C kernel (the Python
    continuous model for ``ideal``) longer than :data:`MAX_SESSION_WALL_S`, with the
    estimate and the fix, before any work."""
    steps = len(compensations) * sum(sc.duration * settings.plant_rate_hz for sc in scenarios)
    rate = IDEAL_STEPS_PER_S if ideal else KERNEL_STEPS_PER_S
    wall = steps / rate
    if wall <= MAX_SESSION_WALL_S:
        return
    runs = len(scenarios) * len(compensations)
    raise InputError(
        f"[simulation]: {runs} run(s) at plant_rate {settings.plant_rate_hz:.6g} Hz are "
        f"{steps:.3g} plant steps, an estimated {wall / 60:.3g} min at about "
        f"{rate:.2g} steps/s, over the limit of {MAX_SESSION_WALL_S / 60:g} min; "
        "give shorter durations, a lower plant_rate, or fewer runs (--scenario, --compensation)"
    )


def check_budget(
    settings: SimSettings, scenarios: Sequence[Scenario], compensations: Sequence[str]
) -> None:
    """Refuse (InputError) runs whose whole traces would not fit :data:`MAX_SESSION_BYTES`
    (the Python API's :func:`run_scenario` and ``--ideal`` hold every step), or a scenario
    too short for one plant step, before any work."""
    _check_steps(settings, scenarios)
    check_session_time(settings, scenarios, compensations)
    need, seconds = session_bytes(settings, scenarios, compensations)
    if need <= MAX_SESSION_BYTES:
        return
    runs = len(scenarios) * len(compensations)
    biggest = max(scenarios, key=lambda s: s.duration)
    raise InputError(
        f"[simulation]: {runs} run(s) of {seconds:.6g} s of simulated time in all (the longest: "
        f"{biggest.name}, {biggest.duration:.6g} s) at plant_rate {settings.plant_rate_hz:.6g} Hz "
        f"need {need / 1e9:.3g} GB of traces held whole, over the limit of "
        f"{MAX_SESSION_BYTES / 1e9:g} GB; give shorter durations, a lower plant_rate, or fewer "
        "runs (--scenario, --compensation); recgen simulate without --ideal streams its runs"
    )


#: Longest run (plant steps) whose .npz keeps every plant step (2^22: 233 s at 18 kHz);
#: a longer one keeps every log sample (``[simulation] log_rate``): :mod:`recgen.simulate.sinks`.
NPZ_FULL_STEPS = 1 << 22
#: Memory of the process before any run (Python, numpy, scipy, matplotlib, the kernel);
#: measured: benchmarks/bench_simulate.py.
BASE_BYTES = 2.5e8
#: Bytes per plant step of a chunk in flight: its 17 columns, its inputs, the copies the
#: sinks and the metrics make of it.
_CHUNK_STEP_BYTES = 8 * 50
#: Bytes per plant step of a window the metrics keep (values and their fit's copies).
_WINDOW_STEP_BYTES = 8 * 3 * 6


def streamed_bytes(
    settings: SimSettings,
    scenarios: Sequence[Scenario],
    compensations: Sequence[str],
    ideal: bool = False,
    chunk_steps: int | None = None,
) -> tuple[float, str]:
    """(peak bytes, what dominates) of a streamed session: the process, one chunk in flight,
    the largest run's windows, and the plot data every run keeps until the plots are drawn."""

    rate = settings.plant_rate_hz
    chunk = min(CHUNK_STEPS if chunk_steps is None else chunk_steps, CHUNK_STEPS)
    worst, kept, why = 0.0, 0.0, "one chunk in flight"
    for sc in scenarios:
        steps = sc.duration * rate
        window = min(steps, NOISE_WINDOW_STEPS)
        spectrum = min(steps, SPECTRUM_STEPS) if sc.ramp_to is not None else 0.0
        run = min(steps, chunk) * _CHUNK_STEP_BYTES + window * _WINDOW_STEP_BYTES
        run += spectrum * 8 * 5
        if ideal:  # the continuous model runs whole
            run += steps * _STEP_BYTES * 2
        if run > worst:
            worst = run
            why = f"{sc.name}'s {'whole trace (--ideal)' if ideal else 'chunk and windows'}"
        kept += len(compensations) * (window * 8 * 3 + spectrum * 8)
    return BASE_BYTES + worst + kept, why


def check_session_memory(
    settings: SimSettings,
    scenarios: Sequence[Scenario],
    compensations: Sequence[str],
    ideal: bool = False,
    chunk_steps: int | None = None,
) -> None:
    """Refuse (InputError) a session whose estimated peak memory exceeds
    :data:`MAX_SESSION_BYTES`, with the figure and the fix, before any work."""
    _check_steps(settings, scenarios)
    check_session_time(settings, scenarios, compensations, ideal)
    for sc in scenarios:  # a long run's .npz keeps the log rate: it must divide the plant rate
        if sc.duration * settings.plant_rate_hz > NPZ_FULL_STEPS:
            log_step(settings)
    need, why = streamed_bytes(settings, scenarios, compensations, ideal, chunk_steps)
    if need <= MAX_SESSION_BYTES:
        return
    runs = len(scenarios) * len(compensations)
    fix = "run without --ideal (the full loop streams), or give shorter durations"
    if not ideal:
        fix = "give fewer runs (--scenario, --compensation) or a lower plant_rate"
    raise InputError(
        f"[simulation]: {runs} run(s) at plant_rate {settings.plant_rate_hz:.6g} Hz need an "
        f"estimated {need / 1e9:.3g} GB at peak (most of it {why}), over the limit of "
        f"{MAX_SESSION_BYTES / 1e9:g} GB; {fix}"
    )


def check_filter_rates(drive: Drive, settings: SimSettings, compensations: Sequence[str]) -> None:
    """The filters' configured sample times must be whole numbers of plant steps (InputError)."""
    for comp in compensations:
        if comp in ("rec", "notch"):
            spec = drive.rec if comp == "rec" else drive.notch
            ticks(spec.sample_time, settings.plant_step, f"[{comp}] sample_time")


@dataclass(frozen=True)
class DesignedFilters:
    """The drive's filters through the pipeline: the run's :class:`recgen.core.record.Build`.

    ``stages`` is the Build (the name :mod:`recgen.simulate.kernel` reads);
    every run of a session or a build reads its Implementations, none
    implements again.
    """

    stages: Build
    rec_derate: float

    @classmethod
    def of(cls, build: Build) -> DesignedFilters:
        """The filters of ``build``, with its REC's inner-gain derate."""
        return cls(build, build.rec_derate)

    def filter_stage(self, role: str) -> FilterRecord:
        return self.stages.filter(role)

    def implementation(self, role: str, variant: str) -> Implementation:
        return self.stages.implementation(role, variant)


def design_filters(drive: Drive, roles: tuple[str, ...] = ("rec", "notch")) -> DesignedFilters:
    """Design, discretise and implement the filters of ``roles`` once for every run.

    :func:`recgen.pipeline.make_build` without the vetting (a simulation needs
    the filters, not the loop analysis), every variant implemented; the REC
    design is kept for its inner-gain derate (the loops ``recgen design``
    vets use it too); a notch-only session skips the (slower) REC design.
    """

    return DesignedFilters.of(make_build(drive, VARIANTS, vet=False, roles=tuple(roles)))


def _profile(
    sc: Scenario, t: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Speed reference and load torque at the times ``t``."""
    w = np.full(t.shape, sc.speed, dtype=float)
    w = w + sc.speed_step * (t >= sc.speed_step_time)
    if sc.ramp_to is not None:
        frac = np.clip((t - sc.ramp_start) / sc.ramp_duration, 0.0, 1.0)
        w = w + (sc.ramp_to - sc.speed) * frac
    if sc.load_rise_time > 0.0:
        rise = np.clip((t - sc.load_step_time) / sc.load_rise_time, 0.0, 1.0)
    else:
        rise = (t >= sc.load_step_time).astype(float)
    if sc.load_drop_time is not None:
        rise = np.where(t >= sc.load_drop_time, 0.0, rise)
    return w, sc.load + sc.load_step * rise


def _speed_loop(drive: Drive, sc: Scenario, period: float, derate: float) -> SpeedLoop:
    reg = drive.speed_regulator
    jt = drive.mechanics.total_inertia
    if sc.inner is not None:
        if reg.kind == "conventional":
            reg = dataclasses.replace(reg, inner=sc.inner)
        else:
            reg = dataclasses.replace(reg, closed_loop=sc.inner / 2.0)
    g = speed_gains(reg, jt, derate)
    if sc.inner is not None and not sc.outer_loop:
        g = dataclasses.replace(g, k3=jt * sc.inner * derate)
    ff = g.feedforward
    return SpeedLoop(
        kind=g.kind,
        k1=g.k1,
        k2=g.k2,
        k3=g.k3,
        outer=sc.outer_loop,
        ff_gain=jt * ff if ff else 0.0,
        ff_rate=ff or 0.0,
        period=period,
    )


def _noise(
    settings: SimSettings, n: int, period: float, seed_offset: int
) -> tuple[NDArray[np.float64], NDArray[np.uint8]]:
    """Torque A/D noise (pu) and dropouts per filter tick, from a seeded generator."""
    rng = np.random.default_rng([settings.seed, seed_offset])
    noise = rng.standard_normal(n) * settings.adc_noise
    if settings.spike_rate > 0.0:
        spikes = rng.random(n) < settings.spike_rate * period
        signs = np.where(rng.random(n) < 0.5, -1.0, 1.0)
        noise = noise + spikes * signs * settings.spike_amplitude
    drop = np.zeros(n, dtype=np.uint8)
    if settings.dropout_rate > 0.0:
        drop = (rng.random(n) < settings.dropout_rate * period).astype(np.uint8)
    return noise, drop


def _check_run(
    settings: SimSettings, scenario: Scenario, compensation: str, held: bool = True
) -> None:
    """Refuse a run that cannot be prepared before any plant is built."""
    if compensation not in COMPENSATIONS:
        raise InputError(
            f"--compensation {compensation!r} is unknown: use one of {', '.join(COMPENSATIONS)}"
        )
    if not (0.0 < scenario.duration <= MAX_DURATION_S):
        raise InputError(
            f"[[simulation.scenario]] {scenario.name} duration: {scenario.duration:g} s is "
            f"outside (0, {MAX_DURATION_S:g}] s; give at most 1 hour of simulated time"
        )
    if held:
        check_budget(settings, (scenario,), (compensation,))
    else:
        check_session_memory(settings, (scenario,), (compensation,))


def _backlash_of(drive: Drive, settings: SimSettings, scenario: Scenario) -> tuple[float, ...]:
    """Full gap width per shaft: a scenario's or a single setting's gap sits on the sensor shaft."""
    backlash = settings.backlash
    if scenario.backlash is not None:
        mech = mechanics_of(drive)
        backlash = tuple(
            scenario.backlash if s == mech.sensor else 0.0 for s in range(len(mech.springs))
        )
    elif len(backlash) == 1:
        mech = mechanics_of(drive)
        backlash = tuple(backlash[0] if s == mech.sensor else 0.0 for s in range(len(mech.springs)))
    return backlash


def _filter_in_loop(
    designed: DesignedFilters | None, compensation: str, variant: str, h: float
) -> tuple[Implementation | None, int, float, float]:
    """(Implementation or None, plant steps per filter tick, speed-gain derate, DAC clamp)."""
    if compensation == "off":
        return None, 1, 1.0, math.inf
    role = "rec" if compensation == "rec" else "notch"
    if designed is None:
        raise ValueError(f"a run with the {role} in the loop needs its designed filters")
    impl = designed.implementation(role, variant)
    n_filter = ticks(impl.sample_time, h, f"[{role}] sample_time")
    derate = 1.0
    dac = math.inf
    if role == "rec":
        derate = designed.rec_derate
        if impl.output_clamp is not None:
            dac = float(impl.output_clamp)
    return impl, n_filter, derate, dac


def _injection_of(
    injection: NDArray[np.float64] | None, scenario: Scenario, settings: SimSettings, steps: int
) -> NDArray[np.float64]:
    """The per-step torque-reference injection: the caller's (checked), a PRBS, or zeros."""
    if injection is None and scenario.excitation == "prbs":
        return prbs_injection(scenario, settings, steps)
    if injection is None:
        return np.zeros(steps)
    inj = np.asarray(injection, dtype=float).reshape(-1)
    if inj.size < steps:
        raise InputError(
            f"injection: {inj.size} samples for {steps} plant steps; give one per plant step "
            f"(plant rate {settings.plant_rate_hz:g} Hz x {scenario.duration:g} s)"
        )
    inj = np.ascontiguousarray(inj[:steps])
    if not np.all(np.isfinite(inj)):
        raise InputError("injection: holds non-finite samples; give finite per-unit values")
    return inj


def _ripple_of(
    drive: Drive, settings: SimSettings, scenario: Scenario
) -> tuple[tuple[float, float], ...]:
    """(electrical rad/s per pu speed x harmonic, amplitude) of each ripple harmonic, or ()."""
    if not scenario.ripple:
        return ()
    if drive.pole_pairs is None or drive.speed_base is None:
        raise InputError(
            "[simulation] ripple: the ripple frequency follows the electrical frequency: "
            "add [drive] pole_pairs and speed_base"
        )
    we = drive.pole_pairs * drive.speed_base
    return tuple((r.harmonic * we, r.amplitude) for r in (settings.ripple or DEFAULT_RIPPLE))


def _tach_of(drive: Drive, settings: SimSettings) -> tuple[str, float]:
    """(tach model the loop runs, pulses per pu angle; 0 unless whole pulses are counted)."""
    ppr = 0.0
    if settings.tach == "pulse" and not settings.tach_fractional:
        if drive.speed_base is None:
            raise InputError(
                '[simulation] tach = "pulse": pulses per revolution need the speed base: '
                'add [drive] speed_base (e.g. "150 rpm")'
            )
        ppr = drive.speed_base / (2.0 * math.pi) * settings.tach_pulses_per_rev
    tach = settings.tach
    if tach == "pulse" and settings.tach_fractional:
        tach = "simple"  # a fractional-pulse tach behaves like the simple one (domain brief)
    return tach, ppr


def _steady_start(
    plant: PlantModel,
    speed: SpeedLoop,
    settings: SimSettings,
    compensation: str,
    impl: Implementation | None,
    w0: float,
    l0: float,
) -> tuple[NDArray[np.float64], float, float, float, float]:
    """(x0, v0, integrator0, ff_state0, filter_input0): the loop at rest at t = 0."""
    v0 = l0
    x0 = steady_state(plant, w0, l0)
    tau_s0 = float(plant.regime_of(x0).c_tau @ x0 + plant.regime_of(x0).tau_offset)
    filter_in0 = 0.0
    rec0 = 0.0
    if compensation == "rec" and impl is not None:
        filter_in0 = adc(tau_s0, settings.adc_bits, settings.adc_full_scale)
        rec0 = _steady_out(impl, filter_in0)
    elif compensation == "notch":
        filter_in0 = v0
    tau_sr0 = v0 - rec0
    if speed.outer:
        u_o = w0 + tau_sr0 / speed.k3
        integ = u_o / speed.k1 if speed.kind == "conventional" else (u_o - speed.k2 * w0) / speed.k1
    else:
        integ = 0.0
        w_start = w0 - tau_sr0 / speed.k3
        x0 = steady_state(plant, w_start, l0)
    ff0 = w0 / speed.ff_rate if speed.ff_gain else 0.0
    return x0, v0, integ, ff0, filter_in0


@dataclass
class NoiseStream:
    """:func:`_noise`'s draws, taken tick range after tick range: the same values in pieces.

    The normals come first from the seeded generator, then (each a fixed count of
    uniforms) the spikes, their signs and the dropouts: each stream gets its own copy of
    the generator advanced to where its draws start, so a chunk draws only its own ticks.
    """

    settings: SimSettings
    period: float
    normal: np.random.Generator
    spikes: np.random.Generator
    signs: np.random.Generator
    drops: np.random.Generator

    @classmethod
    def of(cls, settings: SimSettings, n: int, period: float, seed_offset: int) -> NoiseStream:
        normal = np.random.default_rng([settings.seed, seed_offset])
        after = copy.deepcopy(normal)
        for done in range(0, n, _DRAW_BLOCK):  # where the uniforms start (normals vary in cost)
            after.standard_normal(min(_DRAW_BLOCK, n - done))

        def at(offset: int) -> np.random.Generator:
            g = copy.deepcopy(after)
            bits = g.bit_generator
            if not isinstance(bits, np.random.PCG64):  # pragma: no cover - default_rng's
                raise TypeError(f"the noise generator is {type(bits).__name__}, not PCG64")
            bits.advance(offset)  # one 64-bit draw per uniform double
            return g

        spiky = settings.spike_rate > 0.0
        return cls(settings, period, normal, at(0), at(n), at(2 * n if spiky else 0))

    def take(self, count: int) -> tuple[NDArray[np.float64], NDArray[np.uint8]]:
        """The next ``count`` ticks' (noise, dropout flags)."""
        st = self.settings
        noise = self.normal.standard_normal(count) * st.adc_noise
        if st.spike_rate > 0.0:
            spikes = self.spikes.random(count) < st.spike_rate * self.period
            signs = np.where(self.signs.random(count) < 0.5, -1.0, 1.0)
            noise = noise + spikes * signs * st.spike_amplitude
        drop = np.zeros(count, dtype=np.uint8)
        if st.dropout_rate > 0.0:
            drop = (self.drops.random(count) < st.dropout_rate * self.period).astype(np.uint8)
        return noise, drop


#: Normals drawn per call while a NoiseStream finds where its uniforms start.
_DRAW_BLOCK = 1 << 20


@dataclass
class StepSource:
    """The per-step inputs of one run (references, load, injection, A/D noise) chunk by chunk.

    :meth:`chunk` gives the :class:`LoopInputs` of steps ``k0 .. k1`` from the run's
    plan (its per-step arrays empty); chunks must come in order from step 0 (the
    noise is drawn as it goes). Every value is the one the whole-run arrays of
    :func:`prepare` hold at that step.
    """

    scenario: Scenario
    step: float
    steps: int
    injection: NDArray[np.float64] | None  # the caller's, checked; None: a PRBS or zeros
    prbs: NDArray[np.float64] | None  # one PRBS period per plant step
    noise: NoiseStream
    n_filter: int

    def profile(
        self, k0: int, k1: int
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """(speed reference, load, injection) at steps ``k0 .. k1``."""
        k = np.arange(k0, k1)
        w_ref, load = _profile(self.scenario, np.asarray(k * self.step, dtype=np.float64))
        if self.injection is not None:
            inj = self.injection[k0:k1]
        elif self.prbs is not None:
            inj = self.prbs[k % self.prbs.size]
        else:
            inj = np.zeros(k1 - k0)
        return np.ascontiguousarray(w_ref), np.ascontiguousarray(load), inj

    def chunk(self, plan: LoopInputs, k0: int, k1: int) -> LoopInputs:
        """The inputs of steps ``k0 .. k1`` (``k0`` a whole number of filter ticks)."""
        w_ref, load, inj = self.profile(k0, k1)
        t0, t1 = -(-k0 // self.n_filter), -(-k1 // self.n_filter)
        noise, drop = self.noise.take(t1 - t0)
        return dataclasses.replace(
            plan,
            steps=k1 - k0,
            speed_ref=w_ref,
            load=load,
            injection=inj,
            adc_noise=noise,
            adc_dropout=drop,
            first_step=k0,
            first_tick=t0,
        )


def prepare(
    drive: Drive,
    settings: SimSettings,
    scenario: Scenario,
    compensation: str,
    designed: DesignedFilters | None,
    variant: str = "f64",
    injection: NDArray[np.float64] | None = None,
    regulator_drive: Drive | None = None,
) -> tuple[LoopInputs, Implementation | None]:
    """(LoopInputs, Implementation or None) of one run; InputError for bad combinations.

    ``regulator_drive`` (default ``drive``) is the drive the speed gains are tuned
    on: a Monte Carlo draw perturbs the plant, not the commissioned regulator.
    """
    _check_run(settings, scenario, compensation)  # every step is held: the traces' budget
    plan, impl, source = prepare_plan(
        drive, settings, scenario, compensation, designed, variant, injection, regulator_drive
    )
    steps = plan.steps
    w_ref, load, _ = source.profile(0, steps)
    n_ticks = steps // plan.n_filter + 1
    noise, drop = _noise(settings, n_ticks, plan.n_filter * settings.plant_step, 0)
    inputs = dataclasses.replace(
        plan,
        speed_ref=w_ref,
        load=load,
        injection=_injection_of(injection, scenario, settings, steps),
        adc_noise=noise,
        adc_dropout=drop,
    )
    return inputs, impl


def prepare_plan(
    drive: Drive,
    settings: SimSettings,
    scenario: Scenario,
    compensation: str,
    designed: DesignedFilters | None,
    variant: str = "f64",
    injection: NDArray[np.float64] | None = None,
    regulator_drive: Drive | None = None,
) -> tuple[LoopInputs, Implementation | None, StepSource]:
    """(plan, Implementation or None, StepSource): a run without its per-step arrays.

    The plan is :func:`prepare`'s LoopInputs with ``steps`` the run's length and
    empty per-step arrays; :meth:`StepSource.chunk` fills them a chunk at a time.
    """
    _check_run(settings, scenario, compensation, held=False)
    h = settings.plant_step
    steps = int(round(scenario.duration / h))
    backlash = _backlash_of(drive, settings, scenario)
    mech = mechanics_of(drive)
    plant = build_plant(
        drive,
        mech,
        h,
        order=settings.torque_regulator_order,
        sensor_bandwidth=settings.torque_sensor_bandwidth,
        backlash=backlash,
    )
    t_speed, speed_field = speed_period(drive, settings)
    n_speed = ticks(t_speed, h, speed_field)
    n_tach = n_speed
    if settings.tach_rate_hz is not None:
        n_tach = ticks(1.0 / settings.tach_rate_hz, h, "[simulation] tach_rate")
    impl, n_filter, derate, dac = _filter_in_loop(designed, compensation, variant, h)
    speed = _speed_loop(regulator_drive or drive, scenario, n_speed * h, derate)
    source = _source_of(injection, scenario, settings, steps, n_filter)
    w_ref, load, _ = source.profile(0, 1)
    ripple = _ripple_of(drive, settings, scenario)
    tach, ppr = _tach_of(drive, settings)
    x0, v0, integ, ff0, filter_in0 = _steady_start(
        plant, speed, settings, compensation, impl, float(w_ref[0]), float(load[0])
    )
    empty = np.zeros(0)
    plan = LoopInputs(
        plant=plant,
        steps=steps,
        speed_ref=empty,
        load=empty,
        injection=empty,
        speed=speed,
        n_speed=n_speed,
        n_tach=n_tach,
        tach=tach,
        pulses_per_pu_s=ppr,
        compensation=compensation,
        n_filter=n_filter,
        adc_bits=settings.adc_bits,
        adc_full_scale=settings.adc_full_scale,
        adc_noise=empty,
        adc_dropout=np.zeros(0, dtype=np.uint8),
        torque_limit=settings.torque_limit if settings.torque_limit is not None else math.inf,
        rate_limit=(
            settings.rate_limit
            if settings.rate_limit is not None and scenario.rate_limit
            else math.inf
        ),
        rate_in_loop=settings.rate_limit_mode == "in_loop",
        ripple=ripple,
        dac_clamp=dac,
        x0=x0,
        v0=v0,
        integrator0=integ,
        ff_state0=ff0,
        filter_input0=filter_in0,
    )
    _check_frame(plan)
    return plan, impl, source


def _check_frame(plan: LoopInputs) -> None:
    """Refuse (InputError) rates whose common frame is so long that one chunk of whole frames
    would not fit :data:`MAX_SESSION_BYTES` (coprime tick counts at a high plant rate)."""
    chunk = chunk_length(plan)
    need = BASE_BYTES + chunk * _CHUNK_STEP_BYTES
    if need <= MAX_SESSION_BYTES:
        return
    raise InputError(
        f"[simulation]: the speed regulator, tach and filter come round together only every "
        f"{frame_steps(plan)} plant steps (every {plan.n_speed}, {plan.n_tach} and "
        f"{plan.n_filter} steps), and one chunk of whole frames needs an estimated "
        f"{need / 1e9:.3g} GB, over the limit of {MAX_SESSION_BYTES / 1e9:g} GB; give rates "
        "whose tick counts share factors (e.g. all dividing 1 ms), or a lower plant_rate"
    )


def _source_of(
    injection: NDArray[np.float64] | None,
    scenario: Scenario,
    settings: SimSettings,
    steps: int,
    n_filter: int,
) -> StepSource:
    """The run's StepSource: the caller's injection checked whole, the noise stream seeded."""
    inj = prbs = None
    if injection is not None:
        inj = _injection_of(injection, scenario, settings, steps)
    elif scenario.excitation == "prbs":
        prbs = prbs_injection(scenario, settings, 0)
    n_ticks = steps // n_filter + 1
    noise = NoiseStream.of(settings, n_ticks, n_filter * settings.plant_step, 0)
    return StepSource(scenario, settings.plant_step, steps, inj, prbs, noise, n_filter)


def _steady_out(impl: Implementation, x_pu: float) -> float:

    return ReferenceFilter(impl, x_pu).steady_output


def run_scenario(
    drive: Drive,
    scenario: Scenario | str,
    *,
    compensation: str = "off",
    variant: str = "f64",
    settings: SimSettings | None = None,
    injection: NDArray[np.float64] | None = None,
    engine: str = "c",
    designed: DesignedFilters | None = None,
    regulator_drive: Drive | None = None,
) -> Traces:
    """Simulate one scenario in closed loop and return its per-plant-step traces.

    This is the stable Python API of ``recgen simulate`` (system identification builds its
    test traces with it).

    Parameters
    ----------
    drive
        The validated drive (:func:`recgen.config.load_config`).
    scenario
        A :class:`~recgen.core.scenarios.Scenario` or the name of a built-in or
        configured one (``load_step``, ``speed_step``, ``ramp``, ``backlash_step``).
    compensation
        ``"off"``, ``"notch"`` or ``"rec"``: which generated filter runs in the loop.
    variant
        ``f64``, ``f32``, ``q31`` or ``q15``: the filter's number format.
    settings
        The simulated hardware (pulse tach, A/D bits and noise, torque ripple, backlash,
        clamps...); default: the drive file's ``[simulation]`` section, else
        :class:`~recgen.core.scenarios.SimSettings` defaults (ideal sensors, no backlash, 2 pu
        torque limit). Use ``dataclasses.replace`` to change single fields.
    injection
        Optional per-unit signal added to the torque reference (before the torque limit and
        the delay), one sample per plant step (``settings.plant_rate_hz`` x
        ``scenario.duration`` samples, longer is cut), e.g. a PRBS for identification. The
        speed loop stays closed.
    engine
        ``"c"``: the whole loop in C around the compiled generated filter;
        ``"python"``: the Python reference loop with the filter's Python
        reference model (slow; the C must match it to 1e-12 pu for f64).
    designed
        Filters from :func:`design_filters` to reuse across runs (optional).
    regulator_drive
        The drive the speed regulator's gains are tuned on (default:
        ``drive``); ``recgen sweep`` passes the nominal drive with a
        perturbed ``drive``, as a commissioned regulator stays as tuned.

    Returns
    -------
    Traces
        ``columns`` maps every name of :data:`~recgen.simulate.loop.TRACE_COLUMNS` and
        :data:`~recgen.simulate.loop.EXTRA_COLUMNS` to a float64 array with one value per
        plant step (``time_s = k / plant_rate_hz``); the shaft torque is the true torque of
        the sensor shaft, the measured torque what the A/D delivered to the REC.

    Raises
    ------
    InputError
        A bad setting (exit 2), e.g. a sample time that is not a multiple of the plant step.
    DesignError
        The simulation diverged (exit 1): the message says when and which state.
    """

    if settings is None:
        settings = settings_of(drive)
    if isinstance(scenario, str):
        scenario = scenario_by_name(settings, scenario)
    if designed is None and compensation != "off":
        check_filter_rates(drive, settings, (compensation,))
        designed = design_filters(drive, (compensation,))
    inputs, impl = prepare(
        drive, settings, scenario, compensation, designed, variant, injection, regulator_drive
    )
    traces = _run_engine(engine, inputs, impl, designed, variant)
    traces.frame_steps = frame_steps(inputs)
    return traces


def _run_engine(
    engine: str,
    inputs: LoopInputs,
    impl: Implementation | None,
    designed: DesignedFilters | None,
    variant: str,
) -> Traces:
    """One prepared run in C, or in the Python reference with the filter's reference model."""
    if engine == "python":
        filt = None
        if impl is not None:
            filt = ReferenceFilter(impl, inputs.filter_input0)
        return run_python(inputs, filt)
    if engine == "c":
        return run_c(inputs, impl, designed, variant)
    raise InputError(f"engine {engine!r} is unknown: use 'c' or 'python'")


def frame_steps(inputs: LoopInputs) -> int:
    """Plant steps after which every sampled block of the run updates together again."""
    return math.lcm(inputs.n_speed, inputs.n_tach, inputs.n_filter)


#: Plant steps a streamed run simulates at a time (rounded down to whole frames): about
#: 37 MB of trace columns per chunk.
CHUNK_STEPS = 1 << 18


def chunk_length(inputs: LoopInputs, chunk_steps: int | None = None) -> int:
    """Steps per chunk: whole frames (every sampled block aligned), at least one frame."""
    frame = frame_steps(inputs)
    target = CHUNK_STEPS if chunk_steps is None else chunk_steps
    return max(target // frame, 1) * frame


def run_chunks(
    plan: LoopInputs,
    impl: Implementation | None,
    source: StepSource,
    designed: DesignedFilters | None,
    variant: str,
    engine: str = "c",
    chunk_steps: int | None = None,
) -> Iterator[tuple[int, dict[str, NDArray[np.float64]]]]:
    """(first step, columns) of each chunk of a planned run, in order.

    The engine carries the loop's state from chunk to chunk, so the columns
    joined are exactly those of one whole run (:func:`run_scenario`).
    """
    if engine == "python":
        filt = None if impl is None else ReferenceFilter(impl, plan.filter_input0)
        runner: PythonRun | KernelRun = PythonRun(plan, filt)
    elif engine == "c":
        runner = KernelRun(plan, impl, designed, variant)
    else:
        raise InputError(f"engine {engine!r} is unknown: use 'c' or 'python'")
    size = chunk_length(plan, chunk_steps)
    for k0 in range(0, plan.steps, size):
        k1 = min(k0 + size, plan.steps)
        yield k0, runner.run(source.chunk(plan, k0, k1))
