"""``recgen sweep DRIVE --draws N --seed S``: time-domain Monte Carlo with the C in the loop.

Per draw the uncertain quantities of ``[sweep]`` (default: the control
chart's five, thesis ch. 17, plus backlash gap and sensor noise when
configured; :mod:`recgen.sweep.draws`) perturb the plant, and the scenario
runs with each compensation through the compiled-C loop of ``recgen
simulate`` (:mod:`recgen.sweep.engine`), on dask.distributed or serially
(:mod:`recgen.sweep.cluster`). The output folder (default
``out/<drive>_sweep/``) holds ``draws.csv`` and ``draws.parquet`` (one row
per draw and compensation), ``summary.json`` (quantiles, the exceedance
probability of ``[sweep] torque_rating`` with its exact 95 % interval), the
plots and ``manifest.json``; it is written atomically at the end. Finished
draws are journalled beside it (``<DIR>.journal.jsonl``) as they come in:
an interrupted sweep keeps them and ``--resume`` goes on from there; the
journal is removed when the folder is written.

Exit status: 0 the sweep ran (its numbers are the answer, a diverged draw is
one of them); 2 bad input (nothing written).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from recgen.core.errors import EXIT_OK, InputError
from recgen.core.names import MANIFEST
from recgen.io.progress import Counter, add_quiet_argument

if TYPE_CHECKING:
    from recgen.core.drive import Drive
    from recgen.core.scenarios import Scenario, SimSettings, SweepQuantity, SweepSettings
    from recgen.sweep.cluster import RunInfo
    from recgen.sweep.draws import Draw
    from recgen.sweep.engine import SweepJob

__all__ = ["register", "run", "run_sweep"]

_COMPENSATIONS = ("off", "notch", "rec")
#: A journal line, a table row or a summary, as JSON holds it.
JsonObject = dict[str, Any]


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``sweep`` sub-parser."""
    p = subparsers.add_parser(
        "sweep",
        help="time-domain Monte Carlo over the drive's uncertain parameters, C in the loop",
        description="Draw the uncertain plant parameters of [sweep] (default: the control "
        "chart's five, plus backlash and sensor noise when configured), simulate each draw "
        "with every compensation through the compiled C, and write the per-draw table "
        "(CSV, Parquet), the summary with quantiles and the torque rating's exceedance "
        "probability, and plots.",
    )
    p.add_argument("drive", metavar="DRIVE", help="drive file (.toml)")
    p.add_argument(
        "--draws", type=int, default=None, metavar="N", help="draws (default: [sweep] draws, 1000)"
    )
    p.add_argument(
        "--seed", type=int, default=None, metavar="S", help="seed (default: [sweep] seed, 2001)"
    )
    p.add_argument(
        "--scenario",
        default=None,
        metavar="NAME",
        help="scenario to run per draw (default: [sweep] scenario, load_step)",
    )
    p.add_argument(
        "--compensation",
        action="append",
        choices=_COMPENSATIONS,
        help="off, notch or rec (repeatable; default: all three)",
    )
    p.add_argument(
        "--variant",
        default="f64",
        metavar="V",
        help="the filters' number format in the loop: f64, f32, q31 or q15 (default f64)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="dask worker processes of the local cluster (default: the cores; "
        "0: serially in this process)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="an existing dask scheduler, e.g. tcp://host:8786 (default: "
        "DASK_SCHEDULER_ADDRESS, else a local cluster)",
    )
    p.add_argument(
        "-o", "--output", metavar="DIR", default=None, help="output folder (out/<drive>_sweep/)"
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="go on from the draws an interrupted sweep of the same settings journalled",
    )
    add_quiet_argument(p)
    p.add_argument("--json", action="store_true", help="print the summary and paths as JSON")
    p.set_defaults(func=run)


def _journal_path(target: Path) -> Path:
    return target.parent / f"{target.name}.journal.jsonl"


def _read_journal(path: Path, identity: JsonObject) -> dict[int, list[JsonObject]]:
    """Finished draws of an earlier run of the same sweep (a torn last line is dropped)."""
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        return {}
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(
            f"--resume: cannot read {path} ({exc}): remove it to start afresh"
        ) from None
    try:
        head = json.loads(lines[0]) if lines else None
    except json.JSONDecodeError:
        head = None
    if not isinstance(head, dict) or head.get("sweep") != identity:
        raise InputError(
            f"--resume: {path} is the journal of a different sweep (drive, seed, scenario, "
            "compensations, variant or quantities differ): run without --resume to start afresh"
        )
    done: dict[int, list[JsonObject]] = {}
    for line in lines[1:]:
        try:
            entry = json.loads(line)
        except json.JSONDecodeError:
            continue  # the line a killed run was writing
        done[int(entry["draw"])] = entry["rows"]
    return done


def run(args: argparse.Namespace) -> int:
    """Run the sweep, write the folder, print the summary; exit 0 or 2."""
    result = run_sweep(
        args.drive,
        draws=args.draws,
        seed=args.seed,
        scenario=args.scenario,
        compensations=tuple(args.compensation or _COMPENSATIONS),
        variant=args.variant,
        workers=args.workers,
        scheduler=args.scheduler,
        output=args.output,
        resume=args.resume,
        quiet=args.quiet,
    )
    if args.json:
        from recgen.io.jsonout import print_json

        print_json(result)
    else:
        _print_summary(result)
    return EXIT_OK


def run_sweep(
    config: str,
    *,
    draws: int | None = None,
    seed: int | None = None,
    scenario: str | None = None,
    compensations: tuple[str, ...] = _COMPENSATIONS,
    variant: str = "f64",
    workers: int | None = 0,
    scheduler: str | None = None,
    output: str | None = None,
    resume: bool = False,
    quiet: bool = True,
    drive: Drive | None = None,
) -> JsonObject:
    """The whole sweep of ``config`` (or an already loaded ``drive``); the JSON record."""
    from recgen.commands.common import load_drive
    from recgen.core.scenarios import SweepSettings, scenario_by_name, settings_of
    from recgen.io.atomic import check_target, write_tree
    from recgen.simulate.runner import check_filter_rates
    from recgen.sweep.cluster import scheduler_address
    from recgen.sweep.draws import make_draws, quantities_of
    from recgen.sweep.summary import (
        columns_of,
        plots,
        summarise,
        table_csv,
        table_parquet,
        table_rows,
    )

    drive = drive if drive is not None else load_drive(config)
    spec = drive.sweep or SweepSettings()
    n, s, var = _checked_options(spec, draws, seed, workers, variant)
    address = scheduler_address(scheduler)
    settings = settings_of(drive)
    sc = scenario_by_name(settings, scenario or spec.scenario)
    comps = tuple(c for c in _COMPENSATIONS if c in compensations)
    check_filter_rates(drive, settings, comps)
    quantities = quantities_of(spec, settings)
    target = check_target(output if output is not None else Path("out") / f"{drive.name}_sweep")
    journal = _journal_path(target)
    identity = _identity(drive, s, sc, settings, comps, var, quantities)
    done = _read_journal(journal, identity) if resume else {}
    done = {i: r for i, r in done.items() if i < n}
    all_draws = make_draws(s, n, quantities)
    todo = [d for d in all_draws if d.index not in done]
    if workers is None:
        workers = os.cpu_count() or 1
    counter = Counter(n, len(done), command="sweep", unit="draws", quiet=quiet)
    job = (drive, settings, sc, comps, var)
    ran = _run_journalled(journal, identity, done, todo, resume, counter, job, workers, address)
    rating = spec.torque_rating
    rows = table_rows(done, comps, rating)
    columns = columns_of(quantities)
    summary = summarise(rows, comps, rating)
    record = _sweep_record(drive, settings, identity, n, sc, comps, quantities, rating, summary)
    files: dict[str, str | bytes] = {
        "draws.csv": table_csv(rows, columns),
        "draws.parquet": table_parquet(rows, columns),
        "summary.json": json.dumps(record, indent=2, sort_keys=True) + "\n",
        **plots(rows, quantities, comps, rating),
    }
    files[MANIFEST] = _manifest(files)
    path = write_tree(target, files)
    journal.unlink(missing_ok=True)
    return {
        **record,
        "directory": str(path),
        "draws_table": str(path / "draws.csv"),
        "parquet": str(path / "draws.parquet"),
        "ran": ran,
    }


def _checked_options(
    spec: SweepSettings, draws: int | None, seed: int | None, workers: int | None, variant: str
) -> tuple[int, int, str]:
    """(draws, seed, variant) after the flags override [sweep]; refused before any work."""
    from recgen.pipeline import parse_variants

    n = spec.draws if draws is None else draws
    s = spec.seed if seed is None else seed
    if n < 1:
        raise InputError(f"--draws {n}: give at least 1 draw")
    if s < 0:
        raise InputError(f"--seed {s}: give a seed >= 0 (numpy.random.SeedSequence)")
    if workers is not None and workers < 0:
        raise InputError(f"--workers {workers}: give 0 (serial) or more worker processes")
    chosen = parse_variants([variant])
    if len(chosen) != 1:
        raise InputError(
            f"--variant {variant}: a sweep runs one variant; give f64, f32, q31 or q15"
        )
    return n, s, chosen[0]


def _identity(
    drive: Drive,
    seed: int,
    sc: Scenario,
    settings: SimSettings,
    comps: tuple[str, ...],
    var: str,
    quantities: tuple[SweepQuantity, ...],
) -> JsonObject:
    """What makes two sweeps the same: a journal of another identity is not resumed."""
    from recgen.core.drive import drive_sha256

    return {
        "drive_sha256": drive_sha256(drive),
        "seed": seed,
        "scenario": sc.name,
        "scenario_settings": repr(sc),
        "simulation": repr(settings),
        "compensations": list(comps),
        "variant": var,
        "quantities": [[q.name, q.distribution, q.spread] for q in quantities],
    }


def _run_journalled(
    journal: Path,
    identity: JsonObject,
    done: dict[int, list[JsonObject]],
    todo: list[Draw],
    resume: bool,
    counter: Counter,
    job: SweepJob,
    workers: int,
    address: str | None,
) -> RunInfo:
    """Run the draws still to do, journalling each as it lands (so --resume can go on);
    ``done`` gains their rows. Returns how they ran."""
    from recgen.sweep.cluster import run_draws

    ran: RunInfo = {"engine": "none", "workers": 0, "scheduler": address}
    journal.parent.mkdir(parents=True, exist_ok=True)
    with journal.open("a" if resume and done else "w", encoding="utf-8") as fh:
        if not (resume and done):
            fh.write(json.dumps({"sweep": identity}, sort_keys=True) + "\n")
            fh.flush()

        def keep(rows: list[JsonObject]) -> None:
            done[rows[0]["draw"]] = rows
            fh.write(json.dumps({"draw": rows[0]["draw"], "rows": rows}, sort_keys=True) + "\n")
            fh.flush()
            counter.step()

        if todo:
            ran = run_draws(job, todo, keep, workers=workers, scheduler=address)
    return ran


def _sweep_record(
    drive: Drive,
    settings: SimSettings,
    identity: JsonObject,
    n: int,
    sc: Scenario,
    comps: tuple[str, ...],
    quantities: tuple[SweepQuantity, ...],
    rating: float | None,
    summary: JsonObject,
) -> JsonObject:
    """summary.json's record: what was drawn and run, and the summary."""
    from recgen.sweep.draws import nominal_values

    record: JsonObject = {
        "command": "recgen sweep",
        "drive": drive.name,
        "design_sha256": identity["drive_sha256"],
        "draws": n,
        "seed": identity["seed"],
        "scenario": sc.name,
        "compensations": list(comps),
        "variant": identity["variant"],
        "quantities": [
            {"name": q.name, "distribution": q.distribution, "spread": q.spread} for q in quantities
        ],
        "nominal": {q.name: nominal_values(drive, settings)[q.name] for q in quantities},
        "torque_rating_pu": rating,
        "summary": summary,
    }
    if rating is None:
        record["note"] = (
            "no [sweep] torque_rating: no exceedance probability; add the shaft's rating (pu)"
        )
    return record


def _manifest(files: dict[str, str | bytes]) -> str:
    """manifest.json: what recgen wrote here (so a later sweep may replace the folder)."""
    import hashlib

    from recgen import __version__

    digest = {
        name: hashlib.sha256(data if isinstance(data, bytes) else data.encode("utf-8")).hexdigest()
        for name, data in sorted(files.items())
    }
    record = {"recgen_version": __version__, "command": "recgen sweep", "files": digest}
    return json.dumps(record, indent=2, sort_keys=True) + "\n"


def _fmt(x: float | None, digits: int = 4) -> str:
    return "-" if x is None else f"{x:.{digits}g}"


def _print_summary(result: JsonObject) -> None:
    print(
        f"recgen sweep: drive {result['drive']}, {result['draws']} draws (seed {result['seed']}), "
        f"scenario {result['scenario']}, variant {result['variant']}"
    )
    head = (
        f"  {'':7s} {'diverged':>8s} {'settled':>8s}  peak torque p50/p95/max (pu)   settle p50/p95"
    )
    print(head)
    for comp, e in result["summary"].items():
        pk = e["metrics"]["peak_shaft_torque_pu"]
        st = e["metrics"]["settle_cycles"]
        q, sq = pk["quantiles"] or {}, st["quantiles"] or {}
        line = (
            f"  {comp:7s} {e['diverged']:8d} {e['settled']:8d}  "
            f"{_fmt(q.get('p50'))} / {_fmt(q.get('p95'))} / {_fmt(pk['max'])}"
        )
        line = f"{line:<62s} {_fmt(sq.get('p50'), 3)} / {_fmt(sq.get('p95'), 3)}"
        print(line)
        ex = e["exceedance"]
        if ex is not None:
            lo, hi = ex["ci95"]
            print(
                f"          P(peak > {e['torque_rating_pu']:g} pu) = {ex['probability']:.4g} "
                f"({ex['exceeding']}/{ex['draws']}; 95 % CI {lo:.4g} .. {hi:.4g})"
            )
    if result.get("note"):
        print(f"  note: {result['note']}")
    print(f"  table: {result['draws_table']}")
