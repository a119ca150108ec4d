"""``recgen design [CONFIG] [--json] [-o design.json]``: design the REC and notch, vet them.

Prints the readable summary (or, with ``--json``, design.json on stdout);
``-o`` writes design.json atomically (temporary file beside it, then rename)
and only when the design passes its own checks. Exit status 0 when done, 1
when the design fails its own checks (the summary says why), 2 for bad input.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

from recgen.commands.common import add_config_argument, load_drive
from recgen.errors import DesignError, InputError

__all__ = ["register", "run", "check_output", "write_atomically"]


def register(subparsers) -> None:
    """Add the ``design`` sub-command."""
    parser = subparsers.add_parser(
        "design",
        help="design the REC and notch filter and vet them on the speed loops",
        description="Design the REC (LQR/LTR) and the notch filter of a drive, vet them by "
        "successive loop closure (Pade model and exact delay) and sweep the REC's robustness.",
    )
    add_config_argument(parser)
    parser.add_argument(
        "--json", action="store_true", help="print design.json instead of the summary"
    )
    parser.add_argument(
        "-o",
        "--output",
        metavar="FILE",
        default=None,
        help="also write design.json to FILE (atomically; not written if the design fails)",
    )
    parser.set_defaults(func=run)


def check_output(path: str | os.PathLike[str]) -> Path:
    """Refuse an output path that cannot be written, before any work is done."""
    target = Path(path).absolute()
    if target.is_dir():
        raise InputError(f"-o {path}: is a directory; give a file name such as design.json")
    parent = target.parent
    if not parent.is_dir():
        raise InputError(f"-o {path}: folder {parent} does not exist; create it or choose another")
    if not os.access(parent, os.W_OK):
        raise InputError(f"-o {path}: folder {parent} is not writable; choose another file")
    return target


def write_atomically(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename."""
    target = check_output(path)
    parent = target.parent
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=parent)
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, target)
        tmp = None
    except PermissionError as exc:
        raise InputError(f"-o {path}: not writable ({exc.strerror}); choose another file") from None
    except OSError as exc:
        raise InputError(f"-o {path}: cannot write ({exc.strerror}); choose another file") from None
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
    return target


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def run(args: argparse.Namespace) -> int:
    """Design, print, optionally write; DesignError (exit 1) when a check fails."""
    from recgen.design import design_drive
    from recgen.design.report import format_design

    drive = load_drive(args.config)
    if args.output:
        check_output(args.output)
    design = design_drive(drive)
    text = design.to_json()
    sys.stdout.write(text if args.json else format_design(design))
    sys.stdout.flush()
    if design.failures:
        reasons = "; ".join(design.failures)
        extra = f" ({args.output} not written)" if args.output else ""
        raise DesignError(f"the design fails its own checks{extra}: {reasons}")
    if args.output:
        write_atomically(args.output, text)
    return 0
