"""Artefacts made once per test run and shared by every pytest-xdist worker.

Each xdist worker is its own process with its own session, so a session
fixture alone builds once per worker. :func:`once` makes an artefact once
per run, under a file lock in the run's base temporary folder, whichever
worker asks first; the others wait and read its JSON result. A failure
writes nothing, so the next caller tries again (and fails the same way).

A worker that asks while the other is building waits on the lock, idle. So the
tests that read one build carry one ``xdist_group`` (:func:`build_group`) and,
under ``--dist loadgroup`` (pyproject's addopts), run on one worker: the build
costs one worker its time, never both. xdist sends the largest groups first,
so the two big builds (the lab's two, the mill stand's) start at once on two
workers instead of meeting at the end.
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

__all__ = ["build_group", "once"]


def once(tmp_path_factory, name: str, make: Callable[[Path], dict]) -> dict:
    """``make(folder)`` once per test run (all workers); its JSON-ready result."""
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent  # the run's directory, common to all workers
    root = base / f"recgen-{name}"
    with open(base / f"recgen-{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        done = base / f"recgen-{name}.json"
        if not done.exists():
            shutil.rmtree(root, ignore_errors=True)
            root.mkdir(parents=True)
            done.write_text(json.dumps(make(root)))
        return json.loads(done.read_text())


def build_group(example: str) -> pytest.MarkDecorator:
    """The ``xdist_group`` of every test that reads the session build of ``example``."""
    return pytest.mark.xdist_group(f"build-{example}")
