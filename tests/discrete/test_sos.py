"""Second-order sections: response kept, ordering rule, scaling norms (checked with scipy)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _arith_cases import lab_notch, lab_rec, mill_notch, mill_rec
from scipy import signal

from recgen.core.errors import InputError
from recgen.discrete import discretize, to_sos
from recgen.discrete.sos import DEFAULT_TARGET


@pytest.mark.parametrize("make", [lab_notch, mill_notch, lab_rec, mill_rec])
def test_cascade_keeps_the_response(make):
    """The per-unit sos equals the zpk response to 1e-10 (scipy freqz_zpk as reference)."""
    df = discretize(make())
    c = to_sos(df)
    wt = np.linspace(0.01, 3.1, 300)
    _, ref = signal.freqz_zpk(df.zeros, df.poles, df.gain, wt)
    _, got = signal.sosfreqz(c.pu_sos(), wt)
    np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-12)


def test_pairing_and_ordering():
    """3rd order: one first-order + one biquad; 4th: two biquads; ascending pole radius."""
    c3 = to_sos(discretize(lab_rec()))
    assert [s.order for s in c3.sections] == [1, 2]
    c4 = to_sos(discretize(mill_rec()))
    assert [s.order for s in c4.sections] == [2, 2]
    radii = [s.pole_radius for s in c4.sections]
    assert radii == sorted(radii)
    # the DC-block pole is paired with the other real pole, last: bilinear prewarped at 114
    # rad/s maps s = -100 to z = (c - 100) / (c + 100), c = 114 / tan(114 T / 2) (hand)
    c = 114.0 / math.tan(114.0 * 1e-3 / 2)
    assert c4.sections[-1].pole_radius == pytest.approx((c - 100.0) / (c + 100.0), rel=1e-12)
    real = sorted(abs(p) for p in c4.sections[-1].poles)
    assert real[0] == pytest.approx((c - 770.51) / (c + 770.51), rel=1e-12)  # the -770.51 pole
    # complex pole pair gets the complex zero pair (nearest)
    biquad = c3.sections[1]
    assert all(abs(z.imag) > 0.1 for z in biquad.zeros)


@pytest.mark.parametrize("norm", ["l1", "l2", "linf"])
def test_scaling_norm_of_every_internal_node(norm):
    """Norm from the input to each section output equals the target (scipy sosfilt / sosfreqz)."""
    c = to_sos(discretize(mill_rec()), norm=norm)
    rows = c.rows()
    for i in range(len(rows)):
        part = rows[: i + 1]
        if norm == "linf":
            _, h = signal.sosfreqz(part, worN=1 << 16)
            val = np.max(np.abs(h))
        else:
            x = np.zeros(20000)
            x[0] = 1.0
            h = signal.sosfilt(part, x)
            val = np.sum(np.abs(h)) if norm == "l1" else np.sqrt(np.sum(h * h))
        assert val == pytest.approx(DEFAULT_TARGET, rel=1e-6 if norm != "linf" else 1e-4)


def test_bad_norm_is_input_error():
    with pytest.raises(InputError, match="norm"):
        to_sos(discretize(lab_notch()), norm="l3")
