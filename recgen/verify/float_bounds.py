"""Derived error bounds of the float (f64, f32) filters: unit roundoff times the filter's gains.

A float variant has no LSB. What it has is the unit roundoff ``u`` of its
type (``2**-53`` for f64, ``2**-24`` for f32): every ``+``, ``-`` and ``*``
of the C (IEEE 754, round to nearest, no fused multiply-add) returns the
exact result times ``(1 + d)``, ``|d| <= u``. Each such rounding is an error
source inside the filter; its effect at the output is the error filtered by
the impulse response from that point to the output. Summing
``max|error| * ||g||_1`` over the sources bounds the output error against
the **exact linear response of the stored coefficients** (what the float
words say, evaluated without rounding). The bounds here are first order in
``u``; the neglected terms are ``u`` times smaller (below ``1e-7`` of the
bound for f32) and underflow adds at most ``2**-1074`` (``2**-149``) per
operation, so neither can matter.

DF2T section ``i`` (``b``, ``a`` its stored words, ``X``/``Y`` bounds on its
input/output magnitude) rounds nine times per sample: ``b0 x`` and the sum
``y`` enter ``y`` directly; ``b1 x``, ``a1 y``, their difference and the sum
with ``s2`` enter ``s1`` (so ``y`` one sample later); ``b2 x``, ``a2 y`` and
their difference enter ``s2`` (two samples later). All of them reach the
output through the same path ``G_i = (1 / A_i(z)) * H_{i+1}(z) ... H_n(z) * g``,
and the nine values are at most ``2 X sum|b| + 2 Y (1 + sum|a|)`` in sum, so

    R = u * [ sum_i (2 X_i sum|b_i| + 2 Y_i (1 + |a1_i| + |a2_i|)) ||G_i||_1 + |g| Y_n ]

(the last term the output-stage product, absent when ``g == 1``). ``X_i``,
``Y_i`` come from the input bound and the impulse responses from the input to
each section's input and output: ``||h||_1 x_max`` for any input bounded by
``x_max``, ``max|h| x0`` for an impulse ``x0``.

``init_steady(x)`` sets each section's state from its stored DC gain ``d_i``
(the C computes ``y_i = d_i y_{i-1}``, ``s2 = b2 v - a2 y``, ``s1 = (b1 v - a1
y) + s2``). Against the exact steady state of the stored words (``D_i =
B_i / A_i``, ``B = b0 + b1 + b2``, ``A = 1 + a1 + a2``, evaluated exactly) the
computed DC gain is off by at most ``Delta_i = u_64 (2 sum|b| / |A| + |D_i|
(2 (1 + sum|a|) / |A| + 1)) (+ u |D_i|`` for f32, rounded from float64),
the chain of products ``y_i`` by ``E_i``, and the two state words by
``sigma2 <= |b2| E_{i-1} + |a2| E_i + 2u (|b2| |v| + |a2| |y|)`` and
``sigma1 <= |b1| E_{i-1} + |a1| E_i + sigma2 + u (3 (|b1| |v| + |a1| |y|) +
|s2|)``. A state offset enters the output like an error at ``y_i`` (``s1`` at
once, ``s2`` one sample later), so every output after ``init_steady`` is within

    B_dc = R + sum_i (sigma1_i + sigma2_i) ||G_i||_1

of ``x * D_1 ... D_n * g``, and moves by at most ``2 B_dc``.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from typing import TYPE_CHECKING

import numpy as np
from scipy import signal

from recgen.core.formats import OWN_FORMATS
from recgen.verify.checks import settle_samples

if TYPE_CHECKING:
    from recgen.fixedpoint.formats import Implementation

__all__ = ["UNIT_ROUNDOFF", "FloatErrorModel", "DC_FORMULA", "TAIL_FORMULA"]

#: Unit roundoff of each float variant (round to nearest), from the format registry.
UNIT_ROUNDOFF = {f.name: f.unit_roundoff for f in OWN_FORMATS if f.arithmetic == "df2t"}

DC_FORMULA = "B_dc = R + sum_i (sigma1_i + sigma2_i) ||G_i||_1 (about x D_1..D_n g, exact)"
TAIL_FORMULA = "bound = max|h_tail| + R(u) + R(2^-53), X_i, Y_i = max|h| x0 (impulse x0)"


@dataclass(frozen=True)
class _Section:
    b: tuple[float, float, float]
    a: tuple[float, float]
    dc_gain: float


class FloatErrorModel:
    """Impulse responses and rounding bounds of one float Implementation (per unit in and out).

    Parameters
    ----------
    impl
        A float :class:`~recgen.fixedpoint.Implementation` (``f64`` or ``f32``).
    """

    def __init__(self, impl: Implementation) -> None:
        self.variant = impl.variant
        self.u = UNIT_ROUNDOFF[impl.variant]
        self.g = float(impl.output_gain)
        self.sections = [
            _Section(
                (float(s.b[0]), float(s.b[1]), float(s.b[2])),
                (float(s.a[0]), float(s.a[1])),
                float(s.dc_gain),
            )
            for s in impl.sections
        ]
        radius = max((_radius(s.a) for s in self.sections), default=0.0)

        n = settle_samples(radius, 1e-17) * (len(self.sections) + 1)
        delta = np.zeros(max(n, 8))
        delta[0] = 1.0
        # h_in[i]: filter input -> section i input; h_out[i]: -> section i output.
        self.h_in, self.h_out = [], []
        v = delta
        for s in self.sections:
            self.h_in.append(v)
            v = signal.lfilter(s.b, [1.0, *s.a], v)
            self.h_out.append(v)
        self.h = v * self.g  # the whole filter
        # G_i: from a rounding inside section i to the output.
        self.g_l1 = []
        for i, s in enumerate(self.sections):
            gi = signal.lfilter([1.0], [1.0, *s.a], delta)
            for later in self.sections[i + 1 :]:
                gi = signal.lfilter(later.b, [1.0, *later.a], gi)
            self.g_l1.append(float(np.sum(np.abs(gi))) * abs(self.g))

    # -- rounding during steps ------------------------------------------------
    def rounding(self, x_in: list[float], y_out: list[float], u: float | None = None) -> float:
        """``R`` for section input/output magnitude bounds ``x_in``, ``y_out`` (pu)."""
        u = self.u if u is None else u
        total = 0.0
        for s, xi, yi, gl in zip(self.sections, x_in, y_out, self.g_l1, strict=True):
            sb = sum(abs(c) for c in s.b)
            sa = 1.0 + sum(abs(c) for c in s.a)
            total += (2.0 * xi * sb + 2.0 * yi * sa) * gl
        if self.g != 1.0 and y_out:
            total += abs(self.g) * y_out[-1]
        return u * total

    def rounding_bounded_input(self, x_max: float) -> float:
        """``R`` for any input with ``|x| <= x_max`` (``X_i = ||h_in_i||_1 x_max``)."""
        return self.rounding(
            [float(np.sum(np.abs(h))) * x_max for h in self.h_in],
            [float(np.sum(np.abs(h))) * x_max for h in self.h_out],
        )

    def rounding_impulse(self, x0: float, u: float | None = None) -> float:
        """``R`` for a single impulse of height ``x0`` (``X_i = max|h_in_i| |x0|``)."""
        return self.rounding(
            [float(np.max(np.abs(h))) * abs(x0) for h in self.h_in],
            [float(np.max(np.abs(h))) * abs(x0) for h in self.h_out],
            u,
        )

    def impulse_tail(self, x0: float, start: int, stop: int) -> float:
        """max |exact linear response| (pu) to an impulse ``x0`` over samples ``start..stop-1``."""
        tail = self.h[start:stop]
        return float(np.max(np.abs(tail))) * abs(x0) if tail.size else 0.0

    def limit_cycle_bound(self, x0: float, start: int, stop: int) -> float:
        """Bound on |output| from ``start`` on after an impulse ``x0`` (pu): the linear tail,
        the variant's rounding and the float64 rounding of the tail's own computation."""
        return (
            self.impulse_tail(x0, start, stop)
            + self.rounding_impulse(x0)
            + self.rounding_impulse(x0, UNIT_ROUNDOFF["f64"])
        )

    # -- init_steady -----------------------------------------------------------
    def exact_dc(self) -> list[Fraction]:
        """``D_i = (b0 + b1 + b2) / (1 + a1 + a2)`` of the stored words, exactly."""
        out = []
        for s in self.sections:
            den = 1 + Fraction(s.a[0]) + Fraction(s.a[1])
            out.append(sum(map(Fraction, s.b), Fraction(0)) / den)
        return out

    def steady(self, x: float) -> tuple[float, float]:
        """(exact steady output ``x D_1 .. D_n g``, ``B_dc``) for ``init_steady(x)`` (pu)."""
        u, u64 = self.u, UNIT_ROUNDOFF["f64"]
        dcs = self.exact_dc()
        exact = Fraction(x)
        err = 0.0  # E_{i-1}: |computed - exact| of the section input
        sigma_terms = 0.0
        for s, d, gl in zip(self.sections, dcs, self.g_l1, strict=True):
            den = abs(1.0 + s.a[0] + s.a[1])
            dabs = abs(float(d))
            sb = sum(abs(c) for c in s.b)
            sa = 1.0 + sum(abs(c) for c in s.a)
            delta = u64 * (2.0 * sb / den + dabs * (2.0 * sa / den + 1.0))
            if self.variant != "f64":
                delta += u * dabs
            v = abs(float(exact)) + err  # |computed input|
            y_exact = exact * d
            err_y = delta * v + dabs * err + u * (dabs + delta) * v
            y = abs(float(y_exact)) + err_y
            b1, b2 = abs(s.b[1]), abs(s.b[2])
            a1, a2 = abs(s.a[0]), abs(s.a[1])
            s2 = b2 * v + a2 * y
            sigma2 = b2 * err + a2 * err_y + 2.0 * u * s2
            sigma1 = b1 * err + a1 * err_y + sigma2 + u * (3.0 * (b1 * v + a1 * y) + s2)
            sigma_terms += (sigma1 + sigma2) * gl
            exact, err = y_exact, err_y
        out = float(exact * Fraction(self.g))
        return out, self.rounding_bounded_input(abs(x)) + sigma_terms


def _radius(a: tuple[float, float]) -> float:
    """Largest |root| of ``1 + a1 z^-1 + a2 z^-2``."""
    if a[1] == 0.0:
        return abs(a[0])
    return float(np.max(np.abs(np.roots([1.0, a[0], a[1]]))))
