"""Helpers the sub-commands share: the CONFIG argument and loading the drive.

Importing this module stays cheap (``recgen --help`` imports every command):
the config loader (pydantic, pint) is imported when a drive is loaded.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from recgen.core.errors import InputError

if TYPE_CHECKING:
    from recgen.core.drive import Drive

__all__ = ["add_config_argument", "load_drive"]


def add_config_argument(parser: argparse.ArgumentParser) -> None:
    """Add the optional positional CONFIG (default: the bundled lab drive) to ``parser``."""
    parser.add_argument(
        "config",
        nargs="?",
        default=None,
        metavar="CONFIG",
        help="drive file (.toml); default: the bundled example examples/lab_15hp.toml",
    )


def load_drive(path: str | Path | None) -> Drive:
    """Load and validate the drive at ``path``; None means the bundled lab example."""
    from recgen.config import load_config
    from recgen.io.resources import example_config

    if path is None:
        try:
            path = example_config("lab_15hp")
        except FileNotFoundError as exc:
            raise InputError(f"no CONFIG given and {exc}; give the path of a drive file") from None
    drive = load_config(path)
    for w in drive.config_warnings:  # e.g. a deprecated key: every command says so
        print(f"recgen: warning: {drive.config_path}: {w}", file=sys.stderr)
    return drive
