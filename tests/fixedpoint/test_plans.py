"""Precision plans (recgen.fixedpoint.plans): predicted error against the exact model."""

from __future__ import annotations

import numpy as np
import pytest
from _arith_cases import ALL
from scipy import signal

from recgen.discrete import discretize, to_sos
from recgen.fixedpoint.bounds import analyse_bounds
from recgen.fixedpoint.plans import (
    all_plans,
    measured_rms_lsb,
    plan_of,
    predicted_rms_lsb,
    with_plan,
)
from recgen.fixedpoint.realise import implement


@pytest.fixture(scope="module")
def lab_q31():
    """The arithmetic tests' stand-ins for the lab notch (1 section) and REC (2 sections)."""
    return {
        name: {"q31": implement(to_sos(discretize(ALL[name]())), "q31")}
        for name in ("lab_notch", "lab_rec")
    }


N = 4000  # samples: the RMS estimates scatter by about 2 % at this length


def _coefficient_rms_lsb(impl, n: int = N, seed: int = 20010615) -> float:
    """RMS (LSB) of the stored coefficients' float64 response against the design, scipy only."""
    rng = np.random.default_rng(seed)
    u = rng.uniform(-1.0, 1.0, n) * impl.input_full_scale
    peak = np.max(np.abs(signal.sosfilt(impl.design_sos(), u)))
    clamp = impl.output_clamp
    limit = impl.output_full_scale if clamp is None else min(impl.output_full_scale, clamp)
    x = impl.input_from_word(impl.to_word(u * min(1.0, 0.9 * limit / peak)))
    d = signal.sosfilt(impl.quantised_sos(), x) - signal.sosfilt(impl.design_sos(), x)
    return float(np.sqrt(np.mean(d**2)) / impl.lsb_pu)


def test_every_plan_predicts_the_measured_error(lab_q31):
    """Measured RMS = sqrt(predicted rounding^2 + coefficient quantisation^2) within 5 %.

    The measurement runs the exact integer model; the coefficient part is
    scipy's float64 response of the stored against the designed sections:
    rounding and coefficient errors are uncorrelated, so their powers add.
    """
    for prefix, by_variant in lab_q31.items():
        impl = by_variant["q31"]
        coeff = _coefficient_rms_lsb(impl)
        plans = all_plans(impl)
        assert len(plans) == {1: 3, 2: 8}[len(impl.sections)]
        for plan, im in plans:
            want = np.hypot(predicted_rms_lsb(im), coeff)
            got = measured_rms_lsb(im, n=N)
            assert got == pytest.approx(want, rel=0.05), (prefix, plan)
            assert analyse_bounds(im).overflow_free, (prefix, plan)


def test_default_plan_round_trips_and_carry_needs_a_feedback_taker(lab_q31):
    impl = lab_q31["lab_rec"]["q31"]
    assert with_plan(impl, plan_of(impl)) == impl
    with pytest.raises(ValueError, match="needs feedback"):
        with_plan(impl, ("carry", "plain"))
    # the default carries every residue on: only the output rounding is left, 1/sqrt(12)
    assert predicted_rms_lsb(impl) == pytest.approx(12**-0.5, rel=1e-6)
    assert predicted_rms_lsb(impl, ("plain", "plain")) > 2 * predicted_rms_lsb(impl)
