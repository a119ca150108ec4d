"""The derived float bounds of ``recgen verify`` (recgen.verify.float_bounds).

Checked against a hand calculation for one first-order section, and on the
lab notch and a DC-blocking resonant filter: the float model of the C (numpy
float32 / float64 in the C's order) stays within the bound of the exact linear
response of its stored words (scipy ``sosfilt`` in float64 for f32; exact
fractions for the DC gain), and the bound is not vacuous (within a few
decades of what is measured).
"""

from __future__ import annotations

import math
from fractions import Fraction
from types import SimpleNamespace

import numpy as np
import pytest
from scipy import signal

from recgen.core.filters import ContinuousFilter, FilterIO
from recgen.discrete import discretize, to_sos
from recgen.fixedpoint import implement
from recgen.fixedpoint.reference import simulate
from recgen.verify.float_bounds import UNIT_ROUNDOFF, FloatErrorModel

T = 1e-3


def _pair(w: float, zeta: float) -> tuple[complex, complex]:
    p = complex(-zeta * w, w * math.sqrt(1.0 - zeta * zeta))
    return p, p.conjugate()


def _filters() -> dict[str, ContinuousFilter]:
    notch = ContinuousFilter(
        _pair(285.0, 0.0), _pair(285.0, 0.2), 1.0, FilterIO("notch", T, 2.0, 2.0, prewarp=285.0)
    )
    # s / (s + 100) times a resonant pair: a zero at DC, like a REC with rec.dc_block
    block = ContinuousFilter(
        (0j, *_pair(240.0, 0.05)),
        (-100 + 0j, *_pair(300.0, 0.3)),
        1.0,
        FilterIO("rec", T, 2.0, 1.0),
    )
    return {"notch": notch, "dc_block": block}


def test_first_order_section_by_hand():
    """y = b0 x - a1 y1: R = u (2 x |b0| + 2 Y (1 + |a1|)) / (1 - |a1|), Y = |b0| x / (1 - |a1|)."""
    b0, a1, x = 0.3, -0.9, 0.7
    sec = SimpleNamespace(b=(b0, 0.0, 0.0), a=(a1, 0.0), dc_gain=b0 / (1 + a1))
    impl = SimpleNamespace(variant="f32", output_gain=1.0, sections=(sec,))
    m = FloatErrorModel(impl)
    u = 2.0**-24
    y = abs(b0) * x / (1 - abs(a1))
    expect = u * (2 * x * abs(b0) + 2 * y * (1 + abs(a1))) / (1 - abs(a1))
    assert m.rounding_bounded_input(x) == pytest.approx(expect, rel=1e-9)
    # exact DC of the stored words: 0.3 / 0.1 in binary, not the decimal 3
    exact, bound = m.steady(x)
    dc = Fraction(b0) / (1 + Fraction(a1))
    assert exact == float(Fraction(x) * dc)
    assert bound > expect


@pytest.mark.parametrize("name", ["notch", "dc_block"])
@pytest.mark.parametrize("variant", ["f32", "f64"])
def test_model_within_bound_of_exact_linear_response(name, variant):
    impl = implement(to_sos(discretize(_filters()[name])), variant)
    m = FloatErrorModel(impl)
    ifs = impl.input_full_scale
    t = np.float32 if variant == "f32" else np.float64
    if variant == "f32":  # float64 reference of the stored words: error ~1e-16, negligible
        xw = np.random.default_rng(7).uniform(-ifs, ifs, 5000).astype(t)
        y = simulate(impl, xw).astype(float)
        sos = np.array([[*s.b, 1.0, *s.a] for s in impl.sections])
        sos[-1, :3] *= impl.output_gain
        ref = signal.sosfilt(sos, xw.astype(float))
        err = float(np.max(np.abs(y - ref)))
        bound = m.rounding_bounded_input(ifs)
        assert err <= bound
        assert err >= bound * 1e-4  # the bound is a bound, not a vacuous number
    # init_steady: every output within B_dc of x times the exact stored DC gain
    x0 = np.array([0.5 * ifs, -0.3 * ifs], dtype=t)
    out = simulate(impl, np.repeat(x0[:, None], 1000, axis=1), steady=x0).astype(float)
    for row, xi in zip(out, x0, strict=True):
        exact, b_dc = m.steady(float(xi))
        assert float(np.max(np.abs(row - exact))) <= b_dc
        assert b_dc < 1e6 * UNIT_ROUNDOFF[variant]  # bounded by the filter's gains


def test_impulse_tail_bound_holds():
    impl = implement(to_sos(discretize(_filters()["notch"])), "f32")
    m = FloatErrorModel(impl)
    x = np.zeros(4000, dtype=np.float32)
    x[0] = np.float32(impl.input_full_scale)
    y = np.abs(simulate(impl, x).astype(float))
    for start in (100, 400, 1000):
        assert float(np.max(y[start:])) <= m.limit_cycle_bound(float(x[0]), start, y.size)
