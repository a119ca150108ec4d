"""Continuous filters shared by the arithmetic tests (discrete, sos, fixedpoint, bounds, emit).

Stand-ins for what recgen.design produces: the lab hard notch (285 rad/s,
zn 0, z0 0.2), the mill notch (110 rad/s, zn 0.1, z0 0.2), a 3rd-order
REC-like filter with the thesis' LTR estimator poles and DC gain -0.51, and
its 4th-order variant with a 100 rad/s DC block; and a frozen copy of the
REC that recgen.design produces for examples/lab_15hp.toml (``REAL``, kept out
of ``ALL`` so the golden tables stay four).
"""

from __future__ import annotations

import numpy as np

from recgen.core.filters import ContinuousFilter, FilterIO

REC_POLES = (-383.37 + 713.50j, -383.37 - 713.50j, -770.51 + 0j)
REC_ZEROS = (-150.0 + 600.0j, -150.0 - 600.0j)
REC_DC = -0.51


def notch(w: float, zn: float, z0: float, t: float = 1e-3, prewarp: bool = True):
    """Biquad notch (s^2 + 2 zn w s + w^2) / (s^2 + 2 z0 w s + w^2), unit gain."""
    z = tuple(complex(r) for r in np.roots([1.0, 2 * zn * w, w * w]))
    p = tuple(complex(r) for r in np.roots([1.0, 2 * z0 * w, w * w]))
    return ContinuousFilter(z, p, 1.0, FilterIO("notch", t, 2.0, 2.0, None, w if prewarp else None))


def lab_notch(t: float = 1e-3, prewarp: bool = True):
    return notch(285.0, 0.0, 0.2, t, prewarp)


def mill_notch(t: float = 1e-3):
    return notch(110.0, 0.1, 0.2, t)


def _gain_for_dc(zeros, poles, dc):
    return dc * float(np.real(np.prod(-np.array(poles)) / np.prod(-np.array(zeros))))


def lab_rec(t: float = 1e-3, prewarp: float | None = 292.0):
    """3rd-order REC-like filter, DC gain -0.51, clamp 0.67 pu, IFS 2 pu, OFS 1 pu."""
    k = _gain_for_dc(REC_ZEROS, REC_POLES, REC_DC)
    return ContinuousFilter(REC_ZEROS, REC_POLES, k, FilterIO("rec", t, 2.0, 1.0, 0.67, prewarp))


def mill_rec(t: float = 1e-3):
    """4th order: the REC times the DC block s / (s + 100)."""
    k = _gain_for_dc(REC_ZEROS, REC_POLES, REC_DC)
    return ContinuousFilter(
        REC_ZEROS + (0j,), REC_POLES + (-100.0 + 0j,), k, FilterIO("rec", t, 2.0, 1.0, 0.67, 114.0)
    )


ALL = {"lab_notch": lab_notch, "mill_notch": mill_notch, "lab_rec": lab_rec, "mill_rec": mill_rec}


def lab15_rec(t: float = 1e-3):
    """The lab_15hp REC as designed (zpk, full float64 digits): output gain ~22 after L1."""
    zeros = (-184.90241255745832 + 0j, -95.70728013003816 + 0j)
    poles = (
        -770.543746733639 + 0j,
        -383.3920508014604 - 713.5633045447116j,
        -383.3920508014604 + 713.5633045447116j,
    )
    return ContinuousFilter(
        zeros, poles, 8048.971838214213, FilterIO("rec", t, 2.0, 1.0, 0.67, 292.0863895101305)
    )


REAL = {"lab15_rec": lab15_rec}
