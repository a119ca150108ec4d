"""Benchmark (not a test): ``recgen sweep`` draws per second on 1 and 2 dask workers, memory.

Run from the repository root::

    PYTHONPATH=$PWD python benchmarks/bench_sweep.py [--rate-draws 30] [--draws 1000]

1. **Rate**: a ``LocalCluster`` of 1, then 2 single-threaded worker processes;
   each worker first runs one draw (it designs the nominal filters and compiles
   the drive's C once: the set-up, timed apart), then ``--rate-draws`` draws of
   the lab drive's ``load_step`` (1.5 s) with off, notch and REC are timed:
   draws per second, the 2/1 ratio, and the figure for N workers estimated
   from it (``rate_1 x N x efficiency``, the efficiency the 2-worker one).
2. **Memory**: each worker's resident set size after its draws (psutil).
3. **Sweep**: ``recgen sweep`` of ``--draws`` draws x three compensations on
   2 workers, as a user runs it (wall time including cluster start), and its
   summary: per compensation the quantiles of the peak shaft torque and the
   probability it exceeds a rating of 1.0 pu, with its exact 95 % interval.

Writes ``benchmarks/results_sweep.md`` (or ``--out``). Times are from a
shared machine: indicative, not a contract; the load average is printed.
"""

from __future__ import annotations

import argparse
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

RATING = 1.0  # pu, the bench's shaft rating (the lab's 50 % load step peaks near 1.4 pu off)


def _job():
    from recgen.config import load_config
    from recgen.core.scenarios import SweepSettings, scenario_by_name, settings_of
    from recgen.io.resources import example_config
    from recgen.sweep.draws import make_draws, quantities_of

    drive = load_config(example_config("lab_15hp"))
    settings = settings_of(drive)
    sc = scenario_by_name(settings, "load_step")
    job = (drive, settings, sc, ("off", "notch", "rec"), "f64")
    return job, quantities_of(SweepSettings(), settings), make_draws


def rate(workers: int, n: int) -> dict:
    """Set-up and draws per second on a LocalCluster of ``workers``; RSS per worker."""
    import psutil
    from distributed import Client, LocalCluster, wait

    from recgen.sweep.cluster import _task

    job, quantities, make_draws = _job()
    draws = make_draws(2001, n + workers, quantities)
    t0 = time.perf_counter()
    with (
        LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=40,
        ) as cluster,
        Client(cluster) as client,
    ):
        t_cluster = time.perf_counter() - t0
        shared = client.scatter(job, broadcast=True)
        addrs = sorted(client.scheduler_info()["workers"])
        t1 = time.perf_counter()
        warm = [
            client.submit(_task, shared, d, workers=[a], pure=False)
            for a, d in zip(addrs, draws[:workers], strict=True)
        ]
        wait(warm)
        t_setup = time.perf_counter() - t1
        cpu0 = client.run(lambda: sum(psutil.Process().cpu_times()[:2]))
        t2 = time.perf_counter()
        futs = [client.submit(_task, shared, d, pure=False) for d in draws[workers:]]
        wait(futs)
        t_draws = time.perf_counter() - t2
        cpu1 = client.run(lambda: sum(psutil.Process().cpu_times()[:2]))
        rss = client.run(lambda: psutil.Process().memory_info().rss)
        cpu = sum(cpu1[a] - cpu0[a] for a in cpu1)
    return {
        "workers": workers,
        "cluster_s": t_cluster,
        "setup_s": t_setup,
        "draws": n,
        "draws_s": t_draws,
        "rate": n / t_draws,
        "cpu_per_draw": cpu / n,
        "rss_mb": sorted(v / 2**20 for v in rss.values()),
    }


def sweep(draws: int, out: Path) -> tuple[float, dict]:
    """``recgen sweep`` as a user runs it (2 workers), with a rating; wall and JSON."""
    from recgen.commands.sweep import run_sweep
    from recgen.config import parse_config
    from recgen.io.resources import example_config

    text = example_config("lab_15hp").read_text() + f"\n[sweep]\ntorque_rating = {RATING}\n"
    drive = parse_config(text, "lab_15hp.toml + [sweep]")
    t0 = time.perf_counter()
    result = run_sweep(
        "", drive=drive, draws=draws, seed=2001, workers=2, output=str(out), quiet=False
    )
    return time.perf_counter() - t0, result


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rate-draws", type=int, default=30)
    ap.add_argument("--draws", type=int, default=1000)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results_sweep.md"))
    args = ap.parse_args()
    from machine import load, machine_line

    start = load()
    r1 = rate(1, args.rate_draws)
    print(f"1 worker: {r1}", file=sys.stderr)
    r2 = rate(2, args.rate_draws)
    print(f"2 workers: {r2}", file=sys.stderr)
    with tempfile.TemporaryDirectory() as tmp:
        wall, result = sweep(args.draws, Path(tmp) / "sweep")
    eff = r2["rate"] / (2.0 * r1["rate"])
    lines = [
        f"# recgen sweep: draws per second, memory per worker, a {args.draws}-draw sweep",
        "",
        f"`PYTHONPATH=$PWD python benchmarks/bench_sweep.py --rate-draws {args.rate_draws} "
        f"--draws {args.draws}`, Python {platform.python_version()}. "
        + machine_line(start, load()),
        "",
        "One draw = the lab drive's `load_step` (1.5 s at 18 kHz plant rate) with off, notch "
        "and REC (f64 C in the loop), the plant perturbed by the control chart's five "
        "parameters (variance 0.01).",
        "",
        "| workers | cluster start (s) | set-up per worker: design + compile (s) | draws | "
        "time (s) | draws/s | worker CPU per draw (s) | RSS per worker (MB) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in (r1, r2):
        lines.append(
            f"| {r['workers']} | {r['cluster_s']:.2f} | {r['setup_s']:.2f} | {r['draws']} | "
            f"{r['draws_s']:.2f} | {r['rate']:.3f} | {r['cpu_per_draw']:.4f} | "
            + ", ".join(f"{m:.0f}" for m in r["rss_mb"])
            + " |"
        )
    lines += [
        "",
        f"Ratio 2 workers / 1 worker: {r2['rate'] / r1['rate']:.2f} (parallel efficiency "
        f"{eff:.2f}) at this load. The wall rate here is set by the machine's other jobs (a "
        "worker got about "
        f"{r1['cpu_per_draw'] * r1['rate']:.0%} of a core with 1 worker, "
        f"{r2['cpu_per_draw'] * r2['rate'] / 2:.0%} each with 2); "
        "the worker CPU per draw is the figure that carries over. Estimate for a cluster of "
        f"N dedicated single-threaded workers: N / {r2['cpu_per_draw']:.4f} s = "
        f"{1 / r2['cpu_per_draw']:.1f} x N draws/s (the scheduler's overhead per task, a few "
        f"ms, is small against a draw), e.g. N = 16: {16 / r2['cpu_per_draw']:.0f} draws/s, "
        f"10^4 draws in {1e4 * r2['cpu_per_draw'] / 16:.0f} s after each worker's set-up.",
        "",
        f"## `recgen sweep` of {args.draws} draws x three compensations, 2 workers",
        "",
        f"Wall time {wall:.1f} s including the cluster's start and each worker's set-up "
        f"({args.draws / wall:.3f} draws/s overall). Rating {RATING:g} pu.",
        "",
        "| compensation | diverged | settled | peak torque p05 / p50 / p95 / max (pu) | "
        "P(peak > rating) | 95 % CI (Clopper-Pearson) |",
        "|---|---|---|---|---|---|",
    ]
    for comp, e in result["summary"].items():
        pk = e["metrics"]["peak_shaft_torque_pu"]
        q = pk["quantiles"]
        ex = e["exceedance"]
        lines.append(
            f"| {comp} | {e['diverged']} | {e['settled']} | {q['p05']:.4f} / {q['p50']:.4f} / "
            f"{q['p95']:.4f} / {pk['max']:.4f} | {ex['probability']:.4f} ({ex['exceeding']}/"
            f"{ex['draws']}) | {ex['ci95'][0]:.4f} .. {ex['ci95'][1]:.4f} |"
        )
    Path(args.out).write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
