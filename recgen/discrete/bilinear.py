"""Bilinear (Tustin) transform of a :class:`~recgen.core.filters.ContinuousFilter`, in zpk.

The transform maps ``s -> K (z - 1) / (z + 1)`` with ``K = 2/T`` (plain, as
the thesis' MATLAB ``c2dm``) or ``K = wp / tan(wp T / 2)`` when prewarped at
``wp`` rad/s, so that the discrete response equals the continuous one exactly
at ``wp`` (the notch frequency, or the drive's resonance for the REC). It works
on poles and zeros directly: a pole ``p`` goes to ``(K + p)/(K - p)``, every
zero at infinity to ``z = -1``, and the gain picks up
``prod(K - z_i) / prod(K - p_i)``. No polynomial is ever formed.

Rules that raise :class:`~recgen.core.errors.DesignError`:

* a pole with ``Re p >= 0`` (the filter must be stable to be scaled and bounded);
* a pole whose natural frequency ``|p|`` is at or beyond Nyquist ``pi / T``
  (the sample time is too long for that dynamics: the bilinear map would fold
  it far from where it was designed);
* a prewarp frequency at or beyond Nyquist (``tan`` has no finite value there).

A filter designed in discrete time (``ContinuousFilter.designed_discrete``)
is not transformed: :func:`discretize` returns its own z-plane roots, and
refuses a pole on or outside the unit circle.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from recgen.core.errors import DesignError
from recgen.core.filters import ContinuousFilter, DiscreteZpk, ZpkFilter, zpk_product

__all__ = ["DiscreteFilter", "FrequencyDifference", "discretize", "ct_dt_difference"]


@dataclass(frozen=True)
class DiscreteFilter(ZpkFilter):
    """``H(z) = gain * prod(1 - z_i z^-1) / prod(1 - p_i z^-1)`` (as many zeros as poles).

    Carries the continuous filter's :class:`~recgen.core.filters.FilterIO` (role,
    sample time, full scales, clamp), so the rest of the pipeline needs
    nothing else; its ``prewarp`` is the frequency (rad/s) that was matched
    exactly, or None for the plain transform (and for a discrete design).
    """

    @property
    def nyquist(self) -> float:
        """pi / T in rad/s."""
        return self.io.nyquist

    def frequency_response(self, w: NDArray[np.float64]) -> NDArray[np.complex128]:
        """H(e^{jwT}) for w in rad/s, evaluated in zpk form."""
        zinv = np.exp(-1j * np.asarray(w, dtype=float) * self.sample_time)
        return zpk_product(self.gain, self.zeros, self.poles, zinv.shape, lambda r: 1.0 - r * zinv)


@dataclass(frozen=True)
class FrequencyDifference:
    """Largest CT-vs-DT difference on a log grid up to ``w_max`` (rad/s)."""

    w_max: float
    max_db: float
    w_at_max_db: float
    max_deg: float
    w_at_max_deg: float


def _real_if_close(values: Iterable[complex]) -> tuple[complex, ...]:
    """Tuple of complex values with conjugate pairs made exact and tiny imaginary parts dropped."""
    out = []
    for value in values:
        v = complex(value)
        if abs(v.imag) <= 1e-12 * max(1.0, abs(v)):
            v = complex(v.real, 0.0)
        out.append(v)
    return tuple(out)


def discretize(cf: ContinuousFilter) -> DiscreteFilter:
    """Bilinear-transform ``cf`` at its sample time, prewarped at ``cf.prewarp`` rad/s if set.

    Parameters
    ----------
    cf : ContinuousFilter
        Zeros, poles and gain in rad/s, with the sample time.

    Returns
    -------
    DiscreteFilter
        Zeros, poles and gain in z (the same DC gain or, prewarped, the same
        response at the prewarp frequency).
    """
    t = cf.sample_time
    if not t > 0.0:
        raise DesignError(f"{cf.role}: sample time must be positive, got {t!r} s")
    if cf.designed_discrete is not None:
        return _as_designed(cf, cf.designed_discrete)
    nyquist = math.pi / t
    poles = np.asarray(cf.poles, dtype=complex)
    zeros = np.asarray(cf.zeros, dtype=complex)
    if len(zeros) > len(poles):
        raise DesignError(f"{cf.role}: {len(zeros)} zeros but {len(poles)} poles: not proper")
    for p in poles:
        if p.real >= 0.0:
            raise DesignError(
                f"{cf.role}: pole {p:.6g} rad/s is not in the left half plane: the filter "
                "must be stable to be implemented"
            )
        if abs(p) >= nyquist:
            raise DesignError(
                f"{cf.role}: pole {p:.6g} rad/s (|p| = {abs(p):.6g} rad/s) is at or beyond "
                f"Nyquist pi/T = {nyquist:.6g} rad/s for T = {t:.6g} s: shorten the sample time"
            )
    if cf.prewarp is None:
        k = 2.0 / t
    else:
        wp = cf.prewarp
        if not 0.0 < wp < nyquist:
            raise DesignError(
                f"{cf.role}: prewarp frequency {wp:.6g} rad/s must lie in (0, pi/T = "
                f'{nyquist:.6g}) rad/s: shorten the sample time or set prewarp = "none"'
            )
        k = wp / math.tan(wp * t / 2.0)
    zd = (k + zeros) / (k - zeros)
    pd = (k + poles) / (k - poles)
    zd = np.concatenate([zd, -np.ones(len(poles) - len(zeros))])
    gain = complex(cf.gain) * np.prod(k - zeros) / np.prod(k - poles)
    return DiscreteFilter(_real_if_close(zd), _real_if_close(pd), float(gain.real), cf.io)


def _as_designed(cf: ContinuousFilter, dz: DiscreteZpk) -> DiscreteFilter:
    """The discrete design ``dz``'s own z-plane roots (no transform), refused when not stable."""
    if len(dz.zeros) != len(dz.poles):
        raise DesignError(
            f"{cf.role}: the discrete design has {len(dz.zeros)} zeros for {len(dz.poles)} poles "
            "(give zeros at the origin for the missing ones): this is a bug, report it"
        )
    for p in dz.poles:
        if abs(p) >= 1.0:
            raise DesignError(
                f"{cf.role}: discrete pole {complex(p):.6g} (|z| = {abs(p):.6g}) is not inside "
                "the unit circle: the filter must be stable to be implemented"
            )
    # nothing was prewarped: a view that says otherwise keeps its own io, the discrete says None
    io = cf.io if cf.io.prewarp is None else replace(cf.io, prewarp=None)
    return DiscreteFilter(
        zeros=_real_if_close(np.asarray(dz.zeros, dtype=complex)),
        poles=_real_if_close(np.asarray(dz.poles, dtype=complex)),
        gain=float(dz.gain),
        io=io,
    )


def ct_dt_difference(
    cf: ContinuousFilter, df: DiscreteFilter, w_max: float, n: int = 4000
) -> FrequencyDifference:
    """Largest magnitude (dB) and phase (deg) gap between ``cf`` and ``df`` up to ``w_max``.

    Parameters
    ----------
    cf : ContinuousFilter
        The continuous filter.
    df : DiscreteFilter
        Its discrete form.
    w_max : float
        Highest frequency compared (rad/s).
    n : int, optional
        Grid points.

    Returns
    -------
    FrequencyDifference
        The largest gaps and where they are.

    Notes
    -----
    The grid is log-spaced from ``w_max / 1000`` to ``min(w_max, 0.999 pi/T)``.
    Magnitudes are floored at -100 dB below the larger peak so that a notch's
    exact zero does not turn into an infinite dB difference, and phase is only
    compared where both magnitudes are above that floor (it is undefined at a zero).
    """
    w_top = min(float(w_max), 0.999 * df.nyquist)
    w = np.geomspace(w_top / 1000.0, w_top, n)
    hc = cf.frequency_response(w)
    hd = df.frequency_response(w)
    floor = 1e-5 * max(np.max(np.abs(hc)), np.max(np.abs(hd)))
    mc = np.maximum(np.abs(hc), floor)
    md = np.maximum(np.abs(hd), floor)
    ddb = np.abs(20.0 * np.log10(md / mc))
    ok = (np.abs(hc) > floor) & (np.abs(hd) > floor)
    ddeg = np.where(ok, np.abs(np.degrees(np.angle(hd / np.where(ok, hc, 1.0)))), 0.0)
    i, j = int(np.argmax(ddb)), int(np.argmax(ddeg))
    return FrequencyDifference(w_top, float(ddb[i]), float(w[i]), float(ddeg[j]), float(w[j]))
