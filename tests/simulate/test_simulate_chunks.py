"""A run simulated in chunks equals the whole run bit for bit (C kernel and Python reference).

Long runs stream: the engine carries the loop's state from one chunk of whole
frames to the next and the per-step inputs (references, load, PRBS, A/D noise)
are drawn chunk by chunk; here the chunk is forced down to one or a few frames
and every column of every step is compared exactly.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from recgen.config import load_config
from recgen.core.scenarios import SimSettings, scenario_by_name
from recgen.io.resources import example_config
from recgen.simulate.loop import EXTRA_COLUMNS, TRACE_COLUMNS
from recgen.simulate.runner import (
    NoiseStream,
    _noise,
    design_filters,
    prepare,
    prepare_plan,
    run_chunks,
)

#: Hardware effects on, so every carried state matters (tach counts, A/D, noise, spikes,
#: dropouts, backlash regimes, the rate clamp).
HARDWARE = SimSettings(
    tach="pulse",
    tach_pulses_per_rev=1024,
    adc_bits=12,
    adc_noise=0.002,
    spike_rate=40.0,
    spike_amplitude=0.05,
    dropout_rate=20.0,
    rate_limit=200.0,
    backlash=(0.004,),
    seed=7,
)


@pytest.fixture(scope="module")
def lab():
    drive = load_config(example_config("lab_15hp"))
    return drive, design_filters(drive)


def _joined(plan, impl, source, designed, variant, engine, chunk):
    parts = list(run_chunks(plan, impl, source, designed, variant, engine, chunk))
    assert len(parts) > 1
    return {c: np.concatenate([cols[c] for _, cols in parts]) for c in parts[0][1]}


def _whole(impl, inputs, designed, variant, engine):
    from recgen.simulate.runner import _run_engine

    return _run_engine(engine, inputs, impl, designed, variant).columns


@pytest.mark.parametrize(
    ("engine", "comp", "variant", "duration", "chunk"),
    [
        ("c", "rec", "q31", 0.3, 18),
        ("c", "notch", "f64", 0.3, 90),
        ("c", "off", "f64", 0.3, 1000),
        ("python", "rec", "f64", 0.02, 36),
        ("python", "notch", "q15", 0.02, 54),
    ],
)
def test_chunked_run_equals_the_whole_run_exactly(lab, engine, comp, variant, duration, chunk):
    drive, designed = lab
    sc = dataclasses.replace(
        scenario_by_name(HARDWARE, "load_step"), duration=duration, load_step_time=duration / 3
    )
    whole_inputs, impl = prepare(drive, HARDWARE, sc, comp, designed, variant)
    whole = _whole(impl, whole_inputs, designed, variant, engine)
    plan, impl, source = prepare_plan(drive, HARDWARE, sc, comp, designed, variant)
    joined = _joined(plan, impl, source, designed, variant, engine, chunk)
    for c in TRACE_COLUMNS + EXTRA_COLUMNS:
        assert whole[c].tobytes() == joined[c].tobytes(), c


def test_noise_stream_draws_the_whole_runs_values():
    st = dataclasses.replace(HARDWARE, spike_rate=300.0, dropout_rate=100.0)
    noise, drop = _noise(st, 10_001, 1e-3, 0)
    stream = NoiseStream.of(st, 10_001, 1e-3, 0)
    parts = [stream.take(n) for n in (1, 999, 4000, 5001)]
    assert np.concatenate([p[0] for p in parts]).tobytes() == noise.tobytes()
    assert np.concatenate([p[1] for p in parts]).tobytes() == drop.tobytes()


def test_the_motor_angle_may_grow_past_the_runaway_bound(lab):
    """An hour at 1 pu turns the motor through 3600 pu of angle: not a runaway (it used to stop
    every run past 1000 s at full speed as 'diverged'); the speed still is bounded."""
    from recgen.core.scenarios import Scenario
    from recgen.simulate.runner import run_scenario

    drive, _ = lab
    sc = Scenario("long", duration=1100.0, speed=1.0)
    tr = run_scenario(drive, sc, settings=SimSettings(plant_rate_hz=1000.0))
    assert tr.columns["motor_speed_pu"][-1] == pytest.approx(1.0)
    plan, _impl, _ = prepare_plan(drive, SimSettings(plant_rate_hz=1000.0), sc, "off", None)
    assert plan.plant.state_names[plan.plant.i_theta] == "motor_angle"


def test_a_frame_too_long_for_one_chunk_is_refused(lab, monkeypatch):
    """Chunks are whole frames: rates whose frame would not fit the memory limit are refused
    with the figure before any step (forced here by a tiny limit)."""
    from recgen.core.errors import InputError
    from recgen.core.scenarios import scenario_by_name
    from recgen.simulate import runner

    drive, designed = lab
    sc = scenario_by_name(HARDWARE, "load_step")
    monkeypatch.setattr(runner, "MAX_SESSION_BYTES", runner.BASE_BYTES + 1.0)
    monkeypatch.setattr(runner, "check_session_memory", lambda *a, **k: None)
    with pytest.raises(InputError, match=r"every 18, 18 and 18 steps.*GB, over the limit"):
        prepare_plan(drive, HARDWARE, sc, "rec", designed, "f64")
