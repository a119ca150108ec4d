"""Benchmark (not a test): do the identified 95 % intervals hold the truth 95 % of the time?

Run from anywhere::

    python benchmarks/bench_identify_coverage.py [--seeds 100] [--out FILE]

Issue 21: standard errors must be honest. The lab drive of the issue's
external simulator (two inertias, 1.5 % shaft damping, 200 rad/s torque
regulator, 5.5 ms delay) is made into open-loop PRBS traces whose periodic
steady state is exactly the fit's model (``tests/support/_identify_sim.py``,
:func:`periodic_trace`: an 11-bit PRBS of 0.02 pu, 6 periods at 1 kHz, white
sensor noise, the shaft torque through a 12-bit A/D), once with the clean
sensor noise (0.002 pu torque, 2e-5 pu speed) and once with 10x it. Each
seed runs the whole of ``recgen identify`` after the CSV: the FRF
(:func:`recgen.identify.frf.estimate_frf`), both regulator orders
(:func:`recgen.identify.fit.identify`) and the verdict
(:func:`recgen.identify.adequacy.judge`). Counted: how often the interval
value +/- 1.96 stderr of the first-order fit (the truth's order) holds the
true w0, wz, zeta, JT, Tr and Td, over every seed that gave a fit (refused
or not: an honest error bar is owed either way), and the verdicts.
Writes Markdown to ``benchmarks/results_identify_coverage.md`` (or ``--out``);
``tests/identify/test_adequacy.py`` checks its format and that every
coverage lies in 90-99 %, and reruns 20 seeds.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests" / "support"))

#: The parameters whose intervals are counted, with the table's column names.
PARAMETERS = {
    "resonance": "w0",
    "antiresonance": "wz",
    "damping_ratio": "zeta",
    "inertia": "JT",
    "bandwidth": "Tr",
    "delay": "Td",
}
#: Noise multiples of the two cases.
CASES = {"clean": 1.0, "10x noise": 10.0}
Z95 = 1.959963984540054


def coverage(noise: float, seeds: int, first_seed: int = 0, full: bool = True) -> dict:
    """Counts over ``seeds`` traces at ``noise`` times the clean sensor noise.

    ``full``: the whole identification (both orders, the verdict); else the first-order
    fit alone (:func:`recgen.identify.fit.fit_order`, a quarter of the time).
    """
    from _identify_sim import LAB_TRUTH, periodic_trace

    from recgen.core.errors import DesignError
    from recgen.identify.adequacy import judge
    from recgen.identify.fit import fit_band, fit_order, identify
    from recgen.identify.frf import estimate_frf
    from recgen.identify.prbs import PrbsSpec
    from recgen.identify.traces import Trace

    spec = PrbsSpec(11, 1, 0.02, 6)
    traces = periodic_trace(
        LAB_TRUTH,
        spec,
        torque_noise=0.002 * noise,
        speed_noise=2e-5 * noise,
        seeds=tuple(range(first_seed, first_seed + seeds)),
    )
    held = {name: 0 for name in PARAMETERS}
    z = {name: [] for name in PARAMETERS}
    counts = {"seeds": seeds, "fitted": 0, "adequate": 0, "refused": 0, "no fit": 0, "order 2": 0}
    for cols in traces:
        trace = Trace(
            "coverage", 1e-3, cols["time"], cols["torque_reference"], cols["shaft_torque"],
            cols["motor_speed"], None, None, {}, 0.0,
        )  # fmt: skip
        frf = estimate_frf(trace)
        if full:
            try:
                ident = identify(frf, trace)
            except DesignError:
                counts["no fit"] += 1
                continue
            fit = ident.fits[1]
            counts["order 2"] += ident.chosen == 2
            counts["adequate" if judge(ident, trace).adequate else "refused"] += 1
        else:
            fit = fit_order(frf, fit_band(frf), 1)
        counts["fitted"] += 1
        for name in PARAMETERS:
            score = (fit.values[name] - LAB_TRUTH[name]) / fit.stderr[name]
            z[name].append(score)
            held[name] += abs(score) <= Z95
    fitted = max(counts["fitted"], 1)
    return {
        "counts": counts,
        "coverage": {name: held[name] / fitted for name in PARAMETERS},
        "z_std": {name: float(np.std(z[name])) for name in PARAMETERS},
        "z_mean": {name: float(np.mean(z[name])) for name in PARAMETERS},
    }


def table(results: dict[str, dict]) -> list[str]:
    """The Markdown coverage table (one row per case), as the test parses it."""
    head = "| case | seeds | fitted | adequate | refused | no fit | " + " | ".join(
        PARAMETERS.values()
    )
    lines = [head + " |", "|---" * (6 + len(PARAMETERS)) + "|"]
    for case, r in results.items():
        c = r["counts"]
        cells = [case, c["seeds"], c["fitted"], c["adequate"], c["refused"], c["no fit"]]
        cells += [f"{100 * r['coverage'][n]:.0f} %" for n in PARAMETERS]
        lines.append("| " + " | ".join(str(x) for x in cells) + " |")
    return lines


def main() -> None:
    from recgen import __version__

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=100)
    parser.add_argument(
        "--out", default=str(Path(__file__).with_name("results_identify_coverage.md"))
    )
    args = parser.parse_args()
    from machine import load, machine_line

    start, load0 = time.perf_counter(), load()
    results = {case: coverage(noise, args.seeds) for case, noise in CASES.items()}
    elapsed = time.perf_counter() - start
    lines = [
        "# Identification: coverage of the 95 % intervals",
        "",
        f"recgen {__version__}, Python {platform.python_version()}, numpy {np.__version__}, "
        f"{elapsed:.0f} s for {2 * args.seeds} identifications; generated by `python "
        f"benchmarks/bench_identify_coverage.py --seeds {args.seeds}`. "
        + machine_line(load0, load()),
        "",
        "Lab drive as the fit's own model (w0 292.09, wz 245.05 rad/s, zeta 0.015, JT 0.2969 s, "
        "Tr 200 rad/s, Td 5.5 ms), open loop, 11-bit PRBS of 0.02 pu, 6 periods at 1 kHz; "
        "clean: 0.002 pu torque and 2e-5 pu speed sensor noise, 12-bit torque A/D. Coverage: "
        "share of fitted seeds whose first-order value +/- 1.96 stderr holds the truth "
        "(target 90-99 %).",
        "",
        *table(results),
        "",
        "Standard deviation of (value - truth) / stderr (1 when the error bars are honest):",
        "",
        "| case | " + " | ".join(PARAMETERS.values()) + " |",
        "|---" * (1 + len(PARAMETERS)) + "|",
    ]
    for case, r in results.items():
        lines.append(f"| {case} | " + " | ".join(f"{r['z_std'][n]:.2f}" for n in PARAMETERS) + " |")
    orders = ", ".join(f"{case} {r['counts']['order 2']}" for case, r in results.items())
    lines += ["", f"Second-order regulator chosen (the truth is first order): {orders}.", ""]
    Path(args.out).write_text("\n".join(lines), encoding="utf-8")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
