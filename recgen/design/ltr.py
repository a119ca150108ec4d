"""Loop transfer recovery indices (thesis 7.1.2): the ideal loop against the recovered one.

The ideal loop is the state-feedback loop ``Km (sI - A)^-1 B`` broken at the
plant input; the recovered loop is the same cut with the compensator in place,
``H(s) G(s)`` with ``H`` the filter from shaft torque to the (subtracted)
correction. Both are negative-feedback loop gains: the closed loop is stable
when the Nyquist plot of ``L`` encircles -1 as often as ``L`` has unstable
poles. Everything is evaluated from state-space matrices or zpk factors, never
through polynomials.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "LoopMargins",
    "RecoveryIndices",
    "ss_response",
    "jw",
    "Roots",
    "grid_margins",
    "recovery_error",
    "recovery_indices",
]


#: eigenvalues or roots: numpy gives a real array when every one is real, else complex
Roots = NDArray[np.inexact[Any]]


def ss_response(
    a: ArrayLike, b: ArrayLike, c: ArrayLike, d: ArrayLike, w: ArrayLike
) -> NDArray[np.complex128]:
    """SISO ``C (jwI - A)^-1 B + D`` on a frequency grid (rad/s), by linear solves."""
    a_ = np.atleast_2d(np.asarray(a, dtype=float))
    b_ = np.asarray(b, dtype=float).reshape(-1, 1)
    c_ = np.asarray(c, dtype=float).reshape(1, -1)
    d_ = float(np.asarray(d, dtype=float).reshape(-1)[0]) if np.size(d) else 0.0
    n = a_.shape[0]
    w_ = np.asarray(w, dtype=float)
    if n == 0:
        return np.full(w_.shape, d_, dtype=complex)
    # One batched solve over the grid: (jw I - A) x = b for every w.
    m = 1j * w_[:, None, None] * np.eye(n)[None, :, :] - a_[None, :, :]
    x = np.linalg.solve(m, np.broadcast_to(b_, (len(w_), n, 1)))
    out: NDArray[np.complex128] = (c_[None, :, :] @ x)[:, 0, 0] + d_
    return out


def jw(w: NDArray[np.float64]) -> NDArray[np.complex128]:
    """``s = jw`` on a grid of w (rad/s) as complex128 (numpy's stubs lose it in ``1j * w``)."""
    return w * np.complex128(1j)


@dataclass(frozen=True)
class LoopMargins:
    """Classical margins of a negative-feedback loop gain ``L`` on a grid.

    ``gain_margin_up``: smallest factor above 1 that brings a phase crossover
    to -1 (inf if none); ``gain_margin_down``: largest factor below 1 that
    does (0 if none); ``phase_margin_deg``: the smallest ``180 - |arg L|``
    over all gain crossovers (inf if ``|L|`` never crosses 1).
    """

    gain_margin_up: float
    gain_margin_down: float
    phase_margin_deg: float
    gain_crossovers_rad_s: tuple[float, ...]
    phase_crossovers_rad_s: tuple[float, ...]

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (inf kept as None)."""

        def fin(x: float) -> float | None:
            return None if not math.isfinite(x) else float(x)

        return {
            "gain_margin_up": fin(self.gain_margin_up),
            "gain_margin_down": self.gain_margin_down,
            "phase_margin_deg": fin(self.phase_margin_deg),
            "gain_crossovers_rad_s": list(self.gain_crossovers_rad_s),
            "phase_crossovers_rad_s": list(self.phase_crossovers_rad_s),
        }


def grid_margins(loop: NDArray[np.complex128], w: NDArray[np.float64]) -> LoopMargins:
    """Margins from a sampled frequency response, crossings interpolated in log w.

    For comparing two loops on one grid (LTR); the refined exact-delay margins
    of the vetting are :func:`recgen.design.delay_margins.loop_margins`.
    """
    loop = np.asarray(loop)
    w = np.asarray(w, dtype=float)
    mag = np.abs(loop)
    lw = np.log(w)
    up, down = math.inf, 0.0
    pms: list[float] = []
    gcs: list[float] = []
    pcs: list[float] = []
    for i in range(len(w) - 1):
        if abs(np.angle(loop[i + 1] / loop[i])) > math.pi / 2:
            continue  # the segment jumps across a pole on the jw axis: no crossing
        m0, m1 = math.log(mag[i]), math.log(mag[i + 1])
        if m0 * m1 < 0.0:
            t = m0 / (m0 - m1)
            li = loop[i] + t * (loop[i + 1] - loop[i])
            gcs.append(float(math.exp(lw[i] + t * (lw[i + 1] - lw[i]))))
            pms.append(180.0 - abs(math.degrees(np.angle(li))))
        y0, y1 = loop[i].imag, loop[i + 1].imag
        if y0 * y1 < 0.0:
            t = y0 / (y0 - y1)
            x = loop[i].real + t * (loop[i + 1].real - loop[i].real)
            if x < 0.0:
                pcs.append(float(math.exp(lw[i] + t * (lw[i + 1] - lw[i]))))
                factor = float(-1.0 / x)
                if factor > 1.0:
                    up = min(up, factor)
                else:
                    down = max(down, factor)
    return LoopMargins(
        gain_margin_up=up,
        gain_margin_down=down,
        phase_margin_deg=min(pms) if pms else math.inf,
        gain_crossovers_rad_s=tuple(gcs),
        phase_crossovers_rad_s=tuple(pcs),
    )


def recovery_error(
    ideal: NDArray[np.complex128], recovered: NDArray[np.complex128]
) -> NDArray[np.float64]:
    """``|L_ideal - L_recovered| / |1 + L_ideal|``: relative error of the return difference.

    Below 1 at every frequency, the recovered loop encircles -1 as the ideal
    one does (so it is stable when both loops have the same unstable poles).
    """
    err: NDArray[np.float64] = np.abs(ideal - recovered) / np.abs(1.0 + ideal)
    return err


@dataclass(frozen=True)
class RecoveryIndices:
    """Ideal against recovered loop: margins of both and the largest difference."""

    ideal: LoopMargins
    recovered: LoopMargins
    max_error: float  # max over w of recovery_error
    max_error_frequency_rad_s: float
    max_abs_difference: float  # max over w of |L_ideal - L_recovered|

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form."""
        return {
            "ideal": self.ideal.to_dict(),
            "recovered": self.recovered.to_dict(),
            "max_error": self.max_error,
            "max_error_frequency_rad_s": self.max_error_frequency_rad_s,
            "max_abs_difference": self.max_abs_difference,
        }


def recovery_indices(
    ideal: NDArray[np.complex128], recovered: NDArray[np.complex128], w: NDArray[np.float64]
) -> RecoveryIndices:
    """Compare two sampled loop gains on the same grid."""
    err = recovery_error(ideal, recovered)
    k = int(np.argmax(err))
    return RecoveryIndices(
        ideal=grid_margins(ideal, w),
        recovered=grid_margins(recovered, w),
        max_error=float(err[k]),
        max_error_frequency_rad_s=float(w[k]),
        max_abs_difference=float(np.max(np.abs(ideal - recovered))),
    )
