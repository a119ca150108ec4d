"""The hand-over between continuous design and implementation.

:mod:`recgen.design` produces one :class:`ContinuousFilter` per filter (REC,
notch); :mod:`recgen.discrete` and :mod:`recgen.fixedpoint` turn it into
second-order sections and number formats. Kept in zpk form (rad/s) on
purpose: never through high-order polynomials.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ContinuousFilter"]


@dataclass(frozen=True)
class ContinuousFilter:
    """A designed SISO filter ``H(s) = gain * prod(s - z) / prod(s - p)``.

    ``role`` is "rec" or "notch" (it names the C prefix ``<drive>_<role>``).
    ``prewarp`` is the bilinear prewarp frequency in rad/s, or None for the
    plain transform. Full scales and the clamp are per unit.
    """

    role: str
    zeros: tuple[complex, ...]
    poles: tuple[complex, ...]
    gain: float
    sample_time: float
    prewarp: float | None
    input_full_scale: float
    output_full_scale: float
    output_clamp: float | None = None

    @property
    def order(self) -> int:
        return len(self.poles)

    def frequency_response(self, w: np.ndarray) -> np.ndarray:
        """H(jw) evaluated in zpk form (no polynomial expansion)."""
        s = 1j * np.asarray(w, dtype=float)
        h = np.full(s.shape, self.gain, dtype=complex)
        for z in self.zeros:
            h *= s - z
        for p in self.poles:
            h /= s - p
        return h

    @property
    def dc_gain(self) -> float:
        return float(self.frequency_response(np.array([0.0]))[0].real)
