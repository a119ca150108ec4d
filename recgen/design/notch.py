"""Biquad notch and first-order lag filters at the inner speed regulator output (thesis 4.2-4.3).

Notch: ``C(s) = (s^2 + 2 zn w s + w^2) / (s^2 + 2 z0 w s + w^2)`` (unit DC
gain); lag: ``wl / (s + wl)``. Presets (:data:`recgen.core.drive.NOTCH_PRESETS`) are
resolved by the config into explicit numbers; ``drive.notch.preset`` only records which. The
filter runs at the speed regulator's own sample time, so its frequency must
stay below that Nyquist frequency.

The report gives the departure angle of the resonant poles as the inner speed
loop closes, eq. 4.21 (zero plant damping assumed):
``phi_d = 180 - atan(w0/Tr) - w0 Td 180/pi + beta_zero - alpha_notch`` with
``alpha_notch = atan2(w0 - w sqrt(1 - z0^2), z0 w)`` the angle of the upper
notch pole seen from ``j w0`` and ``beta_zero = atan2(w0 - w sqrt(1 - zn^2),
zn w)`` that of the upper zero (90 deg for the thesis' hard notch, zn = 0,
w < w0); the lower pole and zero are taken to cancel, as in the thesis. For
the lag filter the last two terms become ``-atan(w0/wl)``. The exact phase
of the filter at ``j w0`` is reported beside it.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from recgen.core.drive import Drive, NotchSpec, TorqueRegulator
from recgen.core.errors import DesignError, InputError
from recgen.core.filters import ContinuousFilter, FilterIO
from recgen.design.delay_budget import plant_regulator

__all__ = ["NotchDesign", "design_notch", "departure_angle"]


def _quadratic_roots(w: float, zeta: float) -> tuple[complex, complex]:
    """Roots of ``s^2 + 2 zeta w s + w^2``, upper (or less negative real) first."""
    if zeta < 1.0:
        re, im = -zeta * w, w * math.sqrt(1.0 - zeta * zeta)
        return complex(re, im), complex(re, -im)
    r = w * math.sqrt(zeta * zeta - 1.0)
    return complex(-zeta * w + r, 0.0), complex(-zeta * w - r, 0.0)


def departure_angle(
    resonance: float,
    torque_bandwidth: float,
    delay: float,
    filter_angle_deg: float = 0.0,
    order: int = 1,
    damping: float = 0.7,
) -> float:
    """Eq. 4.12 plus a filter's net angle at the resonance (deg).

    ``phi_d = 180 - atan(w0/Tr) - w0 Td 180/pi + filter_angle``; a second-order
    regulator (``order=2``, ``damping`` zr) puts its own phase lag in place of the atan.
    """
    lag = TorqueRegulator(torque_bandwidth, 0.0, order=order, damping=damping)
    alpha_tau = math.degrees(lag.lag_angle(resonance))
    return 180.0 - alpha_tau - math.degrees(resonance * delay) + filter_angle_deg


@dataclass(frozen=True)
class NotchDesign:
    """The designed notch (or lag) filter and its effect on the departure angle."""

    filter: ContinuousFilter
    kind: str  # "notch" | "lag"
    preset: str | None
    frequency_rad_s: float | None  # notch w
    numerator_damping: float | None  # zn
    denominator_damping: float | None  # z0
    lag_frequency_rad_s: float | None  # wl
    depth_db: float | None  # |C(j w)| = zn / z0 in dB (notch)
    departure_angle_deg: float  # eq. 4.21 (notch) or 4.12 with the lag's angle
    departure_angle_unfiltered_deg: float  # eq. 4.12
    phase_at_resonance_deg: float  # exact arg C(j w0)
    warnings: tuple[str, ...] = field(default_factory=tuple)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict (complex -> [re, im]) with the issue's ``notch.*`` keys."""
        f = self.filter
        return {
            "kind": self.kind,
            "preset": self.preset,
            "frequency_rad_s": self.frequency_rad_s,
            "numerator_damping": self.numerator_damping,
            "denominator_damping": self.denominator_damping,
            "lag_frequency_rad_s": self.lag_frequency_rad_s,
            "depth_db": self.depth_db,
            "departure_angle_deg": self.departure_angle_deg,
            "departure_angle_unfiltered_deg": self.departure_angle_unfiltered_deg,
            "phase_at_resonance_deg": self.phase_at_resonance_deg,
            "order": f.order,
            "zeros": [[z.real, z.imag] for z in f.zeros],
            "poles": [[p.real, p.imag] for p in f.poles],
            "gain": f.gain,
            "dc_gain": f.dc_gain,
            "sample_time": f.sample_time,
            "prewarp_rad_s": f.prewarp,
            "input_full_scale": f.input_full_scale,
            "output_full_scale": f.output_full_scale,
            "output_clamp": f.output_clamp,
            "warnings": list(self.warnings),
        }


def _positive(name: str, value: object, hint: str) -> float:
    if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0.0:
        raise InputError(f"notch.{name} must be a positive number, got {value!r}: {hint}")
    return float(value)


@dataclass(frozen=True)
class _Shape:
    """One filter kind's roots and gain, the departure angle it gives and its report fields."""

    zeros: tuple[complex, ...]
    poles: tuple[complex, ...]
    gain: float
    prewarp: float | None
    departure_angle_deg: float
    frequency: float | None = None  # notch w
    numerator_damping: float | None = None  # zn
    denominator_damping: float | None = None  # z0
    lag_frequency: float | None = None  # wl
    depth_db: float | None = None  # zn / z0 in dB; None for the lag and for zn = 0 (infinite)
    warnings: tuple[str, ...] = ()


def _notch_numbers(spec: NotchSpec, t: float, nyquist: float) -> tuple[float, float, float]:
    """``w, zn, z0`` of the notch, refused if the biquad would be a peak or beyond Nyquist."""
    w = _positive("frequency", spec.frequency, "the (under-estimated) resonance in rad/s")
    zn, z0 = spec.numerator_damping, spec.denominator_damping
    if not (isinstance(zn, (int, float)) and 0.0 <= zn < 1.0):
        raise InputError(f"notch.numerator_damping must be in [0, 1), got {zn!r}")
    if not (isinstance(z0, (int, float)) and 0.0 < z0 <= 1.0):
        raise InputError(f"notch.denominator_damping must be in (0, 1], got {z0!r}")
    if zn >= z0:
        raise InputError(
            f"notch.numerator_damping {zn} must be below notch.denominator_damping {z0} "
            "for a notch (else it is a peak)"
        )
    if w >= nyquist:
        raise DesignError(
            f"notch frequency {w:.1f} rad/s is at or beyond the Nyquist frequency "
            f"{nyquist:.1f} rad/s of notch.sample_time {t}: shorten the notch's "
            "sample time"
        )
    return w, zn, z0


def _notch(spec: NotchSpec, w0: float, phi0: float, t: float, nyquist: float) -> _Shape:
    """The biquad notch (thesis 4.3, "the phase game"): its phase at w0 moves phi_d (eq. 4.21)."""
    w, zn, z0 = _notch_numbers(spec, t, nyquist)
    beta = math.degrees(math.atan2(w0 - w * math.sqrt(1.0 - zn * zn), zn * w))
    alpha = math.degrees(math.atan2(w0 - w * math.sqrt(1.0 - z0 * z0), z0 * w))
    warnings: tuple[str, ...] = ()
    if w > w0:
        warnings = (
            f"notch frequency {w:.0f} rad/s is above the resonance {w0:.0f} rad/s: "
            "under-estimate it (thesis 4.3)",
        )
    return _Shape(
        zeros=_quadratic_roots(w, zn),
        poles=_quadratic_roots(w, z0),
        gain=1.0,
        prewarp=w if spec.prewarp == "notch" else None,
        departure_angle_deg=phi0 + beta - alpha,
        frequency=w,
        numerator_damping=zn,
        denominator_damping=z0,
        depth_db=20.0 * math.log10(zn / z0) if zn > 0.0 else None,
        warnings=warnings,
    )


def _lag(spec: NotchSpec, w0: float, phi0: float, t: float, nyquist: float) -> _Shape:
    """The first-order lag (thesis 4.2, "the gain game"): attenuation at w0, paid in phi_d."""
    wl = _positive("lag_frequency", spec.lag_frequency, "the lag corner in rad/s")
    if wl >= nyquist:
        raise DesignError(
            f"lag frequency {wl:.1f} rad/s is at or beyond the Nyquist frequency "
            f"{nyquist:.1f} rad/s of notch.sample_time {t}"
        )
    return _Shape(
        zeros=(),
        poles=(complex(-wl, 0.0),),
        gain=wl,
        prewarp=wl if spec.prewarp == "notch" else None,
        departure_angle_deg=phi0 - math.degrees(math.atan(w0 / wl)),
        lag_frequency=wl,
    )


def _departure_warning(phi: float) -> tuple[str, ...]:
    """Under 90 deg the resonant poles leave for the right half plane as the speed loop closes."""
    if phi >= 90.0:
        return ()
    return (
        f"notch departure angle {phi:.0f} deg is under 90 deg: the resonant poles head for the "
        "right half plane as the inner speed loop closes (thesis 4.1.3)",
    )


def design_notch(drive: Drive) -> NotchDesign:
    """Build the ``[notch]`` filter of ``drive`` and its departure-angle report.

    Parameters
    ----------
    drive : Drive
        The validated drive; ``drive.notch`` says notch or lag and its numbers.

    Returns
    -------
    NotchDesign
        The filter and how it moves the resonance's departure angle.

    Raises
    ------
    InputError
        When the notch's numbers are out of range (the config reader refuses them first).
    """
    spec = drive.notch
    t = _positive("sample_time", spec.sample_time, "the notch's sample period in s")
    nyquist = math.pi / t
    w0 = drive.mechanics.resonance
    # eq. 4.12's Td is the plant's time lag without sample-data effects (thesis 3.1.3)
    tr = plant_regulator(drive)
    phi0 = departure_angle(w0, tr.bandwidth, tr.delay, order=tr.order, damping=tr.damping)
    if spec.prewarp not in ("notch", "none"):
        raise InputError(f"notch.prewarp must be 'notch' or 'none', got {spec.prewarp!r}")
    if spec.kind == "notch":
        shape = _notch(spec, w0, phi0, t, nyquist)
    elif spec.kind == "lag":
        shape = _lag(spec, w0, phi0, t, nyquist)
    else:
        raise InputError(f"notch.kind must be 'notch' or 'lag', got {spec.kind!r}")
    io = FilterIO(
        role="notch",
        sample_time=t,
        input_full_scale=spec.input_full_scale,
        output_full_scale=spec.output_full_scale,
        output_clamp=spec.output_clamp,
        prewarp=shape.prewarp,
    )
    filt = ContinuousFilter(zeros=shape.zeros, poles=shape.poles, gain=shape.gain, io=io)
    phase = math.degrees(cmath.phase(complex(filt.frequency_response(np.array([w0]))[0])))
    return NotchDesign(
        filter=filt,
        kind=spec.kind,
        preset=spec.preset,
        frequency_rad_s=shape.frequency,
        numerator_damping=shape.numerator_damping,
        denominator_damping=shape.denominator_damping,
        lag_frequency_rad_s=shape.lag_frequency,
        depth_db=shape.depth_db,
        departure_angle_deg=shape.departure_angle_deg,
        departure_angle_unfiltered_deg=phi0,
        phase_at_resonance_deg=phase,
        warnings=shape.warnings + _departure_warning(shape.departure_angle_deg),
    )
