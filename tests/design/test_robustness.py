"""REC robustness sweeps (recgen.design.robustness) against the trends of thesis 7.2-7.5.

Thesis chapter 7 studies the lab REC with compensator dynamics and k = 1 (sec.
7.1.4), so the trend tests use that REC; the estimator-dynamics case is
checked against fig. 7-11 (10 ms of plant delay is unstable).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from recgen.commands.common import load_drive
from recgen.design.loop_plant import plant_model
from recgen.design.rec import design_rec
from recgen.design.robustness import sweep_robustness, with_sensor_lag
from recgen.io.resources import example_config


def _lab(dynamics: str):
    drive = load_drive(example_config("lab_15hp"))
    # chapter 7's setting: k = 1 and the thesis' 20 % criterion (the example's own floor
    # is for the loops as they run, see examples/lab_15hp.toml)
    rec = dataclasses.replace(drive.rec, dynamics=dynamics, output_gain=1.0, damping_floor=0.2)
    # and chapter 7's delays: designed for 8 ms, nominal 8 ms as the loops see it (7.5 ms
    # outside the REC + half of its 1 ms sample; the file's budget is 7.9 ms, issue 20)
    tr = dataclasses.replace(drive.torque_regulator, delay=7.5e-3)
    drive = dataclasses.replace(drive, rec=rec, torque_regulator=tr)
    rd = design_rec(drive)
    return drive, sweep_robustness(drive, rd.filter, rd.derate_inner)


@pytest.fixture(scope="module")
def compensator():
    return _lab("compensator")


@pytest.fixture(scope="module")
def estimator():
    return _lab("estimator")


def _point(sweep, value):
    return min(sweep.points, key=lambda p: abs(p.value - value))


def test_delay_more_margin_below_nominal(compensator):
    """Thesis 7.2: more margin for 6 ms than for 10 ms around the 8 ms design."""
    drive, rob = compensator
    sw = rob.sweep("delay")
    assert sw.nominal == pytest.approx(8e-3)
    lo, hi = _point(sw, 6e-3), _point(sw, 10e-3)
    assert lo.value == pytest.approx(6e-3) and hi.value == pytest.approx(10e-3)
    assert lo.rec_loop_stable_exact_delay and hi.rec_loop_stable_exact_delay
    assert lo.rec_loop_margins.modulus_margin > hi.rec_loop_margins.modulus_margin + 0.1
    assert lo.rec_loop_margins.gain_margin_db > hi.rec_loop_margins.gain_margin_db
    # "even at 10 ms we have plenty of margin" (compensator dynamics)
    assert hi.rec_loop_margins.gain_margin_db > 3.0


def test_delay_estimator_dynamics_unstable_at_10ms(estimator):
    """Thesis fig. 7-11: with estimator dynamics, 10 ms of plant delay is unstable."""
    _, rob = estimator
    sw = rob.sweep("delay")
    assert _point(sw, 8e-3).rec_loop_stable_exact_delay
    assert not _point(sw, 10e-3).rec_loop_stable_exact_delay


def test_stiffness_overestimating_resonance_is_worse(compensator):
    """Thesis 7.5: 20 % damping holds for K from about 80 % to 130 % of nominal."""
    drive, rob = compensator
    sw = rob.sweep("stiffness")
    lo, hi = sw.rec_loop_range
    k = drive.mechanics.stiffness
    assert lo / k == pytest.approx(0.80, abs=0.05)
    assert hi / k == pytest.approx(1.30, abs=0.05)
    # real K lower than designed (resonance over-estimated) tolerates less
    assert 1.0 - lo / k < hi / k - 1.0


def test_torque_bandwidth_underestimating_is_better(compensator):
    """Thesis 7.4: damping falls faster when the real Tr is below the design value."""
    drive, rob = compensator
    sw = rob.sweep("torque_bandwidth")
    tr = drive.torque_regulator.bandwidth
    assert _point(sw, 0.5 * tr).rec_loop_damping < _point(sw, 2.0 * tr).rec_loop_damping
    lo, hi = sw.rec_loop_range
    assert tr / lo < hi / tr
    # "damping increases for a short while then decreases" beyond nominal
    above = [p.rec_loop_damping for p in sw.points if p.ratio > 1.0]
    assert max(above) > _point(sw, tr).rec_loop_damping
    assert above[-1] < max(above) - 0.03


def test_sensor_lag_damping_falls_with_bandwidth(compensator):
    """Thesis 7.3: slower torque sensors cost damping; stable at 300 rad/s, want > 3 x w0."""
    drive, rob = compensator
    sw = rob.sweep("sensor_lag")
    zeta = [p.rec_loop_damping for p in sw.points]  # bandwidths descending
    assert all(a >= b - 1e-9 for a, b in zip(zeta, zeta[1:], strict=False))
    assert sw.points[-1].rec_loop_stable_exact_delay  # lag at w0 (292 rad/s): still stable
    assert sw.rec_loop_range[0] > 3.0 * drive.mechanics.resonance
    assert sw.rec_loop_range[1] is None


def test_with_sensor_lag_response():
    """The lagged plant's shaft torque is the plant's times a/(jw + a), speed unchanged."""
    drive = load_drive(example_config("lab_15hp"))
    plant = plant_model(drive.mechanics, drive.torque_regulator)
    lagged = with_sensor_lag(plant, 500.0)
    w = np.geomspace(1.0, 1e4, 50)
    t0, w0 = plant.response(w)
    t1, w1 = lagged.response(w)
    assert np.allclose(t1, t0 * 500.0 / (1j * w + 500.0), rtol=1e-9)
    assert np.allclose(w1, w0, rtol=1e-9)
