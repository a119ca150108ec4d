"""Second-order sections: pairing, ordering and scaling for fixed point.

Rules (see docs/arithmetic.md):

* **Pairing** follows scipy's ``zpk2sos(pairing="keep_odd")``: take the pole
  closest to the unit circle, give it the nearest zeros (a conjugate pair or
  two real zeros), repeat; an odd order leaves one first-order section
  (stored as a degenerate biquad, ``b2 = a2 = 0``). Pairing each high-Q pole
  pair with its nearest zeros keeps every section's peak gain low.
* **Ordering**: ascending pole radius, so the section closest to the unit
  circle (highest Q) is last ("up" ordering). Its resonant gain then never
  feeds another section, which minimises the peak of the internal nodes under
  L1/L-inf scaling, and its large round-off noise is not amplified by a later
  resonance. For the filters here (notch: one section; REC: one pair and one
  or two real poles) the rule is also what one would choose by hand.
* **Scaling**: the cascade works in normalised units, input ``x / IFS`` and
  output ``y / OFS`` (full scales in pu). Every section gets a gain so that
  the chosen norm of the transfer function from the input to its output
  equals ``target`` (default ``1 - 2**-8``): with the L1 norm of the impulse
  response this guarantees ``|node| <= target`` for any input within full
  scale (the no-overflow proof of :mod:`recgen.fixedpoint.bounds`); L-inf
  (peak frequency response: no overflow for sines) and L2 (white noise) are
  options without that guarantee. The rest of the overall gain
  ``k IFS / OFS`` is a memoryless output stage; only there may the signal
  exceed full scale, and it then saturates like the D/A it feeds, without
  disturbing any recursion.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import signal

from recgen.core.errors import DesignError, InputError
from recgen.core.filters import CarriesIO, FilterIO
from recgen.discrete.bilinear import DiscreteFilter

__all__ = [
    "NORMS",
    "DEFAULT_TARGET",
    "Section",
    "SosCascade",
    "to_sos",
    "norm_of",
    "impulse_response",
    "impulse_length",
]

NORMS = ("l1", "linf", "l2")
#: Norm of every internal node after scaling: one 256th below full scale.
DEFAULT_TARGET = 1.0 - 2.0**-8


@dataclass(frozen=True)
class Section:
    """One unit section ``(1 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2)`` (b0 = 1)."""

    b: tuple[float, float, float]
    a: tuple[float, float]
    zeros: tuple[complex, ...]
    poles: tuple[complex, ...]

    @property
    def order(self) -> int:
        return len(self.poles)

    @property
    def pole_radius(self) -> float:
        return max(abs(p) for p in self.poles)

    def row(self, gain: float = 1.0) -> NDArray[np.float64]:
        """scipy sos row ``[b0 b1 b2 1 a1 a2]`` with the numerator times ``gain``."""
        return np.array([gain * self.b[0], gain * self.b[1], gain * self.b[2], 1.0, *self.a])


@dataclass(frozen=True)
class SosCascade(CarriesIO):
    """Sections in execution order, each scaled, plus the output gain.

    ``cumulative[i]`` is the product of the numerator gains of sections
    0..i: the chosen norm from the (normalised) input to section i's output
    equals ``target``. The remaining gain ``k IFS / OFS / cumulative[-1]`` is
    a separate memoryless output stage (:meth:`output_gain`), so saturation at
    the output never feeds back into a recursion. Full scales only change
    that output gain, never the internal scaling. ``io`` is the discrete
    filter's own :class:`~recgen.core.filters.FilterIO`.
    """

    sections: tuple[Section, ...]
    cumulative: tuple[float, ...]  # len N
    gain: float  # overall pu gain k of H(z)
    io: FilterIO
    norm: str
    target: float

    def rows(self) -> NDArray[np.float64]:
        """(N, 6) scaled sections: normalised input (x / IFS) to last section's output."""
        prev = 1.0
        out = []
        for sec, c in zip(self.sections, self.cumulative, strict=True):
            out.append(sec.row(c / prev))
            prev = c
        return np.array(out)

    def output_gain(
        self, input_full_scale: float | None = None, output_full_scale: float | None = None
    ) -> float:
        """Gain of the output stage: last section's output -> y / OFS."""
        ifs = self.input_full_scale if input_full_scale is None else input_full_scale
        ofs = self.output_full_scale if output_full_scale is None else output_full_scale
        return self.gain * ifs / ofs / self.cumulative[-1]

    def sos(self) -> NDArray[np.float64]:
        """(N, 6) scipy sos of the whole filter in normalised units (x/IFS -> y/OFS)."""
        r = self.rows()
        r[-1, :3] *= self.output_gain()
        return r

    def pu_sos(self) -> NDArray[np.float64]:
        """(N, 6) scipy sos of the whole filter, pu in -> pu out."""
        r = self.rows()
        r[-1, :3] *= self.output_gain(1.0, 1.0)
        return r

    def frequency_response(self, w: NDArray[np.float64]) -> NDArray[np.complex128]:
        """Per-unit H(e^{jwT}) of the cascade (w in rad/s)."""
        _, h = signal.sosfreqz(self.pu_sos(), worN=np.asarray(w, float) * self.sample_time)
        return np.asarray(h, dtype=complex)


def impulse_length(radius: float, floor: float = 1e-18) -> int:
    """Samples after which an impulse response with pole radius ``radius`` is below ``floor``."""
    if radius <= 0.0:
        return 64
    if radius >= 1.0:
        raise DesignError(f"pole radius {radius:.12g} is not inside the unit circle")
    n = int(np.ceil(np.log(floor) / np.log(radius))) + 64
    return int(min(max(n, 64), 2**22))


def impulse_response(sos: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """First ``n`` samples of the impulse response of ``sos`` (float64)."""
    x = np.zeros(n)
    x[0] = 1.0
    return np.asarray(signal.sosfilt(sos, x), dtype=float)


def norm_of(sos: NDArray[np.float64], norm: str) -> float:
    """L1 (sum of |h|), L2 (sqrt of sum h^2) or L-inf (peak |H|) of ``sos``.

    Parameters
    ----------
    sos : ndarray, shape (n, 6)
        Second-order sections ``[b0, b1, b2, 1, a1, a2]``.
    norm : str
        ``"l1"``, ``"l2"`` or ``"linf"``.

    Returns
    -------
    float
        The norm of the cascade's impulse (L1, L2) or frequency (L-inf) response.
    """
    if norm == "linf":
        _, h = signal.sosfreqz(sos, worN=1 << 15)
        return float(np.max(np.abs(h)))
    radius = max(max(abs(r) for r in np.roots(row[3:])) if row[5] or row[4] else 0.0 for row in sos)
    h = impulse_response(sos, impulse_length(radius))
    if norm == "l1":
        return float(np.sum(np.abs(h)))
    if norm == "l2":
        return float(np.sqrt(np.sum(h * h)))
    raise InputError(f"norm = {norm!r}: expected one of {', '.join(NORMS)}")


def _section_from_row(row: NDArray[np.float64]) -> Section:
    """Unit section (b0 = 1) and its roots from a scipy sos row."""
    b = row[:3] / row[0]
    a = row[4:] / row[3]
    first = b[2] == 0.0 and a[1] == 0.0
    zb = np.roots(b[:2]) if first else np.roots(b)
    pa = np.roots([1.0, a[0]]) if first else np.roots([1.0, *a])
    return Section(
        (1.0, float(b[1]), float(b[2])),
        (float(a[0]), float(a[1])),
        _exact_real(zb),
        _exact_real(pa),
    )


def _exact_real(roots: Iterable[complex]) -> tuple[complex, ...]:
    """Roots as complex numbers, an imaginary part below 1e-14 made exactly zero."""
    return tuple(complex(x.real, 0.0) if abs(x.imag) < 1e-14 else complex(x) for x in roots)


def to_sos(df: DiscreteFilter, norm: str = "l1", target: float = DEFAULT_TARGET) -> SosCascade:
    """Pair, order and scale ``df`` into second-order sections (rules in the module doc).

    Parameters
    ----------
    df : DiscreteFilter
        The discrete filter.
    norm : str, optional
        Section scaling norm, one of :data:`NORMS` (``"l1"`` proves no overflow).
    target : float, optional
        Each section's norm is scaled to this (just below 1).

    Returns
    -------
    SosCascade
        The sections and the output gain left after them.
    """
    if norm not in NORMS:
        raise InputError(f"norm = {norm!r}: expected one of {', '.join(NORMS)}")
    if not 0.0 < target <= 1.0:
        raise InputError(f"scaling target = {target!r}: expected a value in (0, 1]")
    if df.order == 0:
        raise DesignError(f"{df.role}: a filter without poles has no sections")
    for p in df.poles:
        if abs(p) >= 1.0:
            raise DesignError(f"{df.role}: discrete pole {p:.6g} is not inside the unit circle")
    rows = signal.zpk2sos(np.array(df.zeros), np.array(df.poles), 1.0, pairing="keep_odd")
    sections = sorted((_section_from_row(r) for r in rows), key=lambda s: s.pole_radius)
    cumulative = []
    unit = np.empty((0, 6))
    for sec in sections:
        unit = np.vstack([unit, sec.row()])
        cumulative.append(target / norm_of(unit, norm))
    return SosCascade(
        sections=tuple(sections),
        cumulative=tuple(cumulative),
        gain=float(df.gain),
        io=df.io,
        norm=norm,
        target=float(target),
    )
