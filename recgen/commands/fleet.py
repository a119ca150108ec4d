"""``recgen build A.toml B.toml ...`` (or a folder of drive files): a whole mill in one go.

Every drive is built by ``recgen.commands.build.build_drive`` into its own
folder ``-o DIR/<drive>/`` (default ``out/``, so each drive lands where its
single build would), atomically as a single build is, by ``-j N`` worker
processes (default: the cores). Before any work every file is loaded and
validated, and two drives of one ``[drive] name`` (one folder) are refused
(exit 2), as is a drive folder recgen did not write. A drive that fails a
check, or whose build stops on an error, never stops the others; the
summary names it and the exit status is 1.

The summary, one row per drive in the order given: verdict, the least
resonant damping of the sampled loops per compensation (every variant's
stored coefficients, :mod:`recgen.design.sampled`), the load step's settle
cycles per compensation (``simulation.json``) and every filter's
coefficient CRC-32 per variant (``coefficients.json``, the
``<PREFIX>_COEFF_CRC32`` a commissioning engineer reads back from the
drive). It is printed, and written as ``fleet.json`` and ``fleet.csv`` in
``-o DIR``; both depend only on the drive files, never on timing or order.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import os
import sys
from collections.abc import Callable, Mapping
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import TYPE_CHECKING, Any

from recgen.core.errors import EXIT_DESIGN, EXIT_OK, InputError

if TYPE_CHECKING:
    from recgen.core.drive import Drive

__all__ = ["run_fleet", "drive_files", "fleet_row", "FLEET_JSON", "FLEET_CSV", "COLUMNS"]

FLEET_JSON = "fleet.json"
FLEET_CSV = "fleet.csv"
#: fleet.json's ``command``: how recgen knows the file is its own (and may replace it).
FLEET_COMMAND = "recgen build (fleet)"
#: Sampled-loop compensations (design.json's names) and simulated ones (simulation.json's).
LOOP_COMPENSATIONS = ("none", "notch", "rec")
SIM_COMPENSATIONS = ("off", "notch", "rec")
COLUMNS = (
    "drive",
    "config",
    "verdict",
    *(f"least_sampled_damping_{c}" for c in LOOP_COMPENSATIONS),
    *(f"settle_cycles_{c}" for c in SIM_COMPENSATIONS),
    "crc32",
    "failures",
)
#: One drive's summary row (fleet.json's ``drives`` entries; JSON-shaped).
Row = dict[str, Any]
#: A worker that builds one drive: (config, output, variants, cores, compare) -> its row.
BuildOne = Callable[[str, str, tuple[str, ...], tuple[str, ...], bool], Row]


def drive_files(configs: list[str]) -> list[Path]:
    """The drive files named on the command line, a folder standing for its ``*.toml``."""
    out: list[Path] = []
    for c in configs:
        p = Path(c)
        if p.is_dir():
            found = sorted(q for q in p.glob("*.toml") if q.is_file())
            if not found:
                raise InputError(f"{c}: the folder holds no drive file (*.toml): give drive files")
            out.extend(found)
        elif p.is_file():
            out.append(p)
        else:
            raise InputError(f"{c}: no such drive file: give the path of a .toml drive file")
    seen: set[Path] = set()
    unique = []
    for p in out:
        key = p.resolve()
        if key not in seen:
            seen.add(key)
            unique.append(p)
    return unique


def _check_root(root: Path) -> Path:
    """The fleet folder: a folder (or none yet) that is not itself one drive's build folder."""
    from recgen.core.names import MANIFEST
    from recgen.io.atomic import BUILD_MARKER, path_errors

    if not os.fspath(root):
        raise InputError("-o DIR is empty: give an output folder, e.g. -o out/mill")
    with path_errors(root, "choose another -o DIR"):
        root = Path(os.path.abspath(root))
        if root.exists() and not root.is_dir():
            raise InputError(f"-o {root}: exists and is a file; give a folder for the fleet")
        for marker in (BUILD_MARKER, MANIFEST):
            if (root / marker).is_file():
                raise InputError(
                    f"-o {root}: is one drive's output folder ({marker}); a fleet writes one "
                    "folder per drive under -o DIR: choose another folder, e.g. -o out/mill"
                )
    return root


def _owned_json(path: Path) -> bool:
    try:
        return bool(json.loads(path.read_text(encoding="utf-8")).get("command") == FLEET_COMMAND)
    except (OSError, UnicodeDecodeError, ValueError, AttributeError):
        return False


def _owned_csv(path: Path) -> bool:
    try:
        with path.open(encoding="utf-8") as fh:
            return fh.readline().rstrip("\r\n") == ",".join(COLUMNS)
    except (OSError, UnicodeDecodeError):
        return False


def fleet_row(record: Row, files: Mapping[str, str | bytes]) -> Row:
    """One drive's summary from its build's files (design.json, simulation.json, coefficients)."""
    design = json.loads(files["design.json"])
    least: dict[str, float | None] = {}
    for comp in LOOP_COMPENSATIONS:
        values = [
            s["min_resonant_damping"]
            for loop in design.get("loops", [])
            if loop.get("compensation") == comp and loop.get("configured")  # the verdict's rates
            for s in (loop.get("sampled") or {}).values()
            if s.get("min_resonant_damping") is not None
        ]
        least[comp] = min(values) if values else None
    settle: dict[str, float | None] = dict.fromkeys(SIM_COMPENSATIONS)
    if "simulation.json" in files:
        for run in json.loads(files["simulation.json"]).get("runs", []):
            if run.get("scenario") == "load_step" and run.get("compensation") in settle:
                settle[run["compensation"]] = run.get("settle_cycles")
    crc: dict[str, dict[str, str]] = {}
    if "coefficients.json" in files:
        for t in json.loads(files["coefficients.json"]).get("tables", []):
            crc.setdefault(t["role"], {})[t["variant"]] = t["crc32"]
    return {
        "drive": record["drive"],
        "verdict": "PASS" if record["passed"] else "FAIL",
        "design_sha256": record["design_sha256"],
        "least_sampled_damping": least,
        "settle_cycles": settle,
        "crc32": crc,
        "failures": list(record["failures"]),
    }


def _error_row(name: str, message: str) -> Row:
    return {"drive": name, "verdict": "ERROR", "failures": [message]}


def run_fleet(args: argparse.Namespace, configs: list[str], build_one: BuildOne) -> int:
    """Build every drive of ``configs``; print and write the summary; exit 0, 1 or 2.

    ``build_one(config, output, variants, cores, compare)`` builds one drive in a worker
    process and returns its row (:func:`fleet_row`); it is
    :func:`recgen.commands.build.build_for_fleet`, passed in so that this module needs
    nothing of the command that calls it.
    """
    from recgen.commands.verify import core_option
    from recgen.config import load_config
    from recgen.io.atomic import check_target, write_file
    from recgen.pipeline import parse_variants, require_own_variant
    from recgen.verify.build import usable_compilers

    variants = require_own_variant(parse_variants(args.variant or ["all"], cmsis=True))
    usable_compilers(("gcc", "clang"))
    cores = core_option(args)
    jobs = getattr(args, "jobs", None)
    if jobs is not None and jobs < 1:
        raise InputError(f"-j {jobs}: give at least 1 job (default: the {os.cpu_count()} cores)")
    root = _check_root(Path(args.output if args.output is not None else "out"))
    paths = drive_files(configs)
    drives = [load_config(p) for p in paths]  # every file valid before any work (exit 2)
    by_name: dict[str, Path] = {}
    for path, drive in zip(paths, drives, strict=True):
        if drive.name in by_name:
            raise InputError(
                f"{by_name[drive.name]} and {path} both name [drive] name = {drive.name!r}: "
                "each drive gets the folder of its name; give every drive its own name"
            )
        by_name[drive.name] = path
    for drive in drives:
        check_target(root / drive.name)  # a folder recgen did not write: refused now
    if root.exists():
        for name, owned in ((FLEET_JSON, _owned_json), (FLEET_CSV, _owned_csv)):
            if (root / name).exists() and not owned(root / name):
                raise InputError(
                    f"-o {root}: {name} exists and was not written by recgen: move it away "
                    "or choose another -o DIR"
                )
    root.mkdir(parents=True, exist_ok=True)
    quiet = getattr(args, "quiet", False)
    rows = _build_all(build_one, paths, drives, root, variants, cores, args, jobs, quiet)
    summary = {
        "command": FLEET_COMMAND,
        "variants": list(variants),
        "drives": rows,
        "passed": all(r["verdict"] == "PASS" for r in rows),
        "failed": [r["drive"] for r in rows if r["verdict"] != "PASS"],
    }
    write_file(root / FLEET_JSON, json.dumps(summary, indent=2, sort_keys=True) + "\n", _owned_json)
    write_file(root / FLEET_CSV, fleet_csv(rows), _owned_csv)
    if getattr(args, "json", False):
        from recgen.io.jsonout import print_json

        print_json({**summary, "directory": str(root), "table": str(root / FLEET_CSV)})
    else:
        print(fleet_table(rows))
        print(f"recgen build: fleet of {len(rows)} drives in {root} ({FLEET_JSON}, {FLEET_CSV})")
    for r in rows:
        if r["verdict"] != "PASS":
            print(f"recgen build: FAILED: drive {r['drive']} ({r['verdict']})", file=sys.stderr)
            for f in r["failures"]:
                print(f"recgen build:   {r['drive']}: {f}", file=sys.stderr)
    return EXIT_OK if summary["passed"] else EXIT_DESIGN


def _build_all(
    build_one: BuildOne,
    paths: list[Path],
    drives: list[Drive],
    root: Path,
    variants: tuple[str, ...],
    cores: tuple[str, ...],
    args: argparse.Namespace,
    jobs: int | None,
    quiet: bool,
) -> list[Row]:
    """Build the drives in worker processes; one row per drive in the order given."""
    import multiprocessing

    workers = min(jobs or os.cpu_count() or 1, len(paths))
    rows: dict[int, Row] = {}
    ctx = multiprocessing.get_context("spawn")  # a clean interpreter per worker
    compare = getattr(args, "compare", False)
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futures = {
            pool.submit(
                build_one, str(p), str(root / d.name), tuple(variants), tuple(cores), compare
            ): i
            for i, (p, d) in enumerate(zip(paths, drives, strict=True))
        }
        try:
            for done, fut in enumerate(as_completed(futures), start=1):
                i = futures[fut]
                name = drives[i].name
                try:
                    row = fut.result()
                except Exception as exc:  # a killed worker: BrokenProcessPool
                    row = _error_row(
                        name, f"the build process stopped: {exc or type(exc).__name__}"
                    )
                row = {"drive": name, "config": paths[i].name, **row}
                rows[i] = row
                if not quiet:
                    print(
                        f"recgen build [{done}/{len(paths)}] {name:<24s} {row['verdict']}",
                        file=sys.stderr,
                    )
        except BaseException:
            pool.shutdown(wait=True, cancel_futures=True)
            raise
    return [rows[i] for i in range(len(paths))]


def _num(x: float | None, digits: int = 4) -> str:
    return "-" if x is None else f"{x:.{digits}g}"


def _crc_text(crc: Mapping[str, Mapping[str, str]]) -> str:
    return " ".join(f"{role}/{v}={c}" for role in sorted(crc) for v, c in sorted(crc[role].items()))


def _flat(row: Row) -> list[str]:
    least = row.get("least_sampled_damping") or {}
    settle = row.get("settle_cycles") or {}
    return [
        row["drive"],
        row.get("config", ""),
        row["verdict"],
        *(_num(least.get(c), 6) for c in LOOP_COMPENSATIONS),
        *(_num(settle.get(c), 6) for c in SIM_COMPENSATIONS),
        _crc_text(row.get("crc32") or {}),
        " | ".join(row.get("failures", [])),
    ]


def fleet_csv(rows: list[Row]) -> str:
    """fleet.csv: one line per drive, the columns of :data:`COLUMNS` ("-": no value)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for r in rows:
        w.writerow(_flat(r))
    return buf.getvalue()


def fleet_table(rows: list[Row]) -> str:
    """The printed summary: drive, verdict, least sampled damping, settle cycles, CRCs."""
    head = [
        "drive",
        "verdict",
        "zeta none",
        "zeta notch",
        "zeta rec",
        "settle off",
        "settle notch",
        "settle rec",
        "CRC-32 (rec, notch; f64 f32 q31 q15)",
    ]
    body = []
    for r in rows:
        least = r.get("least_sampled_damping") or {}
        settle = r.get("settle_cycles") or {}
        crc = r.get("crc32") or {}
        crcs = "; ".join(
            " ".join(crc[role].get(v, "-") for v in ("f64", "f32", "q31", "q15"))
            for role in ("rec", "notch")
            if role in crc
        )
        body.append(
            [
                r["drive"],
                r["verdict"],
                *(_num(least.get(c), 3) for c in LOOP_COMPENSATIONS),
                *(_num(settle.get(c), 3) for c in SIM_COMPENSATIONS),
                crcs or "-",
            ]
        )
    widths = [max(len(x[i]) for x in [head, *body]) for i in range(len(head))]
    lines = [
        "  ".join(c.ljust(w) for c, w in zip(line, widths, strict=True)).rstrip()
        for line in [head, *body]
    ]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)
