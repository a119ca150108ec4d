"""The sheet's design plots drawn in a background thread are the inline plots, byte for byte."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from recgen.commands.common import load_drive
from recgen.design.curves import root_loci, torque_responses
from recgen.design.loops import vet_drive
from recgen.filters import ContinuousFilter
from recgen.sheet.assemble import _system_plots
from recgen.sheet.background import DesignPlots


@pytest.fixture(scope="module")
def lab_notch_design():
    """The lab drive with its notch (285 rad/s, zn 0, z0 0.2): loci and torque response only."""
    drive = load_drive(None)
    w, z = 285.0, 0.2
    pole = complex(-z * w, w * (1.0 - z * z) ** 0.5)
    notch = ContinuousFilter(
        "notch", (1j * w, -1j * w), (pole, pole.conjugate()), 1.0, 1e-3, w, 2.0, 2.0
    )
    loops = vet_drive(drive, None, 1.0, notch)
    design = SimpleNamespace(
        torque=torque_responses(drive, [lp for lp in loops if lp.configured], {"notch": notch}),
        loci=(root_loci(drive, notch, 1.0, "notch"),),
        robustness=None,
        sampled=(),  # no "what runs" section
    )
    return drive, design


def test_background_plots_equal_inline(lab_notch_design):
    drive, design = lab_notch_design
    plots = DesignPlots(drive, design)
    plots.wait()
    inline = _system_plots(
        SimpleNamespace(drive=drive, torque=design.torque, loci=design.loci, robustness=None)
    )
    drawn = plots.system_plots()
    assert [p["title"] for p in drawn] == [
        "Closed loop: torque reference -> shaft torque",
        "Successive root loci, notch",
    ]
    assert drawn == inline  # same SVG bytes: the thread changes when, not what
    assert plots.what_runs()["available"] is False


def test_background_error_reaches_the_caller(lab_notch_design):
    drive, _ = lab_notch_design
    broken = SimpleNamespace(torque=None, loci=(object(),), robustness=None, sampled=())
    plots = DesignPlots(drive, broken)
    with pytest.raises(AttributeError):
        plots.system_plots()
