"""What a time simulation runs: the frozen settings and scenarios (per unit, SI times).

:mod:`recgen.config.simulation` fills these from the drive file's
``[simulation]`` section and ``[[simulation.scenario]]`` tables; the built-in
scenarios (:data:`BUILTIN_SCENARIOS`) are what runs when the file names none.
Speeds and torques are per unit, times in seconds, rates in Hz where the
name says ``_hz``, angles in rad (mechanical, at the shaft). These records sit on the
ground floor, beside :class:`recgen.core.drive.Drive` which holds them, so that the
drive-file reader and the simulator both build on them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from recgen.core.errors import InputError

if TYPE_CHECKING:
    from recgen.core.drive import Drive

__all__ = [
    "MAX_DURATION_S",
    "Ripple",
    "SimSettings",
    "Scenario",
    "BUILTIN_SCENARIOS",
    "COMPENSATIONS",
    "scenario_by_name",
    "settings_of",
    "prbs_duration",
    "PRBS_MIN_BITS",
    "PRBS_MAX_BITS",
    "SWEEP_QUANTITIES",
    "SWEEP_DISTRIBUTIONS",
    "SweepQuantity",
    "SweepSettings",
]

#: Longest scenario, simulated time (s).
MAX_DURATION_S = 3600.0
#: Register lengths a PRBS scenario may use: those of :data:`recgen.identify.prbs.TAPS`.
PRBS_MIN_BITS, PRBS_MAX_BITS = 3, 20
#: What ``--compensation`` may name, in the order runs are reported.
COMPENSATIONS = ("off", "notch", "rec")


@dataclass(frozen=True)
class Ripple:
    """Drive torque ripple: ``amplitude`` pu at ``harmonic`` x the electrical frequency."""

    harmonic: float
    amplitude: float


@dataclass(frozen=True)
class SimSettings:
    """The ``[simulation]`` section: the simulated drive's hardware.

    ``None`` switches an effect off (ideal). The plant step is ``1 /
    plant_rate_hz``; the speed regulator, tach and filters run every whole
    number of plant steps. The speed regulator runs at the drive's
    ``[speed_regulator] sample_time`` (:attr:`recgen.core.drive.Drive.speed_sample_time`),
    the rate the design vets; ``speed_regulator_rate_hz`` overrides it for an
    experiment from Python only (a drive file's deprecated ``[simulation]
    speed_regulator_rate`` becomes the drive's own period when it is read).
    """

    plant_rate_hz: float = 18000.0
    speed_regulator_rate_hz: float | None = None  # None: the drive's speed_sample_time
    log_rate_hz: float = 1000.0  # the trace of a PRBS scenario, and its PRBS sample rate
    tach: str = "ideal"  # "ideal", "simple" or "pulse"
    tach_rate_hz: float | None = None  # default: the speed regulator's rate
    tach_pulses_per_rev: float = 1024.0
    tach_fractional: bool = False
    torque_sensor_bandwidth: float | None = None  # rad/s
    adc_bits: int | None = None
    adc_full_scale: float = 2.0  # pu
    adc_noise: float = 0.0  # pu rms
    spike_rate: float = 0.0  # per second
    spike_amplitude: float = 0.0  # pu
    dropout_rate: float = 0.0  # per second (sample reads 0)
    seed: int = 1
    torque_limit: float | None = 2.0  # pu
    rate_limit: float | None = None  # pu/s
    rate_limit_mode: str = "in_loop"  # or "reference"
    torque_regulator_order: int = 1
    backlash: tuple[float, ...] = ()  # full gap width per shaft (rad); () = none
    ripple: tuple[Ripple, ...] = ()
    scenarios: tuple[Scenario, ...] = ()

    @property
    def plant_step(self) -> float:
        """Plant integration step (s)."""
        return 1.0 / self.plant_rate_hz


@dataclass(frozen=True)
class Scenario:
    """One run's references and disturbances.

    The speed starts at ``speed`` (steady state), steps by ``speed_step``
    at ``speed_step_time`` and ramps to ``ramp_to`` from ``ramp_start`` over
    ``ramp_duration``; the load starts at ``load``, rises by ``load_step``
    at ``load_step_time`` over ``load_rise_time`` (roll bite; 0: a step) and
    drops back at ``load_drop_time`` (tail-out; None: never). ``backlash``
    (rad, full width) and ``inner`` (rad/s) override the settings and the
    configured regulator; ``outer_loop=False`` opens the outer speed loop
    (inner proportional loop only).

    ``excitation="prbs"`` injects a maximum-length PRBS at the torque reference
    (``prbs_bits``, each bit held ``prbs_divider`` samples of the log rate,
    +/-``prbs_amplitude`` pu, ``prbs_periods`` periods: :func:`prbs_duration`) and
    writes the run's trace at the log rate in the columns ``recgen identify`` reads.
    """

    name: str
    duration: float = 2.0
    speed: float = 0.5
    speed_step: float = 0.0
    speed_step_time: float = 0.5
    ramp_to: float | None = None
    ramp_start: float = 0.5
    ramp_duration: float = 1.0
    load: float = 0.0
    load_step: float = 0.0
    load_step_time: float = 0.5
    load_rise_time: float = 0.0
    load_drop_time: float | None = None
    ripple: bool = False
    outer_loop: bool = True
    inner: float | None = None
    backlash: float | None = None
    rate_limit: bool = True
    description: str = ""
    excitation: str | None = None  # None or "prbs"
    prbs_bits: int = 10
    prbs_divider: int = 1
    prbs_amplitude: float = 0.05
    prbs_periods: int = 8


#: The built-in scenarios (thesis sec. 8.5 and 12.1; the ramp of ch. 11's Campbell table).
BUILTIN_SCENARIOS: tuple[Scenario, ...] = (
    Scenario(
        "load_step",
        duration=1.5,
        speed=0.5,
        load_step=0.5,
        description="50 % load step at half speed (sec. 8.5)",
    ),
    Scenario(
        "speed_step",
        duration=1.5,
        speed=0.5,
        speed_step=0.025,
        description="2.5 % speed step at half speed (sec. 8.5)",
    ),
    Scenario(
        "ramp",
        duration=10.0,
        speed=0.0,
        ramp_to=2.0,
        ramp_start=0.5,
        ramp_duration=9.0,
        load=0.1,
        ripple=True,
        description="speed ramp 0 -> 2 pu with the torque ripple harmonics (Campbell check)",
    ),
    Scenario(
        "backlash_step",
        duration=1.5,
        speed=0.5,
        speed_step=-0.05,
        load=0.02,
        outer_loop=False,
        inner=10.0,
        backlash=0.004,
        description="outer loop off, inner 10 r/s, 2 % load, 5 % down step, "
        "+/-0.002 rad backlash (sec. 12.1)",
    ),
)


def prbs_duration(bits: int, divider: int, periods: int, log_rate_hz: float) -> float:
    """Simulated time (s) of ``periods`` PRBS periods of ``2**bits - 1`` bits held
    ``divider`` log samples each."""
    return periods * ((1 << bits) - 1) * divider / log_rate_hz


#: Ripple used by ``ramp`` when the drive file gives none: x6 and x24 at 2 % and 1 %.
DEFAULT_RIPPLE = (Ripple(6.0, 0.02), Ripple(24.0, 0.01))


def settings_of(drive: Drive) -> SimSettings:
    """The drive's ``[simulation]`` settings, or the defaults when the file has none."""
    sim = drive.simulation
    return sim if sim is not None else SimSettings()


def scenario_by_name(settings: SimSettings | None, name: str) -> Scenario:
    """The configured scenario ``name`` (it overrides a built-in one), else the built-in one."""
    pool = {s.name: s for s in BUILTIN_SCENARIOS}
    if settings is not None:
        pool.update({s.name: s for s in settings.scenarios})
    if name not in pool:
        raise InputError(
            f"--scenario {name!r} is unknown: use one of {', '.join(pool)} "
            "or add a [[simulation.scenario]] table with that name"
        )
    return pool[name]


#: Quantities a sweep may draw (``[[sweep.parameter]] name``): the control chart's five
#: (thesis ch. 17), the shaft damping, the backlash gap and the torque sensor's noise.
SWEEP_QUANTITIES = (
    "torque_bandwidth",
    "delay",
    "stiffness",
    "motor_inertia",
    "load_inertia",
    "damping",
    "backlash",
    "adc_noise",
)
#: How a quantity's factor (drawn value / nominal) is distributed, per ``spread`` s:
#: normal ``1 + s z`` (floored at 1e-3, the control chart's), uniform ``1 + s u`` with u
#: in [-1, 1], lognormal ``exp(s z)``, fixed 1.
SWEEP_DISTRIBUTIONS = ("normal", "uniform", "lognormal", "fixed")


@dataclass(frozen=True)
class SweepQuantity:
    """One uncertain quantity of a sweep: its distribution and relative spread."""

    name: str
    distribution: str = "normal"
    spread: float = 0.1


@dataclass(frozen=True)
class SweepSettings:
    """The ``[sweep]`` section: the time-domain Monte Carlo of ``recgen sweep``.

    ``quantities`` given in the file replace the default of that quantity
    (the chart's five, normal with ``sqrt(variance)``; backlash and sensor
    noise likewise when ``[simulation]`` configures them); ``torque_rating``
    (pu) is the shaft torque whose exceedance probability the summary gives.
    """

    draws: int = 1000
    seed: int = 2001
    build_draws: int = 0
    variance: float = 0.01
    torque_rating: float | None = None
    scenario: str = "load_step"
    quantities: tuple[SweepQuantity, ...] = ()
