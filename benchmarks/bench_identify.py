"""Benchmark (not a test): ``recgen identify`` on 60 s of 1 kHz data (speed and accuracy).

Run from anywhere::

    python benchmarks/bench_identify.py [--out FILE]

Simulates the bundled lab drive with :mod:`recgen.simulate` (speed loop
closed at 1/0.3 rad/s, pulse tach, 0.5 mrad backlash, x6 torque ripple; a
12-bit PRBS of 0.02 pu on the torque reference, 15 periods = 61.4 s, the
first 2 unlogged), samples it at 1 kHz, puts the shaft torque through a
12-bit A/D with 0.002 pu noise, and writes the trace CSV. Then times, best
of 3: reading and checking the CSV, the FRF estimate, the fit (both
regulator orders, sequential and joint delay), and the whole command
in-process (plus the drive TOML checked by the config loader, the JSON and
the SVG plot). The issue's target is 60 s of 1 kHz data identified in at
most 5 s. Also records the identified values against the true drive.
Writes a Markdown table to ``benchmarks/results_identify.md`` (or ``--out``).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import platform
import re
import tempfile
import time
from pathlib import Path

import numpy as np
from machine import load, machine_line

from recgen import __version__
from recgen.cli import main
from recgen.config import load_config
from recgen.identify.fit import identify
from recgen.identify.frf import estimate_frf
from recgen.identify.prbs import PrbsSpec, prbs_sequence
from recgen.identify.traces import read_trace
from recgen.io.resources import example_config


def _best(fn, repeats: int = 3):
    """((best wall s, best CPU s), last result): CPU time moves less with the machine's load."""
    wall = cpu = float("inf")
    out = None
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        wall, cpu = min(wall, time.perf_counter() - t), min(cpu, time.process_time() - c)
    return (wall, cpu), out


def _trace(drive, spec: PrbsSpec, preroll: int) -> dict[str, np.ndarray]:
    from recgen.simulate import Ripple, Scenario, SimSettings
    from recgen.simulate.loop import adc, run_python
    from recgen.simulate.runner import prepare

    exc = prbs_sequence(spec)
    settings = SimSettings(
        plant_rate_hz=1000.0,
        speed_regulator_rate_hz=1000.0,
        tach="pulse",
        tach_pulses_per_rev=2.0**18,
        backlash=(0.0005,),
        ripple=(Ripple(6.0, 0.005),),
        seed=7,
    )
    scenario = Scenario("prbs", duration=exc.size / 1000.0, speed=0.5, load=0.2, ripple=True)
    inputs, _ = prepare(drive, settings, scenario, "off", None, injection=exc)
    cols = run_python(inputs, None).columns
    cut = slice(spec.period_samples * preroll, None)
    rng = np.random.default_rng(7)
    shaft = cols["shaft_torque_pu"][cut]
    shaft = np.array([adc(v, 12, 2.0) for v in shaft + rng.normal(0.0, 0.002, shaft.size)])
    return {
        "time": np.arange(shaft.size) / 1000.0,
        "torque_reference": cols["torque_reference_pu"][cut],
        "shaft_torque": shaft,
        "motor_speed": cols["measured_speed_pu"][cut],
    }


def main_(out: Path) -> None:
    text = example_config("lab_15hp").read_text()
    text = re.sub(r'^inner = "[^"]*"', 'inner = "1 rad/s"', text, count=1, flags=re.M)
    text = re.sub(r'^outer = "[^"]*"', 'outer = "0.3 rad/s"', text, count=1, flags=re.M)
    spec = PrbsSpec(bits=12, divider=1, amplitude=0.02, periods=17)
    with tempfile.TemporaryDirectory() as tmp:
        true_path = Path(tmp) / "lab_true.toml"
        true_path.write_text(text)
        drive = load_config(true_path)
        cols = _trace(drive, spec, preroll=2)
        names = list(cols)
        rows = np.column_stack([cols[n] for n in names])
        csv = Path(tmp) / "lab_prbs.csv"
        csv.write_text(
            ",".join(names)
            + "\n"
            + "\n".join(",".join(repr(float(v)) for v in r) for r in rows)
            + "\n"
        )
        start = load()
        t_read, trace = _best(lambda: read_trace(csv))
        t_frf, frf = _best(lambda: estimate_frf(trace, drive))
        t_fit, ident = _best(lambda: identify(frf))

        def command():
            buf = io.StringIO()
            with contextlib.redirect_stdout(buf):
                code = main(["identify", str(csv), "--closed-loop", str(true_path), "--json"])
            assert code == 0
            return json.loads(buf.getvalue())

        t_cmd, report = _best(command)
        end = load()
    m, reg = drive.mechanics, drive.torque_regulator
    truth = [
        ("resonance (rad/s)", "resonance_rad_s", m.resonance, 1.0),
        ("anti-resonance (rad/s)", "antiresonance_rad_s", m.antiresonance, 1.0),
        ("total inertia (s)", "inertia_pu_s", m.total_inertia, 1.0),
        ("damping ratio", "damping_ratio", m.damping_ratio, 1.0),
        ("torque bandwidth (rad/s)", "torque_bandwidth_rad_s", reg.bandwidth, 1.0),
        ("delay (ms)", "delay_s", reg.delay, 1e3),
    ]
    lines = [
        "# Identification benchmark",
        "",
        f"recgen {__version__}, Python {platform.python_version()}, numpy {np.__version__}, "
        "generated by `python benchmarks/bench_identify.py`. " + machine_line(start, end),
        "",
        f"## {trace.time.size} samples at 1 kHz ({trace.duration:.1f} s, "
        f"{frf.averages} PRBS periods of {spec.period_samples} averaged), lab drive "
        "(best of 3)",
        "",
        "| stage | wall (s) | CPU (s) |",
        "|---|---:|---:|",
        f"| read and check the CSV | {t_read[0]:.3f} | {t_read[1]:.3f} |",
        f"| FRF estimate ({frf.method}) | {t_frf[0]:.3f} | {t_frf[1]:.3f} |",
        f"| fit, both regulator orders | {t_fit[0]:.3f} | {t_fit[1]:.3f} |",
        "| whole command in-process (+ TOML check, JSON, SVG plot) "
        f"| {t_cmd[0]:.3f} | {t_cmd[1]:.3f} |",
        "",
        "Target: 60 s of 1 kHz data identified in at most 5 s.",
        "",
        "## Identified against the true drive (same run)",
        "",
        "| value | true | identified | +/- 1 stderr | error |",
        "|---|---:|---:|---:|---:|",
    ]
    for label, key, want, scale in truth:
        got, err = report[key] * scale, report[f"{key}_stderr"] * scale
        rel = f"{100 * (got / (want * scale) - 1):+.2f} %" if key != "delay_s" else ""
        if key == "delay_s":
            rel = f"{got - want * scale:+.3f} ms"
        lines.append(f"| {label} | {want * scale:.6g} | {got:.6g} | {err:.2g} | {rel} |")
    adequacy = report["adequacy"]
    lines += [
        "",
        f"Regulator order chosen: {report['torque_regulator_order']}; fit rms "
        f"{report['fit_rms_db']:.2f} dB / {report['fit_rms_deg']:.1f} deg; delay by sec. "
        f"5.1.3 {1e3 * report['delay_sequential_s']:.3f} ms vs joint "
        f"{1e3 * report['delay_joint_s']:.3f} ms.",
        f"Adequacy: {adequacy['verdict']} (chi-square per degree of freedom "
        f"{adequacy['chi2_dof']:.3g}, whiteness p {adequacy['whiteness_p_value']:.2g}, "
        f"max |correlation| {adequacy['max_abs_correlation']:.3f}); "
        f"{len(report['modes'])} mode(s).",
    ]
    out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--out", type=Path, default=Path(__file__).resolve().parent / "results_identify.md"
    )
    main_(ap.parse_args().out)
