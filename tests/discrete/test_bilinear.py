"""Bilinear transform: scipy's bilinear_zpk as the reference, prewarping, the Nyquist rule."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from _arith_cases import lab_notch, lab_rec, mill_rec
from scipy import signal

from recgen.core.errors import DesignError
from recgen.discrete import ct_dt_difference, discretize


def _sorted(v):
    return np.array(sorted(np.asarray(v, complex), key=lambda c: (round(c.real, 9), c.imag)))


@pytest.mark.parametrize("make", [lab_notch, lab_rec, mill_rec])
def test_plain_bilinear_matches_scipy(make):
    """Plain transform: poles, zeros and gain equal scipy.signal.bilinear_zpk at fs = 1/T."""
    cf = make()
    cf = dataclasses.replace(cf, io=dataclasses.replace(cf.io, prewarp=None))
    df = discretize(cf)
    z, p, k = signal.bilinear_zpk(cf.zeros, cf.poles, cf.gain, 1.0 / cf.sample_time)
    np.testing.assert_allclose(_sorted(df.zeros), _sorted(z), atol=1e-12)
    np.testing.assert_allclose(_sorted(df.poles), _sorted(p), atol=1e-12)
    assert df.gain == pytest.approx(float(np.real(k)), rel=1e-12)


def test_prewarp_matches_response_at_prewarp_frequency():
    """Prewarped at the notch frequency, the discrete zeros sit exactly at e^{j w T}."""
    cf = lab_notch()
    df = discretize(cf)
    zt = np.exp(1j * 285.0 * 1e-3)
    assert min(abs(z - zt) for z in df.zeros) < 1e-12
    # the REC prewarped at 292 rad/s: equal response there to 1e-12 relative
    rec = lab_rec()
    drec = discretize(rec)
    w = np.array([292.0])
    np.testing.assert_allclose(drec.frequency_response(w), rec.frequency_response(w), rtol=1e-12)
    # DC gain is kept by the bilinear map (s = 0 -> z = 1)
    assert drec.dc_gain == pytest.approx(-0.51, rel=1e-12)


def test_ct_dt_difference_against_direct_evaluation():
    """The reported max dB gap equals a direct scipy freqs_zpk / freqz_zpk evaluation."""
    cf = lab_rec(prewarp=None)
    df = discretize(cf)
    w_max = 2 * 292.0
    d = ct_dt_difference(cf, df, w_max)
    w = np.geomspace(w_max / 1000, w_max, 4000)
    _, hc = signal.freqs_zpk(cf.zeros, cf.poles, cf.gain, w)
    _, hd = signal.freqz_zpk(df.zeros, df.poles, df.gain, w * cf.sample_time)
    expect = np.max(np.abs(20 * np.log10(np.abs(hd) / np.abs(hc))))
    assert d.max_db == pytest.approx(expect, rel=1e-9)
    # plain bilinear warps frequency by tan: phase error well above 0 but under a few degrees
    assert 0.05 < d.max_deg < 10.0
    # prewarping at the resonance shrinks the gap near it
    pre = ct_dt_difference(lab_rec(), discretize(lab_rec()), w_max)
    assert pre.max_db < d.max_db


def test_pole_beyond_nyquist_is_a_design_error():
    """At T = 5 ms, pi/T = 628 rad/s is below the REC's |p| = 810 rad/s: exit 1."""
    with pytest.raises(DesignError, match="Nyquist"):
        discretize(lab_rec(t=5e-3, prewarp=None))
    # at 3.8 ms pi/T = 827 rad/s clears |p| = 810 and 770.5 rad/s
    assert math.pi / 3.8e-3 > abs(lab_rec().poles[0])
    discretize(lab_rec(t=3.8e-3, prewarp=None))


def test_unstable_and_bad_prewarp_rejected():
    cf = lab_notch()
    with pytest.raises(DesignError, match="left half plane"):
        discretize(dataclasses.replace(cf, poles=(1.0 + 0j, -2.0 + 0j)))
    with pytest.raises(DesignError, match="prewarp"):
        discretize(dataclasses.replace(cf, io=dataclasses.replace(cf.io, prewarp=4000.0)))
