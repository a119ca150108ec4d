"""Benchmark (not a test): hostile input per surface, and how each case ends.

Run from anywhere::

    python benchmarks/bench_hostile.py [--out FILE]

Issue 26: every input surface is held like the drive file: a value outside
its physical range ends in exit 2 with a sentence naming the field, never in
a traceback, a runaway allocation or exit 0 with a figure that looks fine.
The corpus is deterministic (fixed lists and a seeded generator):

* ``[simulation]``: every ranged key (``recgen.core.limits.RANGES``) with twelve
  hostile numbers (nan, +-inf, -1, 0, 1e-300, 1e-6, 1, 1e3, 1e6, 1e300,
  2^64), each through ``recgen inspect`` in-process;
* ``[simulation]`` memory: scenario durations x plant rates through the
  estimate ``recgen simulate`` makes before the first step;
* CSV traces: a valid 1200-row trace with a mutated header unit, one mutated
  cell and a truncation, drawn from a seeded generator, through
  ``recgen.identify.traces.read_trace``;
* the command line: every command that reads a path, given a missing one, with
  each of its options set to each of eighteen hostile values, in-process
  (tests/commands/test_cli_fuzz.py draws combinations of them with hypothesis).

Counted per surface: exit 0 (accepted), exit 2 (refused with a sentence),
and anything else (a traceback: the figure that must stay 0). Writes
Markdown to ``benchmarks/results_hostile.md`` (or ``--out``).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import math
import platform
import sys
import time
from pathlib import Path
from tempfile import TemporaryDirectory

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

HOSTILE_NUMBERS = (
    math.nan,
    math.inf,
    -math.inf,
    -1.0,
    0.0,
    1e-300,
    1e-6,
    1.0,
    1e3,
    1e6,
    1e300,
    2.0**64,
)


def _toml_number(key: str, x: float, unit: str) -> str:
    if key == "seed":
        return str(int(x)) if math.isfinite(x) else "-1"
    text = (
        "nan"
        if math.isnan(x)
        else ("inf" if x == math.inf else "-inf" if x == -math.inf else repr(x))
    )
    return f'"{text} {unit}"' if unit else text


def simulation_values(tmp: Path) -> dict[str, int]:
    """Every ranged [simulation] key x HOSTILE_NUMBERS through ``recgen inspect``."""
    from recgen.cli import main
    from recgen.core import limits
    from recgen.io.resources import example_config

    base = example_config("lab_15hp").read_text(encoding="utf-8")
    counts = {"cases": 0, "exit 0": 0, "exit 2": 0, "other": 0}
    for key, bounds in sorted(limits.RANGES["SimulationSection"].items()):
        unit = "rad/s" if bounds.unit == "rad/s" else ""
        for x in HOSTILE_NUMBERS:
            path = tmp / "sim.toml"
            path.write_text(base + f"\n[simulation]\n{key} = {_toml_number(key, x, unit)}\n")
            counts["cases"] += 1
            err = io.StringIO()
            try:
                with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                    rc = main(["inspect", str(path)])
            except Exception:  # noqa: BLE001 - a traceback is what is counted
                rc = -1
            # exit 2 names the key, or the rate it makes impossible (a plant rate of 1e6 rad/s
            # that the 180 Hz regulator does not divide)
            ok = rc == 0 or (rc == 2 and "[simulation] " in err.getvalue())
            counts[f"exit {rc}" if ok and rc in (0, 2) else "other"] += 1
    return counts


def simulation_memory() -> dict[str, int]:
    """Scenario durations x plant rates through the estimate before the first step."""
    from recgen.core.errors import InputError
    from recgen.core.scenarios import Scenario, SimSettings
    from recgen.simulate.runner import check_budget

    counts = {"cases": 0, "exit 0": 0, "exit 2": 0, "other": 0}
    for hz in (1.0, 1e3, 18e3, 1e5, 1e6):
        for duration in (1e-3, 0.1, 1.5, 60.0, 600.0, 3600.0):
            counts["cases"] += 1
            settings = SimSettings(plant_rate_hz=hz, speed_regulator_rate_hz=min(hz, 180.0))
            try:
                check_budget(settings, (Scenario("x", duration=duration),), ("off", "rec"))
                counts["exit 0"] += 1
            except InputError:
                counts["exit 2"] += 1
            except Exception:  # noqa: BLE001
                counts["other"] += 1
    return counts


def traces(tmp: Path, cases: int = 150) -> dict[str, int]:
    """Mutated CSV traces through ``read_trace``: a Trace, an InputError, or other."""
    from recgen.core.errors import InputError
    from recgen.identify.traces import read_trace

    rng = np.random.default_rng(26)
    n = 1200
    cols = {
        "time": np.arange(n) * 1e-3,
        "torque_reference": rng.normal(0.0, 0.05, n),
        "shaft_torque": rng.normal(0.2, 0.05, n),
        "motor_speed": 0.5 + rng.normal(0.0, 0.01, n),
    }
    names = list(cols)
    rows = [",".join(repr(float(v)) for v in r) for r in np.column_stack(list(cols.values()))]
    units = ["s", "ms", "us", "rpm", "0*rpm", "-rpm", "1e300*rpm", "", "pu", "%", "N*m", "kg"]
    cells = ["nan", "inf", "", "1e400", "x", "1,2", "\x00", "1e-300", "-0"]
    bases = {"speed_base": 15.7, "torque_base": 745.0}
    counts = {"cases": 0, "exit 0": 0, "exit 2": 0, "other": 0}
    for _ in range(cases):
        column = int(rng.integers(len(names)))
        header = list(names)
        if rng.random() < 0.7:
            header[column] = f"{names[column]} [{units[int(rng.integers(len(units)))]}]"
        lines = list(rows)
        if rng.random() < 0.5:
            row = int(rng.integers(n))
            parts = lines[row].split(",")
            parts[column] = cells[int(rng.integers(len(cells)))]
            lines[row] = ",".join(parts)
        cut = int(rng.integers(0, n + 1)) if rng.random() < 0.3 else n
        path = tmp / "t.csv"
        path.write_text(",".join(header) + "\n" + "\n".join(lines[:cut]) + "\n", encoding="utf-8")
        counts["cases"] += 1
        try:
            read_trace(path, {}, bases)
            counts["exit 0"] += 1
        except InputError as exc:
            counts["exit 2" if "np." not in str(exc) else "other"] += 1
        except Exception:  # noqa: BLE001
            counts["other"] += 1
    return counts


#: Values a hurried or hostile user types for a command-line option.
HOSTILE_OPTION_VALUES = (
    "", "-1", "0", "nan", "inf", "1e400", "abc", "1 ms", "10 parsecs", "--", "\u00fc",
    "\x00", "../../etc/passwd", "/dev/null", "tcp://", "q7", "all,q7", " ",
)  # fmt: skip


def command_line(tmp: Path) -> dict[str, int]:
    """Every command that reads a path, given a missing one, with each of its options set
    to each hostile value (one option at a time), in-process. A refusal counts as exit 2
    only when its one-line message names the option or the missing path."""
    import argparse
    import os

    from recgen.cli import _build_parser, main

    parser = _build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    counts = {"cases": 0, "exit 0": 0, "exit 2": 0, "other": 0}
    here = os.getcwd()
    os.chdir(tmp)
    try:
        for command, sp in sorted(sub.choices.items()):
            paths = ["missing/drive.toml" for a in sp._actions if not a.option_strings]
            if not paths:
                continue  # cmake-dir, prbs: nothing to read
            options = [
                a
                for a in sp._actions
                if a.option_strings
                and not isinstance(a, (argparse._HelpAction, argparse._VersionAction))
            ]
            names = ["drive.toml", *(o for a in options for o in a.option_strings)]
            for action in options:
                values = [None] if action.nargs == 0 else HOSTILE_OPTION_VALUES
                for value in values:
                    argv = [command, *paths, action.option_strings[-1]]
                    argv += [] if value is None else [value]
                    err = io.StringIO()
                    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
                        try:
                            rc = main(argv)
                        except SystemExit as exc:
                            rc = exc.code if isinstance(exc.code, int) else 2
                        except Exception:  # noqa: BLE001 - counted: the figure that must stay 0
                            rc = -1
                    last = (err.getvalue().strip().splitlines() or [""])[-1]
                    counts["cases"] += 1
                    if rc == 0:
                        counts["exit 0"] += 1
                    elif (
                        rc == 2
                        and "Traceback" not in err.getvalue()
                        and any(n in last for n in names)
                    ):
                        counts["exit 2"] += 1
                    else:
                        counts["other"] += 1
    finally:
        os.chdir(here)
    return counts


def main() -> None:
    from recgen import __version__

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "results_hostile.md"))
    args = parser.parse_args()
    from machine import load, machine_line

    start, load0 = time.perf_counter(), load()
    with TemporaryDirectory() as tmp:
        surfaces = {
            "`[simulation]` values (inspect)": simulation_values(Path(tmp)),
            "`[simulation]` memory (simulate's estimate)": simulation_memory(),
            "CSV traces (identify's reader)": traces(Path(tmp)),
            "command-line options (every reading command)": command_line(Path(tmp)),
        }
    took = time.perf_counter() - start
    lines = [
        "# Hostile input: cases per surface and how they end",
        "",
        f"recgen {__version__}, Python {platform.python_version()}, numpy {np.__version__}, "
        f"{took:.0f} s in all. Regenerate: `python benchmarks/bench_hostile.py`. "
        + machine_line(load0, load()),
        "",
        "exit 2: refused with a sentence naming the field (or column); other: a traceback or a "
        "message without the field (must be 0).",
        "",
        "| surface | cases | exit 0 | exit 2 | other |",
        "|---|---|---|---|---|",
    ]
    for name, c in surfaces.items():
        lines.append(f"| {name} | {c['cases']} | {c['exit 0']} | {c['exit 2']} | {c['other']} |")
    Path(args.out).write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
