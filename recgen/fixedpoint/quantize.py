"""Coefficient quantisation checks: quantised poles, zeros and damping beside the designed ones.

Rule enforced by :func:`check_quantised` (and so by
:func:`~recgen.fixedpoint.realise.implement`): every quantised pole must lie
inside the unit circle, and quantisation may use up at most half of the
designed distance to it, ``1 - |p_q| >= (1 - |p_d|) / 2``. Otherwise the
design cannot be realised in that number format: :class:`DesignError` (exit 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from recgen.core.errors import DesignError
from recgen.fixedpoint.formats import Implementation

__all__ = [
    "RootRow",
    "QuantisationReport",
    "quantisation_report",
    "check_quantised",
    "pole_margins_ok",
]

#: Share of the designed distance to the unit circle that quantisation may use.
MARGIN_SHARE = 0.5


@dataclass(frozen=True)
class RootRow:
    """One pole or zero: designed and quantised location, radius, damping, frequency."""

    section: int
    kind: str  # "pole" or "zero"
    designed: complex
    quantised: complex
    designed_radius: float
    quantised_radius: float
    designed_damping: float
    quantised_damping: float
    designed_frequency: float  # rad/s (continuous equivalent, log(z)/T)
    quantised_frequency: float


@dataclass(frozen=True)
class QuantisationReport:
    """Pole/zero rows, the worst radius and whether the margin rule holds."""

    variant: str
    rows: tuple[RootRow, ...]
    max_pole_radius: float
    min_margin_ratio: float  # min over poles of (1-|p_q|) / (1-|p_d|)
    ok: bool
    #: Sections whose integer init_steady state is an exact fixed point (a1 + a2 < 0).
    steady_exact: tuple[bool, ...]


def _roots(poly: tuple[float, ...]) -> np.ndarray:
    """Roots of ``1 + c1 z^-1 + c2 z^-2`` (or first order when c2 == 0)."""
    c = [float(v) for v in poly]
    if c[2] == 0.0:
        return np.roots(c[:2]) if c[1] != 0.0 or c[0] != 0.0 else np.array([])
    return np.roots(c)


def _damping(z: complex, t: float) -> tuple[float, float]:
    """(damping ratio, natural frequency rad/s) of the s-plane equivalent log(z)/T."""
    if z == 0:
        return 1.0, math.inf
    s = complex(np.log(complex(z))) / t
    wn = abs(s)
    return (-s.real / wn if wn > 0 else 1.0), wn


def _match(designed: np.ndarray, quantised: np.ndarray) -> list[tuple[complex, complex]]:
    """Pair each designed root with its nearest quantised one (greedy, deterministic)."""
    left = list(quantised)
    pairs = []
    for d in sorted(designed, key=lambda v: (v.real, v.imag)):
        j = int(np.argmin([abs(d - q) for q in left]))
        pairs.append((complex(d), complex(left.pop(j))))
    return pairs


def quantisation_report(impl: Implementation, df: object | None = None) -> QuantisationReport:
    """Designed vs quantised poles and zeros per section (``df`` unused beyond its sample time)."""
    t = impl.sample_time if df is None else float(getattr(df, "sample_time", impl.sample_time))
    rows = []
    ratios = []
    radius = 0.0
    ok = True
    steady = []
    for i, sec in enumerate(impl.sections):
        da = (1.0, *sec.design_a)
        qa = (1.0, *sec.real_a())
        db = tuple(v / sec.design_b[0] for v in sec.design_b) if sec.design_b[0] else sec.design_b
        qb0 = sec.real_b()[0]
        qb = tuple(v / qb0 for v in sec.real_b()) if qb0 else sec.real_b()
        for kind, dpoly, qpoly in (("pole", da, qa), ("zero", db, qb)):
            for d, q in _match(_roots(dpoly), _roots(qpoly)):
                dz, dw = _damping(d, t)
                qz, qw = _damping(q, t)
                rows.append(RootRow(i, kind, d, q, abs(d), abs(q), dz, qz, dw, qw))
                if kind == "pole":
                    radius = max(radius, abs(q))
                    ratio = (1.0 - abs(q)) / (1.0 - abs(d)) if abs(d) < 1.0 else -math.inf
                    ratios.append(ratio)
                    if not (abs(q) < 1.0 and ratio >= MARGIN_SHARE):
                        ok = False
        steady.append(bool(impl.is_fixed and sum(sec.a) < 0))
    return QuantisationReport(
        impl.variant, tuple(rows), radius, min(ratios) if ratios else math.inf, ok, tuple(steady)
    )


def check_quantised(impl: Implementation) -> QuantisationReport:
    """Raise DesignError when a quantised pole leaves the unit circle or uses up its margin."""
    rep = quantisation_report(impl)
    if not rep.ok:
        bad = [
            r
            for r in rep.rows
            if r.kind == "pole"
            and not (
                r.quantised_radius < 1.0
                and (1.0 - r.quantised_radius) >= MARGIN_SHARE * (1.0 - r.designed_radius)
            )
        ]
        r = bad[0]
        raise DesignError(
            f"{impl.role} ({impl.variant}): section {r.section} pole {r.designed:.12g} "
            f"(radius {r.designed_radius:.12g}) quantises to radius {r.quantised_radius:.12g}: "
            "it would leave the unit circle or lose more than half its stability margin; "
            "add damping, lengthen the sample time or choose a wider variant (f64)"
        )
    if impl.is_fixed:
        for i, sec in enumerate(impl.sections):
            if 2**sec.q + sum(sec.a) <= 0:
                raise DesignError(f"{impl.role}: section {i} has A(1) <= 0 after quantisation")
    return rep


def pole_margins_ok(rows: np.ndarray, words: list[np.ndarray], shifts: list[int]) -> bool:
    """The margin rule of :func:`check_quantised` for candidate words (before an Implementation)."""
    for row, w, s in zip(rows, words, shifts, strict=True):
        scale = 2.0 ** (31 - s)
        rd = _roots((1.0, float(row[4]), float(row[5])))
        rq = _roots((1.0, float(w[3]) / scale, float(w[4]) / scale))
        d = float(np.max(np.abs(rd))) if rd.size else 0.0
        q = float(np.max(np.abs(rq))) if rq.size else 0.0
        if not (q < 1.0 and (1.0 - q) >= MARGIN_SHARE * (1.0 - d)):
            return False
        if scale + float(w[3]) + float(w[4]) <= 0:
            return False
    return True
