"""Sampled-data loops as they run (recgen.design.sampled): poles, convergence, margins, failure.

The references here are built independently of recgen.design.sampled:

* an augmented state space on *half* the sample period, discretised by
  ``scipy.signal.cont2discrete`` (ZOH), with the 8.5 ms delay as 17 whole
  half-periods of a shift register (no fractional part to treat), the
  filters from ``scipy.signal.sos2zpk`` / ``zpk2ss`` and the controllers
  updated every second (or fourth) half-period; its map over the frame must
  have the same poles as the module's modified-z-transform assembly on the
  full period;
* the continuous loop's exact-delay roots, found by Newton's method on the
  quasi-polynomial ``det(sI - A - e^{-s Td} b c)``: the sampled resonant pair
  must converge to them as the sample time shrinks.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
from pathlib import Path

import numpy as np
import pytest
import scipy.signal

from recgen import pipeline
from recgen.cli import main
from recgen.commands.common import load_drive
from recgen.design.loop_plant import plant_model, stage_matrices, stage_poles
from recgen.design.notch import design_notch
from recgen.design.rec import design_rec
from recgen.design.sampled import loop_matrices, monodromy, sampled_loop
from recgen.fixedpoint import implement
from recgen.io.resources import example_config
from recgen.models.speed_regulator import speed_gains


@pytest.fixture(scope="module")
def lab():
    drive = load_drive(None)
    rec = design_rec(drive)
    plant = plant_model(drive.mechanics, drive.torque_regulator)
    gains = speed_gains(drive.speed_regulator, drive.mechanics.total_inertia, rec.derate_inner)
    return drive, rec, design_notch(drive), plant, gains


def _stored(filt, variant="f64", t=None):
    if t is not None:
        filt = dataclasses.replace(filt, io=dataclasses.replace(filt.io, sample_time=t))
    _, cascade = pipeline.discretise(filt)
    return implement(cascade, variant).quantised_sos()


def _half_tick_reference(plant, gains, delay, rec_sos, half, every_rec, every_speed):
    """Frame map of the loop on a base of ``half`` s: scipy ZOH, integer delay, own controllers."""
    n_p = plant.a.shape[0]
    ad, bd, *_ = scipy.signal.cont2discrete(
        (plant.a, plant.b[:, None], np.eye(n_p), np.zeros((n_p, 1))), half, method="zoh"
    )
    k = round(delay / half)
    assert abs(k * half - delay) < 1e-12
    z, p, g = scipy.signal.sos2zpk(rec_sos)
    ar, br, cr, dr = scipy.signal.zpk2ss(z, p, g)
    n_r = ar.shape[0]
    # state: plant, delay line u[n-1..n-k], REC state, REC held, integrator, speed held
    n = n_p + k + n_r + 3
    ib, ir = n_p, n_p + k
    ihr, io, ihs = ir + n_r, ir + n_r + 1, ir + n_r + 2
    tau = np.zeros(n)
    tau[:n_p] = plant.c_tau
    wm = np.zeros(n)
    wm[:n_p] = plant.c_w
    t_speed = every_speed * half
    frame = np.lcm(every_rec, every_speed)
    total = np.eye(n)
    for j in range(frame):
        m = np.zeros((n, n))
        if j % every_rec == 0:
            m[ir:ihr, ir:ihr] = ar
            m[ir:ihr, :] += np.outer(br[:, 0], tau)
            m[ihr, :] = dr[0, 0] * tau
            m[ihr, ir:ihr] += cr[0]
        else:
            m[ir:ihr, ir:ihr] = np.eye(n_r)
            m[ihr, ihr] = 1.0
        if j % every_speed == 0:
            u_o = gains.k1 * np.eye(n)[io] - gains.k1 * gains.k2 * wm
            m[ihs, :] = gains.k3 * (u_o - wm)
            m[io, :] = -t_speed * wm
            m[io, io] += 1.0
        else:
            m[io, io] = 1.0
            m[ihs, ihs] = 1.0
        v = m[ihr] + m[ihs]
        m[:n_p, :n_p] = ad
        m[:n_p, ib + k - 1] = bd[:, 0]  # the input applied now is v from k ticks ago
        m[ib, :] = v
        for i in range(1, k):
            m[ib + i, ib + i - 1] = 1.0
        total = m @ total
    return total


def _nonzero_sorted(z):
    z = z[np.abs(z) > 1e-3]
    return z[np.lexsort((z.imag, np.round(np.abs(z), 8)))]


@pytest.mark.parametrize("speed_period", [1e-3, 2e-3])
def test_poles_match_an_independent_half_period_assembly(lab, speed_period):
    """Modified z-transform on 1 ms (8.5 ms = 8 samples + 0.5) == integer delay on 0.5 ms."""
    drive, rec, _, plant, gains = lab
    plant = dataclasses.replace(plant, delay=8.5e-3)
    sos = _stored(rec.filter)
    m = loop_matrices(plant, gains, speed_period, rec_sos=sos, rec_period=1e-3)
    ours = _nonzero_sorted(np.linalg.eigvals(monodromy(m)))
    ref = _half_tick_reference(plant, gains, 8.5e-3, sos, 0.5e-3, 2, round(speed_period / 0.5e-3))
    theirs = _nonzero_sorted(np.linalg.eigvals(ref))
    # the delay line's poles near 0 are sensitive; the loop's own poles agree tightly
    big = theirs[np.abs(theirs) > 0.2]
    for z in big:
        assert np.min(np.abs(ours - z)) < 1e-7 * max(1.0, abs(z))
    assert np.sum(np.abs(ours) > 0.2) == big.size
    assert m.frame_period == pytest.approx(max(1e-3, speed_period))


def _exact_root(cut, delay, s):
    """Newton on det(sI - A - exp(-s Td) b c) from ``s``."""
    n = cut.a.shape[0]

    def f(x):
        return np.linalg.det(
            x * np.eye(n) - cut.a - np.exp(-x * delay) * np.outer(cut.b_ud, cut.c_v)
        )

    for _ in range(60):
        h = 1e-7 * abs(s)
        s = s - f(s) / ((f(s + h) - f(s - h)) / (2 * h))
    return s


def test_sampled_loop_converges_to_the_exact_delay_loop(lab):
    """As T shrinks the sampled resonant pair approaches the continuous exact-delay root."""
    drive, rec, _, plant, gains = lab
    w0 = drive.mechanics.resonance
    band = (0.8 * w0, 1.3 * w0)
    cut = stage_matrices(plant, rec.filter.state_space(), None, gains, "outer")
    pade, _ = stage_poles(cut, plant, "outer")  # Newton starts from the Pade pair
    pairs = [p for p in pade if p.imag > 0 and band[0] < abs(p) < band[1]]
    start = min(pairs, key=lambda p: -p.real / abs(p))
    target = _exact_root(cut, plant.delay, complex(start))
    assert band[0] < abs(target) < band[1]
    errors = []
    for t in (1e-3, 2.5e-4, 6.25e-5):
        s = sampled_loop(
            "f64",
            plant,
            gains,
            t,
            band,
            rec_sos=_stored(rec.filter, t=t),
            rec_period=t,
            margins=False,
        )
        near = min(s.closed_loop_poles, key=lambda p: abs(p - target))
        errors.append(abs(near - target))
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 0.01 * abs(target)
    assert errors[1] / errors[2] > 2.5  # first order in T (the hold's half-sample lag)


def test_gain_margin_is_where_the_lifted_loop_reaches_the_unit_circle(lab):
    """The frequency-response gain margin puts the closed-loop spectral radius at 1."""
    drive, rec, notch, plant, gains = lab
    w0 = drive.mechanics.resonance
    for kw in (
        {"rec_sos": _stored(rec.filter), "rec_period": 1e-3},
        {"notch_sos": _stored(notch.filter)},
    ):
        s = sampled_loop("f64", plant, gains, 1e-3, (20.0, 3 * w0), **kw)
        m = loop_matrices(plant, gains, 1e-3, **kw)
        kappa = 10.0 ** (s.gain_margin_db / 20.0)
        radius = np.max(np.abs(np.linalg.eigvals(monodromy(m, kappa))))
        assert s.stable and radius == pytest.approx(1.0, abs=2e-4)


@pytest.fixture(scope="module")
def floor_run(tmp_path_factory):
    """The lab's delay counted twice: 8 ms as the plant, the REC designed for 8.5 ms.

    Continuous REC loop 0.239 passes the default floor 0.2, sampled 0.177 does not (the
    bookkeeping issue 20 removed from the bundled file, which states the 7.4 ms budget).
    """
    text = example_config("lab_15hp").read_text()
    assert 'delay = "7.4 ms" ' in text and 'design_delay = "8 ms" ' in text
    text = text.replace('delay = "7.4 ms" ', 'delay = "8 ms" ')
    text = text.replace('design_delay = "8 ms" ', "# design_delay removed ")
    cfg = tmp_path_factory.mktemp("floor") / "lab.toml"
    cfg.write_text(text)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["design", str(cfg), "--json", "--draws", "40", "--seed", "7"])
    return rc, json.loads(out.getvalue()), err.getvalue()


def test_quantised_loop_under_the_floor_fails_with_a_sentence(floor_run):
    rc, d, err = floor_run
    assert rc == 1
    assert any(
        "sampled with the f64, f32, q31 and q15 coefficients as stored" in f for f in d["failures"]
    )
    assert "continuous loop passes" in err and "rec.damping_floor 0.2" in err
    assert "rec.design_delay" in err  # the delay fix, not torque_regulator.delay
    assert "torque_regulator.delay" not in err
    # the advice tried on the file names the value (recgen.stages.advise)
    fixes = [f for a in d["advice"] if a["kind"] == "sampled" for f in a["fixes"]]
    assert any(f["field"] == "rec.design_delay" for f in fixes), d["advice"]


def test_design_json_sampled_and_control_chart_contract(floor_run):
    _, d, _ = floor_run
    keys = {"stable", "closed_loop_poles", "min_resonant_damping", "gain_margin_db"}
    for loop in d["loops"]:
        assert set(loop["sampled"]) == {"f64", "f32", "q31", "q15"}
        for entry in loop["sampled"].values():
            assert keys | {"phase_margin_deg"} <= set(entry)
            assert all(len(p) == 2 for p in entry["closed_loop_poles"])
    rec = next(x for x in d["loops"] if x["compensation"] == "rec" and x["configured"])
    # Regression pins, recgen's own figures (the sampled model itself is checked against an
    # independent half-period assembly and the exact-delay root in the tests above). The
    # thesis anchors them only loosely: about 20 % continuous (sec. 8.3), about 10 % on its
    # digital bench; what must hold is that, the delay counted twice, sampling costs damping.
    sampled = rec["sampled"]["q31"]["min_resonant_damping"]
    continuous = rec["sampled_reference"]["continuous"]["min_resonant_damping"]
    assert sampled == pytest.approx(0.177, abs=2e-3)
    assert continuous == pytest.approx(0.239, abs=2e-3)
    assert 0.10 <= sampled < continuous
    assert d["delay_budget"]["plant_delay_s"] == pytest.approx(8e-3)
    assert d["delay_budget"]["design_delay_s"] == pytest.approx(8.5e-3)
    cc = d["control_chart"]
    assert (cc["draws"], cc["seed"], cc["variance"]) == (40, 7, 0.01)
    for comp in ("notch", "rec"):
        for peak in ("speed_peak_db", "torque_peak_db"):
            t = cc[comp][peak]
            assert t["low"] <= t["high"] and set(t) == {"low", "nominal", "high"}
        assert set(cc[comp]["ellipse"]) == {"center", "axes", "angle_deg"}
    # the lab's uncompensated loop is unstable (loops[].stable): no peak, no ellipse of none
    bare = cc["none"]
    assert bare["nominal_stable"] is False and bare["stable_fraction"] == 0.0
    assert bare["torque_peak_db"] == {"low": None, "nominal": None, "high": None}
    assert bare["ellipse"] is None
    assert {"multiplicative_margin", "thesis_lag", "safe_ranges"} <= set(d["chapter7"])


def test_build_sheet_and_design_json_carry_what_runs(lab_build):
    """The lab build (the session's shared one): sections in both sheets, keys in design.json."""
    b = lab_build
    first, second = Path(b["first"]), Path(b["second"])
    md = (first / "sheet.md").read_text()
    html = (first / "sheet.html").read_text()
    for heading in ("What runs: sampled loops", "Chapter 7 margins", "control chart"):
        assert heading in md and heading in html
    assert 'aria-label="control-chart"' in html
    text = (first / "design.json").read_text()
    assert text == (second / "design.json").read_text()  # seeded: byte-identical
    d = json.loads(text)
    rec = next(x for x in d["loops"] if x["compensation"] == "rec" and x["configured"])
    z = rec["sampled"]["q15"]["min_resonant_damping"]
    # the 23.1 %: 7.4 ms plant, the hold exact, the REC designed for 8 ms
    assert z == pytest.approx(0.231, abs=2e-3)
    assert f"| rec 20/10 | q15 | yes | {z:.3f} |" in md  # the sheet prints what design.json holds
    assert d["control_chart"]["draws"] == 500 and set(d["loops"][0]["sampled"]) == {
        "f64",
        "f32",
        "q31",
        "q15",
    }
