"""The control chart sees instability (issue 20, deliverable 5), against independent checks.

Each draw's closed loop is checked: here the draws are drawn again from the
documented recipe (nominal x (1 + e), e normal, one seeded generator) and
each loop is built again without recgen's loop assembly, the continuous one
with python-control (Pade delay, ``control.feedback``) and the sampled one
with numpy/scipy (``scipy.signal.cont2discrete`` for the held input, a shift
register for the whole samples of the delay, the outer integrator by forward
rectangle); their verdicts must be the chart's, draw by draw. The stable
share's interval is checked against scipy's ``binomtest``; the verdict (a
compensated loop over ``[chart] max_unstable`` fails, exit 1), the
``[chart]`` section (exit 2 for bad values) and the sheet's cells are
checked on the command line.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import math
import re

import control
import numpy as np
import pytest
import scipy.linalg
import scipy.signal
import scipy.stats

from recgen.cli import main
from recgen.commands.common import load_drive
from recgen.config import parse_config
from recgen.core.drive import SpeedRegulator
from recgen.design.control_chart import (
    ChartSampling,
    chart_settings,
    control_chart,
    wilson_interval,
)
from recgen.design.notch import design_notch
from recgen.design.rec import design_rec
from recgen.fixedpoint import implement
from recgen.io.resources import example_config
from recgen.models.speed_regulator import speed_gains
from recgen.pipeline import discretise

#: Work-torque regulator, wc 10 rad/s with a 20 rad/s feedforward, for all three loops.
WT_10_20 = SpeedRegulator("work_torque", 20.0, 5.0, closed_loop=10.0, feedforward=20.0)
REGS = {c: WT_10_20 for c in ("none", "notch", "rec")}
BRUTE_DRAWS = 40


def _with_damping(drive, zeta):
    m = drive.mechanics
    damping = zeta * 2.0 * math.sqrt(m.stiffness * m.equivalent_inertia)
    return dataclasses.replace(drive, mechanics=dataclasses.replace(m, damping=damping))


def _sampling(drive, rec, notch) -> ChartSampling:
    sos = {
        role: implement(discretise(f.filter)[1], "f64").quantised_sos()
        for role, f in (("rec", rec), ("notch", notch))
    }
    return ChartSampling(sos["rec"], sos["notch"], drive.rec.sample_time, drive.notch.sample_time)


@pytest.fixture(scope="module")
def mill():
    drive = load_drive(example_config("mill_stand"))
    rec, notch = design_rec(drive), design_notch(drive)
    return drive, rec, notch, _sampling(drive, rec, notch)


@pytest.fixture(scope="module")
def stand(mill):
    """The mill stand at wc 10 / Tm 20, damped so its uncompensated nominal torque peak is 20 dB.

    The thesis' table 17-2 figure; the nominal loop is stable, about a fifth
    of the drawn plants are not.
    """
    drive, rec, notch, _ = mill
    lo, hi = 1e-3, 0.3
    for _ in range(30):
        mid = math.sqrt(lo * hi)
        cc = control_chart(
            _with_damping(drive, mid), rec.filter, notch.filter, rec.derate_inner, 3,
            regulators=REGS, check=False,
        )  # fmt: skip
        peak = cc.charts["none"].torque_peak_db.nominal
        lo, hi = (mid, hi) if peak > 20.0 else (lo, mid)
    return _with_damping(drive, math.sqrt(lo * hi))


def _draws(drive, draws: int, seed: int, variance: float) -> np.ndarray:
    """The drawn plants as the chart documents them: (Tr, Td, K, J1, J2) x max(1 + e, 1e-3),
    Td the continuous loops' delay (plant delay + the REC hold's half sample, delay budget)."""
    from recgen.design.delay_budget import loop_regulator

    m, tr = drive.mechanics, loop_regulator(drive)
    nominal = np.array([tr.bandwidth, tr.delay, m.stiffness, m.motor_inertia, m.load_inertia])
    e = np.random.default_rng(seed).standard_normal((draws, 5)) * math.sqrt(variance)
    return nominal * np.maximum(1.0 + e, 1e-3)


def _plant(row, damping):
    """Torque lag and two-inertia mechanics: x = (T, w1, w2, twist), in u, out (tau_s, w1)."""
    tr, _, k, j1, j2 = row
    a = np.array(
        [
            [-tr, 0.0, 0.0, 0.0],
            [1.0 / j1, -damping / j1, damping / j1, -k / j1],
            [0.0, damping / j2, -damping / j2, k / j2],
            [0.0, 1.0, -1.0, 0.0],
        ]
    )
    b = np.array([[tr], [0.0], [0.0], [0.0]])
    c = np.array([[0.0, damping, -damping, k], [0.0, 1.0, 0.0, 0.0]])
    return a, b, c


def _pade_stable(row, damping, gains, comp, rec, notch, order=6) -> tuple[bool, float]:
    """python-control: the continuous loop with a Pade delay; (stable, largest real part)."""
    a, b, c = _plant(row, damping)
    num, den = control.pade(row[1], order)
    plant = control.ss(a, b, c, np.zeros((2, 1))) * control.ss(control.tf(num, den))
    s = control.tf("s")
    c_o = gains.k1 * (1 / s + gains.k2) if gains.kind == "conventional" else gains.k1 / s
    speed = control.ss(gains.k3 * (1 + c_o))
    if comp == "notch":
        speed = speed * control.ss(control.zpk(notch.zeros, notch.poles, notch.gain))

    def static(d):
        return control.ss(np.zeros((0, 0)), np.zeros((0, len(d[0]))), np.zeros((1, 0)), d)

    r = (
        control.ss(control.zpk(rec.zeros, rec.poles, rec.gain))
        if comp == "rec"
        else static([[0.0]])
    )
    k = static([[1.0, 1.0]])
    k = k * control.append(r, -speed)  # u = R tau_s - K3 N (1 + C_o) w_m
    closed = control.feedback(plant, k, sign=1)
    worst = float(np.max(closed.poles().real))
    return worst < 0.0, worst


def _sampled_radius(row, damping, gains, period, notch_sos=None, rec_sos=None, delay=None) -> float:
    """numpy/scipy: the sampled loop at ``period`` (plant held, delay k T + tau), its radius.

    ``rec_sos``: a REC at the same period, from the sampled shaft torque to a correction
    added to the held torque reference; ``delay``: the plant delay (default the row's).
    """
    a, b, c = _plant(row, damping)
    td = row[1] if delay is None else delay
    k = int(math.floor(td / period + 1e-9))
    tau = td - k * period
    d0 = np.zeros((2, 1))
    g_new = scipy.signal.cont2discrete((a, b, c, d0), period - tau, method="zoh")[1][:, 0]
    g_old = np.zeros(4)
    if tau > 0.0:
        g_tau = scipy.signal.cont2discrete((a, b, c, d0), tau, method="zoh")[1][:, 0]
        g_old = scipy.linalg.expm(a * (period - tau)) @ g_tau
    phi = scipy.linalg.expm(a * period)
    nb = k + 1  # held references u[n-1] .. u[n-k-1]
    nf = nr = 0
    if notch_sos is not None:
        an, bn, cn, dn = scipy.signal.tf2ss(*scipy.signal.sos2tf(notch_sos))
        nf = an.shape[0]
    if rec_sos is not None:
        ar, br, cr, dr = scipy.signal.tf2ss(*scipy.signal.sos2tf(rec_sos))
        nr = ar.shape[0]
    n = 4 + nb + 1 + nf + nr
    i_o, i_f, i_r = 4 + nb, 4 + nb + 1, 4 + nb + 1 + nf
    w_m = np.zeros(n)
    w_m[:4] = c[1]
    tau_s = np.zeros(n)
    tau_s[:4] = c[0]
    d_w = -gains.k1 * gains.k2 if gains.kind == "conventional" else 0.0
    e_in = (d_w - 1.0) * gains.k3 * w_m  # K3 (k1 x_o + d_w w_m - w_m)
    e_in[i_o] += gains.k3 * gains.k1
    m = np.zeros((n, n))
    u_now = e_in
    if nf:
        m[i_f : i_f + nf, :] = np.outer(bn[:, 0], e_in)
        m[i_f : i_f + nf, i_f : i_f + nf] += an
        u_now = dn[0, 0] * e_in
        u_now[i_f : i_f + nf] += cn[0]
    if nr:  # the REC reads this sample's shaft torque; its output joins the reference
        m[i_r:, :] = np.outer(br[:, 0], tau_s)
        m[i_r:, i_r:] += ar
        u_now = u_now + dr[0, 0] * tau_s
        u_now[i_r:] += cr[0]
    m[:4, :4] = phi
    if k == 0:
        m[:4, :] += np.outer(g_new, u_now)
    else:
        m[:4, 4 + k - 1] += g_new
    m[:4, 4 + k] += g_old
    m[4, :] = u_now
    for j in range(1, nb):
        m[4 + j, 4 + j - 1] = 1.0
    m[i_o, :] = -period * w_m
    m[i_o, i_o] += 1.0
    return float(np.max(np.abs(np.linalg.eigvals(m))))


def test_draws_are_the_documented_recipe(stand, mill):
    _, rec, notch, _ = mill
    cc = control_chart(stand, rec.filter, notch.filter, rec.derate_inner, 25, 9, check=False)
    assert np.array_equal(cc.inputs.params[1:], _draws(stand, 25, 9, 0.01))


def test_continuous_verdicts_match_python_control_pade_draw_by_draw(stand, mill):
    """The exact-delay check of each draw against python-control's Pade-6 closed loop."""
    _, rec, notch, _ = mill
    cc = control_chart(
        stand, rec.filter, notch.filter, rec.derate_inner, BRUTE_DRAWS, 2001, regulators=REGS
    )
    assert cc.stability.startswith("continuous")
    rows = _draws(stand, BRUTE_DRAWS, 2001, 0.01)
    jt = stand.mechanics.total_inertia
    unstable = 0
    for comp in ("none", "notch", "rec"):
        gains = speed_gains(REGS[comp], jt, rec.derate_inner if comp == "rec" else 1.0)
        ch = cc.charts[comp]
        for i, row in enumerate(rows):
            ok, worst = _pade_stable(row, stand.mechanics.damping, gains, comp, rec.filter,
                                     notch.filter)  # fmt: skip
            if abs(worst) > 0.05:  # Pade-6 and the exact delay agree off the boundary
                assert bool(ch.stable[i]) == ok, (comp, i, worst)
            unstable += not ok
        nominal = _pade_stable(_draws(stand, 1, 0, 0.0)[0], stand.mechanics.damping, gains, comp,
                               rec.filter, notch.filter)[0]  # fmt: skip
        assert ch.nominal_stable == nominal
    assert ch.nominal_stable and cc.charts["none"].nominal_stable
    # a known share is unstable: the uncompensated loop about a fifth, never all
    assert 0 < cc.charts["none"].unstable_draws < BRUTE_DRAWS
    assert unstable == sum(cc.charts[c].unstable_draws for c in cc.charts)


def test_sampled_stable_fraction_against_an_independent_sampled_loop(stand, mill):
    """The build's check (sampled, sections as stored): per draw against numpy's own loop,
    and the 500-draw share inside the binomial interval of the brute-force draws."""
    drive, rec, notch, sampling = mill
    cc = control_chart(
        stand, rec.filter, notch.filter, rec.derate_inner, 500, 2001, regulators=REGS,
        sampling=sampling,
    )  # fmt: skip
    assert cc.stability.startswith("sampled")
    gains = speed_gains(WT_10_20, stand.mechanics.total_inertia)
    rows = _draws(stand, BRUTE_DRAWS, 2001, 0.01)
    radius = np.array([_sampled_radius(r, stand.mechanics.damping, gains, 1e-3) for r in rows])
    ch = cc.charts["none"]
    assert np.array_equal(ch.stable[:BRUTE_DRAWS], radius < 1.0)
    k = int(np.sum(radius < 1.0))
    assert 0 < k < BRUTE_DRAWS
    ci = scipy.stats.binomtest(k, BRUTE_DRAWS).proportion_ci(0.95, method="wilson")
    assert ci.low <= ch.stable_fraction <= ci.high
    assert ch.stable_fraction == pytest.approx(ch.stable_draws / 500)
    # the nominal loop is stable: its peak is the 20 dB it was damped to
    assert ch.nominal_stable and ch.torque_peak_db.nominal == pytest.approx(20.0, abs=0.05)


def test_sampled_notch_verdicts_of_the_example_mill_stand(mill):
    """The bundled mill stand (20/10 rad/s, hard notch): a third of the notch draws unstable."""
    drive, rec, notch, sampling = mill
    cc = control_chart(drive, rec.filter, notch.filter, rec.derate_inner, BRUTE_DRAWS, 3,
                       sampling=sampling)  # fmt: skip
    rows = _draws(drive, BRUTE_DRAWS, 3, 0.01)
    jt = drive.mechanics.total_inertia
    for comp, sos in (("none", None), ("notch", sampling.notch_sos)):
        gains = speed_gains(drive.speed_regulator, jt)
        r = [_sampled_radius(x, drive.mechanics.damping, gains, 1e-3, sos) for x in rows]
        assert np.array_equal(cc.charts[comp].stable, np.array(r) < 1.0), comp
    notch_share = cc.charts["notch"].stable_fraction
    assert 0.2 < notch_share < 0.95
    # an unstable nominal has no peak; its ellipse is that of the stable draws, if any
    none = cc.charts["none"]
    assert none.nominal_stable is False
    assert none.torque_peak_db.nominal is None and none.speed_peak_rad_s is None
    d = cc.to_dict()
    assert d["none"]["torque_peak_db"]["nominal"] is None
    assert d["differences_db"]["rec"]["torque_peak_db"] is None
    assert d["notch"]["stable_fraction_ci"] == list(cc.charts["notch"].stable_fraction_ci)


@pytest.mark.parametrize("k,n", [(0, 500), (1, 500), (9, 500), (250, 500), (499, 500), (500, 500),
                                 (0, 3), (17, 40), (9_990, 10_000)])  # fmt: skip
def test_wilson_interval_is_scipys(k, n):
    ci = scipy.stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(ci.low, abs=1e-12) and hi == pytest.approx(ci.high, abs=1e-12)


# ----------------------------------------------------------------- the drive file and the verdict

LAB_CHART = """
[chart]
draws = 60
seed = 11
variance = 0.04
"""


def _design(tmp_path, extra: str, *args: str):
    cfg = tmp_path / "lab.toml"
    cfg.write_text(example_config("lab_15hp").read_text() + extra)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["design", str(cfg), "--json", "--quiet", *args])
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def lab_over_limit(tmp_path_factory):
    return _design(tmp_path_factory.mktemp("chart"), LAB_CHART)


def test_a_compensated_loop_over_max_unstable_fails_naming_the_key_and_share(lab_over_limit):
    rc, out, err = lab_over_limit
    assert rc == 1
    d = json.loads(out)
    cc = d["control_chart"]
    assert (cc["draws"], cc["seed"], cc["variance"], cc["max_unstable"]) == (60, 11, 0.04, 0.01)
    assert cc["stability"].startswith("sampled loop (f64 sections as stored")
    # the REC meets the floor at nominal: over max_unstable on 20 % sigma plants, it fails
    rec = cc["rec"]
    bad = rec["unstable_draws"]
    assert bad / 60 > 0.01 and bad == round((1.0 - rec["stable_fraction"]) * 60)
    share = f"{bad} of 60 REC draws are unstable ({100.0 * bad / 60:.1f} %"
    (failure,) = [f for f in d["failures"] if share in f]
    assert "above [chart] max_unstable 0.01" in failure and failure in err
    (advice,) = [a for a in d["advice"] if a["kind"] == "chart"]
    assert advice["figure"]["value"] == pytest.approx(bad / 60)
    # the lab's hard notch already misses the floor at nominal: its share is a finding
    notch = cc["notch"]
    nb = notch["unstable_draws"]
    assert nb / 60 > 0.01
    assert not any("of 60 notch draws are unstable" in f for f in d["failures"])
    assert any(
        f"{nb} of 60 notch draws are unstable" in w and "(a finding)" in w for w in d["warnings"]
    )
    # the uncompensated loop is a finding, never a failure
    none = cc["none"]
    assert none["nominal_stable"] is False and none["torque_peak_db"]["nominal"] is None
    assert not any("uncompensated" in f for f in d["failures"])
    assert any("uncompensated draws are unstable" in w for w in d["warnings"])


def test_the_lab_nominal_uncompensated_loop_is_unstable_in_loops_and_chart(lab_over_limit):
    d = json.loads(lab_over_limit[1])
    (bare,) = [x for x in d["loops"] if x["compensation"] == "none" and x["configured"]]
    assert bare["stable"] is False and bare["sampled"]["f64"]["stable"] is False
    entry = d["control_chart"]["none"]
    assert entry["nominal_stable"] is False
    assert entry["speed_peak_db"]["nominal"] is None and entry["torque_peak_db"]["nominal"] is None
    assert entry["nominal_torque_peak_rad_s"] is None
    assert d["control_chart"]["differences_db"]["notch"]["torque_peak_db"] is None


def test_max_unstable_above_the_shares_passes_and_options_override(tmp_path, lab_over_limit):
    shares = json.loads(lab_over_limit[1])["control_chart"]
    worst = max(shares[c]["unstable_draws"] for c in ("notch", "rec")) / 60
    rc, out, _ = _design(tmp_path, LAB_CHART + f"max_unstable = {worst + 0.05:.3f}\n",
                         "--draws", "60", "--seed", "11")  # fmt: skip
    d = json.loads(out)
    assert rc == 0, d["failures"]
    assert not any("max_unstable" in f for f in d["failures"])
    # the same draws: the options name the file's values again
    assert d["control_chart"]["notch"]["stable_fraction"] == shares["notch"]["stable_fraction"]


#: The lab on wider plants: 2 of 60 REC draws unstable, over a 2 % limit; one of recgen's
#: single-field fixes leaves 1 of 60.
LAB_CHART_FIXABLE = """
[chart]
draws = 60
seed = 11
variance = 0.02
max_unstable = 0.02
"""


def _set_rec_key(text: str, field: str, value) -> str:
    """``text`` with ``section.key = value``: the key's line replaced, or added to the section."""
    section, key = field.split(".", 1)
    written = f'"{value}"' if isinstance(value, str) else repr(value)
    head = text.index(f"[{section}]\n")
    nxt = text.find("\n[", head + 1)
    end = len(text) if nxt < 0 else nxt
    body, n = re.subn(
        rf"(?m)^{re.escape(key)}\s*=.*$", f"{key} = {written}", text[head:end], count=1
    )
    if not n:
        body = body.rstrip("\n") + f"\n{key} = {written}\n"
    return text[:head] + body + text[end:]


def _rec_draws_unstable(drive, draws: int, seed: int, variance: float) -> int:
    """How many of the chart's drawn plants the REC loop leaves unstable, counted without
    recgen's loop assembly: numpy/scipy's sampled loop of each draw (the REC's f64 sections
    as stored, speed regulator and REC every 1 ms), the drawn delay less the REC's hold."""
    rec = design_rec(drive)
    sos = implement(discretise(rec.filter)[1], "f64").quantised_sos()
    t = drive.rec.sample_time
    assert drive.speed_sample_time == t == 1e-3  # one rate: the assembly above
    gains = speed_gains(drive.speed_regulator, drive.mechanics.total_inertia, rec.derate_inner)
    rows = _draws(drive, draws, seed, variance)
    radius = [
        _sampled_radius(r, drive.mechanics.damping, gains, t, rec_sos=sos, delay=r[1] - t / 2)
        for r in rows
    ]
    return int(np.sum(np.array(radius) >= 1.0))


@pytest.fixture(scope="module")
def lab_chart_advised():
    """The lab failing its chart verdict, and that failure's fixes as stages.advise keeps them."""
    from recgen.design import design_drive
    from recgen.pipeline import make_build
    from recgen.stages.advise import advise

    text = example_config("lab_15hp").read_text() + LAB_CHART_FIXABLE
    drive = parse_config(text, "lab_chart.toml")
    quick = design_drive(drive, robustness_points=3, chart_stability="sampled")
    design = make_build(drive, ("f64",), design=quick).design  # the chart samples f64
    (failure,) = [f for f in design.failures if getattr(f, "kind", "") == "chart"]
    (advised,) = advise(drive, [failure], text=text)
    return text, drive, design, advised


def test_the_chart_fix_advise_keeps_makes_the_rebuilt_chart_pass(lab_chart_advised):
    """A chart-kind fix applied: the REC's unstable share, counted independently, drops
    from over ``[chart] max_unstable`` to within it, and the rebuilt verdict passes.

    A fix that meets the limit is built whole: one that breaks another check (here
    rec.output_gain 0.44 takes the nominal REC loop under rec.damping_floor) says so in
    its side effects and ranks after those that break nothing."""
    from recgen.design import design_drive
    from recgen.pipeline import make_build

    text, drive, design, advised = lab_chart_advised
    spec = design.control_chart  # the file's [chart], defaults filled in
    assert (spec.draws, spec.seed, spec.variance) == (60, 11, 0.02)
    n = spec.draws
    before = _rec_draws_unstable(drive, n, spec.seed, spec.variance)
    assert before == design.control_chart.charts["rec"].unstable_draws
    assert before / n > spec.max_unstable
    assert advised.kind == "chart" and advised.figure.value == pytest.approx(before / n)
    # the fix advise puts first is one it found to meet the limit on this drive file
    fix = advised.fixes[0]
    assert fix.meets_limit, advised.tried
    assert not fix.side_effects
    (gain,) = [f for f in advised.fixes if f.field == "rec.output_gain"]
    assert gain.meets_limit and any("rec loop" in s and "rec.damping_floor" in s
                                    for s in gain.side_effects)  # fmt: skip
    fixed_text = _set_rec_key(text, fix.field, fix.value)  # a plain edit of the file
    assert fixed_text != text
    fixed = parse_config(fixed_text, "lab_chart.toml")
    quick = design_drive(fixed, robustness_points=3, chart_stability="sampled")
    rebuilt = make_build(fixed, ("f64",), design=quick).design
    assert not [f for f in rebuilt.failures if getattr(f, "kind", "") == "chart"]
    after = _rec_draws_unstable(fixed, n, spec.seed, spec.variance)
    assert after == rebuilt.control_chart.charts["rec"].unstable_draws
    assert after / n <= spec.max_unstable < before / n
    assert fix.figure_after == pytest.approx(after / n, abs=1e-12)


def test_chart_settings_option_over_file_over_default():
    text = example_config("lab_15hp").read_text()
    drive = parse_config(text + "\n[chart]\ndraws = 30\nvariance = 0.02\n", "x.toml")
    s = chart_settings(drive)
    assert (s.draws, s.seed, s.variance, s.max_unstable) == (30, 2001, 0.02, 0.01)
    s = chart_settings(drive, draws=40, seed=3, max_unstable=0.2)
    assert (s.draws, s.seed, s.variance, s.max_unstable) == (40, 3, 0.02, 0.2)


@pytest.mark.parametrize(
    "line,says",
    [
        ("draws = 2", "[chart] draws = 2"),
        ("draws = 2.5", "[chart] draws = 2.5"),
        ("seed = -1", "[chart] seed = -1"),
        ("variance = 0.3", "[chart] variance = 0.3"),
        ("variance = 0", "[chart] variance = 0"),
        ("max_unstable = 1.0", "[chart] max_unstable = 1.0"),
        ("max_unstable = -0.1", "[chart] max_unstable = -0.1"),
        ('max_unstable = "1 %"', "[chart] max_unstable"),
        ("drwas = 100", "did you mean 'draws'"),
    ],
)
def test_bad_chart_values_exit_2(tmp_path, line, says):
    rc, out, err = _design(tmp_path, f"\n[chart]\n{line}\n")
    assert rc == 2 and out == ""
    assert says in err and "Traceback" not in err


def test_the_summary_prints_the_stable_share_and_unstable(tmp_path):
    cfg = tmp_path / "lab.toml"
    cfg.write_text(example_config("lab_15hp").read_text() + "\n[chart]\ndraws = 20\n")
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        main(["design", str(cfg), "--quiet"])
    text = out.getvalue()
    lines = [ln.split() for ln in text.splitlines()]
    # the peak table: an unstable nominal is "unstable", never a dB figure
    (peaks,) = [ln for ln in lines if ln[:1] == ["none"] and len(ln) == 10]
    assert peaks[2] == peaks[5] == "unstable" and set(peaks[1:]) == {"unstable", "-"}
    # the stability table: nominal verdict, stable draws, share, Wilson interval
    (row,) = [ln for ln in lines if ln[:3] == ["none", "unstable", "0/20"]]
    lo, hi = wilson_interval(0, 20)
    assert row[3:] == ["0.0", "%", f"{100 * lo:.1f}-{100 * hi:.1f}", "%"]
    assert "each draw's closed loop checked for stability: sampled loop" in text


def test_the_plot_marks_the_unstable_draws(mill):
    from recgen.sheet.whatruns import control_chart_svg

    drive, rec, notch, sampling = mill
    cc = control_chart(drive, rec.filter, notch.filter, rec.derate_inner, 60, sampling=sampling)
    svg = control_chart_svg("control-chart", cc)
    for comp in ("none", "notch"):
        ch = cc.charts[comp]
        assert 0 < ch.unstable_draws
        assert f"{comp}: unstable draws ({ch.unstable_draws} of 60)" in svg
    assert "nominal loop unstable: none" in svg
    assert "rec: unstable draws" not in svg or cc.charts["rec"].unstable_draws > 0


def test_batched_exact_delay_count_is_the_one_loop_count(mill):
    """The continuous check counts many loops at once; each verdict is rhp_roots_exact_delay's."""
    from recgen.core.drive import TorqueRegulator, TwoInertia
    from recgen.design.delay_margins import rhp_roots_exact_delay
    from recgen.design.loop_plant import plant_model, stage_matrices

    drive, rec, notch, _ = mill
    cc = control_chart(drive, rec.filter, notch.filter, rec.derate_inner, 30, 4)
    m = drive.mechanics
    ss = {"rec": rec.filter.state_space(), "notch": notch.filter.state_space()}
    for comp, ch in cc.charts.items():
        gains = speed_gains(drive.speed_regulator, m.total_inertia,
                            rec.derate_inner if comp == "rec" else 1.0)  # fmt: skip
        for i, (tr, td, k, j1, j2) in enumerate(cc.inputs.params):
            plant = plant_model(TwoInertia(j1, j2, k, m.damping), TorqueRegulator(tr, td, 2))
            r, n = (ss.get(comp), None) if comp == "rec" else (None, ss.get(comp))
            cut = stage_matrices(plant, r, n, gains, "outer")
            one = rhp_roots_exact_delay(cut.a, cut.b_ud, cut.c_v, td) == 0
            got = ch.nominal_stable if i == 0 else bool(ch.stable[i - 1])
            assert got == one, (comp, i)


def test_the_drawn_plant_is_plant_model(mill):
    """The chart's own two-inertia plant (no python-control objects) is plant_model's."""
    import sys

    from recgen.design.loop_plant import plant_model

    chart_module = sys.modules["recgen.design.control_chart"]
    drive, *_ = mill
    m, tr = drive.mechanics, drive.torque_regulator
    row = np.array([tr.bandwidth, tr.delay, m.stiffness, m.motor_inertia, m.load_inertia])
    mine = chart_module._draw_plant(row, 0.05, tr.pade_order)
    ref = plant_model(dataclasses.replace(m, damping=0.05), tr)
    w = np.array([3.0, 30.0, 114.0, 500.0])
    for x, y in zip(mine.response(w), ref.response(w), strict=True):
        assert x == pytest.approx(y, rel=1e-12)
    assert np.sort_complex(np.linalg.eigvals(mine.a)) == pytest.approx(
        np.sort_complex(np.linalg.eigvals(ref.a)), abs=1e-9
    )
    assert mine.delay == ref.delay


def test_without_realisable_f64_sections_the_chart_is_checked_continuous(mill):
    """The vetting of what runs falls back to the exact-delay check and says so."""
    from recgen.vetting import _checked_chart

    drive, rec, notch, sampling = mill
    pending = control_chart(drive, rec.filter, notch.filter, rec.derate_inner, 12, check=False)
    assert pending.stability is None and pending.charts["notch"].stable_fraction is None
    impl = implement(discretise(notch.filter)[1], "f64")
    chart, note = _checked_chart(drive, pending, {("rec", "f64"): "no", ("notch", "f64"): impl})
    assert chart.stability.startswith("continuous") and "not sampled" in note
    ref = control_chart(drive, rec.filter, notch.filter, rec.derate_inner, 12)
    for comp in ("none", "notch", "rec"):
        assert np.array_equal(chart.charts[comp].stable, ref.charts[comp].stable)
    rec_impl = implement(discretise(rec.filter)[1], "f64")
    chart, note = _checked_chart(drive, pending, {("rec", "f64"): rec_impl, ("notch", "f64"): impl})
    assert note is None and chart.stability == sampling.describe()
