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
from recgen.core.scenarios import SimSettings, scenario_by_name
from recgen.io.resources import example_config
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


#: A drive with noisy hardware and a PRBS scenario (its CSV is the logged trace).
_SIMULATION = """
[simulation]
plant_rate = "9 kHz"
speed_regulator_rate = "1 kHz"
log_rate = "1 kHz"
adc_bits = 12
adc_noise = 0.002
spike_rate = 30
spike_amplitude = 0.05
seed = 3

[[simulation.scenario]]
name = "prbs"
excitation = "prbs"
prbs_bits = 8
prbs_divider = 1
prbs_amplitude = 0.04
prbs_periods = 2
speed = 0.5
load = 0.2
"""


def _bytes(value):
    from pathlib import Path

    return Path(value).read_bytes() if isinstance(value, Path) else value


def test_streamed_session_files_do_not_depend_on_the_chunk():
    """Every file (CSV, logged CSV, .npz, metrics.json, manifest) byte-identical with chunks of
    a few frames and with the default chunk (one chunk for these runs)."""
    from recgen.config import parse_config
    from recgen.simulate.session import simulate_runs

    text = example_config("lab_15hp").read_text(encoding="utf-8") + _SIMULATION
    drive = parse_config(text, "noisy.toml")
    names, comps = ("load_step", "prbs"), ("off", "rec")
    whole = simulate_runs(drive, names, comps)
    small = simulate_runs(drive, names, comps, chunk_steps=9 * 37)
    try:
        assert whole.runs == small.runs
        assert sorted(whole.files) == sorted(small.files)
        for name, value in whole.files.items():
            assert _bytes(value) == _bytes(small.files[name]), name
    finally:
        whole.close()
        small.close()


def test_sinks_write_the_whole_trace_writers_bytes(lab, tmp_path):
    """The streamed CSV, logged CSV and .npz equal outputs.trace_csv, tracelog.log_csv and
    outputs.trace_npz of the whole trace; a run past NPZ_FULL_STEPS keeps the log rate."""
    from recgen.simulate import sinks
    from recgen.simulate.outputs import trace_csv, trace_npz
    from recgen.simulate.tracelog import log_csv

    drive, designed = lab
    settings = dataclasses.replace(HARDWARE, log_rate_hz=1000.0)
    sc = dataclasses.replace(scenario_by_name(settings, "load_step"), duration=0.3)
    tr = run_scenario(drive, sc, compensation="rec", settings=settings, designed=designed)
    n = tr.time.size
    made = [
        (sinks.TraceCsvSink(tmp_path / "a.csv", tr.step), trace_csv(tr).encode()),
        (sinks.LogCsvSink(tmp_path / "b.csv", settings, n), log_csv(tr, settings).encode()),
        (sinks.NpzSink(tmp_path / "c.npz"), trace_npz(tr)),
    ]
    thin = sinks.NpzSink(tmp_path / "d.npz", 18)
    for k0 in range(0, n, 1000):
        for sink, _ in [*made, (thin, None)]:
            sink.feed(k0, {c: v[k0 : k0 + 1000] for c, v in tr.columns.items()})
    for sink, expected in made:
        assert sink.close().read_bytes() == expected
    with np.load(thin.close()) as z:
        assert z["time_s"].tobytes() == tr.time[::18].tobytes()
        assert z["shaft_torque_pu"].tobytes() == tr.columns["shaft_torque_pu"][::18].tobytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv", "b.csv", "c.npz", "d.npz"]


def test_a_long_run_keeps_the_log_rate_in_its_npz(monkeypatch):
    """Past NPZ_FULL_STEPS (forced down to 1000 steps here) the session's .npz holds every log
    sample (1 kHz: every 18th plant step) and the CSV its 2 kHz rows as before."""
    from recgen.simulate import runner, sinks
    from recgen.simulate.session import simulate_runs

    monkeypatch.setattr(runner, "NPZ_FULL_STEPS", 1000)
    monkeypatch.setattr(sinks, "NPZ_FULL_STEPS", 1000)
    drive = load_config(example_config("lab_15hp"))
    session = simulate_runs(drive, ("load_step",), ("off",), chunk_steps=18 * 100)
    try:
        with np.load(session.files["load_step_off_f64.npz"]) as z:
            t = z["time_s"]
        steps = int(round(1.5 * 18000))
        assert t.tobytes() == (np.arange(0, steps, 18) * (1.0 / 18000.0)).tobytes()
        rows = session.files["load_step_off_f64.csv"].read_text().splitlines()
        assert len(rows) == 1 + 1.5 * 2000
    finally:
        session.close()


def test_a_noise_window_past_its_cap_keeps_its_last_steps(lab, monkeypatch):
    """The one departure from the whole trace's figures: a noise window over
    NOISE_WINDOW_STEPS keeps its last steps, and noise_window_s says where it starts."""
    drive, designed = lab
    sc = scenario_by_name(HARDWARE, "load_step")
    tr = run_scenario(drive, sc, compensation="rec", settings=HARDWARE, designed=designed)
    w0 = drive.mechanics.resonance
    monkeypatch.setattr(meter, "NOISE_WINDOW_STEPS", 900)
    got, _ = _streamed(tr, sc, w0, None, 1800)
    lo, hi = got["noise_window_s"]
    assert hi == 0.5 and lo == pytest.approx(0.5 - 900 / 18000.0)
    window = (tr.time >= lo - 1e-12) & (tr.time < hi)
    assert np.count_nonzero(window) == 900
    expected = meter.rms_about_trend(tr.time[window], tr.columns["shaft_torque_pu"][window])
    assert got["shaft_torque_noise_rms_pu"] == expected
