"""The statistics a drive engineer reads first (thesis 3.1, 4.1, 10, 11).

:func:`drive_statistics` turns a :class:`recgen.core.drive.Drive` into a frozen
:class:`DriveStatistics`: resonance and anti-resonance, inertias, damping,
ripple and resonant gains, the departure angle of the resonant poles as the
inner speed loop closes (eq. 4.12, with and without the configured delay,
cross-checked on the root locus of the Pade plant), the significant time lag
(eq. 4.13) and, for a multi-mass drive, natural frequencies, mode shapes and
the equivalent two-inertia model.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from recgen.core.drive import Drive, TorqueRegulator, TwoInertia
from recgen.models import multimass
from recgen.models.plant import drive_plant

__all__ = [
    "DriveStatistics",
    "MultiMassStatistics",
    "drive_statistics",
    "departure_angle_formula",
    "significant_time_lag",
    "departure_angle_root_locus",
    "resonant_gain",
    "to_hz",
]

#: Degrees by which the eq. 4.12 and root-locus departure angles may differ before
#: :attr:`DriveStatistics.departure_angles_differ` says so (Pade phase error, damping).
DEPARTURE_AGREEMENT_DEG = 1.0


def to_hz(w: float) -> float:
    """rad/s -> Hz (explicit 2 pi, never through a unit library's dimensionless radian)."""
    return w / (2.0 * math.pi)


def resonant_gain(mech: TwoInertia) -> float | None:
    """Applied torque -> shaft torque gain at w0, eq. 3.16; None when undamped (infinite)."""
    zeta = mech.damping_ratio
    if zeta <= 0.0:
        return None
    return mech.ripple_gain * math.sqrt(1.0 + 4.0 * zeta * zeta) / (2.0 * zeta)


def regulator_angle(
    resonance: float, bandwidth: float, order: int = 1, damping: float = 0.7
) -> float:
    """Phase lag (rad) of the torque regulator at the resonance: ``atan(w0/Tr)`` (order 1),
    ``atan2(2 zr wr w0, wr^2 - w0^2)`` (order 2: the regulator's own phase, not eq. 4.12's)."""
    return TorqueRegulator(bandwidth, 0.0, order=order, damping=damping).lag_angle(resonance)


def departure_angle_formula(
    resonance: float, bandwidth: float, delay: float, order: int = 1, damping: float = 0.7
) -> float:
    """Eq. 4.12: ``180 - atan(w0/Tr) - w0 Td 180/pi`` (deg), zero damping, exact delay.

    A second-order regulator (``order=2``) puts its own phase at w0 in place of the atan.
    """
    lag = regulator_angle(resonance, bandwidth, order, damping)
    return 180.0 - math.degrees(lag) - math.degrees(resonance * delay)


def significant_time_lag(
    resonance: float, bandwidth: float, order: int = 1, damping: float = 0.7
) -> float:
    """Eq. 4.13: the delay (s) that puts the departure angle at 90 deg (0 if the regulator
    alone lags 90 deg or more at the resonance)."""
    lag = regulator_angle(resonance, bandwidth, order, damping)
    return max(math.pi / 2.0 - lag, 0.0) / resonance


def _wrap_deg(angle: float) -> float:
    """An angle in (-180, 180] degrees."""
    wrapped = math.fmod(angle + 180.0, 360.0)
    if wrapped <= 0.0:
        wrapped += 360.0
    return wrapped - 180.0


def departure_angle_root_locus(
    mech: TwoInertia, reg: TorqueRegulator, delay: str = "pade"
) -> float:
    """Departure angle (deg, in (-180, 180]) of the upper resonant pole, inner speed loop.

    The loop is ``tau_ref = K3 (u - w_motor)`` around the plant's torque
    reference -> motor speed (Pade delay, torque lag, two-inertia with its
    damping). Near the open-loop pole p the loop gain is ``r / (s - p)``, so
    the locus leaves p along ``-r``: the angle condition evaluated through the
    residue ``r = C v w^H B / (w^H v)`` (right and left eigenvectors), with no
    polynomial forms.
    """
    plant = drive_plant(mech, reg, delay)
    col = plant.input_labels.index("tau_ref")
    row = plant.output_labels.index("w_motor")
    a = np.asarray(plant.A)
    b = np.asarray(plant.B)[:, col]
    c = np.asarray(plant.C)[row, :]
    lam, left, right = scipy.linalg.eig(a, left=True, right=True)
    zeta = mech.damping_ratio
    w0 = mech.resonance
    target = complex(-zeta * w0, w0 * math.sqrt(max(0.0, 1.0 - zeta * zeta)))
    k = int(np.argmin(np.abs(lam - target)))
    v, u = right[:, k], left[:, k]
    residue = (c @ v) * (u.conj() @ b) / (u.conj() @ v)
    return _wrap_deg(math.degrees(np.angle(-residue)))


@dataclass(frozen=True)
class MultiMassStatistics:
    """Modes of a multi-mass drive and the two-inertia model matched to one of them.

    ``mode_shapes[i][j]``: mode i at inertia j (max amplitude 1);
    ``shaft_twists[i][k]``: mode i's twist of shaft k (from that shape);
    ``motor_share[i]``: share of mode i's kinetic energy in the motor;
    ``selected_mode``: index (into the natural frequencies) of the matched mode.
    """

    inertia_names: tuple[str, ...]
    shaft_names: tuple[str, ...]
    natural_frequencies_hz: tuple[float, ...]
    mode_shapes: tuple[tuple[float, ...], ...]
    shaft_twists: tuple[tuple[float, ...], ...]
    motor_share: tuple[float, ...]
    visible: tuple[bool, ...]
    modal_damping_ratios: tuple[float, ...]
    selected_mode: int
    equivalent: TwoInertia
    sensor_shaft: str


@dataclass(frozen=True)
class DriveStatistics:
    """Statistics of one drive (rad/s, s, deg; per-unit inertias in s)."""

    resonance_rad_s: float
    antiresonance_rad_s: float
    inertia_pu_s: float
    motor_inertia_pu_s: float
    load_inertia_pu_s: float
    stiffness_pu: float
    damping_pu: float
    damping_ratio: float
    ripple_gain: float
    resonant_gain: float | None  # None: undamped, infinite
    torque_bandwidth_rad_s: float
    delay_s: float
    pade_order: int
    departure_angle_deg: float  # eq. 4.12 with the configured delay
    departure_angle_no_delay_deg: float  # eq. 4.12 without delay
    departure_angle_locus_deg: float  # root locus of the Pade plant
    departure_angle_locus_no_delay_deg: float  # root locus without delay
    significant_time_lag_s: float
    multimass: MultiMassStatistics | None = None
    torque_regulator_order: int = 1
    torque_regulator_damping: float | None = None  # zr of an order-2 regulator

    @property
    def resonance_hz(self) -> float:
        """w0 in Hz."""
        return to_hz(self.resonance_rad_s)

    @property
    def antiresonance_hz(self) -> float:
        """wz in Hz."""
        return to_hz(self.antiresonance_rad_s)

    @property
    def departure_angles_differ(self) -> bool:
        """Whether eq. 4.12 and the root locus disagree by more than the agreement band."""
        pairs = (
            (self.departure_angle_deg, self.departure_angle_locus_deg),
            (self.departure_angle_no_delay_deg, self.departure_angle_locus_no_delay_deg),
        )
        return any(abs(_wrap_deg(f - n)) > DEPARTURE_AGREEMENT_DEG for f, n in pairs)

    def to_dict(self) -> dict[str, Any]:
        """One JSON-ready mapping (infinite quantities as None), sorted-key friendly."""
        out: dict[str, Any] = {
            "resonance_rad_s": self.resonance_rad_s,
            "resonance_hz": self.resonance_hz,
            "antiresonance_rad_s": self.antiresonance_rad_s,
            "antiresonance_hz": self.antiresonance_hz,
            "inertia_pu_s": self.inertia_pu_s,
            "motor_inertia_pu_s": self.motor_inertia_pu_s,
            "load_inertia_pu_s": self.load_inertia_pu_s,
            "stiffness_pu": self.stiffness_pu,
            "damping_pu": self.damping_pu,
            "damping_ratio": self.damping_ratio,
            "ripple_gain": self.ripple_gain,
            "resonant_gain": self.resonant_gain,
            "torque_bandwidth_rad_s": self.torque_bandwidth_rad_s,
            "torque_regulator_order": self.torque_regulator_order,
            "torque_regulator_damping": self.torque_regulator_damping,
            "delay_s": self.delay_s,
            "pade_order": self.pade_order,
            "departure_angle_deg": self.departure_angle_deg,
            "departure_angle_no_delay_deg": self.departure_angle_no_delay_deg,
            "departure_angle_locus_deg": self.departure_angle_locus_deg,
            "departure_angle_locus_no_delay_deg": self.departure_angle_locus_no_delay_deg,
            "departure_angles_differ": self.departure_angles_differ,
            "significant_time_lag_s": self.significant_time_lag_s,
        }
        mm = self.multimass
        if mm is not None:
            eq = mm.equivalent
            out["natural_frequencies_hz"] = list(mm.natural_frequencies_hz)
            out["modes"] = [
                {
                    "frequency_hz": f,
                    "shape": dict(zip(mm.inertia_names, shape, strict=True)),
                    "shaft_twist": dict(zip(mm.shaft_names, twist, strict=True)),
                    "motor_share": share,
                    "visible_at_motor": vis,
                    "damping_ratio": zeta,
                }
                for f, shape, twist, share, vis, zeta in zip(
                    mm.natural_frequencies_hz,
                    mm.mode_shapes,
                    mm.shaft_twists,
                    mm.motor_share,
                    mm.visible,
                    mm.modal_damping_ratios,
                    strict=True,
                )
            ]
            out["equivalent_two_inertia"] = {
                "mode": mm.selected_mode,
                "resonance_rad_s": eq.resonance,
                "antiresonance_rad_s": eq.antiresonance,
                "motor_inertia_pu_s": eq.motor_inertia,
                "load_inertia_pu_s": eq.load_inertia,
                "stiffness_pu": eq.stiffness,
                "damping_pu": eq.damping,
            }
            out["sensor_shaft"] = mm.sensor_shaft
        return {k: _finite_or_none(v) for k, v in out.items()}


def _finite_or_none(value: object) -> object:
    """Infinite or NaN floats become None (JSON null), recursively."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite_or_none(v) for v in value]
    return value


def _multimass_statistics(drive: Drive) -> MultiMassStatistics | None:
    """Modes and equivalent model of ``drive.multimass`` (None for a two-inertia drive)."""
    mm = drive.multimass
    if mm is None:
        return None
    modes = multimass.modal_analysis(mm)
    index = multimass.selected_mode(mm)[0]
    shafts = multimass.spring_names(mm)
    return MultiMassStatistics(
        inertia_names=multimass.inertia_names(mm),
        shaft_names=shafts,
        natural_frequencies_hz=modes.frequencies_hz,
        mode_shapes=modes.shapes,
        shaft_twists=modes.twists,
        motor_share=modes.motor_share,
        visible=modes.visible,
        modal_damping_ratios=modes.damping_ratios,
        selected_mode=index,
        equivalent=multimass.equivalent_two_inertia(mm),
        sensor_shaft=shafts[mm.sensor_spring],
    )


def drive_statistics(drive: Drive) -> DriveStatistics:
    """Statistics of ``drive.mechanics`` (the design model) and its torque path."""
    mech = drive.mechanics
    # the plant delay (recgen.design.delay_budget): the torque path plus the REC's
    # computation, without sample-data effects, as eq. 4.12's Td (thesis 3.1.3)
    reg = drive.torque_regulator
    reg = dataclasses.replace(reg, delay=reg.delay + drive.rec.computation_delay)
    w0 = mech.resonance
    no_delay = dataclasses.replace(reg, delay=0.0)
    return DriveStatistics(
        resonance_rad_s=w0,
        antiresonance_rad_s=mech.antiresonance,
        inertia_pu_s=mech.total_inertia,
        motor_inertia_pu_s=mech.motor_inertia,
        load_inertia_pu_s=mech.load_inertia,
        stiffness_pu=mech.stiffness,
        damping_pu=mech.damping,
        damping_ratio=mech.damping_ratio,
        ripple_gain=mech.ripple_gain,
        resonant_gain=resonant_gain(mech),
        torque_bandwidth_rad_s=reg.bandwidth,
        delay_s=reg.delay,
        pade_order=reg.pade_order,
        departure_angle_deg=departure_angle_formula(
            w0, reg.bandwidth, reg.delay, order=reg.order, damping=reg.damping
        ),
        departure_angle_no_delay_deg=departure_angle_formula(
            w0, reg.bandwidth, 0.0, order=reg.order, damping=reg.damping
        ),
        departure_angle_locus_deg=departure_angle_root_locus(mech, reg),
        departure_angle_locus_no_delay_deg=departure_angle_root_locus(mech, no_delay),
        significant_time_lag_s=significant_time_lag(
            w0, reg.bandwidth, order=reg.order, damping=reg.damping
        ),
        multimass=_multimass_statistics(drive),
        torque_regulator_order=reg.order,
        torque_regulator_damping=reg.damping if reg.order == 2 else None,
    )
