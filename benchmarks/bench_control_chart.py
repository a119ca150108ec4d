"""Benchmark (not a test): the Monte Carlo control chart, 10^4 draws, time and determinism.

Run from anywhere::

    python benchmarks/bench_control_chart.py [--draws 10000] [--seed 2001] [--out FILE]

On the bundled mill stand (its REC and notch as designed, the drive's own
speed regulator): the wall-clock time of
:func:`recgen.design.control_chart.control_chart` for ``--draws`` draws (best
of 3, the issue's budget is 5 s for 10^4 on this machine), split into the
peaks and the sampled stability check of every draw (the f64 sections as
stored, as the build checks them), whether two runs with one seed give
byte-identical JSON, and the resulting Low/Nominal/High table with the
stable share. Writes Markdown to ``benchmarks/results_control_chart.md`` (or
``--out``).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from recgen import __version__
from recgen.commands.common import load_drive
from recgen.design.control_chart import (
    ChartSampling,
    check_stability,
    control_chart,
    speed_loop_period,
)
from recgen.design.notch import design_notch
from recgen.design.rec import design_rec
from recgen.fixedpoint import implement
from recgen.pipeline import discretise
from recgen.resources import example_config


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--draws", type=int, default=10_000)
    parser.add_argument("--seed", type=int, default=2001)
    parser.add_argument("--out", default=str(Path(__file__).with_name("results_control_chart.md")))
    args = parser.parse_args()
    drive = load_drive(example_config("mill_stand"))
    rec, notch = design_rec(drive), design_notch(drive)

    sos = {
        role: implement(discretise(f.filter)[1], "f64").quantised_sos()
        for role, f in (("rec", rec), ("notch", notch))
    }
    sampling = ChartSampling(
        sos["rec"], sos["notch"], drive.rec.sample_time, speed_loop_period(drive)
    )

    def run():
        t0 = time.perf_counter()
        peaks = control_chart(
            drive, rec.filter, notch.filter, rec.derate_inner, args.draws, args.seed, check=False
        )
        t1 = time.perf_counter()
        checked = check_stability(peaks, sampling)
        return checked, t1 - t0, time.perf_counter() - t1

    run()  # warm-up
    times, peak_times, check_times, texts = [], [], [], []
    for _ in range(3):
        cc, tp, tc = run()
        times.append(tp + tc)
        peak_times.append(tp)
        check_times.append(tc)
        texts.append(json.dumps(cc.to_dict(), sort_keys=True))
    identical = len(set(texts)) == 1
    digest = hashlib.sha256(texts[0].encode()).hexdigest()[:16]
    lines = [
        "# Control chart benchmark",
        "",
        f"recgen {__version__}, Python {platform.python_version()}, numpy {np.__version__}, "
        f"{platform.machine()}, {os.cpu_count()} cores (shared machine: times are indicative).",
        "",
        f"Mill stand (`examples/mill_stand.toml`), {args.draws} draws, seed {args.seed}, "
        "relative variance 0.01, three compensations, 400-point frequency grid; stability "
        "sampled with the f64 sections as stored (REC and speed regulator at 1 ms).",
        "",
        "| measure | value |",
        "|---|---|",
        f"| best of 3 wall time | {min(times):.2f} s |",
        f"| worst of 3 wall time | {max(times):.2f} s |",
        f"| of it: peaks (best of 3) | {min(peak_times):.2f} s |",
        f"| of it: sampled stability of every draw (best of 3) | {min(check_times):.2f} s |",
        "| issue budget | 5 s |",
        f"| byte-identical JSON over 3 runs | {'yes' if identical else 'NO'} |",
        f"| sha256 of the JSON (first 16) | `{digest}` |",
        "",
        "| compensation | speed low | speed nominal | speed high | torque low | torque nominal "
        "| torque high | stable draws | 95 % interval |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---|",
    ]

    def cell(x):
        return "-" if x is None else f"{x:.2f}"

    for comp, ch in cc.charts.items():
        s, t = ch.speed_peak_db, ch.torque_peak_db
        nominal = "unstable" if ch.nominal_stable is False else None
        lo, hi = ch.stable_fraction_ci
        lines.append(
            f"| {comp} | {cell(s.low)} | {nominal or cell(s.nominal)} | {cell(s.high)} | "
            f"{cell(t.low)} | {nominal or cell(t.nominal)} | {cell(t.high)} | "
            f"{ch.stable_draws} | {100 * lo:.1f}-{100 * hi:.1f} % |"
        )
    Path(args.out).write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
