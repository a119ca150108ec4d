"""One speed-loop rate: ``[speed_regulator] sample_time`` read by the vetting and the simulation.

The figures compared are independent: the sampled vetting's least resonant
damping is an eigenvalue of the lifted loop (recgen.design.sampled), the
simulation's a modal fit of a time trace of the whole nonlinear loop
(recgen.simulate, plant at 18 kHz, the generated C in it). They agree only
if both close the same loop at the same rates.
"""

from __future__ import annotations

import json
import math
import re
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from _shared_builds import shared_example_build

from recgen.cli import main
from recgen.config import parse_config
from recgen.core.errors import InputError
from recgen.core.scenarios import Scenario, SimSettings, settings_of
from recgen.io.resources import example_config
from recgen.simulate.metrics import resonant_modes, run_metrics
from recgen.simulate.runner import design_filters, run_scenario

EXAMPLES = sorted(p.stem for p in Path(example_config("lab_15hp")).parent.glob("*.toml"))
#: A small load step at half speed: every loop stays linear (nothing clamps).
SMALL_STEP = Scenario("small_load_step", duration=1.1, speed=0.5, load_step=0.001)
COMPENSATIONS = {"none": "off", "notch": "notch", "rec": "rec"}

STAND = """
[drive]
name = "stand"
[mechanics]
resonance = "18 Hz"
antiresonance = "{wz} rad/s"
inertia = 0.71
[torque_regulator]
bandwidth = "200 rad/s"
delay = "4 ms"
pade_order = 1
[speed_regulator]
type = "conventional"
inner = "25 rad/s"
outer = "8 rad/s"
{speed}
[notch]
frequency = "110 rad/s"
numerator_damping = 0.1
denominator_damping = 0.2
{notch}
"""


def _stand(speed: str = "", notch: str = 'sample_time = "1 ms"', extra: str = "") -> str:
    """The issue's 3 MW test stand: J2/J1 1.5 (wz = w0 sqrt(J1/JT)), 18 Hz, 4 ms, 25/8 rad/s."""
    wz = 2.0 * math.pi * 18.0 * math.sqrt(1.0 / 2.5)
    return STAND.format(wz=f"{wz:.9g}", speed=speed, notch=notch) + extra


# ---------------------------------------------------------------- the drive-file key


@pytest.mark.parametrize(
    ("text", "period"),
    [('"180 Hz"', 1.0 / 180.0), ('"5 ms"', 5e-3), ('"1 kHz"', 1e-3), ('"2 ms"', 2e-3)],
)
def test_sample_time_takes_a_time_or_a_rate(text, period):
    drive = parse_config(_stand(speed=f"sample_time = {text}"))
    assert drive.speed_regulator.sample_time == pytest.approx(period, rel=1e-12)
    assert drive.speed_sample_time == pytest.approx(period, rel=1e-12)
    assert drive.speed_sample_time_source == "[speed_regulator] sample_time"


def test_default_is_the_notch_sample_time():
    drive = parse_config(_stand(notch='sample_time = "2 ms"'))
    assert drive.speed_regulator.sample_time is None
    assert drive.speed_sample_time == pytest.approx(2e-3)
    assert drive.speed_sample_time_source == "default: notch.sample_time"
    assert parse_config(_stand(notch="")).speed_sample_time == pytest.approx(1e-3)


@pytest.mark.parametrize(
    ("speed", "extra", "needles"),
    [
        ('sample_time = "2 kg"', "", ["[speed_regulator] sample_time", '"180 Hz"']),
        ('sample_time = "0 Hz"', "", ["[speed_regulator] sample_time", "positive"]),
        ('sample_time = "1 s"', "", ["[speed_regulator] sample_time", "at most 0.1 s"]),
        ("sample_time = 0.001", "", ["[speed_regulator] sample_time", "with a unit"]),
        # 5.56 ms is 100.08 steps of the 18 kHz plant: the rate must be exact
        ('sample_time = "5.56 ms"', "", ["[speed_regulator] sample_time", "plant_rate"]),
        (
            'sample_time = "180 Hz"',
            '[simulation]\nspeed_regulator_rate = "360 Hz"\n',
            ["[simulation] speed_regulator_rate", "[speed_regulator] sample_time", "deprecated"],
        ),
    ],
)
def test_bad_sample_times_are_refused_naming_the_fields(speed, extra, needles):
    with pytest.raises(InputError) as err:
        parse_config(_stand(speed=speed, extra=extra))
    for needle in needles:
        assert needle in str(err.value)


def test_deprecated_simulation_rate_alone_sets_the_one_rate(tmp_path, capsys):
    text = _stand(extra='[simulation]\nspeed_regulator_rate = "360 Hz"\n')
    drive = parse_config(text)
    assert drive.speed_sample_time == pytest.approx(1.0 / 360.0, rel=1e-12)
    assert drive.speed_sample_time_source.startswith("[simulation] speed_regulator_rate")
    assert drive.simulation.speed_regulator_rate_hz is None  # one rate: the drive's
    (warning,) = drive.config_warnings
    assert "deprecated" in warning and '[speed_regulator] sample_time = "360 Hz"' in warning
    path = tmp_path / "stand.toml"
    path.write_text(text)
    assert main(["inspect", str(path)]) == 0
    assert "warning" in capsys.readouterr().err
    # the same rate stated twice: accepted, the repetition warned about
    both = parse_config(
        _stand(
            speed='sample_time = "360 Hz"', extra='[simulation]\nspeed_regulator_rate = "360 Hz"\n'
        )
    )
    assert both.speed_sample_time == pytest.approx(1.0 / 360.0) and both.config_warnings


def test_the_simulation_runs_the_speed_regulator_at_the_drives_rate():
    drive = parse_config(_stand(speed='sample_time = "180 Hz"'))
    tr = run_scenario(
        drive, Scenario("s", duration=0.1, speed=0.5, speed_step=0.01, speed_step_time=0.01)
    )
    # the torque reference (off: the regulator's held output) changes only on its ticks
    v = tr.columns["torque_reference_pu"]
    changes = np.nonzero(np.diff(v))[0] + 1
    assert changes.size > 3 and np.all(changes % 100 == 0)  # 18 kHz / 180 Hz = 100 steps
    assert tr.frame_steps == 100


# ---------------------------------------------------------------- the modal fit


def test_modal_fit_recovers_known_modes():
    """Two damped sines plus a constant, read at 1 ms: poles to 1e-8, amplitudes to 1e-8."""
    t = np.arange(400) * 1e-3
    p1, p2 = complex(-0.1 * 300.0, 300.0 * math.sqrt(0.99)), complex(-0.3 * 70.0, 70.0 * 0.954)
    y = 0.4 + 0.02 * np.exp(p1.real * t) * np.cos(p1.imag * t + 0.3)
    y += 0.05 * np.exp(p2.real * t) * np.sin(p2.imag * t)
    found = sorted(
        ((p, a) for p, a in resonant_modes(y, 1e-3) if p.imag > 0), key=lambda m: abs(m[0])
    )
    assert len(found) == 2
    (q2, a2), (q1, a1) = found
    assert q1 == pytest.approx(p1, rel=1e-8) and q2 == pytest.approx(p2, rel=1e-8)
    assert a1 == pytest.approx(0.02, rel=1e-6) and a2 == pytest.approx(0.05, rel=1e-6)


# ---------------------------------------------------------------- design and simulation agree


def _frame(*periods: float) -> float:
    """Least common multiple of sample periods (s): 1/180 s and 1 ms make 50 ms."""
    fr = [Fraction(p).limit_denominator(10**6) for p in periods]
    num = math.lcm(*(f.numerator for f in fr))
    return num / math.gcd(*(f.denominator for f in fr))


def _sampled_least(loop: dict) -> tuple[float, float]:
    """(damping, natural frequency) of the sampled f64 loop's least damped pair in its band."""
    lo, hi = loop["resonant_band_rad_s"]
    pairs = []
    for x, im in loop["sampled"]["f64"]["closed_loop_poles"]:
        wn = math.hypot(x, im)
        if im > 0.0 and lo <= wn <= hi:
            pairs.append((-x / wn, wn))
    return min(pairs)


@pytest.mark.parametrize("name", EXAMPLES)
def test_simulated_damping_matches_the_sampled_vetting(tmp_path_factory, name):
    """The load step's least damped mode in simulate = the sampled vetting's, per compensation.

    Every example's vetting samples the plant the drive has, the one simulate runs: the
    two-inertia examples their design plant, ``mill_multimass`` its full eight-inertia
    chain (not the equivalent two-inertia model its REC is designed on). The figures agree
    to 1e-4 (damping) and 1e-4 relative (frequency) for all of them; for the chain the
    vetting says so (``sampled_reference.plant``).
    """
    rc, out = shared_example_build(tmp_path_factory, name)
    design = json.loads((out / "design.json").read_text())
    drive = parse_config(example_config(name).read_text(), str(example_config(name)))
    settings = settings_of(drive)
    assert settings.tach == "ideal" and settings.adc_bits is None
    designed = design_filters(drive)
    w0 = drive.mechanics.resonance
    band = (2.0 * drive.speed_regulator.outer, 3.0 * w0)
    for loop in design["loops"]:
        if not loop["configured"] or loop["plant"] != "two-inertia":
            continue
        comp = loop["compensation"]
        plant = "two-inertia" if drive.multimass is None else "multi-mass"
        assert loop["sampled_reference"]["plant"] == plant
        assert loop["sampled"]["f64"]["frame_period_s"] == pytest.approx(drive.speed_sample_time)
        zeta, wn = _sampled_least(loop)
        tr = run_scenario(
            drive,
            SMALL_STEP,
            compensation=COMPENSATIONS[comp],
            settings=settings,
            designed=designed,
        )
        m = run_metrics(tr, SMALL_STEP, w0, band)
        assert m["torque_limit_s"] == m["rate_clamp_s"] == m["dac_clamp_s"] == 0.0
        assert m["resonant_damping"] == pytest.approx(zeta, abs=1e-4), comp
        assert m["resonant_frequency_rad_s"] == pytest.approx(wn, rel=1e-4), comp
        if drive.multimass is not None and comp != "none":  # the sheet says where they part
            chain = loop["sampled_reference"]["continuous"]["min_resonant_damping"]
            run = loop["sampled"]["f64"]["min_resonant_damping"]
            line = (
                f"{comp} 20/10: least resonant damping {loop['min_resonant_damping']:.3f} on "
                f"the equivalent (continuous), {chain:.3f} on the chain (continuous), "
                f"{run:.3f} on the chain as sampled (f64)"
            )
            sheet = (out / "sheet.md").read_text()
            assert "sampled on the full multi-mass chain (8 inertias" in sheet
            assert line in sheet and "why they differ" in sheet


@pytest.mark.parametrize(
    ("speed", "notch"),
    [
        ('sample_time = "180 Hz"', 'sample_time = "1 ms"'),  # the stand at its rate
        ('sample_time = "2 ms"', 'sample_time = "1 ms"'),  # notch faster than the regulator
        ('sample_time = "1 ms"', 'sample_time = "2 ms"'),  # notch slower
    ],
)
def test_multi_rate_loops_match_the_simulation(speed, notch):
    """Speed regulator, notch and REC at their own rates: the vetting lifts what simulate runs.

    At 180 Hz against the filters' 1 ms the frame is 50 ms (Nyquist 63 rad/s): the
    resonance (about 140 rad/s) is found on its own branch, not folded.
    """
    from recgen.design.loop_vetting import vet_drive
    from recgen.pipeline import make_build
    from recgen.simulate.runner import DesignedFilters
    from recgen.vetting import vet_sampled

    drive = parse_config(_stand(speed=speed, notch=notch))
    build = make_build(drive, ("f64",), vet=False)
    rec, notch_filter = build.rec.filter, build.notch.filter
    loops = vet_drive(drive, rec, build.rec.derate_inner, notch_filter)
    impls = {(f.role, "f64"): f.implementations["f64"] for f in build.filters}
    sampled = vet_sampled(drive, loops, rec, notch_filter, ("f64",), implementations=impls)
    designed = DesignedFilters.of(build)
    w0 = drive.mechanics.resonance
    band = (2.0 * drive.speed_regulator.outer, 3.0 * w0)
    sc = Scenario("small", duration=2.5, speed=0.5, load_step=0.001)
    for s in sampled:
        if not s.configured:
            continue
        vetted = s.variants["f64"]
        periods = [drive.speed_sample_time]
        if s.compensation != "none":
            periods.append((drive.rec if s.compensation == "rec" else drive.notch).sample_time)
        assert vetted.frame_period_s == pytest.approx(_frame(*periods))
        tr = run_scenario(drive, sc, compensation=COMPENSATIONS[s.compensation], designed=designed)
        m = run_metrics(tr, sc, w0, band)
        assert m["torque_limit_s"] == 0.0
        assert m["resonant_damping"] == pytest.approx(vetted.min_resonant_damping, abs=1e-3)
        # the resonance on its own branch, never folded under the 50 ms frame's 63 rad/s
        assert 0.9 * w0 < m["resonant_frequency_rad_s"] < band[1], s.compensation


# ---------------------------------------------------------------- the torque-limit flag


def test_torque_limit_counts_the_speed_regulators_clamp():
    """A ramp the regulator cannot follow: its output sits at the limit, and the flag says so.

    Uncompensated, the torque reference is the regulator's held output, so the
    steps where it equals the 2 pu limit exactly are the steps the regulator
    clamps (before the fix the flag read 0 there: the final clamp never acted).
    """
    drive = parse_config(example_config("lab_15hp").read_text())
    ramp = Scenario(
        "steep", duration=1.0, speed=0.0, ramp_to=2.0, ramp_start=0.1, ramp_duration=0.2
    )
    settings = SimSettings()
    for engine in ("c", "python"):
        tr = run_scenario(drive, ramp, settings=settings, engine=engine)
        at_limit = np.abs(tr.columns["torque_reference_pu"]) == settings.torque_limit
        assert at_limit.sum() > 500  # 28 ms of 1 s
        assert np.array_equal(tr.columns["torque_limit"] == 1.0, at_limit)
        m = run_metrics(tr, ramp, drive.mechanics.resonance)
        assert m["torque_limit_s"] == pytest.approx(at_limit.sum() * tr.step)
    # a load step beyond the limit: the clamp acts after the event, no free response to fit
    big = Scenario("big", duration=1.0, speed=0.5, load_step=2.5)
    m = run_metrics(run_scenario(drive, big), big, drive.mechanics.resonance)
    assert m["torque_limit_s"] > 0.0 and m["resonant_damping"] is None


def test_torque_limit_counts_the_regulator_clamp_under_the_rec():
    """With the REC in the loop the reference can sit under the limit while the regulator clamps."""
    # the lab at 8 ms (as when the case was found): there the REC's output opposes the
    # clamped regulator's for part of the step, the case the flag must not miss
    text = example_config("lab_15hp").read_text().replace('delay = "7.4 ms"', 'delay = "8 ms"')
    drive = parse_config(re.sub(r"^design_delay = .*$", "", text, count=1, flags=re.M))
    step = Scenario("big", duration=0.6, speed=0.5, speed_step=1.0, speed_step_time=0.1)
    tr = run_scenario(drive, step, compensation="rec", engine="python")
    v = tr.columns["torque_reference_pu"]
    rec = tr.columns["rec_output_pu"]
    flagged = tr.columns["torque_limit"] == 1.0
    regulator_at_limit = np.abs(v - rec) >= 2.0 - 1e-12  # v = regulator + REC when unclamped
    assert np.any(flagged & (np.abs(v) < 2.0))  # the old flag missed these
    assert np.all(flagged[regulator_at_limit])
