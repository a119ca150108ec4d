"""The clamp flags of ``recgen simulate`` (issue 20, item 6): each on a scenario that drives it.

``rate_clamp_s`` (torque rate-of-rise clamp) and ``dac_clamp_s`` (the REC's
D/A output clamp) are checked against the traces themselves: the clamped
signal never exceeds its limit, the flag is set exactly where it sits on
it, and the same scenario without the clamp exceeds the limit (so the clamp
was binding). The torque-limit flag is tested with the speed regulator's
clamp where that is fixed.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from recgen.config import parse_config
from recgen.core.scenarios import Scenario, SimSettings
from recgen.io.resources import example_config
from recgen.simulate import run_scenario
from recgen.simulate.metrics import run_metrics
from recgen.simulate.runner import design_filters

LAB = example_config("lab_15hp").read_text(encoding="utf-8")
STEP = Scenario("step", duration=0.4, speed=0.5, load_step=0.5, load_step_time=0.05)
RATE = 5.0  # pu/s: a 0.5 pu load step needs at least 0.1 s of rise


@pytest.fixture(scope="module")
def lab():
    return parse_config(LAB, "lab.toml")


@pytest.mark.parametrize("mode", ["in_loop", "reference"])
def test_rate_limit_flag_marks_the_clamped_steps(lab, mode):
    settings = SimSettings(rate_limit=RATE, rate_limit_mode=mode)
    tr = run_scenario(lab, STEP, settings=settings, engine="python")
    c, h = tr.columns, tr.step
    m = run_metrics(tr, STEP, lab.mechanics.resonance)
    signal = c["applied_torque_pu"] if mode == "in_loop" else c["torque_reference_pu"]
    slope = np.abs(np.diff(signal)) / h
    assert np.max(slope) <= RATE * (1 + 1e-9)
    # in the loop the flag of step k clamps the increment k -> k + 1 of the applied torque;
    # on the reference it clamps k - 1 -> k of the reference
    flag = c["rate_clamp"] > 0.5
    flagged = flag[:-1] if mode == "in_loop" else flag[1:]
    assert np.any(flagged)
    assert np.allclose(slope[flagged], RATE, rtol=1e-9)  # on the limit where flagged
    assert m["rate_clamp_s"] == pytest.approx(np.sum(c["rate_clamp"]) * h)
    assert m["rate_clamp_s"] >= 0.05
    # the same step without the clamp rises faster than the limit: it was binding
    free = run_scenario(lab, STEP, settings=SimSettings(), engine="python")
    assert run_metrics(free, STEP, lab.mechanics.resonance)["rate_clamp_s"] == 0.0
    assert np.max(np.abs(np.diff(free.columns["applied_torque_pu"]))) / h > 2 * RATE
    # a scenario may switch the clamp off
    off = dataclasses.replace(STEP, rate_limit=False)
    tr_off = run_scenario(lab, off, settings=settings, engine="python")
    assert run_metrics(tr_off, off, lab.mechanics.resonance)["rate_clamp_s"] == 0.0


def test_dac_flag_marks_the_clamped_rec_output():
    clamp = 0.05  # under the REC's steady offset |R(0)| x 0.5 pu load
    drive = parse_config(
        LAB.replace("output_clamp = 0.67 ", f"output_clamp = {clamp} "), "lab_dac.toml"
    )
    assert drive.rec.output_clamp == clamp
    designed = design_filters(drive, ("rec",))
    tr = run_scenario(drive, STEP, compensation="rec", designed=designed, engine="python")
    c, h = tr.columns, tr.step
    out = np.abs(c["rec_output_pu"])
    assert np.max(out) <= clamp * (1 + 1e-12)
    flag = c["dac_clamp"] > 0.5
    assert np.array_equal(flag, out >= clamp)
    m = run_metrics(tr, STEP, drive.mechanics.resonance)
    assert m["dac_clamp_s"] == pytest.approx(np.sum(flag) * h)
    # the steady REC output wants more than the clamp: clamped for most of the run after it
    assert m["dac_clamp_s"] >= 0.5 * (STEP.duration - STEP.load_step_time)
    # the lab's own 0.67 pu clamp: the same step reaches it for a few samples only, and
    # goes well past 0.05 pu (so the 0.05 pu clamp was binding)
    lab = parse_config(LAB, "lab.toml")
    tr_lab = run_scenario(lab, STEP, compensation="rec", engine="python")
    out_lab = np.abs(tr_lab.columns["rec_output_pu"])
    assert np.array_equal(tr_lab.columns["dac_clamp"] > 0.5, out_lab >= lab.rec.output_clamp)
    m_lab = run_metrics(tr_lab, STEP, lab.mechanics.resonance)
    assert m_lab["dac_clamp_s"] < 0.05 * m["dac_clamp_s"]
    assert np.max(out_lab) > 2 * clamp
