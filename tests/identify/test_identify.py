"""``recgen identify`` on traces no one fitted by hand: the issue-11 time simulation.

Each true drive (the lab drive, the mill stand, two random drives) is
simulated by :mod:`recgen.simulate` with a PRBS on the torque reference,
the speed loop closed (at low rates: no REC yet), a pulse tach, A/D
quantisation and noise, torque ripple and shaft backlash
(``tests/support/_identify_sim.py``). The identified values must meet the issue's
accuracy: resonance 1 %, anti-resonance 2 %, delay 0.5 ms, torque bandwidth
10 %, inertia 5 %; and the REC designed from the identified drive file must
damp the true plant (:data:`REC_CHECK`).
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from _identify_sim import simulate_prbs_trace, trace_csv

from recgen.cli import main
from recgen.config import load_config
from recgen.identify.fit import identify
from recgen.identify.frf import estimate_frf
from recgen.identify.prbs import PrbsSpec
from recgen.identify.report import drive_toml, report_dict
from recgen.identify.traces import read_trace
from recgen.io.resources import example_config

#: The issue's accuracy: relative for frequencies and inertia, absolute (s) for the delay.
TOL = {"resonance": 0.01, "antiresonance": 0.02, "inertia": 0.05, "bandwidth": 0.10}
DELAY_TOL = 0.5e-3
#: Identification tests run the speed loop slowly (the REC is not there yet).
SLOW_LOOP = ('inner = "1 rad/s"', 'outer = "0.3 rad/s"')


def _slow_loop(text: str) -> str:
    text = re.sub(r'^inner = "[^"]*"', SLOW_LOOP[0], text, count=1, flags=re.M)
    text = re.sub(r'^outer = "[^"]*"', SLOW_LOOP[1], text, count=1, flags=re.M)
    return re.sub(r"^other_rates = .*\n", "", text, flags=re.M)


def _random_drive(seed: int) -> str:
    rng = np.random.default_rng(seed)
    w0 = rng.uniform(90.0, 300.0)
    wz = w0 * rng.uniform(0.45, 0.85)
    return f"""
[drive]
name = "random_{seed}"
speed_base = "{rng.uniform(100.0, 600.0):.1f} rpm"
pole_pairs = 2

[mechanics]
resonance = "{w0:.3f} rad/s"
antiresonance = "{wz:.3f} rad/s"
inertia = {rng.uniform(0.3, 1.5):.4f}
damping_ratio = {rng.uniform(0.002, 0.01):.4f}

[torque_regulator]
bandwidth = "{rng.uniform(150.0, 350.0):.1f} rad/s"
delay = "{rng.uniform(3.0, 9.0):.2f} ms"
pade_order = 2

[speed_regulator]
type = "conventional"
{SLOW_LOOP[0]}
{SLOW_LOOP[1]}
"""


DRIVES = {
    "lab_15hp": lambda: _slow_loop(example_config("lab_15hp").read_text()),
    "mill_stand": lambda: _slow_loop(example_config("mill_stand").read_text()),
    "random_3": lambda: _random_drive(3),
    "random_11": lambda: _random_drive(11),
}
#: The mill and one random drive log the injected PRBS (two-FRF ratio on the excitation);
#: the others do not (open loop rebuilt through the known speed regulator).
LOGS_EXCITATION = {"mill_stand", "random_11"}
#: How the REC designed from the identified file is judged on the true plant: the lab's
#: REC loop reaches its target (least damped pole 0.28 with the true file); the mill's
#: does not even with the true file (0.12: the compensated pole near 85 rad/s), so there
#: the identified REC must do as well as the true file's.
REC_CHECK = {"lab_15hp": "target", "mill_stand": "true file"}
#: Identified through the command line (the others through the library, without the plot).
CLI = {"lab_15hp", "mill_stand"}


def _identify(tmp_path, name: str, capsys, order=1, delay=None, bandwidth=None, cli=None):
    """(true drive, --json report, identified drive file) for one simulated drive."""
    text = DRIVES[name]()
    if delay is not None:
        text = re.sub(r'^delay = "[^"]*"', f'delay = "{delay}"', text, count=1, flags=re.M)
    if bandwidth is not None:
        text = re.sub(
            r'^bandwidth = "[^"]*"', f'bandwidth = "{bandwidth} rad/s"', text, count=1, flags=re.M
        )
    true_path = tmp_path / f"{name}_true.toml"
    true_path.write_text(text)
    true = load_config(true_path)
    cols = simulate_prbs_trace(true, PrbsSpec(bits=11, divider=1, amplitude=0.02, periods=8),
                               order=order)  # fmt: skip
    if name in LOGS_EXCITATION:
        cols["excitation"] = cols.pop("excitation_pu")
    else:
        cols.pop("excitation_pu")
    trace = tmp_path / f"{name}.csv"
    trace.write_text(trace_csv(cols, {"time": "s", "shaft_torque": "pu"}))
    out = tmp_path / f"{name}_identified.toml"
    if name in CLI if cli is None else cli:
        argv = ["identify", str(trace), "--closed-loop", str(true_path), "-o", str(out), "--json"]
        assert main(argv) == 0, capsys.readouterr().err
        return true, json.loads(capsys.readouterr().out), out
    # the same steps as the command, without its plot (test time)
    ident = identify(estimate_frf(read_trace(trace), true))
    out.write_text(drive_toml(ident, read_trace(trace), name, str(true_path), "test"))
    return true, report_dict(ident, read_trace(trace), str(true_path)), out


def _least_damping(rec, true) -> float:
    """Least damping of the REC loop closed on the true Pade plant (u = tau_ref + H tau_s)."""
    from recgen.models.plant import rec_design_plant

    plant = rec_design_plant(true).system
    a, b, c = np.asarray(plant.A), np.asarray(plant.B), np.asarray(plant.C)
    af, bf, cf, df = rec.filter.state_space()
    a_cl = np.block([[a + float(df[0, 0]) * (b @ c), b @ cf], [bf @ c, af]])
    poles = np.linalg.eigvals(a_cl)
    poles = poles[poles.imag > 1e-6]
    return float(np.min(-poles.real / np.abs(poles)))


def _outside_identified(text: str) -> list[str]:
    """The lines of a drive file outside [mechanics] and [torque_regulator]."""
    out, skip = [], False
    for line in text.splitlines():
        if line.startswith("["):
            skip = line.strip() in ("[mechanics]", "[torque_regulator]")
        if not skip:
            out.append(line)
    return out


@pytest.mark.parametrize("name", list(DRIVES))
def test_identified_values_meet_the_issue_accuracy(tmp_path, capsys, name):
    true, r, out = _identify(tmp_path, name, capsys)
    m, reg = true.mechanics, true.torque_regulator
    got = {
        "resonance": (r["resonance_rad_s"], m.resonance),
        "antiresonance": (r["antiresonance_rad_s"], m.antiresonance),
        "inertia": (r["inertia_pu_s"], m.total_inertia),
        "bandwidth": (r["torque_bandwidth_rad_s"], reg.bandwidth),
    }
    for key, (value, want) in got.items():
        assert abs(value / want - 1.0) <= TOL[key], (key, value, want)
    assert abs(r["delay_s"] - reg.delay) <= DELAY_TOL, (r["delay_s"], reg.delay)
    # the delay of sec. 5.1.3 (magnitudes, then linear phase) agrees with the joint fit
    assert abs(r["delay_sequential_s"] - r["delay_s"]) <= DELAY_TOL
    assert r["torque_regulator_order"] == 1
    assert r["frf_method"] == ("excitation" if name in LOGS_EXCITATION else "indirect")
    for key in ("resonance_rad_s", "antiresonance_rad_s", "inertia_pu_s", "delay_s"):
        assert 0.0 < r[f"{key}_stderr"] < abs(r[key]), key
    assert r["fit_rms_db"] < 3.0 and 0.0 < r["coherence_min"] <= 1.0
    # the verdict: these simulated traces (backlash, ripple, pulse tach) support the fit
    assert r["adequacy"]["verdict"] == "adequate", r["adequacy"]["reasons"]
    assert r["adequacy"]["chi2_dof"] == pytest.approx(r["reduced_chi2"])
    # the drive file recgen build reads, with the identified statistics
    ident = load_config(out)
    assert ident.mechanics.resonance == pytest.approx(r["resonance_rad_s"], rel=1e-5)
    assert ident.torque_regulator.delay == pytest.approx(r["delay_s"], abs=1e-8)
    assert ident.speed_regulator == true.speed_regulator
    if name in CLI:  # the drive file it extends keeps its comments (tomlkit), the fit's replaced
        text = out.read_text()
        kept = [  # comments outside the sections identify replaces
            line for line in _outside_identified(DRIVES[name]()) if line.lstrip().startswith("#")
        ]
        rec_comments = [c for c in kept if "REC" in c or "Resonance compensator" in c]
        assert rec_comments and all(c in text for c in rec_comments)
        assert text.startswith("# recgen drive file identified by recgen identify")
    if name in REC_CHECK:
        from recgen.design.rec import design_rec

        achieved = _least_damping(design_rec(ident), true)
        if REC_CHECK[name] == "target":
            assert achieved >= true.rec.target_damping - 0.02, achieved
        else:
            reference = _least_damping(design_rec(true), true)
            assert achieved >= reference - 0.02, (achieved, reference)


@pytest.mark.parametrize("bandwidth", [150.0, 400.0])
def test_second_order_regulator_trades_lag_for_delay(tmp_path, capsys, bandwidth):
    """Thesis sec. 5.2: a first-order regulator with more delay vs a second-order one with less.

    The true torque path is (Tr/(s+Tr))^2 after 3.5 ms. Both fits must keep the total
    low-frequency lag (group delay Td + 1/Tr, or Td + 2 zr/wr) of the true path,
    3.5 ms + 2/Tr (1 ms for the first order, the wrong model at 150 rad/s, 0.5 ms for
    the second); the first-order one puts more of it into the delay. At Tr = 150 rad/s
    the second order is clearly better, chosen, and finds the delay and the lag; at
    400 rad/s both fit about as well (the thesis' 5.5 vs 3.5 ms) and the first order stays.
    """
    _true, r, out = _identify(
        tmp_path, "lab_15hp", capsys, order=2, delay="3.5 ms", bandwidth=bandwidth, cli=False
    )
    second, first = r["orders"]["2"], r["orders"]["1"]
    lag = 3.5e-3 + 2.0 / bandwidth
    # the wrong (first-order) model keeps the lag to 1 ms, the right one to DELAY_TOL
    assert abs(first["delay_s"] + 1.0 / first["torque_bandwidth_rad_s"] - lag) <= 1e-3
    group2 = (
        second["delay_s"] + 2.0 * second["regulator_damping"] / second["torque_bandwidth_rad_s"]
    )
    assert abs(group2 - lag) <= DELAY_TOL
    assert first["delay_s"] > second["delay_s"] + 0.5e-3
    assert r["trade_off"]["extra_delay_of_first_order_s"] == pytest.approx(
        first["delay_s"] - second["delay_s"]
    )
    text = out.read_text()
    if bandwidth == 150.0:
        assert r["torque_regulator_order"] == 2 and second["chi2"] < 0.8 * first["chi2"]
        assert abs(second["delay_s"] - 3.5e-3) <= DELAY_TOL
        assert abs(second["torque_bandwidth_rad_s"] / bandwidth - 1.0) <= TOL["bandwidth"]
        assert "second order wr^2/(s^2 + 2 zr wr s + wr^2) fitted better" in text
    else:
        assert r["torque_regulator_order"] == 1 and second["chi2"] > 0.8 * first["chi2"]
        assert "wr^2/(s^2" not in text and not re.search(r"^order = 2", text, re.M)
    # the drive file carries the regulator the fit chose, as the console and the JSON say
    chosen = r["orders"][str(r["torque_regulator_order"])]
    reg = load_config(out).torque_regulator
    assert reg.order == r["torque_regulator_order"]
    assert reg.delay == pytest.approx(chosen["delay_s"], rel=1e-5)
    assert reg.bandwidth == pytest.approx(chosen["torque_bandwidth_rad_s"], rel=1e-5)
    assert r["torque_bandwidth_rad_s"] == chosen["torque_bandwidth_rad_s"]
    if reg.order == 2:
        assert reg.damping == pytest.approx(chosen["regulator_damping"], rel=1e-5)
        assert r["torque_regulator_damping"] == chosen["regulator_damping"]
