"""Command-line entry point: ``recgen <command> ...``.

Each command lives in :mod:`recgen.commands` as a module with ``register``
(adds its sub-parser) and ``run`` (does the work, returns an exit status).
User mistakes raise :class:`recgen.errors.InputError` (exit 2) and design
failures :class:`recgen.errors.DesignError` (exit 1); both print one clear
message and never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from recgen import __version__
from recgen.errors import EXIT_INPUT, RecgenError

# The design works on small dense matrices (5 to 40 states), where OpenBLAS's
# worker threads cost more in wake-ups than they save: one Riccati solve of the
# lab drive takes 21 ms with them and 1.7 ms without on this project's 2-core
# machine, the whole design stage half the CPU. The parallel work is coarser
# (compilers and processes). Set before numpy is first imported; a value the
# user exported wins.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

__all__ = ["main", "COMMANDS"]

#: Sub-commands in pipeline order; each is ``recgen.commands.<name>``.
COMMANDS = (
    "inspect",
    "design",
    "generate",
    "verify",
    "build",
    "simulate",
    "check",
    "pdf",
    "cmake-dir",
    "prbs",
    "identify",
)


class _Parser(argparse.ArgumentParser):
    """argparse that exits 2 with a one-line message (its default, kept explicit)."""

    def error(self, message: str) -> None:  # pragma: no cover - argparse path
        self.print_usage(sys.stderr)
        self.exit(EXIT_INPUT, f"recgen: error: {message}\n")


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="recgen",
        description="Design resonance compensators and notch filters for AC drives "
        "and emit verified C.",
    )
    parser.add_argument("--version", action="version", version=f"recgen {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"recgen.commands.{name.replace('-', '_')}")
        except ModuleNotFoundError as exc:
            if exc.name == f"recgen.commands.{name.replace('-', '_')}":
                continue  # command not built yet
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; return the exit status (0 ok, 1 design failure, 2 bad input)."""
    parser = _build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except RecgenError as exc:
        print(f"recgen {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("recgen: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
