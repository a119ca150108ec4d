"""Issue 21 item 1: an adequacy verdict for every fit, honest error bars, refusal with exit 1.

The traces are open-loop PRBS records whose periodic steady state is exactly
the fit's model (``tests/support/_identify_sim.py`` :func:`periodic_trace`: the lab
drive of the issue's external simulator, 1.5 % shaft damping, 200 rad/s
regulator, 5.5 ms delay), so that the truth is known to the last digit; a
second mode comes from a three-inertia chain in state space
(:func:`chain_mechanics`), sampled through its own zero-order hold with the
delay exact, independent of the fit's formulas. Coverage of the
95 % intervals over 100 seeds per case is ``benchmarks/bench_identify_coverage.py``
(committed table checked here); 20 seeds rerun here.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from _identify_sim import LAB_TRUTH, chain_mechanics, periodic_trace, trace_csv

from recgen.cli import main
from recgen.config import load_config
from recgen.core.errors import DesignError
from recgen.identify.adequacy import CHI2_DOF_LIMIT, judge, ljung_box
from recgen.identify.fit import identify
from recgen.identify.frf import estimate_frf
from recgen.identify.prbs import PrbsSpec
from recgen.identify.traces import Trace

ROOT = Path(__file__).resolve().parents[2]
TABLE = ROOT / "benchmarks" / "results_identify_coverage.md"


def _bench():
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "bench_identify_coverage", ROOT / "benchmarks" / "bench_identify_coverage.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _trace(cols) -> Trace:
    return Trace("sim.csv", 1e-3, cols["time"], cols["torque_reference"], cols["shaft_torque"],
                 cols["motor_speed"], None, None, {}, 0.0)  # fmt: skip


def test_committed_coverage_table_holds_the_truth_90_to_99_percent():
    """The benchmark's table (100 seeds per case) is in the format it writes, and honest."""
    bench = _bench()
    lines = TABLE.read_text().splitlines()
    head = bench.table({})[0]
    assert head in lines, "benchmarks/results_identify_coverage.md is stale: rerun the benchmark"
    rows = lines[lines.index(head) + 2 : lines.index(head) + 2 + len(bench.CASES)]
    assert [r.split("|")[1].strip() for r in rows] == list(bench.CASES)
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        seeds, fitted = int(cells[1]), int(cells[2])
        assert seeds >= 100 and fitted >= 0.95 * seeds, row
        assert int(cells[3]) + int(cells[4]) + int(cells[5]) == seeds
        for cell in cells[6:]:
            assert 90 <= int(cell.rstrip(" %")) <= 99, row


@pytest.mark.parametrize("case", ["clean", "10x noise"])
def test_twenty_seeds_hold_the_truth(case):
    """The same count on 20 seeds (first-order fit alone, test time): each parameter's
    interval holds the truth in at least 16 of 20, all 120 together in 90-99 %."""
    bench = _bench()
    r = bench.coverage(bench.CASES[case], 20, first_seed=1000, full=False)
    assert r["counts"]["fitted"] == 20
    for name, share in r["coverage"].items():
        assert share >= 0.8, (name, share)
    assert 0.9 <= np.mean(list(r["coverage"].values())) <= 0.99, r["coverage"]


def test_ljung_box_against_scipy_chi2():
    """p-value of white noise is uniform-ish; a random walk is not white; the statistic's
    chi-square tail equals scipy.stats.chi2.sf."""
    from scipy.stats import chi2

    rng = np.random.default_rng(4)
    x = rng.normal(size=400)
    n, lags = x.size, 10
    xc = x - x.mean()
    r = np.array([np.dot(xc[:-k], xc[k:]) for k in range(1, lags + 1)]) / np.dot(xc, xc)
    q = n * (n + 2) * np.sum(r**2 / (n - np.arange(1, lags + 1)))
    assert ljung_box(x, lags) == pytest.approx(chi2.sf(q, lags), rel=1e-10)
    assert ljung_box(np.cumsum(x), lags) < 1e-10


def test_a_good_fit_is_adequate():
    cols = periodic_trace(LAB_TRUTH, PrbsSpec(11, 1, 0.02, 6), seeds=(3,))[0]
    trace = _trace(cols)
    ident = identify(estimate_frf(trace), trace)
    verdict = judge(ident, trace)
    assert verdict.adequate, verdict.reasons
    assert 0.8 < verdict.chi2_dof < CHI2_DOF_LIMIT and verdict.whiteness_p_value > 1e-3
    d = verdict.as_dict()
    assert d["verdict"] == "adequate" and d["reasons"] == []
    assert set(d["relative_stderr"]) == {"resonance", "antiresonance", "damping_ratio",
                                         "inertia", "bandwidth", "delay"}  # fmt: skip
    assert 0.0 < d["max_abs_correlation"] < 0.995


#: The issue's 3-mass chain (per unit): modes at 259 and 448 rad/s, both inside the band.
CHAIN = ([0.2, 0.065, 0.032], [6500.0, 2900.0], [0.4, 0.3])


def _chain_truth():
    """Resonances (free chain) and anti-resonances (motor held) from the eigenvalues."""
    inertias, (k1, k2), _ = CHAIN
    k = np.array([[k1, -k1, 0.0], [-k1, k1 + k2, -k2], [0.0, -k2, k2]])
    free = np.sort(np.linalg.eigvals(np.diag(1.0 / np.array(inertias)) @ k).real)
    held = np.sort(np.linalg.eigvals(np.diag(1.0 / np.array(inertias[1:])) @ k[1:, 1:]).real)
    return np.sqrt(free[1:]), np.sqrt(held)


def test_a_second_mode_in_the_band_is_fitted_and_written_as_a_chain(tmp_path, capsys):
    """Issue 21 item 2: a 3-mass chain's second mode (448 rad/s) inside the coherent band
    was never reported and pushed the regulator to its bound. Both modes now come back
    (modes[]), the drive file holds the chain, the regulator and delay are the truth's."""
    import dataclasses

    resonances, antiresonances = _chain_truth()
    assert 440.0 < resonances[1] < 455.0
    cols = periodic_trace(LAB_TRUTH, PrbsSpec(11, 1, 0.02, 6), seeds=(1,),
                          mechanics=chain_mechanics(*CHAIN))[0]  # fmt: skip
    trace = _trace(cols)
    ident = identify(estimate_frf(trace), trace)
    # the two-inertia fit alone misses the data, and says where: at the second mode
    alone = judge(dataclasses.replace(ident, multimode=None), trace)
    assert not alone.adequate and alone.chi2_dof > CHI2_DOF_LIMIT
    assert abs(alone.worst_rad_s - resonances[1]) < 0.05 * resonances[1]
    assert "a second mode" in alone.advice
    # through the command line: adequate, two modes, the chain written
    csv = tmp_path / "chain.csv"
    csv.write_text(trace_csv(cols))
    assert main(["identify", str(csv), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["adequacy"]["verdict"] == "adequate", r["adequacy"]["reasons"]
    assert len(r["modes"]) == 2
    for mode, w0, wz in zip(r["modes"], resonances, antiresonances, strict=True):
        assert mode["resonance_rad_s"] == pytest.approx(w0, rel=0.005)
        assert mode["antiresonance_rad_s"] == pytest.approx(wz, rel=0.01)
        assert 0.0 < mode["damping_ratio"] < 0.05 and mode["resonance_rad_s_stderr"] > 0.0
    assert r["modes_above_band"] == "not observed"
    assert abs(r["torque_bandwidth_rad_s"] / LAB_TRUTH["bandwidth"] - 1.0) < 0.1
    assert abs(r["delay_s"] - LAB_TRUTH["delay"]) < 0.5e-3
    drive = load_config(tmp_path / "chain.toml")
    assert drive.mechanics.resonance == pytest.approx(resonances[0], rel=0.005)
    text = (tmp_path / "chain.toml").read_text()
    got_j = [float(x) for x in re.findall(r"^inertia_pu = (\S+)", text, flags=re.M)]
    got_k = [float(x) for x in re.findall(r"^stiffness_pu = (\S+)", text, flags=re.M)]
    np.testing.assert_allclose(got_j, CHAIN[0], rtol=0.02)
    np.testing.assert_allclose(got_k, CHAIN[1], rtol=0.02)


def test_chain_from_modes_is_the_cauer_chain():
    """The chain of the true modes is the true chain (to rounding), and two inertias give
    the statistics form's J1 = JT (wz/w0)^2, K = wz^2 J2."""
    from recgen.identify.fit import chain_from_modes

    resonances, antiresonances = _chain_truth()
    modes = [(w0, wz, 0.0) for w0, wz in zip(resonances, antiresonances, strict=True)]
    inertias, springs = chain_from_modes(sum(CHAIN[0]), modes)
    np.testing.assert_allclose(inertias, CHAIN[0], rtol=1e-9)
    np.testing.assert_allclose(springs, CHAIN[1], rtol=1e-9)
    j1 = 0.3 * (245.0 / 292.0) ** 2
    inertias, springs = chain_from_modes(0.3, [(292.0, 245.0, 0.0)])
    np.testing.assert_allclose(inertias, [j1, 0.3 - j1], rtol=1e-12)
    np.testing.assert_allclose(springs, [245.0**2 * (0.3 - j1)], rtol=1e-12)


def test_ten_times_the_noise_too_few_coherent_bins_counts_what_was_given():
    cols = periodic_trace(LAB_TRUTH, PrbsSpec(10, 1, 0.02, 6), torque_noise=0.02,
                          speed_noise=2e-4, seeds=(2,))[0]  # fmt: skip
    trace = _trace(cols)
    with pytest.raises(DesignError) as err:
        identify(estimate_frf(trace), trace)
    text = str(err.value)
    assert "of 255 excited frequency bins of the shaft torque" in text
    assert "6 PRBS periods (6.14 s) at 0.02 pu, logged every 1 ms" in text


def test_ten_times_the_noise_exits_1_without_a_drive_file_unless_forced(tmp_path, capsys):
    """Issue 21: 10x the sensor noise gave a confident wrong file; now exit 1, no drive file,
    the report written with the verdict, and the sentence counts what to record."""
    cols = periodic_trace(LAB_TRUTH, PrbsSpec(10, 1, 0.02, 6), torque_noise=0.02,
                          speed_noise=2e-4, seeds=(0,))[0]  # fmt: skip
    csv = tmp_path / "noisy.csv"
    csv.write_text(trace_csv(cols))
    out = tmp_path / "noisy.toml"
    assert main(["identify", str(csv), "--json"]) == 1
    captured = capsys.readouterr()
    assert not out.exists()
    report = json.loads(captured.out)
    assert report["drive_file"] is None
    adequacy = report["adequacy"]
    assert adequacy["verdict"] == "inadequate" and adequacy["reasons"]
    assert any("torque regulator bandwidth" in r for r in adequacy["reasons"])
    # the sentence: periods recorded, how many are needed, seconds, amplitude, which signal
    m = re.search(r"(\d+) PRBS periods recorded; about (\d+) are needed for these error bars: "
                  r"record (\d+) s, or raise the PRBS amplitude from 0\.02 to ([0-9.]+) pu",
                  captured.err)  # fmt: skip
    assert m, captured.err
    have, need, seconds, amplitude = int(m[1]), int(m[2]), int(m[3]), float(m[4])
    assert have == 6 and need > have and seconds == int(np.ceil(need * 1.023))
    # the amplitude and the periods each buy the same factor on the error bar
    assert amplitude / 0.02 == pytest.approx(np.sqrt((need - 1) / (have - 1)), rel=0.15)
    assert "the shaft torque signal is the noisier" in captured.err
    assert "--force" in captured.err and "Traceback" not in captured.err
    # --force writes it, with a header that says why it was refused; build accepts it
    assert main(["identify", str(csv), "--force"]) == 0
    text = out.read_text()
    assert "# REFUSED by the adequacy check, written because of --force" in text
    load_config(out)
    # a refused rerun removes the earlier (forced) file: it must not pass for this run's
    assert main(["identify", str(csv)]) == 1
    assert not out.exists()
    capsys.readouterr()


@pytest.mark.parametrize(
    ("rate", "regulator_output", "held"),
    [(180.0, 0.0, True), (500.0, 0.0, False), (1000.0, 0.0, False), (180.0, 0.003, True),
     (250.0, 0.003, False)],
)  # fmt: skip
def test_a_torque_reference_held_out_of_step_is_found(rate, regulator_output, held):
    """Issue 21 item 4: a task slower than the log. In step (500, 250 Hz at 1 kHz: every 2 or
    4 samples, the log holds each value as the drive did) is exact; 180 Hz is not."""
    from _identify_sim import held_trace

    from recgen.identify.traces import torque_hold

    cols = held_trace(LAB_TRUTH, PrbsSpec(11, 1, 0.02, 6), regulator_rate_hz=rate,
                      regulator_output=regulator_output)  # fmt: skip
    hold = torque_hold(_trace(cols))
    if not held:
        assert hold is None
        return
    assert hold.samples == pytest.approx(1000.0 / rate, rel=0.03)
    assert hold.rate_hz == pytest.approx(rate, rel=0.03)
    # 180, 360 and 540 Hz folded about 500 Hz: 460 Hz
    assert hold.images_hz() == pytest.approx([rate, 2 * rate, 1000 - 3 * rate], rel=0.03)
    if regulator_output:  # the PRBS at the log rate still repeats: fitted, then refused
        trace = _trace(cols)
        ident = identify(estimate_frf(trace), trace)
        verdict = judge(ident, trace)
        assert not verdict.adequate and "held for 5.5" in verdict.reasons[0]
        assert "bins about those images left out of the fit" in ident.notes[0]
        assert "log in step with the drive's task" in verdict.advice.lower()


def test_a_prbs_resampled_by_a_180_hz_task_exits_1(tmp_path, capsys):
    """Issue 21: a regulator at 180 Hz logged at 1 kHz: exit 1, no drive file, log advice."""
    from _identify_sim import held_trace

    cols = held_trace(LAB_TRUTH, PrbsSpec(11, 1, 0.02, 6), regulator_rate_hz=180.0)
    csv = tmp_path / "held.csv"
    csv.write_text(trace_csv(cols))
    assert main(["identify", str(csv)]) == 1
    err = capsys.readouterr().err
    assert "held for 5.5" in err and "about 180" in err and "log in step" in err.lower()
    assert not (tmp_path / "held.toml").exists() and "Traceback" not in err


def test_a_welch_estimate_too_coarse_for_the_resonance_is_refused():
    """A random (not periodic) binary excitation: Welch, Hann, 0.49 Hz bins; the lab's
    1.5 % resonance is 2 zeta w0 = 8.8 rad/s = 2.9 bins wide, which the window widens:
    the damping comes out high by more than its error bar, so the verdict refuses it."""
    from recgen.identify.fit import model_response

    rng = np.random.default_rng(1)
    n = 30000
    u = np.sign(rng.normal(size=n)) * 0.02
    w = 2 * np.pi * np.fft.rfftfreq(n, 1e-3)[1:]
    gt, gs = model_response(LAB_TRUTH, w, 1e-3, 1)
    spectrum = np.fft.rfft(u)
    shaft = np.fft.irfft(np.concatenate([[0.2 * n], spectrum[1:] * gt]), n)
    speed = np.fft.irfft(np.concatenate([[0.5 * n], spectrum[1:] * gs]), n)
    cols = {"time": np.arange(n) * 1e-3, "torque_reference": u,
            "shaft_torque": shaft + 0.002 * rng.normal(size=n),
            "motor_speed": speed + 2e-5 * rng.normal(size=n)}  # fmt: skip
    trace = _trace(cols)
    frf = estimate_frf(trace)
    assert frf.window == "hann"
    ident = identify(frf, trace)
    fit = ident.fit
    bias = (fit.values["damping_ratio"] - LAB_TRUTH["damping_ratio"]) / fit.stderr["damping_ratio"]
    assert bias > 2.0  # the bias the check is there for
    verdict = judge(ident, trace)
    assert not verdict.adequate and "bins of 0.488 Hz wide" in verdict.reasons[0]
    assert "inject a periodic PRBS" in verdict.sentence()
