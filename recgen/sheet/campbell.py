"""Campbell table: run speeds at which drive ripple harmonics meet a resonance.

A converter-fed motor puts torque ripple at multiples ``h`` of its electrical
(operating) frequency. At a run speed of ``n`` pu the electrical frequency is
``f_e = n * pole_pairs * base_speed_rpm / 60`` Hz, so harmonic ``h`` lands on
a resonance ``f_res`` at ``n = f_res / (h * f_e_base)`` (thesis 11.3, table
11-3). A field engineer uses the table to know at which mill speeds to expect
chatter with each loop setting, and to check it on a run-up.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

from recgen.core.errors import InputError

__all__ = [
    "HARMONICS",
    "CampbellRow",
    "CampbellLine",
    "electrical_base_hz",
    "meeting_speed_pu",
    "campbell_line",
    "campbell_table",
]

#: Ripple harmonics of the electrical frequency that drives produce (thesis 11.3).
HARMONICS = (1, 2, 6, 12, 24)


@dataclass(frozen=True)
class CampbellRow:
    """Where harmonic ``h`` meets one resonance: speed in pu and rpm."""

    harmonic: int
    electrical_hz: float  # operating (electrical) frequency at that speed, Hz
    speed_pu: float
    speed_rpm: float  # motor speed, rpm


@dataclass(frozen=True)
class CampbellLine:
    """One resonance (open loop, or a loop's closed-loop pair) and its meeting speeds."""

    label: str
    resonance_hz: float
    damping: float | None
    rows: tuple[CampbellRow, ...]


def electrical_base_hz(pole_pairs: int, speed_base: float) -> float:
    """Electrical frequency at 1 pu speed (Hz) from pole pairs and base speed (rad/s)."""
    if pole_pairs is None or speed_base is None:
        raise InputError(
            "drive.pole_pairs and drive.speed_base are needed for the Campbell table: "
            "add them to the [drive] section"
        )
    if not (isinstance(pole_pairs, int) and pole_pairs > 0):
        raise InputError(f"drive.pole_pairs must be a positive integer, got {pole_pairs!r}")
    if not (math.isfinite(speed_base) and speed_base > 0):
        raise InputError(f"drive.speed_base must be a positive speed, got {speed_base!r}")
    base_rpm = speed_base * 60.0 / (2.0 * math.pi)
    return pole_pairs * base_rpm / 60.0


def meeting_speed_pu(resonance_hz: float, harmonic: int, base_hz: float) -> float:
    """Run speed (pu) at which ``harmonic`` x electrical frequency equals ``resonance_hz``."""
    return resonance_hz / (harmonic * base_hz)


def campbell_line(
    label: str,
    resonance_rad_s: float,
    pole_pairs: int,
    speed_base: float,
    damping: float | None = None,
    harmonics: Iterable[int] = HARMONICS,
) -> CampbellLine:
    """Meeting speeds of every harmonic with one resonance given in rad/s."""
    base_hz = electrical_base_hz(pole_pairs, speed_base)
    base_rpm = speed_base * 60.0 / (2.0 * math.pi)
    f_res = resonance_rad_s / (2.0 * math.pi)
    rows = []
    for h in harmonics:
        n = meeting_speed_pu(f_res, h, base_hz)
        rows.append(CampbellRow(h, f_res / h, n, n * base_rpm))
    return CampbellLine(label, f_res, damping, tuple(rows))


def campbell_table(
    resonances: Iterable[tuple[str, float, float | None]],
    pole_pairs: int,
    speed_base: float,
    harmonics: Iterable[int] = HARMONICS,
) -> tuple[CampbellLine, ...]:
    """One :class:`CampbellLine` per ``(label, resonance rad/s, damping or None)``."""
    hs = tuple(harmonics)
    return tuple(
        campbell_line(label, w, pole_pairs, speed_base, damping, hs)
        for label, w, damping in resonances
    )
