"""The drive, once validated: a frozen, per-unit description.

:mod:`recgen.config` turns a TOML file into a :class:`Drive`; everything
downstream (models, design, code generation, the sheet) reads only this.
All values are per unit on the motor side (torque base ``T_b``, speed base
``w_b``): inertias in seconds, stiffness in 1/s (pu torque per rad), damping
in pu torque per rad/s, rates in rad/s, times in seconds. Per-unit values on a
geared shaft use that shaft's own bases (speed ``w_b/GR``, torque ``T_b GR``),
which is the same as reflecting J and K to the motor by ``1/GR^2``: the gear
disappears from the per-unit model and is kept only to report roll speeds.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, overload

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    from recgen.core.scenarios import SimSettings, SweepSettings

__all__ = [
    "TwoInertia",
    "Spring",
    "MultiMass",
    "TorqueRegulator",
    "SpeedRegulator",
    "RecSpec",
    "NotchSpec",
    "NOTCH_PRESETS",
    "PRESET_FREQUENCY_FACTOR",
    "ChartSpec",
    "Drive",
    "canonical_json",
    "sha256_of",
    "drive_sha256",
]


@dataclass(frozen=True)
class TwoInertia:
    """Two-inertia mechanics in per unit: J1 (motor), J2 (load), K, L."""

    motor_inertia: float  # J1, s
    load_inertia: float  # J2, s
    stiffness: float  # K, 1/s
    damping: float = 0.0  # L, pu torque / (rad/s)

    @property
    def total_inertia(self) -> float:
        """JT = J1 + J2 (s)."""
        return self.motor_inertia + self.load_inertia

    @property
    def equivalent_inertia(self) -> float:
        """Je = J1 J2 / JT (s)."""
        return self.motor_inertia * self.load_inertia / self.total_inertia

    @property
    def resonance(self) -> float:
        """w0 = sqrt(K JT / (J1 J2)) (rad/s)."""
        return math.sqrt(self.stiffness / self.equivalent_inertia)

    @property
    def antiresonance(self) -> float:
        """wz = sqrt(K / J2) (rad/s): zeros of applied torque -> motor speed."""
        return math.sqrt(self.stiffness / self.load_inertia)

    @property
    def damping_ratio(self) -> float:
        """zeta = L / (2 sqrt(K Je))."""
        return self.damping / (2.0 * math.sqrt(self.stiffness * self.equivalent_inertia))

    @property
    def ripple_gain(self) -> float:
        """J2 / JT: the share of applied torque ripple that reaches the shaft."""
        return self.load_inertia / self.total_inertia

    @classmethod
    def from_statistics(
        cls,
        resonance: float,
        antiresonance: float,
        total_inertia: float,
        damping_ratio: float = 0.0,
    ) -> TwoInertia:
        """Build from what a site measures: w0, wz (rad/s), JT (s), zeta."""
        j1 = total_inertia * (antiresonance / resonance) ** 2
        j2 = total_inertia - j1
        k = antiresonance**2 * j2
        je = j1 * j2 / total_inertia
        return cls(j1, j2, k, 2.0 * damping_ratio * math.sqrt(k * je))


@dataclass(frozen=True)
class Spring:
    """A shaft between inertias ``a`` and ``b`` (indices), per unit."""

    a: int
    b: int
    stiffness: float  # 1/s, reflected to the motor side
    damping: float = 0.0
    name: str = ""


@dataclass(frozen=True)
class MultiMass:
    """Inertias joined by springs (chain or tree), reflected to the motor side.

    Inertia 0 is the motor. ``gear_ratios[i]`` is motor speed / speed of
    inertia i (1 on the motor side). ``load_split[i]`` is the share of the
    load torque taken at inertia i (sums to 1). ``sensor_spring`` indexes the
    spring whose torque the shaft-torque sensor measures.
    """

    inertias: tuple[float, ...]
    springs: tuple[Spring, ...]
    gear_ratios: tuple[float, ...]
    load_split: tuple[float, ...]
    sensor_spring: int = 0
    names: tuple[str, ...] = ()
    mode: int = 1  # which non-rigid mode the equivalent two-inertia model matches (1 = first)


@dataclass(frozen=True)
class TorqueRegulator:
    """Drive torque path: the regulator's lag plus pure delay Td (Pade order 1-3).

    ``delay`` is the torque path outside the compensator (regulator, modulator,
    anti-alias filter, sensor); the REC's own latency is in :class:`RecSpec`
    and :mod:`recgen.design.delay_budget` adds the terms up.

    ``order=1``: ``Tr/(s+Tr)`` with ``bandwidth`` = Tr. ``order=2``:
    ``wr^2/(s^2 + 2 zr wr s + wr^2)`` with ``bandwidth`` = wr (natural
    frequency) and ``damping`` = zr, the form ``recgen identify`` fits.
    """

    bandwidth: float  # Tr (order 1) or wr (order 2), rad/s
    delay: float  # Td, s
    pade_order: int = 2
    order: int = 1
    damping: float = 0.7  # zr (order 2 only)

    @overload
    def response(self, w: float) -> complex: ...
    @overload
    def response(self, w: NDArray[np.float64]) -> NDArray[np.complex128]: ...
    def response(self, w: float | NDArray[np.float64]) -> complex | NDArray[np.complex128]:
        """The lag's complex frequency response at ``w`` (rad/s; scalar or array), no delay."""
        s = 1j * w
        den: complex | NDArray[np.complex128]  # numpy's stubs lose the dtype of s + float
        if self.order == 1:
            den = s + self.bandwidth
            return self.bandwidth / den
        wr = self.bandwidth
        den = s * s + 2.0 * self.damping * wr * s + wr * wr
        return wr * wr / den

    def lag_angle(self, w: float) -> float:
        """Phase lag (rad, >= 0) of the regulator at ``w``: atan(w/Tr), or the
        second-order ``atan2(2 zr wr w, wr^2 - w^2)`` (past 90 deg above wr)."""
        if self.order == 1:
            return math.atan(w / self.bandwidth)
        wr = self.bandwidth
        return math.atan2(2.0 * self.damping * wr * w, wr * wr - w * w)

    def describe(self) -> str:
        """``lag 200 rad/s`` or ``second order 348 rad/s, damping 0.7``, for the reports."""
        if self.order == 1:
            return f"lag {self.bandwidth:g} rad/s"
        return f"second order {self.bandwidth:g} rad/s, damping {self.damping:g}"


@dataclass(frozen=True)
class SpeedRegulator:
    """Speed regulator rates.

    ``kind="conventional"``: inner proportional loop at ``inner`` rad/s, outer
    PI at ``outer`` rad/s. ``kind="work_torque"``: ``closed_loop`` rate wc and
    optional ``feedforward`` rate Tm (rad/s) ; ``inner``/``outer`` then hold
    the derived 2 wc and wc/2 so loop vetting treats both alike.
    """

    kind: str
    inner: float
    outer: float
    closed_loop: float | None = None
    feedforward: float | None = None
    #: Other (inner, outer) speed-loop rates to vet besides the configured one.
    other_rates: tuple[tuple[float, float], ...] = ()
    #: The regulator's period (s), ``[speed_regulator] sample_time``; None: the notch's
    #: sample time (the notch runs in the regulator's output). See :attr:`Drive.speed_sample_time`.
    sample_time: float | None = None


@dataclass(frozen=True)
class RecSpec:
    """The ``[rec]`` section: how to design and implement the REC."""

    sample_time: float = 1e-3  # s
    target_damping: float = 0.25
    ltr_q: float | None = None  # None: choose automatically
    dynamics: str = "estimator"  # or "compensator"
    output_gain: float = 1.0
    dc_block: float | None = None  # high-pass corner, rad/s
    output_clamp: float = 0.67  # pu
    input_full_scale: float = 2.0  # pu (shaft-torque A/D)
    output_full_scale: float = 1.0  # pu (torque-reference D/A)
    derate_inner: str | float | None = None  # "auto", a factor, or None
    prewarp: str = "resonance"  # "resonance" or "none"
    sensor_bandwidth: float | None = None  # torque sensor bandwidth, rad/s
    damping_floor: float = 0.2  # robustness: lowest acceptable resonant damping
    design: str = "continuous"  # or "discrete": LQR/LQE on the exact ZOH plant at sample_time
    #: Sensor read to D/A write, s (at most one sample): part of the plant delay.
    computation_delay: float = 0.0
    #: The delay the REC is designed for, s (None: the budget's total,
    #: recgen.design.delay_budget); over-estimating it never changes the vetted plant.
    design_delay: float | None = None


#: Notch presets (thesis 4.2): (numerator damping zn, denominator damping z0).
NOTCH_PRESETS = {"hard": (0.0, 0.2), "soft": (0.15, 0.45)}
#: A preset notch sits this far below the resonance (thesis: under-estimate w).
PRESET_FREQUENCY_FACTOR = 0.975


@dataclass(frozen=True)
class NotchSpec:
    """The ``[notch]`` section: biquad notch (or first-order lag) filter."""

    kind: str = "notch"  # "notch" or "lag"
    frequency: float = 0.0  # w, rad/s (notch)
    numerator_damping: float = 0.0  # zn
    denominator_damping: float = 0.2  # z0
    preset: str | None = None  # a key of NOTCH_PRESETS, or None (explicit dampings)
    lag_frequency: float | None = None  # wl, rad/s (lag)
    sample_time: float = 1e-3  # s
    prewarp: str = "notch"  # "notch" or "none"
    input_full_scale: float = 2.0  # pu
    output_full_scale: float = 2.0  # pu
    output_clamp: float | None = None  # pu


@dataclass(frozen=True)
class ChartSpec:
    """The ``[chart]`` section: the Monte Carlo control chart, as written (None: not given).

    None takes the default of :mod:`recgen.core.chart_defaults` (a sibling this
    module may not import); ``recgen design``'s options override each value.
    """

    draws: int | None = None
    seed: int | None = None
    variance: float | None = None  # relative variance of each drawn plant parameter
    max_unstable: float | None = None  # largest unstable share of a compensated loop's draws


@dataclass(frozen=True)
class Budget:
    """One filter's ``[precision]`` budget: RMS rounding error in output LSB, or M4F
    instructions per sample (one of the two; :mod:`recgen.fixedpoint.dial` chooses)."""

    error_lsb: float | None = None
    cost: float | None = None


@dataclass(frozen=True)
class Drive:
    """One validated drive, per unit. ``source`` keeps the config text as written."""

    name: str  # a valid C identifier, prefix of generated symbols
    mechanics: TwoInertia  # the design model (equivalent two-inertia if multi-mass)
    torque_regulator: TorqueRegulator
    speed_regulator: SpeedRegulator
    rec: RecSpec
    notch: NotchSpec
    torque_base: float | None = None  # N m
    speed_base: float | None = None  # rad/s (motor side)
    pole_pairs: int | None = None
    multimass: MultiMass | None = None
    #: ``[precision]`` budgets by filter role ({"rec": Budget, ...}; empty: default plans).
    #: Part of the identity: a budget changes the generated C.
    precision: tuple[tuple[str, Budget], ...] = ()
    #: Where the config was read from: shown to the user, never part of the drive's identity.
    config_path: str = field(default="", compare=False)
    #: The config as written: {"section.key": "text with units"}, for the sheet.
    source: dict[str, str] = field(default_factory=dict, compare=False, hash=False)
    #: The ``[simulation]`` settings (recgen.core.scenarios.SimSettings) or None; not part
    #: of the design's identity (design_sha256), like the source text.
    simulation: SimSettings | None = field(default=None, compare=False, hash=False)
    #: The ``[sweep]`` settings (recgen.core.scenarios.SweepSettings) or None; not part of the
    #: design's identity either.
    sweep: SweepSettings | None = field(default=None, compare=False, hash=False)
    #: The ``[chart]`` settings; like ``--draws``, not part of the design's identity.
    chart: ChartSpec = field(default_factory=ChartSpec, compare=False, hash=False)
    #: Warnings about the file itself (a deprecated key), shown by every command.
    config_warnings: tuple[str, ...] = field(default=(), compare=False, hash=False)

    def precision_budget(self, role: str) -> Budget | None:
        """The ``[precision]`` budget of filter ``role`` (None: the default plan)."""
        return dict(self.precision).get(role)

    @property
    def speed_sample_time(self) -> float:
        """The speed regulator's period (s): the one rate design, vetting and simulation use.

        ``[speed_regulator] sample_time`` when the file gives it (or the deprecated
        ``[simulation] speed_regulator_rate``); else ``notch.sample_time``, the period
        the sampled vetting has always used.
        """
        t = self.speed_regulator.sample_time
        return self.notch.sample_time if t is None else t

    @property
    def speed_sample_time_source(self) -> str:
        """Where :attr:`speed_sample_time` comes from, in the drive file's words."""
        if "speed_regulator.sample_time" in self.source:
            return "[speed_regulator] sample_time"
        if "simulation.speed_regulator_rate" in self.source:
            return "[simulation] speed_regulator_rate (deprecated)"
        if self.speed_regulator.sample_time is not None:
            return "[speed_regulator] sample_time"
        return "default: notch.sample_time"


def canonical_json(obj: object) -> str:
    """Sorted-key JSON of a dataclass tree: the input whose sha256 names a build.

    Complex numbers become ``[re, im]``; floats use Python's shortest
    round-trip repr, so the text is stable across runs.
    """

    def convert(value: object) -> object:
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            return {
                f.name: convert(getattr(value, f.name))
                for f in dataclasses.fields(value)
                if f.compare
            }
        if isinstance(value, dict):
            return {str(k): convert(v) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [convert(v) for v in value]
        if isinstance(value, complex):
            return [value.real, value.imag]
        if hasattr(value, "item"):  # numpy scalar
            return convert(value.item())
        return value

    return json.dumps(convert(obj), sort_keys=True, separators=(",", ":"), allow_nan=False)


def sha256_of(obj: object) -> str:
    """sha256 hex digest of :func:`canonical_json`."""
    return hashlib.sha256(canonical_json(obj).encode()).hexdigest()


def drive_sha256(drive: Drive) -> str:
    """The drive's one identity: sha256 of its per-unit values, never of a path.

    Fields declared with ``compare=False`` (the config's location and text)
    are left out, so the same drive names the same build wherever its file
    sits. design.json's ``input_sha256``, the manifests' and build.json's
    ``design_sha256`` and the C banner all carry this value.
    """
    return sha256_of(drive)
