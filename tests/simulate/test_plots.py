"""Simulation figures a drive engineer reads (issue 27): TAF per load event, the speed
step's overshoot, rise time and t63, and the sensor noise the loop passes on.

Every expected number is computed here from the run's own trace with plain numpy, by the
definitions in docs/commands.md (`recgen simulate`), not by recgen.simulate.metrics.
"""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

from recgen.config import parse_config
from recgen.core.scenarios import Scenario, SimSettings
from recgen.io.resources import example_config
from recgen.sheet.simulation import noise_gain_sentence
from recgen.simulate import run_scenario
from recgen.simulate.metrics import run_metrics
from recgen.simulate.runner import design_filters

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")

LAB = example_config("lab_15hp").read_text(encoding="utf-8")

#: The strip enters (80 % load over 20 ms from 0.2 s) and leaves (tail-out at 0.5 s).
ROLL_BITE = Scenario(
    "roll_bite",
    duration=0.8,
    speed=1.0,
    load_step=0.8,
    load_step_time=0.2,
    load_rise_time=0.02,
    load_drop_time=0.5,
)


@pytest.fixture(scope="module")
def lab():
    drive = parse_config(LAB, "lab_15hp.toml")
    return drive, design_filters(drive)


def _run(lab, scenario, compensation="rec", settings=None):
    drive, designed = lab
    kw = {} if settings is None else {"settings": settings}
    tr = run_scenario(drive, scenario, compensation=compensation, designed=designed, **kw)
    return tr, run_metrics(tr, scenario, drive.mechanics.resonance)


def _hand_taf(tr, start, end, change, resonance):
    """Peak of the shaft torque's change over [start, end), from its mean over the period before."""
    t, tau = tr.columns["time_s"], tr.columns["shaft_torque_pu"]
    n = int(round(2 * math.pi / resonance / tr.step))
    before = tau[(t < start - 1e-12)][-n:]
    window = (t >= start - 1e-12) & (t < end - 1e-12)
    rel = (tau[window] - before.mean()) / change
    k = int(np.argmax(rel))
    return rel[k], t[window][k]


def test_taf_per_event_on_rise_plateau_drop(lab):
    """A load that rises and drops within the run: one TAF per change, the run's the largest."""
    drive = lab[0]
    w0 = drive.mechanics.resonance
    tr, m = _run(lab, ROLL_BITE, "rec")
    events = m["taf_events"]
    assert [e["load_change_pu"] for e in events] == [0.8, -0.8]
    rise, t_rise = _hand_taf(tr, 0.2, 0.5, 0.8, w0)
    drop, t_drop = _hand_taf(tr, 0.5, 0.8, -0.8, w0)
    assert events[0]["taf"] == pytest.approx(rise, rel=1e-9)
    assert events[0]["peak_time_s"] == pytest.approx(t_rise)
    assert events[1]["taf"] == pytest.approx(drop, rel=1e-9)
    assert events[1]["peak_time_s"] == pytest.approx(t_drop)
    assert m["taf"] == pytest.approx(max(rise, drop))
    # a torque amplification, not peak over the near-zero torque after tail-out
    assert 1.0 < m["taf"] < 2.0
    tail = tr.columns["shaft_torque_pu"][int(0.9 * tr.columns["time_s"].size) :]
    assert abs(tail.mean()) < 0.05  # what the old definition divided by


def test_taf_on_a_step(lab):
    """A plain load step: one event to the end of the run, TAF by hand."""
    sc = Scenario("step", duration=0.6, speed=0.5, load_step=0.5, load_step_time=0.1)
    tr, m = _run(lab, sc, "rec")
    (event,) = m["taf_events"]
    hand, _ = _hand_taf(tr, 0.1, 0.6, 0.5, lab[0].mechanics.resonance)
    assert event["taf"] == pytest.approx(hand, rel=1e-9) and m["taf"] == event["taf"]


def test_no_load_change_has_no_taf(lab):
    sc = Scenario("sstep", duration=0.6, speed=0.5, speed_step=0.025, speed_step_time=0.1)
    _, m = _run(lab, sc, "rec")
    assert m["taf"] is None and m["taf_events"] == []


def test_speed_step_figures_by_hand(lab):
    """Overshoot, 10-90 % rise and t63 of the motor speed over the step."""
    sc = Scenario("sstep", duration=0.8, speed=0.5, speed_step=0.025, speed_step_time=0.1)
    tr, m = _run(lab, sc, "notch")
    t, w = tr.columns["time_s"], tr.columns["motor_speed_pu"]
    i0 = int(np.searchsorted(t, 0.1 - 1e-12))
    y = (w[i0:] - w[i0 - 1]) / 0.025
    tt = t[i0:] - 0.1
    assert m["speed_overshoot_pct"] == pytest.approx(100 * (y.max() - 1), abs=1e-9)
    t10 = tt[np.argmax(y >= 0.1)]
    t90 = tt[np.argmax(y >= 0.9)]
    assert m["rise_time_s"] == pytest.approx(t90 - t10)
    assert m["t63_s"] == pytest.approx(tt[np.argmax(y >= 1 - math.exp(-1))])
    # the loop's outer rate is 10 rad/s: t63 of a first-order loop there would be 0.1 s
    assert 0.03 < m["t63_s"] < 0.3


def test_noise_rms_and_the_rec_noise_gain(lab):
    """With A/D noise on the shaft-torque sensor the REC passes more of it to the torque
    reference than the loop without it (the thesis' noise-gain trade-off); the figure is the
    rms about the trend over the steady stretch before the load step."""
    noisy = SimSettings(adc_noise=0.01, seed=3)
    sc = Scenario("quiet_then_step", duration=0.5, speed=0.5, load_step=0.5, load_step_time=0.3)
    runs = []
    for comp in ("off", "rec"):
        tr, m = _run(lab, sc, comp, settings=noisy)
        t, ref = tr.columns["time_s"], tr.columns["torque_reference_pu"]
        mask = (t >= 0.06) & (t < 0.3)
        fit = np.polyval(np.polyfit(t[mask], ref[mask], 1), t[mask])
        hand = float(np.sqrt(np.mean((ref[mask] - fit) ** 2)))
        assert m["torque_reference_noise_rms_pu"] == pytest.approx(hand, rel=1e-6)
        assert m["noise_window_s"] == [pytest.approx(0.06), pytest.approx(0.3)]
        runs.append({"scenario": sc.name, "compensation": comp, **m})
    off, rec = (r["torque_reference_noise_rms_pu"] for r in runs)
    # ideal tach: without the REC the shaft-torque sensor is in no loop, so none of its noise
    # reaches the torque reference; the REC feeds it through its gain at high frequency
    assert off == pytest.approx(0.0, abs=1e-12)
    assert rec > 1e-3
    sentence = noise_gain_sentence(runs)
    assert f"{rec:.3g} pu rms" in sentence and "(off)" in sentence


def test_sheet_contents_line_lists_every_numbered_section(lab_build):
    """The sheet's contents line names every numbered section it renders, in order, and the
    sign-off; each link points at a section that exists."""
    import re
    from pathlib import Path

    html = (Path(lab_build["first"]) / "sheet.html").read_text(encoding="utf-8")
    nav = html[html.index('<nav class="toc">') : html.index("</nav>")]
    links = re.findall(r'<a href="#([^"]+)">([^<]+)</a>', nav)
    body = html[html.index("</nav>") :]
    numbered = re.findall(r'<section[^>]*id="([^"]+)"[^>]*>\s*<h2>(\d+) ', body)
    assert [n for _, n in numbered] == [str(i) for i in range(1, len(numbered) + 1)]
    assert [(a, t.split()[0]) for a, t in links if t[0].isdigit()] == numbered
    assert ("signoff", "Sign-off") in links
    assert "simulation" in dict(links)  # "8 Time simulation" since the build simulates
    for anchor, _ in links:
        assert f'id="{anchor}"' in body


def test_noise_spectrum_plot_only_with_noise():
    """The plots carry the steady-state noise spectra when a sensor is noisy, not otherwise."""
    from recgen.simulate.plots import scenario_plots
    from recgen.simulate.session import simulate_runs

    text = LAB + (
        "\n[simulation]\nadc_noise = 0.01\n\n[[simulation.scenario]]\n"
        'name = "quiet"\nduration = "0.3 s"\nload_step = 0.5\nload_step_time = "0.2 s"\n'
    )
    drive = parse_config(text, "noisy.toml")
    session = simulate_runs(drive, ("quiet",), ("off", "rec"))
    files = scenario_plots(session)
    assert "quiet_noise.svg" in files and files["quiet_noise.svg"].lstrip().startswith("<")
    clean = simulate_runs(parse_config(LAB, "lab.toml"), ("speed_step",), ("off",))
    assert not any(k.endswith("_noise.svg") for k in scenario_plots(clean))
