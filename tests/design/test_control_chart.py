"""The two-dimensional control chart (thesis ch. 17) and the chapter 7 margins (thesis ch. 7).

Control chart, thesis tables 17-2 / 17-3 (site mill stand; work-torque
regulator 5 r/s closed loop, 10 r/s feedforward for compensation off and the
REC; 10 r/s / 20 r/s for the biquad, sec. 17.5). The thesis tuned its
parameter variance to the site data and never states the plant damping it
simulated with: the nominal uncompensated shaft-torque gain (20 dB, table
17-2) depends on it directly. The test fixes it the way the thesis fixed its
variance, by matching the uncompensated nominal: the damping ratio is
solved (bisection on the nominal plant only) so the uncompensated nominal
peak is 20 dB, and then the biquad's and the REC's nominal peaks and their
differences are *predicted* and compared with 15 dB / 6.5-9 dB and
-5 dB / -13.5 dB, within 2.5 dB (the thesis reads its numbers off ETFE
plots and rounds them).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.stats

from recgen.commands.common import load_drive
from recgen.core.drive import SpeedRegulator
from recgen.core.errors import InputError
from recgen.design.control_chart import (
    CHI2_95_2DOF,
    ChartSampling,
    control_chart,
    ellipse_of,
    read_measured,
)
from recgen.design.loop_plant import plant_model
from recgen.design.margins_ch7 import chapter7_margins, rec_loop_verdict
from recgen.design.notch import design_notch
from recgen.design.rec import design_rec
from recgen.fixedpoint import implement
from recgen.io.resources import example_config
from recgen.pipeline import discretise


def _wt(wc: float, tm: float) -> SpeedRegulator:
    return SpeedRegulator("work_torque", 2 * wc, wc / 2, closed_loop=wc, feedforward=tm)


THESIS_REGS = {"none": _wt(5, 10), "rec": _wt(5, 10), "notch": _wt(10, 20)}


@pytest.fixture(scope="module")
def mill():
    # the thesis' own REC (ch. 17 charts it): designed for the budget's 8 ms, not the
    # example's deliberate 11 ms over-estimate
    drive = load_drive(example_config("mill_stand"))
    drive = dataclasses.replace(drive, rec=dataclasses.replace(drive.rec, design_delay=None))
    rec = design_rec(drive)
    return drive, rec, design_notch(drive)


def _with_damping(drive, zeta):
    m = drive.mechanics
    damping = zeta * 2.0 * math.sqrt(m.stiffness * m.equivalent_inertia)
    return dataclasses.replace(drive, mechanics=dataclasses.replace(m, damping=damping))


def stored_sampling(drive, rec, notch) -> ChartSampling:
    """The chart's sampled check on the f64 sections as stored, every loop at 1 ms and no
    hold taken out (the build's, recgen.vetting.chart_sampling, adds both)."""
    sos = {
        role: implement(discretise(f.filter)[1], "f64").quantised_sos()
        for role, f in (("rec", rec), ("notch", notch))
    }
    return ChartSampling(sos["rec"], sos["notch"], drive.rec.sample_time, drive.notch.sample_time)


def _chart(drive, rec, notch, draws, seed=5, check=True):
    return control_chart(
        drive,
        rec.filter,
        notch.filter,
        rec.derate_inner,
        draws,
        seed,
        regulators=THESIS_REGS,
        sampling=stored_sampling(drive, rec, notch),
        check=check,
    )


def thesis_damping(drive, rec, notch) -> float:
    """The damping ratio that puts the uncompensated nominal torque peak at 20 dB (table 17-2)."""
    lo, hi = 1e-3, 0.2  # uncompensated nominal torque peak falls with damping
    for _ in range(30):
        mid = math.sqrt(lo * hi)
        nominal = _chart(_with_damping(drive, mid), rec, notch, 3, check=False).charts["none"]
        lo, hi = (mid, hi) if nominal.torque_peak_db.nominal > 20.0 else (lo, mid)
    return math.sqrt(lo * hi)


@pytest.fixture(scope="module")
def thesis_chart(mill):
    drive, rec, notch = mill
    zeta = thesis_damping(drive, rec, notch)
    return zeta, _chart(_with_damping(drive, zeta), rec, notch, 2000)


def test_thesis_tables_17_2_and_17_3(thesis_chart):
    zeta, cc = thesis_chart
    assert 0.005 < zeta < 0.06  # a lightly damped mill, as the site data showed
    none, notch, rec = (cc.charts[c].torque_peak_db for c in ("none", "notch", "rec"))
    assert none.nominal == pytest.approx(20.0, abs=0.05)  # fixed by the choice of zeta
    assert notch.nominal == pytest.approx(15.0, abs=2.5)  # table 17-2: biquad 15 dB
    assert 6.5 - 1.0 <= rec.nominal <= 9.0 + 1.0  # tables 17-1 / 17-2: 9 dB / 6.5 dB
    diff = cc.differences_db()
    assert diff["notch"]["torque_peak_db"] == pytest.approx(-5.0, abs=2.5)  # table 17-3
    assert diff["rec"]["torque_peak_db"] == pytest.approx(-13.5, abs=2.5)
    # the REC narrows the spread most (the thesis' +-2.2 dB against the biquad's +-6.9 dB)
    spread = {
        c: cc.charts[c].torque_peak_db.high - cc.charts[c].torque_peak_db.low for c in cc.charts
    }
    assert spread["rec"] < spread["notch"] < spread["none"]


def test_ellipse_against_scipy_chi2_and_numpy(thesis_chart):
    _, cc = thesis_chart
    ch = cc.charts["none"]
    c2 = scipy.stats.chi2.ppf(0.95, 2)
    assert CHI2_95_2DOF == pytest.approx(c2, rel=1e-12)
    # the ellipse is over the stable draws only (an unstable draw's peak is no gain)
    assert 0 < ch.unstable_draws < ch.stable.size
    x, y = ch.speed_db[ch.stable], ch.torque_db[ch.stable]
    cov = np.cov(x, y)
    lam = np.sort(np.linalg.eigvalsh(cov))[::-1]
    assert ch.ellipse.axes == pytest.approx(tuple(np.sqrt(c2 * lam)), rel=1e-9)
    assert ch.ellipse.center == pytest.approx((x.mean(), y.mean()))
    # the low/high of the table are the ellipse's shadow on each axis
    half = math.sqrt(c2 * cov[1, 1])
    assert ch.torque_peak_db.high - ch.torque_peak_db.low == pytest.approx(2 * half)


def test_ellipse_of_a_known_gaussian():
    """A correlated Gaussian of known covariance: axes, angle and coverage about 95 %."""
    rng = np.random.default_rng(0)
    cov = np.array([[4.0, 1.5], [1.5, 1.0]])
    pts = rng.multivariate_normal([1.0, -2.0], cov, size=20000)
    ell, sample_cov = ellipse_of(pts[:, 0], pts[:, 1])
    lam, vec = np.linalg.eigh(cov)
    assert ell.axes[0] == pytest.approx(math.sqrt(CHI2_95_2DOF * lam[1]), rel=0.02)
    expect = (math.degrees(math.atan2(vec[1, 1], vec[0, 1])) + 90.0) % 180.0 - 90.0
    assert ell.angle_deg == pytest.approx(expect, abs=1.0)
    inside = np.mean([ell.contains(x, y, sample_cov) for x, y in pts[:2000]])
    assert inside == pytest.approx(0.95, abs=0.015)


def test_seeded_draws_are_byte_identical(mill):
    drive, rec, notch = mill
    a = _chart(drive, rec, notch, 300, seed=11).to_dict()
    b = _chart(drive, rec, notch, 300, seed=11).to_dict()
    c = _chart(drive, rec, notch, 300, seed=12).to_dict()
    assert repr(a) == repr(b)
    assert a["none"]["ellipse"] != c["none"]["ellipse"]


def test_measured_csv(tmp_path, mill):
    drive, rec, notch = mill
    path = tmp_path / "site.csv"
    path.write_text("compensation,speed_peak_db,torque_peak_db\nrec,-20,5\nnone,0,80\n")
    measured = read_measured(path)
    # stability left unchecked: every draw counts (the CSV is what is tested here)
    cc = control_chart(
        drive, rec.filter, notch.filter, rec.derate_inner, 200, measured=measured, check=False
    )
    assert cc.charts["none"].measured_inside == (False,)  # 80 dB: far outside
    path.write_text("compensation,speed,torque\nrec,1,2\n")
    with pytest.raises(InputError, match="compensation,speed_peak_db,torque_peak_db"):
        read_measured(path)


@pytest.fixture(scope="module")
def lab_k1():
    """The lab REC of chapter 7 (before the output gain of sec. 8.3: k = 1), both dynamics."""
    drive = load_drive(None)
    # k = 1 and the thesis' 20 % criterion (the example's own floor is for the sampled loops)
    rec = dataclasses.replace(drive.rec, output_gain=1.0, damping_floor=0.2)
    drive = dataclasses.replace(drive, rec=rec)
    out = {}
    for dyn in ("compensator", "estimator"):
        d = dataclasses.replace(drive, rec=dataclasses.replace(drive.rec, dynamics=dyn))
        out[dyn] = (d, design_rec(d).filter)
    return out


def test_thesis_7_2_estimator_dynamics_unstable_at_10_ms(lab_k1):
    """Sec. 7.2: at 10 ms plant delay (designed for 8) estimator dynamics fail, compensator not."""
    for dyn, expect in (("compensator", True), ("estimator", False)):
        drive, rec = lab_k1[dyn]
        tr = dataclasses.replace(drive.torque_regulator, delay=10e-3)
        _, _, exact = rec_loop_verdict(plant_model(drive.mechanics, tr), rec, (20.0, 900.0))
        assert exact is expect, dyn


def test_thesis_7_5_stiffness_range_and_the_margins_table(lab_k1):
    """Sec. 7.5: compensator dynamics keep 20 % damping for stiffness about 80-130 %."""
    drive, rec = lab_k1["compensator"]
    c = chapter7_margins(drive, rec, points=3)
    ranges = {s.dynamics: s for s in c.safe_ranges}
    assert set(ranges) == {"compensator", "estimator"} and ranges["compensator"].designed
    lo, hi = ranges["compensator"].stiffness_ratio
    assert lo == pytest.approx(0.80, abs=0.05) and hi == pytest.approx(1.30, abs=0.05)
    # sec. 7.2's verdict again, as the table's largest exactly stable delay
    assert ranges["compensator"].max_delay_exact_s > 10e-3 > ranges["estimator"].max_delay_exact_s
    # eq. 7.17 with E = -s/(s+a): margin_db > 0 is the small-gain guarantee, so stability follows
    for p in c.lag_sweep:
        if p.margin_db > 0.0:
            assert p.stable_exact_delay
    assert c.thesis_lag.lag_rad_s == 300.0
    assert c.lag_sweep[-1].ratio_to_resonance == pytest.approx(30.0)
