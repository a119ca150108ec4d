"""``recgen prbs --bits N --divider K --amplitude A --periods P -o DIR``: the excitation.

Writes ``prbs.csv`` (columns ``sample``, ``value``), ``prbs.npz`` (the same
arrays), ``prbs.c``/``prbs.h`` (one period as a packed table plus an
injector that adds it to the torque reference, C99 and clean under the
strict flags) and ``manifest.json``, atomically. The amplitude is per unit
torque (``0.05``) or D/A counts (``"200 counts"``).
"""

from __future__ import annotations

import argparse
import re
import sys

from recgen.core.errors import EXIT_OK, InputError

__all__ = ["register", "run", "parse_amplitude"]


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``prbs`` sub-parser."""
    p = subparsers.add_parser(
        "prbs",
        help="write a maximum-length PRBS excitation (CSV, .npz, C table and injector)",
        description="Write a maximum-length pseudo-random binary sequence for an "
        "identification test: prbs.csv, prbs.npz, and prbs.c/prbs.h that add it to the "
        "drive's torque reference.",
    )
    p.add_argument("--bits", type=int, default=10, metavar="N", help="register length 3-20")
    p.add_argument(
        "--divider", type=int, default=1, metavar="K", help="samples each bit is held (default 1)"
    )
    p.add_argument(
        "--amplitude",
        default="0.05",
        metavar="A",
        help="per-unit torque (0.05, the default) or D/A counts ('200 counts')",
    )
    p.add_argument(
        "--periods", type=int, default=8, metavar="P", help="periods to write and play (default 8)"
    )
    p.add_argument("-o", "--output", metavar="DIR", default="prbs", help="output folder")
    from recgen.io.progress import add_quiet_argument

    add_quiet_argument(p)  # accepted on every command; this one prints no progress lines
    p.set_defaults(func=run)


def parse_amplitude(text: str) -> tuple[float, bool]:
    """``"0.05"`` -> (0.05, False); ``"200 counts"`` -> (200.0, True)."""
    m = re.fullmatch(r"\s*([-+0-9.eE]+)\s*(counts?|pu)?\s*", text)
    try:
        value = float(m.group(1)) if m else float("nan")
    except ValueError:
        value = float("nan")
    if m is None or value != value:
        raise InputError(
            f"--amplitude {text!r}: give a per-unit torque such as 0.05 or counts as '200 counts'"
        )
    return value, bool(m.group(2) and m.group(2).startswith("count"))


def run(args: argparse.Namespace) -> int:
    """Compute the sequence and its files, write them in one go."""
    from recgen import __version__
    from recgen.identify.prbs import PrbsSpec, prbs_files
    from recgen.io.atomic import write_tree

    amplitude, counts = parse_amplitude(args.amplitude)
    spec = PrbsSpec(args.bits, args.divider, amplitude, args.periods, counts)
    files = prbs_files(spec, __version__)
    target = write_tree(args.output, files)
    print(
        f"recgen prbs: {spec.bits}-bit sequence, {spec.length} bits x {spec.divider} = "
        f"{spec.period_samples} samples a period, {spec.periods} period(s) in {target}",
        file=sys.stdout,
    )
    return EXIT_OK
