"""The numerical checks run on a compiled filter, each returning plain numbers.

Independent of how the filter was built: every check takes a function that
runs a fresh filter over a buffer (in per unit) or the raw arrays, so the same
code checks the generated C, a hand-written test filter, or a Python model.

- :func:`sine_fit_response`: frequency response by steady-state sine fits
  (least squares on sin, cos and an offset after the transient).
- :func:`fr_errors`: max dB and degree error against a reference response.
- :func:`measured_points`: those fits as JSON-ready dB / degree lists (and back,
  :func:`measured_response`).
- :func:`error_stats`: max and RMS error, in per unit and in LSB.
- :func:`limit_cycle`: zero-input residual after a full-scale impulse.
- :func:`rounding_bound_lsb`: the exact worst case of every rounding of a
  fixed-point implementation at the output (the limit-cycle bound).
- :func:`steady_output`: how constant the output stays after ``init_steady``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy import signal

if TYPE_CHECKING:
    from recgen.fixedpoint.formats import Implementation

__all__ = [
    "fr_frequencies",
    "settle_samples",
    "sine_fit",
    "sine_fit_response",
    "fr_errors",
    "FrErrors",
    "measured_points",
    "measured_response",
    "error_stats",
    "ErrorStats",
    "limit_cycle",
    "LimitCycle",
    "rounding_bound_lsb",
    "steady_bound_lsb",
    "coefficient_error_l1",
    "steady_output",
]


def fr_frequencies(
    sample_time: float, n: int = 60, f0: float = 0.5, top_ratio: float = 0.45
) -> np.ndarray:
    """``n`` log-spaced frequencies (Hz) from ``f0`` to ``top_ratio * fs``."""
    return np.geomspace(f0, top_ratio / sample_time, n)


def settle_samples(max_pole_radius: float, decay: float = 1e-12, cap: int = 200_000) -> int:
    """Samples for the slowest mode (radius ``r``) to decay by the factor ``decay``."""
    r = float(max_pole_radius)
    if r <= 0.0:
        return 1
    if r >= 1.0:
        return cap
    return int(min(cap, math.ceil(math.log(decay) / math.log(r)) + 1))


def sine_fit(y: np.ndarray, omega: float, start: int) -> complex:
    """Complex amplitude ``a + jb`` of ``y[n] ~ a sin(omega n) + b cos(omega n) + c``, n >= start.

    For an input ``sin(omega n)`` this is ``H(e^{j omega})`` (gain times input amplitude).
    """
    n = np.arange(start, y.size)
    basis = np.column_stack([np.sin(omega * n), np.cos(omega * n), np.ones(n.size)])
    coef, *_ = np.linalg.lstsq(basis, np.asarray(y[start:], dtype=float), rcond=None)
    return complex(coef[0], coef[1])


def sine_fit_response(
    run: Callable[[np.ndarray], np.ndarray],
    freqs_hz: np.ndarray,
    sample_time: float,
    amplitudes: np.ndarray,
    settle: int,
    min_window: int = 2048,
    periods: float = 4.0,
) -> np.ndarray:
    """Measured ``H(e^{jwT})`` of ``run`` (fresh filter per call, pu in/out) at ``freqs_hz``.

    Each tone ``A sin(w n T)`` runs for ``settle`` samples (discarded) plus a
    fit window of at least ``min_window`` samples and ``periods`` periods.
    """
    out = np.empty(len(freqs_hz), dtype=complex)
    for i, (f, amp) in enumerate(zip(freqs_hz, amplitudes, strict=True)):
        omega = 2.0 * math.pi * f * sample_time
        window = max(min_window, math.ceil(periods * 2.0 * math.pi / omega))
        n = np.arange(settle + window)
        y = run(amp * np.sin(omega * n))
        out[i] = sine_fit(y, omega, settle) / amp
    return out


@dataclass(frozen=True)
class FrErrors:
    """Frequency-response errors against a reference.

    ``max_db``/``max_deg`` cover the points where the reference gain is at
    least ``floor`` times its peak (a notch's null has no meaningful dB or
    phase); below it ``max_rel_complex`` bounds ``|H - H_ref| / max|H_ref|``.
    """

    max_db: float
    max_deg: float
    max_rel_complex: float
    points: int
    points_in_db: int
    floor: float
    worst_db_hz: float
    worst_deg_hz: float


def fr_errors(
    measured: np.ndarray, reference: np.ndarray, freqs_hz: np.ndarray, floor: float = 1e-3
) -> FrErrors:
    """Max |dB| and |deg| difference (above ``floor`` of peak) and relative complex error."""
    measured = np.asarray(measured, dtype=complex)
    reference = np.asarray(reference, dtype=complex)
    peak = float(np.max(np.abs(reference)))
    use = np.abs(reference) >= floor * peak
    with np.errstate(divide="ignore"):
        db = np.abs(20.0 * np.log10(np.abs(measured[use]) / np.abs(reference[use])))
    deg = np.abs(np.degrees(np.angle(measured[use] / reference[use])))
    rel = np.abs(measured - reference) / peak
    fu = np.asarray(freqs_hz)[use]
    return FrErrors(
        max_db=float(np.max(db)) if db.size else 0.0,
        max_deg=float(np.max(deg)) if deg.size else 0.0,
        max_rel_complex=float(np.max(rel)),
        points=int(measured.size),
        points_in_db=int(np.count_nonzero(use)),
        floor=floor,
        worst_db_hz=float(fu[np.argmax(db)]) if db.size else 0.0,
        worst_deg_hz=float(fu[np.argmax(deg)]) if deg.size else 0.0,
    )


#: Magnitude floor of :func:`measured_points` (a notch's null measures as ~0).
MAG_FLOOR_DB = -300.0


def measured_points(measured: np.ndarray, freqs_hz: np.ndarray) -> dict[str, list[float]]:
    """Sine-fit responses as lists: ``f_hz``, ``w_rad_s``, ``mag_db``, ``phase_deg``.

    dB and degrees (not re/im) because that is what a reader compares with a
    Bode plot; the phase is the principal value in (-180, 180].
    """
    h = np.asarray(measured, dtype=complex)
    f = np.asarray(freqs_hz, dtype=float)
    with np.errstate(divide="ignore"):
        mag = np.maximum(20.0 * np.log10(np.abs(h)), MAG_FLOOR_DB)
    return {
        "f_hz": [float(x) for x in f],
        "w_rad_s": [float(x) for x in 2.0 * math.pi * f],
        "mag_db": [float(x) for x in mag],
        "phase_deg": [float(x) for x in np.degrees(np.angle(h))],
    }


def measured_response(points: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """``(f_hz, complex H)`` back from a :func:`measured_points` record."""
    f = np.asarray(points["f_hz"], dtype=float)
    mag = 10.0 ** (np.asarray(points["mag_db"], dtype=float) / 20.0)
    ph = np.radians(np.asarray(points["phase_deg"], dtype=float))
    return f, mag * np.exp(1j * ph)


@dataclass(frozen=True)
class ErrorStats:
    """Error of an output against a reference, in per unit and in output LSB."""

    max_abs: float
    rms: float
    max_lsb: float
    rms_lsb: float
    mean_lsb: float
    samples: int


def error_stats(y: np.ndarray, reference: np.ndarray, lsb: float) -> ErrorStats:
    """Max/RMS/mean of ``y - reference`` (pu) and the same in units of ``lsb`` (pu)."""
    e = np.asarray(y, dtype=float) - np.asarray(reference, dtype=float)
    max_abs = float(np.max(np.abs(e))) if e.size else 0.0
    rms = float(np.sqrt(np.mean(e * e))) if e.size else 0.0
    mean = float(np.mean(e)) if e.size else 0.0
    return ErrorStats(
        max_abs=max_abs,
        rms=rms,
        max_lsb=max_abs / lsb,
        rms_lsb=rms / lsb,
        mean_lsb=mean / lsb,
        samples=int(e.size),
    )


@dataclass(frozen=True)
class LimitCycle:
    """Zero-input behaviour after a full-scale impulse.

    ``max_lsb`` is the largest output magnitude (in output codes or LSB)
    from sample ``settle`` to the end; ``passed`` when it is <= ``bound_lsb``.
    """

    settle: int
    window: int
    bound_lsb: float
    max_lsb: float
    last_nonzero: int
    passed: bool


def limit_cycle(y: np.ndarray, lsb: float, settle: int, bound_lsb: float = 1.0) -> LimitCycle:
    """Judge the tail ``y[settle:]`` (pu) of an impulse response against ``bound_lsb`` LSB."""
    y = np.asarray(y, dtype=float)
    tail = np.abs(y[settle:]) / lsb
    nz = np.flatnonzero(y != 0.0)
    max_lsb = float(np.max(tail)) if tail.size else 0.0
    return LimitCycle(
        settle=int(settle),
        window=int(tail.size),
        bound_lsb=float(bound_lsb),
        max_lsb=max_lsb,
        last_nonzero=int(nz[-1]) if nz.size else -1,
        passed=bool(max_lsb <= bound_lsb),
    )


def steady_output(y: np.ndarray) -> tuple[float, float]:
    """First output and the largest deviation from it (same units as ``y``)."""
    y = np.asarray(y, dtype=float)
    return float(y[0]), float(np.max(np.abs(y - y[0])))


def _pole_radius(denominator: Sequence[float]) -> float:
    """Largest pole radius of one section's denominator ``[1, a1, a2]`` (0 without poles)."""
    a = [float(c) for c in denominator]
    roots = np.roots(a if a[2] != 0.0 else a[:2]) if (a[1] or a[2]) else np.zeros(1)
    return float(np.max(np.abs(roots))) if roots.size else 0.0


def _stored_rows_and_impulse(impl: Implementation) -> tuple[list[list[float]], np.ndarray, float]:
    """The stored sections as sos rows, an impulse long enough for them to decay to
    1e-16, and the output gain in output LSB per section LSB (``|G| / 2**qo``)."""
    rows = [[*s.real_b(), 1.0, *s.real_a()] for s in impl.sections]
    radius = max((_pole_radius(r[3:]) for r in rows), default=0.0)
    delta = np.zeros(settle_samples(radius, 1e-16) * (len(rows) + 1))
    delta[0] = 1.0
    return rows, delta, abs(float(impl.output_gain)) / 2.0**impl.output_q


def rounding_bound_lsb(impl: Implementation) -> float:
    """Bound on |fixed-point output - exact linear output| in output LSB, from every rounding.

    ``impl`` is a fixed-point :class:`~recgen.fixedpoint.Implementation`; the
    "exact linear output" is the stored-coefficient cascade in exact arithmetic
    from the same state. Without saturation the deviation is linear in the
    rounding errors, each in a known range, so the sum of
    ``max|error| * ||h||_1`` over the sources (h its impulse response to the
    output) is the exact worst case of that error model (attained when the
    errors take the signs of h). The sources, per section ``i`` (``q`` its
    fraction bits, unit: the section's output LSB; ``T_i`` = later sections
    times the output gain ``|G| / 2**qo``):

    - plain section: the output rounding, 1/2, recirculates: ``T_i / A_i``;
    - feedback section: the recursion runs on ``y + e / 2**q``, so the
      output rounding (1/2) reaches only ``T_i``, and not even that when the
      residue is carried on (next section's ``input_residue`` or the
      ``output_residue``); the feedback term's rounding, 1/2 accumulator
      LSB = ``2**-q``, goes through ``T_i / A_i``;
    - input-residue section: the rounding of the carried term, ``2**-q``,
      through ``T_i / A_i``;
    - output stage: the residue term's rounding (``2**-qo``) and the output
      rounding, 1/2.

    A zero-input limit cycle after the linear response has decayed cannot
    exceed it. Computed with scipy from the stored words, independently of
    the generator's bound analysis.
    """
    secs = impl.sections
    rows, delta, gain = _stored_rows_and_impulse(impl)
    total = 0.5  # the output rounding
    if impl.output_residue:
        total += 0.5 / 2.0**impl.output_q
    for i, sec in enumerate(secs):
        later = delta if i + 1 == len(rows) else signal.sosfilt(np.array(rows[i + 1 :]), delta)
        through_poles = float(np.sum(np.abs(signal.lfilter([1.0], [1.0, *rows[i][4:]], later))))
        if not sec.feedback:
            total += 0.5 * through_poles * gain
            continue
        carried = impl.output_residue if i + 1 == len(rows) else secs[i + 1].input_residue
        if not carried:
            total += 0.5 * float(np.sum(np.abs(later))) * gain
        inner = 2 if sec.input_residue else 1  # feedback term (and carried term) roundings
        total += inner * 0.5 / 2.0**sec.q * through_poles * gain
    return total


def steady_bound_lsb(impl: Implementation) -> tuple[float, float]:
    """(exact stored DC gain in pu/pu, bound in output LSB) for fixed-point ``init_steady``.

    ``init_steady`` puts every section at the integer steady state of its
    constant input: the output history ``Y = y 2**q + e`` within one section
    LSB of the exact real steady state ``B x / A`` of the stored words (the
    rounded ``y``, and a residue ``e`` that is exact or 0). A history offset
    ``c`` in ``Y[-1]``, ``Y[-2]`` enters the recursion as ``-(a1 + a2) c``,
    ``-a2 c`` through ``1 / A_i`` (then the later sections and the output
    gain) and leaves the section's constant output ``c`` off, through the later
    sections; with ``c = 1`` section LSB that is at most

        T = sum_i (||H_{i+1..n} g||_1 + (|a1 + a2| + |a2|) ||H_{i+1..n} g / A_i||_1)

    output LSB. The roundings while running add at most
    :func:`rounding_bound_lsb` (``B``), so every output after ``init_steady``
    is within ``B + T`` of the exact DC gain times the input, and moves by at
    most ``2 (B + T)``. Where the integer state is an exact fixed point (the
    residue-feedback kernel with ``a1 + a2 <= 0``) the output does not move
    at all; the bound does not need that.
    """
    rows, delta, gain = _stored_rows_and_impulse(impl)
    total = 0.0
    sos = impl.quantised_sos()  # pu in -> pu out, the stored words' exact values
    dc_pu = float(np.prod(np.sum(sos[:, :3], axis=1) / np.sum(sos[:, 3:], axis=1)))
    for i, row in enumerate(rows):
        a1, a2 = row[4], row[5]
        later = delta if i + 1 == len(rows) else signal.sosfilt(np.array(rows[i + 1 :]), delta)
        through = float(np.sum(np.abs(signal.lfilter([1.0], [1.0, a1, a2], later))))
        total += (float(np.sum(np.abs(later))) + (abs(a1 + a2) + abs(a2)) * through) * gain
    return dc_pu, rounding_bound_lsb(impl) + total


def coefficient_error_l1(design_sos: np.ndarray, stored_sos: np.ndarray) -> float:
    """``||h_design - h_stored||_1``: the largest output error per unit of input amplitude.

    Both are (N, 6) scipy sos, pu in and out; their impulse responses are run
    until the slower one has decayed to 1e-16. For any input bounded by ``X``
    the two outputs differ by at most this times ``X`` (exact, linear).
    """
    rows = [row for sos in (design_sos, stored_sos) for row in np.atleast_2d(sos)]
    radius = max((_pole_radius(row[3:]) for row in rows), default=0.0)
    n = settle_samples(radius, 1e-16) * (len(np.atleast_2d(design_sos)) + 1)
    delta = np.zeros(max(n, 8))
    delta[0] = 1.0
    d = signal.sosfilt(design_sos, delta) - signal.sosfilt(stored_sos, delta)
    return float(np.sum(np.abs(d)))
