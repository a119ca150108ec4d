"""``recgen fmu DIR [--fmi 2|3] [--variant V] [-o OUT] [--json]``: co-simulation source FMUs.

DIR is a folder written by ``recgen build`` or ``recgen generate`` (one variant
folder, or the folder holding them). Per filter and variant one FMI 2.0 and
one FMI 3.0 source FMU (:mod:`recgen.fmu`, docs/fmu.md), written atomically to
OUT (default: ``<DIR>_fmu`` beside DIR) as ``fmi2/<drive>_<filter>_<variant>.fmu``
and ``fmi3/...``, with ``fmu.json`` listing them. The C files go into the FMUs
only when they still match their manifest's sha256 (the C that was verified).
"""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path
from typing import TYPE_CHECKING

from recgen.core.errors import EXIT_OK, InputError
from recgen.core.names import MANIFEST

if TYPE_CHECKING:
    from recgen.verify.run import VariantDir

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``fmu`` sub-parser."""
    p = subparsers.add_parser(
        "fmu",
        help="FMI 2.0 / 3.0 co-simulation source FMUs of the generated filters",
        description="Package each filter of a recgen build or generate folder as an FMI 2.0 "
        "and an FMI 3.0 co-simulation source FMU: the generated C, the runtime and an FMI "
        "wrapper, the communication step fixed to the filter's sample time (docs/fmu.md).",
    )
    p.add_argument("directory", metavar="DIR", help="folder written by recgen build or generate")
    p.add_argument(
        "--fmi",
        action="append",
        choices=("2", "3"),
        help="FMI version (repeatable; default: both)",
    )
    p.add_argument(
        "--variant",
        action="append",
        metavar="V",
        help="variant folder to package: f64, f32, q31 or q15 (repeatable; default: every "
        "variant in DIR)",
    )
    p.add_argument(
        "-o", "--output", metavar="OUT", default=None, help="output folder (default: <DIR>_fmu)"
    )
    p.add_argument("--json", action="store_true", help="print fmu.json (and where) as JSON")
    from recgen.io.progress import add_quiet_argument

    add_quiet_argument(p)  # accepted on every command; this one prints no progress lines
    p.set_defaults(func=run)


def _chosen(dirs: list[VariantDir], wanted: list[str] | None, root: str) -> list[VariantDir]:
    """The variant folders ``--variant`` names (each once), or all; exit 2 for one not there."""
    have = {vd.record.variant: vd for vd in dirs}
    if not wanted:
        return [have[v] for v in sorted(have)]
    out = []
    for v in dict.fromkeys(wanted):
        if v not in have:
            raise InputError(
                f"--variant {v!r}: {root} holds no {v} folder (it holds "
                f"{', '.join(sorted(have))}): choose one of those"
            )
        out.append(have[v])
    return out


def _verified_files(vd: VariantDir) -> dict[str, str]:
    """The texts the FMUs copy, each checked against the sha256 its manifest recorded."""
    names = [n for f in vd.record.filters for n in (f.header, f.source)] + list(vd.record.runtime)
    files = {}
    for name in dict.fromkeys(names):
        path = vd.path / name
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise InputError(
                f"{path}: cannot read ({exc.strerror}): regenerate the folder with "
                "'recgen generate'"
            ) from None
        want = vd.record.files.get(name)
        if want is not None and hashlib.sha256(data).hexdigest() != want:
            raise InputError(
                f"{path} differs from its manifest: regenerate or restore it (an FMU carries "
                "only the C that recgen verified)"
            )
        files[name] = data.decode("utf-8")
    return files


def _default_output(directory: str) -> Path:
    """``<DIR>_fmu`` beside DIR; beside its parent when that is recgen's (a build folder).

    Never inside a recgen folder: a file recgen did not list there would make the
    next ``recgen build`` or ``generate`` refuse to replace it.
    """
    from recgen.io.atomic import is_recgen_output

    here = Path(directory).resolve()
    if (here / MANIFEST).is_file() and is_recgen_output(here.parent):
        here = here.parent
    return here.parent / f"{here.name}_fmu"


def run(args: argparse.Namespace) -> int:
    """Write the FMUs; print where; exit 0 (2 for bad input, nothing written)."""
    from recgen import __version__
    from recgen.fmu import FMI_VERSIONS, folder_fmus
    from recgen.io.atomic import FMU_MARKER, check_target, write_tree
    from recgen.verify.run import find_variant_dirs

    dirs = find_variant_dirs(args.directory)
    chosen = _chosen(dirs, args.variant, args.directory)
    target = check_target(args.output or _default_output(args.directory))
    versions = tuple(v for v in FMI_VERSIONS if v in (args.fmi or FMI_VERSIONS))
    fmus: dict[str, bytes] = {}
    for vd in chosen:
        fmus.update(folder_fmus(vd.record, _verified_files(vd), versions))
    record = {
        "recgen_version": __version__,
        "command": "recgen fmu",
        "fmi": list(versions),
        "variants": [vd.record.variant for vd in chosen],
        "files": {n: hashlib.sha256(d).hexdigest() for n, d in sorted(fmus.items())},
    }
    files: dict[str, str | bytes] = dict(fmus)
    files[FMU_MARKER] = json.dumps(record, indent=2, sort_keys=True) + "\n"
    path = write_tree(target, files)
    if args.json:
        from recgen.io.jsonout import print_json

        print_json({**record, "directory": str(path)})
        return EXIT_OK
    n = len(files) - 1
    print(f"recgen fmu: {n} FMU{'s' if n != 1 else ''} in {path}")
    for name in sorted(files):
        if name != FMU_MARKER:
            print(f"  {name}")
    return EXIT_OK
