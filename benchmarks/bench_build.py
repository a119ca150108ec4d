"""Benchmark (not a test): ``recgen build`` per bundled example, stage by stage, wall and CPU.

Run from anywhere::

    python benchmarks/bench_build.py [--repeats 1] [--examples lab_15hp,...] [--out FILE]

Each example is built in a fresh interpreter (``python bench_build.py --child``)
that runs ``recgen build`` twice through ``recgen.cli.main``:

* **cold**: the first build, as a user sees it: the interpreter start and every
  import are in the process time ("start-up and imports" is the process wall
  time not spent in a stage);
* **warm**: the second build in the same process (libraries imported, caches
  filled): what a long-lived caller (the test suite, a notebook) pays.

The stages are recgen's own (:class:`recgen.io.progress.Progress`, the lines
``recgen build`` prints on stderr); the child only wraps ``Progress.stage``
to read the clocks around each one: wall (``time.perf_counter``) and CPU =
this process's user+sys plus that of its finished children (the compilers
and the compiled test programs), from ``resource.getrusage``. On 2 cores a
stage whose CPU exceeds its wall ran in parallel.

Writes a Markdown table to ``benchmarks/results_build.md`` (or ``--out``).
Times are from a shared machine: indicative, not a contract; the load
average is printed with them.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager, redirect_stdout
from pathlib import Path

EXAMPLES = ("lab_15hp", "mill_stand", "mill_multimass")
#: The libraries whose import time is reported (the heavy ones of the pipeline).
LIBRARIES = (
    "recgen.cli",
    "numpy",
    "scipy.linalg",
    "scipy.signal",
    "control",
    "matplotlib.figure",
    "matplotlib.pyplot",
    "pint",
)
#: What each command imports beyond ``recgen.cli`` (a fresh interpreter, ``--help``-free).
COMMAND_IMPORTS = {
    "cli (argument parsing)": "import recgen.cli",
    "load (recgen check's path)": "from recgen.commands.common import load_drive",
    "design": "import recgen.design",
    "generate": "import recgen.pipeline, recgen.codegen.emit",
    "verify": "import recgen.verify.run",
    "sheet": "import recgen.sheet.assemble",
}


def _cpu() -> float:
    """User+sys seconds of this process and its waited-for children."""
    return _self_cpu() + _children_cpu()


def _self_cpu() -> float:
    me = resource.getrusage(resource.RUSAGE_SELF)
    return me.ru_utime + me.ru_stime


def _children_cpu() -> float:
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return kids.ru_utime + kids.ru_stime


def _child(config: str, outs: list[str]) -> None:
    """In a fresh interpreter: build ``config`` once per folder in ``outs``; JSON on stdout."""
    from recgen.io import progress

    clock: list[dict[str, tuple[float, float, float]]] = []
    original = progress.Progress.stage

    @contextmanager
    def stage(self, name):
        w0, c0, k0 = time.perf_counter(), _cpu(), _children_cpu()
        with original(self, name):
            yield
        clock[-1][name] = (time.perf_counter() - w0, _cpu() - c0, _children_cpu() - k0)

    progress.Progress.stage = stage
    from recgen.cli import main

    runs = []
    for out in outs:
        clock.append({})
        w0, c0 = time.perf_counter(), _cpu()
        with redirect_stdout(io.StringIO()):  # "recgen build: PASS ..." is not the JSON
            code = main(["build", config, "-o", out, "--quiet"])
        runs.append(
            {
                "exit": code,
                "wall": time.perf_counter() - w0,
                "cpu": _cpu() - c0,
                "stages": clock[-1],
            }
        )
        if len(runs) == 1:  # the whole process so far: interpreter start, imports, cold build
            runs[0]["process_wall"], runs[0]["process_cpu"] = _process_age(), _cpu()
    json.dump(runs, sys.stdout)


def _process_age() -> float:
    """Wall seconds since this process started (Linux ``/proc``, 10 ms resolution)."""
    stat = Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()
    uptime = float(Path("/proc/uptime").read_text().split()[0])
    return uptime - float(stat[19]) / os.sysconf("SC_CLK_TCK")


def _example(name: str) -> Path:
    from recgen.io.resources import example_config

    return Path(example_config(name))


def _build(name: str, tmp: Path, env: dict | None = None) -> list[dict]:
    """[cold, warm] run records of example ``name``, each built in the child interpreter."""
    outs = [str(tmp / f"{name}-cold"), str(tmp / f"{name}-warm")]
    proc = subprocess.run(
        [sys.executable, __file__, "--child", str(_example(name)), *outs],
        capture_output=True,
        text=True,
        check=False,
        env=env,
    )
    if proc.returncode != 0:
        raise SystemExit(f"recgen build {name} failed:\n{proc.stderr}")
    runs = json.loads(proc.stdout)
    for run, out in zip(runs, outs, strict=True):
        record = json.loads((Path(out) / "build.json").read_text())
        run["passed"] = bool(record["passed"])
    return runs


def _import_time(code: str, repeats: int) -> tuple[float, float]:
    """Best (wall, CPU) of a fresh interpreter running ``code``, a bare start subtracted."""

    def run(src: str) -> tuple[float, float]:
        best = (float("inf"), float("inf"))
        for _ in range(repeats):
            k0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-c", src], check=True)
            wall = time.perf_counter() - t0
            k1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = (k1.ru_utime + k1.ru_stime) - (k0.ru_utime + k0.ru_stime)
            best = min(best, (wall, cpu))
        return best

    bare, mod = run("pass"), run(code)
    return mod[0] - bare[0], mod[1] - bare[1]


def _import_rows() -> dict[str, str]:
    """Row label -> code of the import-time table: each library, then each command's path."""
    rows = {f"`import {m}`": f"import {m}" for m in LIBRARIES}
    rows.update({f"{label}: `{code}`": code for label, code in COMMAND_IMPORTS.items()})
    return rows


def _table(names, rows, which: int, title: str) -> list[str]:
    """Markdown table "wall / CPU" per stage for run ``which`` (0 cold, 1 warm)."""
    stages = list(dict.fromkeys(s for n in names for s in rows[n][which]["stages"]))
    lines = [
        f"## {title}",
        "",
        "Seconds, wall / CPU (user+sys, with the child processes: compilers and "
        "compiled test programs) / of which child processes.",
        "",
        "| stage | " + " | ".join(names) + " |",
        "|---|" + "---:|" * len(names),
    ]

    def cell(w: float, c: float, k: float | None = None, bold: bool = False) -> str:
        s = f"{w:.2f} / {c:.2f}" + ("" if k is None else f" / {k:.2f}")
        return f"**{s}**" if bold else s

    for s in stages:
        lines.append(
            f"| {s} | "
            + " | ".join(cell(*rows[n][which]["stages"].get(s, (0.0, 0.0, 0.0))) for n in names)
            + " |"
        )
    if which == 0:
        lines.append(
            "| start-up and imports | "
            + " | ".join(
                cell(
                    rows[n][0]["process_wall"] - sum(v[0] for v in rows[n][0]["stages"].values()),
                    rows[n][0]["process_cpu"] - sum(v[1] for v in rows[n][0]["stages"].values()),
                )
                for n in names
            )
            + " |"
        )
        lines.append(
            "| **total (process)** | "
            + " | ".join(
                cell(rows[n][0]["process_wall"], rows[n][0]["process_cpu"], bold=True)
                for n in names
            )
            + " |"
        )
    else:
        lines.append(
            "| **total (in process)** | "
            + " | ".join(cell(rows[n][1]["wall"], rows[n][1]["cpu"], bold=True) for n in names)
            + " |"
        )
    lines.append(
        "| passed | "
        + " | ".join("yes" if rows[n][which]["passed"] else "NO" for n in names)
        + " |"
    )
    return lines + [""]


def main() -> None:
    """Run every build (best cold process wall of ``--repeats``) and write the Markdown."""
    if len(sys.argv) > 2 and sys.argv[1] == "--child":
        _child(sys.argv[2], sys.argv[3:])
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=1, help="processes per example (best kept)")
    ap.add_argument("--examples", default=",".join(EXAMPLES), help="comma-separated names")
    ap.add_argument("--out", default=str(Path(__file__).with_name("results_build.md")))
    ap.add_argument("--no-imports", action="store_true", help="leave out the import-time table")
    args = ap.parse_args()

    from recgen import __version__

    names = [n for n in args.examples.split(",") if n]
    rows = {}
    from machine import load, machine_line

    start = load()
    with tempfile.TemporaryDirectory(prefix="recgen-bench-build-") as tmp:
        for name in names:
            best = None
            for k in range(args.repeats):
                r = _build(name, Path(tmp) / f"r{k}")
                if best is None or r[0]["process_wall"] < best[0]["process_wall"]:
                    best = r
            rows[name] = best
        # the first build after an install also compiles the reference's numba kernels
        # (recgen.fixedpoint.kernels, cached per machine): an empty cache shows that cost
        cache = Path(tmp) / "numba-cache"
        first = _build(
            names[0], Path(tmp) / "first", env={**os.environ, "NUMBA_CACHE_DIR": str(cache)}
        )
    end = load()
    lines = [
        "# recgen build benchmark",
        "",
        f"recgen {__version__}, Python {platform.python_version()}. "
        + machine_line(start, end)
        + f" CPU times are steadier than wall. Best of {args.repeats} process(es); generated "
        f"by `python benchmarks/bench_build.py --repeats {args.repeats} --examples "
        f"{','.join(names)}`.",
        "",
    ]
    lines += _table(names, rows, 0, "Cold: a fresh `recgen build` process")
    lines += _table(names, rows, 1, "Warm: a second build in the same process")
    cold = first[0]
    lines += [
        "## First build after an install",
        "",
        f"`recgen build` of {names[0]} with an empty numba cache (`NUMBA_CACHE_DIR` pointed at a "
        "new folder): the reference kernels are compiled once per machine and cached, so only "
        f"the first build pays it. Process wall / CPU: **{cold['process_wall']:.2f} / "
        f"{cold['process_cpu']:.2f} s** (the cold row above, with the cache: "
        f"{rows[names[0]][0]['process_wall']:.2f} / {rows[names[0]][0]['process_cpu']:.2f} s).",
        "",
    ]
    if args.no_imports:
        lines.append("(import-time table left out: `--no-imports`)")
    else:
        lines += [
            "## Import time of a fresh interpreter",
            "",
            "Seconds, wall / CPU, best of 3, a bare interpreter start subtracted.",
            "",
            "| import | wall / CPU |",
            "|---|---:|",
        ]
        for label, code in _import_rows().items():
            w, c = _import_time(code, 3)
            lines.append(f"| {label} | {w:.2f} / {c:.2f} |")
    text = "\n".join(lines) + "\n"
    Path(args.out).write_text(text)
    print(text)


if __name__ == "__main__":
    main()
