"""Reading traces for ``recgen identify``: units, column flags, bad data (exit 2), the FRF.

Bad data must stop with exit 2 and one sentence naming the column and the
file line and the fix, writing nothing. The Welch estimate is checked
against scipy.signal (csd, welch, coherence) on an open-loop record, and the
periodic ETFE on a PRBS record against the exact response of a known filter.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest
import scipy.signal

from recgen.cli import main
from recgen.identify.frf import estimate_frf, find_period
from recgen.identify.prbs import PrbsSpec, prbs_sequence
from recgen.identify.traces import Trace, read_trace

N = 1200


def _columns(n: int = N) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(5)
    return {
        "time": np.arange(n) * 1e-3,
        "torque_reference": rng.normal(0.0, 0.05, n),
        "shaft_torque": rng.normal(0.2, 0.05, n),
        "motor_speed": 0.5 + rng.normal(0.0, 0.01, n),
    }


def _write(path, cols, header=None):
    names = header or list(cols)
    rows = np.column_stack(list(cols.values()))
    path.write_text(
        ",".join(names) + "\n" + "\n".join(",".join(repr(float(v)) for v in r) for r in rows) + "\n"
    )
    return path


def test_units_in_brackets_and_column_flags(tmp_path):
    cols = _columns()
    header = ["t [ms]", "tref [%]", "shaft_torque [pu]", "w [rpm]"]
    cols["time"] = cols["time"] * 1e3
    path = _write(tmp_path / "t.csv", cols, header)
    bases = {"speed_base": 150.0 * 2.0 * np.pi / 60.0, "torque_base": 745.0}
    tr = read_trace(path, {"time": "t", "input": "tref", "speed": "w"}, bases)
    assert tr.sample_time == pytest.approx(1e-3)
    np.testing.assert_allclose(tr.input, cols["torque_reference"] * 0.01)
    np.testing.assert_allclose(tr.speed, cols["motor_speed"] / 150.0)  # rpm over 150 rpm
    # a unit given with the flag overrides the header; N*m needs the torque base
    flags = {"time": "t", "input": "tref", "speed": "w", "torque": "shaft_torque [N*m]"}
    tr = read_trace(path, flags, bases)
    np.testing.assert_allclose(tr.torque, cols["shaft_torque"] / 745.0)


def _bad(tmp_path, capsys, cols, header=None, extra=()):
    path = _write(tmp_path / "bad.csv", cols, header)
    code = main(["identify", str(path), "-o", str(tmp_path / "out.toml"), *extra])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err and err.count("\n") == 1
    assert not (tmp_path / "out.toml").exists()
    return err


def test_nan_names_column_and_line(tmp_path, capsys):
    cols = _columns()
    cols["shaft_torque"][41] = np.nan
    err = _bad(tmp_path, capsys, cols)
    assert "line 43" in err and "'shaft_torque'" in err and "nan" in err


def test_time_not_increasing(tmp_path, capsys):
    cols = _columns()
    cols["time"][100] = cols["time"][99]
    err = _bad(tmp_path, capsys, cols)
    assert "line 102" in err and "does not increase" in err


def test_jitter_over_the_bound(tmp_path, capsys):
    cols = _columns()
    cols["time"][500:] += 0.2e-3
    err = _bad(tmp_path, capsys, cols)
    assert "line 502" in err and "jitter" in err and "limit 5 %" in err


def test_missing_and_unknown_units(tmp_path, capsys):
    names = ["time", "torque_reference", "shaft_torque", "motor_speed"]
    err = _bad(tmp_path, capsys, _columns(), [names[0], "torque_reference []", *names[2:]])
    assert "no unit" in err and "torque_reference" in err
    err = _bad(tmp_path, capsys, _columns(), [*names[:3], "motor_speed [rpm]"])
    assert "speed_base" in err and "--closed-loop" in err
    err = _bad(tmp_path, capsys, _columns(), ["time [h]", *names[1:]])
    assert "[s], [ms] or [us]" in err


def test_missing_column_names_the_flag(tmp_path, capsys):
    cols = _columns()
    err = _bad(tmp_path, capsys, cols, ["time", "tref", "shaft_torque", "motor_speed"])
    assert "'torque_reference'" in err and "--input COL" in err


def test_saturated_samples(tmp_path, capsys):
    cols = _columns()
    cols["shaft_torque"][300:320] = cols["shaft_torque"].max()
    err = _bad(tmp_path, capsys, cols)
    assert "line 302" in err and "'shaft_torque'" in err and "saturated" in err


def test_too_short_for_the_lowest_frequency(tmp_path, capsys):
    err = _bad(tmp_path, capsys, _columns(3000))
    assert "too short" in err and "0.5 Hz" in err
    cols = _columns(1800)
    cols["torque_reference"] = prbs_sequence(PrbsSpec(9, 1, 0.05, 4))[:1800]
    err = _bad(tmp_path, capsys, cols)
    # 1800 / 511 = 3.52 periods; 4 x 0.511 s = 2.044 s; 4 periods of 2^8 - 1 fit in 1800
    assert "3.5 PRBS periods of 0.511 s recorded; at least 4 are needed" in err
    assert "record 3 s or use --bits 8" in err


def test_the_issue_s_short_prbs_record_counts_its_periods(tmp_path, capsys):
    """Issue 21: 5 s of an 11-bit PRBS (2.4 periods) was refused with 'inject a periodic PRBS'."""
    cols = _columns(5000)
    cols["torque_reference"] = prbs_sequence(PrbsSpec(11, 1, 0.05, 3))[:5000]
    err = _bad(tmp_path, capsys, cols)
    # 5000 / 2047 = 2.44; 4 x 2.047 s = 8.2 s; 4 x 1023 samples fit in 5000
    assert "2.4 PRBS periods of 2.047 s recorded; at least 4 are needed" in err
    assert "record 9 s or use --bits 10" in err
    # under two periods no repeat is seen; the two levels still say it is a PRBS
    cols = _columns(3000)
    cols["torque_reference"] = prbs_sequence(PrbsSpec(11, 1, 0.05, 3))[:3000]
    err = _bad(tmp_path, capsys, cols)
    assert "two-level sequence that does not repeat" in err and "--bits 9 --divider 1" in err


def test_welch_frf_equals_scipy_signal(tmp_path):
    rng = np.random.default_rng(2)
    n = 8192
    u = rng.normal(0.0, 0.1, n)
    b, a = scipy.signal.butter(2, 0.1)
    y = scipy.signal.lfilter(b, a, u) + rng.normal(0.0, 0.002, n)
    z = scipy.signal.lfilter([0.3], [1.0, -0.9], u) + rng.normal(0.0, 0.002, n)
    tr = Trace("x", 1e-3, np.arange(n) * 1e-3, u, y, z, None, None, {}, 0.0)
    frf = estimate_frf(tr)
    assert frf.method == "open-loop" and frf.window == "hann" and frf.period_samples is None
    seg = frf.segment_samples
    kw = dict(fs=1000.0, window="hann", nperseg=seg, noverlap=seg // 2)
    _, puu = scipy.signal.welch(u, **kw)
    for out, g, coh in ((y, frf.torque, frf.coherence_torque), (z, frf.speed, frf.coherence_speed)):
        _, puy = scipy.signal.csd(u, out, **kw)
        _, c = scipy.signal.coherence(u, out, **kw)
        np.testing.assert_allclose(g, (puy / puu)[1:], rtol=1e-9)
        np.testing.assert_allclose(coh, c[1:], rtol=1e-9, atol=1e-12)


def test_periodic_etfe_is_the_exact_response_without_leakage():
    spec = PrbsSpec(9, 2, 0.05, 6)
    u = prbs_sequence(spec)
    assert find_period(u) == spec.period_samples
    b, a = [0.2, 0.1], [1.0, -0.7]
    zi = scipy.signal.lfiltic(b, a, [], [])
    y = scipy.signal.lfilter(b, a, np.tile(u[: spec.period_samples], 20), zi=zi)[0]
    y = y[-u.size :]  # periodic steady state
    tr = Trace("x", 1e-3, np.arange(u.size) * 1e-3, u, y, y, None, None, {}, 0.0)
    frf = estimate_frf(tr)
    assert frf.window == "boxcar" and frf.averages == 5
    _, h = scipy.signal.freqz(b, a, worN=frf.w * 1e-3)
    k = frf.band
    np.testing.assert_allclose(frf.torque[k], h[k], rtol=1e-9)
    np.testing.assert_allclose(frf.coherence_torque[k], 1.0, atol=1e-9)


def test_identify_build_continues_into_recgen_build(tmp_path, capsys, monkeypatch):
    """``--build`` hands the written drive file to recgen build (stubbed here: test time)."""
    from _identify_sim import trace_csv

    from recgen.commands import build

    spec = PrbsSpec(9, 1, 0.02, 6)
    u = prbs_sequence(spec)
    # open loop: applied torque -> two-inertia statistics of the mill, exactly
    from recgen.core.drive import TwoInertia
    from recgen.identify.fit import model_response

    mech = TwoInertia.from_statistics(114.0, 69.0, 0.71, 0.01)
    p = dict(resonance=mech.resonance, antiresonance=mech.antiresonance, inertia=0.71,
             damping_ratio=0.01, bandwidth=200.0, delay=0.008, speed_delay=0.0)  # fmt: skip
    w = 2 * np.pi * np.fft.rfftfreq(spec.period_samples, 1e-3)
    gt, gs = model_response(p, w[1:], 1e-3, 1)
    period = np.fft.rfft(u[: spec.period_samples])
    t_shaft = np.fft.irfft(np.concatenate([[0.2], period[1:] * gt]), spec.period_samples)
    speed = np.fft.irfft(np.concatenate([[0.5], period[1:] * gs]), spec.period_samples)
    cols = {
        "time": np.arange(u.size) * 1e-3,
        "torque_reference": u,
        "shaft_torque": np.tile(t_shaft, spec.periods),
        "motor_speed": np.tile(speed, spec.periods),
    }
    trace = tmp_path / "mill.csv"
    trace.write_text(trace_csv(cols))
    seen = {}
    parser = argparse.ArgumentParser()
    build.register(parser.add_subparsers(dest="command"))
    options = set(vars(parser.parse_args(["build"]))) - {"command", "func"}

    def fake_build(args):
        seen["config"] = args.config
        # every option the real build.run reads (was missing json: a traceback after the build)
        assert options <= set(vars(args)), options - set(vars(args))
        return 0

    monkeypatch.setattr(build, "run", fake_build)
    assert main(["identify", str(trace), "--json", "--build"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert seen["config"] == str(tmp_path / "mill.toml")
    assert report["frf_method"] == "open-loop"
    assert report["resonance_rad_s"] == pytest.approx(114.0, rel=1e-6)
    assert report["antiresonance_rad_s"] == pytest.approx(69.0, rel=1e-6)
    assert report["delay_s"] == pytest.approx(0.008, abs=1e-7)
    for name in ("mill.toml", "mill.identify.json", "mill.identify.svg", "mill.identify.csv"):
        assert (tmp_path / name).is_file()
    table = np.genfromtxt(tmp_path / "mill.identify.csv", delimiter=",", names=True)
    fitted = table["torque_fitted"] == 1.0
    assert fitted.sum() > 12
    db, model_db = table["torque_db"][fitted], table["torque_model_db"][fitted]
    np.testing.assert_allclose(db, model_db, atol=1e-4)
    keys = ["resonance_rad_s", "antiresonance_rad_s", "inertia_pu_s", "damping_ratio",
            "torque_bandwidth_rad_s", "delay_s", "torque_regulator_order"]  # fmt: skip
    assert all(k in report and f"{k}_stderr" in report for k in keys)
    assert "fit_rms_db" in report and "coherence_min" in report
    # same input, same files; a second run replaces recgen's own files
    first = (tmp_path / "mill.toml").read_bytes()
    assert main(["identify", str(trace)]) == 0
    assert (tmp_path / "mill.toml").read_bytes() == first
