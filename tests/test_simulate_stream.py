"""Streamed metrics equal the whole-trace ones exactly (recgen.simulate.meter).

A long run never holds its trace: :class:`RunMeter` is fed chunk by chunk
and its figures must be exactly those of :func:`run_metrics` and
:func:`ripple_metrics` on the whole trace; here on short runs of every
built-in scenario and the hardware effects, with the chunks and the spill's
read-back blocks forced small so every carry and every block edge is crossed.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from recgen.config import load_config
from recgen.resources import example_config
from recgen.scenarios import SimSettings, scenario_by_name
from recgen.simulate import meter
from recgen.simulate.meter import RunMeter, first_at
from recgen.simulate.metrics import ripple_metrics, run_metrics
from recgen.simulate.runner import design_filters, run_scenario

#: The loop against its clamps, with a noisy A/D (the noise figures, the clamp times).
HARDWARE = SimSettings(
    tach="pulse",
    adc_bits=12,
    adc_noise=0.002,
    rate_limit=80.0,
    torque_limit=1.2,
)


@pytest.fixture(scope="module")
def lab():
    drive = load_config(example_config("lab_15hp"))
    return drive, design_filters(drive)


def _streamed(tr, sc, w0, band, chunk):
    m = RunMeter(sc, tr.time.size, tr.step, tr.frame_steps, w0, band)
    try:
        for k0 in range(0, tr.time.size, chunk):
            m.feed(k0, {c: v[k0 : k0 + chunk] for c, v in tr.columns.items()})
        return m.metrics(), m.ripple()
    finally:
        m.close()


@pytest.mark.parametrize(
    ("name", "comp", "settings", "duration"),
    [
        ("load_step", "rec", SimSettings(), None),  # settles, damping, recovery
        ("load_step", "off", SimSettings(), None),  # rings on: the resonant mode
        ("speed_step", "notch", SimSettings(), None),  # the step response
        ("ramp", "rec", SimSettings(), None),  # the ripple peak
        ("backlash_step", "rec", SimSettings(), None),  # the gap
        ("load_step", "rec", HARDWARE, 0.6),  # clamps and noise
        ("load_step", "rec", SimSettings(), 0.004),  # shorter than one resonance period
    ],
)
def test_streamed_metrics_equal_the_whole_trace_metrics(
    lab, monkeypatch, name, comp, settings, duration
):
    drive, designed = lab
    monkeypatch.setattr(meter, "SPILL_BLOCK", 1000)
    sc = scenario_by_name(settings, name)
    if duration is not None:
        sc = dataclasses.replace(sc, duration=duration)
    tr = run_scenario(drive, sc, compensation=comp, settings=settings, designed=designed)
    w0 = drive.mechanics.resonance
    band = (2.0 * drive.speed_regulator.outer, 3.0 * w0)
    whole = run_metrics(tr, sc, w0, band), ripple_metrics(tr, sc, w0)
    for chunk in (1800, 777, tr.time.size):
        assert _streamed(tr, sc, w0, band, chunk) == whole


def test_first_at_is_searchsorted():
    h = 1.0 / 18000.0
    t = np.arange(5000) * h
    for x in (-1.0, 0.0, 1e-12, h, 0.05 - 1e-12, 0.05, 0.1, 0.277777, 1.0, math.nan):
        assert first_at(x, h, t.size) == np.searchsorted(t, x), x
        assert first_at(x, h, t.size, after=True) == np.searchsorted(t, x, side="right"), x
