"""The hand-over between continuous design and implementation.

:mod:`recgen.design` produces one :class:`ContinuousFilter` per filter (REC,
notch); :mod:`recgen.discrete` and :mod:`recgen.fixedpoint` turn it into
second-order sections and number formats. Kept in zpk form (rad/s) on
purpose: never through high-order polynomials. Where a state space is needed
(loop closure, H2 norms), :meth:`ContinuousFilter.state_space` realises it as
a cascade of real sections of at most second order.

The filter's contract with the drive (role, sample time, full scales, clamp,
prewarp) is one :class:`FilterIO`, made with the design and carried by
reference through every later form; :class:`CarriesIO` gives each of them
the read-only ``x.sample_time`` etc. of it.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "CarriesIO",
    "ContinuousFilter",
    "DiscreteZpk",
    "FilterIO",
    "StateSpace",
    "ZpkFilter",
    "real_groups",
    "zpk_product",
]

#: Relative size of an imaginary part under which a root counts as real.
REAL_TOL = 1e-9
#: Largest relative distance between a complex root and its conjugate partner.
CONJUGATE_TOL = 1e-6


@dataclass(frozen=True)
class FilterIO:
    """One filter's contract with the drive, made once with the design, shared by every stage.

    ``role`` is "rec" or "notch" (it names the C prefix ``<drive>_<role>``);
    ``sample_time`` in s; full scales and the output clamp (None: none) per
    unit; ``prewarp`` the bilinear prewarp frequency in rad/s (None: the plain
    transform). The discrete filter, the sections, every Implementation, the
    manifest entry and verify's reference carry this value, not copies of it.
    """

    role: str
    sample_time: float
    input_full_scale: float
    output_full_scale: float
    output_clamp: float | None = None
    prewarp: float | None = None

    def __post_init__(self) -> None:
        """Numbers as floats, so every stage (and the manifest) sees the same values."""
        for name in ("sample_time", "input_full_scale", "output_full_scale"):
            object.__setattr__(self, name, float(getattr(self, name)))
        for name in ("output_clamp", "prewarp"):
            value = getattr(self, name)
            object.__setattr__(self, name, None if value is None else float(value))

    @property
    def nyquist(self) -> float:
        """pi / T in rad/s."""
        return math.pi / self.sample_time


class CarriesIO:
    """Read-only views of the :class:`FilterIO` ``io`` of a record that carries one."""

    io: FilterIO

    @property
    def role(self) -> str:
        return self.io.role

    @property
    def sample_time(self) -> float:
        return self.io.sample_time

    @property
    def input_full_scale(self) -> float:
        return self.io.input_full_scale

    @property
    def output_full_scale(self) -> float:
        return self.io.output_full_scale

    @property
    def output_clamp(self) -> float | None:
        return self.io.output_clamp

    @property
    def prewarp(self) -> float | None:
        return self.io.prewarp


class StateSpace(NamedTuple):
    """``x' = a x + b u``, ``y = c x + d u`` of a SISO system: (n, n), (n, 1), (1, n), (1, 1)."""

    a: NDArray[np.float64]
    b: NDArray[np.float64]
    c: NDArray[np.float64]
    d: NDArray[np.float64]


def real_groups(roots: Iterable[complex]) -> list[list[complex]]:
    """Roots of a real polynomial as conjugate pairs, then real ones two by two (ascending).

    Raises ValueError when a complex root has no conjugate partner (the
    polynomial would not be real).
    """
    upper: list[complex] = []
    lower: list[complex] = []
    reals: list[float] = []
    for r in (complex(x) for x in roots):
        tol = REAL_TOL * max(1.0, abs(r))
        if abs(r.imag) <= tol:
            reals.append(r.real)
        elif r.imag > 0.0:
            upper.append(r)
        else:
            lower.append(r)
    groups: list[list[complex]] = []
    for r in upper:
        j = int(np.argmin([abs(x - r.conjugate()) for x in lower])) if lower else -1
        if j < 0 or abs(lower[j] - r.conjugate()) > CONJUGATE_TOL * max(1.0, abs(r)):
            raise ValueError(f"root {r} has no conjugate partner: not a real filter")
        lower.pop(j)
        groups.append([r, r.conjugate()])
    if lower:
        raise ValueError(f"root {lower[0]} has no conjugate partner: not a real filter")
    reals.sort()
    groups += [[complex(x) for x in reals[i : i + 2]] for i in range(0, len(reals), 2)]
    return groups


def _section(
    zeros: list[complex], poles: list[complex]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float]:
    """Controllable form ``(a, b, c, d)`` of one monic real section of order one or two."""
    den = np.real(np.poly(poles))  # degree <= 2: harmless
    num = np.real(np.poly(zeros)) if zeros else np.array([1.0])
    num = np.concatenate([np.zeros(len(den) - len(num)), num])
    n = len(poles)
    a = np.zeros((n, n))
    a[0, :] = -den[1:]
    a[1:, :-1] = np.eye(n - 1)
    b = np.zeros(n)
    b[0] = 1.0
    return a, b, num[1:] - num[0] * den[1:], float(num[0])


@dataclass(frozen=True)
class DiscreteZpk:
    """A filter designed in discrete time: ``gain * prod(1 - z_i z^-1) / prod(1 - p_i z^-1)``.

    As many zeros as poles (zeros at the origin where the transfer has fewer);
    at the sample time of the :class:`ContinuousFilter` that carries it.
    """

    zeros: tuple[complex, ...]
    poles: tuple[complex, ...]
    gain: float


def zpk_product(
    gain: float,
    zeros: Iterable[complex],
    poles: Iterable[complex],
    shape: tuple[int, ...],
    factor: Callable[[complex], NDArray[np.complex128]],
) -> NDArray[np.complex128]:
    """``gain * prod factor(z) / prod factor(p)``, one root at a time: no polynomial is formed."""
    h = np.full(shape, gain, dtype=complex)
    for z in zeros:
        h *= factor(z)
    for p in poles:
        h /= factor(p)
    return h


@dataclass(frozen=True)
class ZpkFilter(CarriesIO, ABC):
    """A filter in zpk form with its :class:`FilterIO`: what the continuous and discrete share."""

    zeros: tuple[complex, ...]
    poles: tuple[complex, ...]
    gain: float
    io: FilterIO

    @property
    def order(self) -> int:
        """Number of poles (states of any realisation)."""
        return len(self.poles)

    @abstractmethod
    def frequency_response(self, w: NDArray[np.float64]) -> NDArray[np.complex128]:
        """The response at ``w`` rad/s (the subclass says in which plane)."""

    @property
    def dc_gain(self) -> float:
        """The static gain (real) the drive sees."""
        return float(self.frequency_response(np.array([0.0]))[0].real)


@dataclass(frozen=True)
class ContinuousFilter(ZpkFilter):
    """A designed SISO filter ``H(s) = gain * prod(s - z) / prod(s - p)``, at ``io``.

    ``designed_discrete``: set when the filter was designed in discrete time
    (``[rec] design = "discrete"``). The implementation then takes these
    z-plane roots directly (no bilinear transform), and this filter's own
    zpk is only their continuous view: the inverse plain bilinear transform,
    so that the bilinear transform of the view is the discrete design again.
    """

    designed_discrete: DiscreteZpk | None = None

    def frequency_response(self, w: NDArray[np.float64]) -> NDArray[np.complex128]:
        """H(jw) evaluated in zpk form (no polynomial expansion)."""
        s = 1j * np.asarray(w, dtype=float)
        return zpk_product(self.gain, self.zeros, self.poles, s.shape, lambda r: s - r)

    def state_space(self) -> StateSpace:
        """Real realisation as a cascade of sections of at most second order.

        Conjugate pole pairs stay together; zeros go first to the two-pole
        sections (complex pairs before real ones), so no polynomial above
        degree two is formed; the gain scales the output. Raises ValueError
        for an improper filter or one with unpaired complex roots.
        """
        if len(self.zeros) > len(self.poles):
            raise ValueError(f"{self.role}: improper filter (more zeros than poles)")
        pole_groups = sorted(real_groups(self.poles), key=len, reverse=True)
        zero_groups = sorted(real_groups(self.zeros), key=len, reverse=True)
        assigned: list[list[complex]] = [[] for _ in pole_groups]
        for zg in zero_groups:
            # first fit always succeeds: at most one one-pole section, zeros <= poles
            i = next(i for i, pg in enumerate(pole_groups) if len(assigned[i]) + len(zg) <= len(pg))
            assigned[i].extend(zg)
        n = self.order
        a = np.zeros((n, n))
        b = np.zeros(n)
        # cascade x_k' = a_k x_k + b_k u_k, y_k = c_k x_k + d_k u_k, u_{k+1} = y_k: the
        # chain's output so far is c_out x + d_out u
        c_out = np.zeros(n)
        d_out = 1.0
        row = 0
        for pg, zg in zip(pole_groups, assigned, strict=True):
            ak, bk, ck, dk = _section(zg, pg)
            sl = slice(row, row + len(pg))
            a[sl, :] += np.outer(bk, c_out)
            a[sl, sl] += ak
            b[sl] = bk * d_out
            c_out = dk * c_out
            c_out[sl] += ck
            d_out *= dk
            row += len(pg)
        return StateSpace(
            a=a,
            b=b.reshape(n, 1),
            c=(self.gain * c_out).reshape(1, n),
            d=np.array([[self.gain * d_out]]),
        )
