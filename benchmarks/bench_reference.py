"""Benchmark (not a test): Python reference throughput and generate/verify time per variant.

Run from anywhere::

    python benchmarks/bench_reference.py [--batch 2000] [--samples 2000] [--stream 1000000]
        [--skip-verify] [--out FILE]

Measures, on the bundled lab drive:

- the integer/float reference model (:func:`recgen.fixedpoint.simulate`)
  in samples x sections ("stage-samples") per second, in three shapes: a
  wide batch (``--batch`` x ``--samples``), the shape ``recgen verify`` uses
  (:data:`recgen.verify.subject.ROWS` rows of ``DEFAULT_SAMPLES / ROWS``
  samples, one stimulus kind per call) and a single ``--stream``-sample
  signal;
- the first call of :func:`~recgen.fixedpoint.simulate` per variant in a
  fresh process, with an empty numba cache (the loops are compiled and
  cached) and with the cache just written (loaded), CPU and wall time;
- the wall-clock time of ``recgen generate`` and of ``recgen verify`` (gcc
  only, 1e5 samples per stimulus kind) for each variant.

Writes a Markdown table to ``benchmarks/results_reference.md`` (or ``--out``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

from recgen import __version__
from recgen.commands.common import load_drive
from recgen.core.names import VARIANTS
from recgen.fixedpoint import simulate
from recgen.pipeline import generate_files, make_build
from recgen.verify.run import DEFAULT_SAMPLES, verify_directory
from recgen.verify.subject import ROWS


def _throughput(
    shapes: list[tuple[int, int]], repeats: int = 3
) -> list[tuple[str, str, int, list[float]]]:
    """(filter, variant, sections, [best stage-samples / s per shape]) per filter and variant.

    Fixed-point variants run with ``trace=True``, as verify runs them.
    """
    stages = make_build(load_drive(None), vet=False)
    rng = np.random.default_rng(1)
    rows = []
    for fs in stages.filters:
        for v in VARIANTS:
            impl = fs.implementation(v)
            n_sec = len(impl.sections)
            rates = []
            for batch, samples in shapes:
                x = impl.to_word(rng.uniform(-1.0, 1.0, (batch, samples)) * impl.input_full_scale)
                simulate(impl, x[:, :10])  # warm-up
                best = np.inf
                for _ in range(repeats):  # CPU time: on a shared machine wall time counts others
                    t0 = time.process_time()
                    simulate(impl, x, trace=impl.is_fixed)
                    best = min(best, time.process_time() - t0)
                rates.append(batch * samples * n_sec / best)
            rows.append((fs.prefix, v, n_sec, rates))
    return rows


_FIRST_CALL = """
import json, time
import numpy as np
from recgen.commands.common import load_drive
from recgen.fixedpoint import simulate
from recgen.core.names import VARIANTS
from recgen.pipeline import make_build
first = make_build(load_drive(None), vet=False).filters[0]
out = {}
for v in VARIANTS:
    impl = first.implementation(v)
    x = impl.to_word(np.zeros((2, 10)))
    t0, c0 = time.perf_counter(), time.process_time()
    simulate(impl, x, trace=impl.is_fixed)
    out[v] = (time.process_time() - c0, time.perf_counter() - t0)
print(json.dumps(out))
"""


def _first_calls() -> tuple[dict, dict]:
    """{variant: (CPU s, wall s)} of the first simulate call: empty cache, then cache written.

    Runs in fresh processes with ``NUMBA_CACHE_DIR`` set to an empty folder
    (numba then caches there, not beside the source).
    """
    with tempfile.TemporaryDirectory(prefix="recgen-numba-") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        runs = [
            subprocess.run(
                [sys.executable, "-c", _FIRST_CALL],
                env=env,
                check=True,
                capture_output=True,
                text=True,
            ).stdout
            for _ in range(2)
        ]
    cold, warm = (json.loads(r.strip().splitlines()[-1]) for r in runs)
    return cold, warm


def _generate_verify(samples: int) -> list[tuple[str, float, float, bool]]:
    """(variant, generate s, verify s, passed) with gcc."""
    from recgen.io.atomic import write_tree

    drive = load_drive(None)
    out = []
    with tempfile.TemporaryDirectory(prefix="recgen-bench-") as tmp:
        for v in VARIANTS:
            t0 = time.perf_counter()
            target = write_tree(Path(tmp) / v, generate_files(drive, (v,)))
            t1 = time.perf_counter()
            report = verify_directory(target, compilers=("gcc",), samples=samples)
            t2 = time.perf_counter()
            out.append((v, t1 - t0, t2 - t1, bool(report["passed"])))
    return out


def main() -> None:
    """Run both benchmarks and write the Markdown results."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=2000, help="signals per simulate call")
    ap.add_argument("--samples", type=int, default=2000, help="samples per signal")
    ap.add_argument("--stream", type=int, default=1_000_000, help="samples of the single signal")
    ap.add_argument("--verify-samples", type=int, default=DEFAULT_SAMPLES)
    ap.add_argument("--skip-verify", action="store_true", help="only the model's throughput")
    ap.add_argument("--out", default=str(Path(__file__).with_name("results_reference.md")))
    args = ap.parse_args()

    from machine import load, machine_line

    start = load()
    shapes = [(args.batch, args.samples), (ROWS, DEFAULT_SAMPLES // ROWS), (1, args.stream)]
    thr = _throughput(shapes)
    cold, warm = _first_calls()
    gv = [] if args.skip_verify else _generate_verify(args.verify_samples)
    lines = [
        "# Python reference benchmark",
        "",
        f"recgen {__version__}, Python {platform.python_version()}, numpy {np.__version__}, "
        f"numba {numba.__version__}, "
        f"{platform.processor() or 'unknown CPU'}; generated by `python "
        f"benchmarks/bench_reference.py --batch {args.batch} --samples {args.samples} "
        f"--stream {args.stream} --verify-samples {args.verify_samples}`. "
        + machine_line(start, load()),
        "",
        "## Reference model throughput (samples x sections per CPU second, best of 3)",
        "",
        f"| filter | variant | sections | batch {args.batch} x {args.samples} | verify shape "
        f"{ROWS} x {DEFAULT_SAMPLES // ROWS} | one {args.stream}-sample stream |",
        "|---|---|---:|---:|---:|---:|",
    ]
    lines += [
        f"| {f} | {v} | {n} | " + " | ".join(f"{r / 1e6:.1f} M" for r in rates) + " |"
        for f, v, n, rates in thr
    ]
    lines += [
        "",
        "## First simulate call in a fresh process (numba: compile and cache, or load the cache)",
        "",
        "| variant | empty cache: CPU s | wall s | cache written: CPU s | wall s |",
        "|---|---:|---:|---:|---:|",
    ]
    lines += [
        f"| {v} | {cold[v][0]:.2f} | {cold[v][1]:.2f} | {warm[v][0]:.2f} | {warm[v][1]:.2f} |"
        for v in cold
    ]
    lines += [
        "",
        f"Sum over the variants: {sum(c for c, _ in cold.values()):.1f} s CPU to compile, "
        f"{sum(c for c, _ in warm.values()):.1f} s CPU to load (the first variant's figure "
        "includes importing numba).",
    ]
    if gv:
        lines += [
            "",
            f"## generate and verify per variant, in-process (lab drive, gcc only, "
            f"{args.verify_samples} samples per stimulus kind, 5 kinds, 60-point sine-fit "
            "response; results.md's end-to-end table times the two CLI processes, gcc and clang)",
            "",
            "| variant | generate (s) | verify (s) | verify passed |",
            "|---|---:|---:|---|",
        ]
        lines += [f"| {v} | {g:.2f} | {w:.2f} | {'yes' if ok else 'NO'} |" for v, g, w, ok in gv]
    text = "\n".join(lines) + "\n"
    Path(args.out).write_text(text)
    print(text)


if __name__ == "__main__":
    main()
