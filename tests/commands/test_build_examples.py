"""Every bundled example builds to PASS with all four variants (``recgen build``).

The lab drive's build is the session fixture lab_build (conftest.py) (made once per
run); the two mill examples are built here, once each, in parallel workers.
The mill stand used to exit 1 on a float64 rounding judged against a
fixed-point LSB bound (issue 9).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from _shared import build_group
from _shared_builds import shared_example_build

from recgen.core.names import VARIANTS
from recgen.io.resources import examples_dir


def _examples() -> list[str]:
    return sorted(p.stem for p in examples_dir().glob("*.toml"))


def test_the_bundled_examples_are_all_built():
    # the parametrisation covers examples/ whatever it holds; these three at least
    assert {"lab_15hp", "mill_multimass", "mill_stand"} <= set(_examples())


@pytest.mark.parametrize("name", [pytest.param(n, marks=build_group(n)) for n in _examples()])
def test_example_builds_to_pass(name, request, tmp_path_factory):
    if shutil.which("gcc") is None and shutil.which("clang") is None:
        pytest.skip("gcc/clang not found: install gcc or clang")
    if name == "lab_15hp":
        b = request.getfixturevalue("lab_build")  # the session's lab build (conftest.py)
        rc, out = b["rc_first"], b["first"]
    else:
        rc, out = shared_example_build(tmp_path_factory, name)
    build = json.loads((Path(out) / "build.json").read_text())
    assert rc == 0, build["failures"]
    assert build["passed"] and build["failures"] == [] and build["variants"] == list(VARIANTS)
    verify = json.loads((Path(out) / "verify.json").read_text())
    assert verify["passed"] and len(verify["filters"]) == 2 * len(VARIANTS)
