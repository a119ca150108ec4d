"""``recgen build`` of a bundled example, made once per test run and shared by every worker.

The lab drive's two builds are the session fixture ``lab_build`` (tests/conftest.py);
this is the same once-per-run cache (:func:`_shared.once`) for the other examples,
so that the test that every example passes and the sheet-algorithm test share one build.
"""

from __future__ import annotations

import contextlib
import io
import shutil
from pathlib import Path

import pytest
from _shared import once

from recgen.cli import main
from recgen.io.resources import example_config


def shared_example_build(tmp_path_factory, name: str) -> tuple[int, Path]:
    """(exit status, folder) of ``recgen build examples/<name>.toml`` for this test run."""
    if shutil.which("gcc") is None and shutil.which("clang") is None:
        pytest.skip("gcc/clang not found: install gcc or clang")

    def make(root: Path) -> dict:
        out = root / name
        with contextlib.redirect_stdout(io.StringIO()):
            rc = main(["build", str(example_config(name)), "-o", str(out), "--quiet"])
        return {"rc": rc, "out": str(out)}

    r = once(tmp_path_factory, f"build-{name}", make)
    return int(r["rc"]), Path(r["out"])
