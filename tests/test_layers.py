"""The package's import layering, enforced with import-linter (contracts in pyproject.toml).

One contract per rule: the pipeline order as layers (no stage imports a
later one, the shared names at the bottom), no circles between sibling
modules, commands on top, the shared names (roles, variants, C identifier
rules) needing nothing but the errors, independence of the config reader
from the drive's users, rendering that never designs, a sheet that never
re-runs the loop models, verification that never re-designs, a ground
floor without heavy libraries, and a command line that loads them only when
a command runs. A broken contract prints the offending import chain.
"""

from __future__ import annotations

import pkgutil
import tomllib
from pathlib import Path

from importlinter.cli import lint_imports

import recgen

PYPROJECT = Path(__file__).resolve().parent.parent / "pyproject.toml"


def _contracts() -> list[dict]:
    return tomllib.loads(PYPROJECT.read_text())["tool"]["importlinter"]["contracts"]


def test_every_contract_is_kept(tmp_path, capsys):
    status = lint_imports(
        config_filename=str(PYPROJECT), no_cache=True, no_logo=True, cache_dir=str(tmp_path)
    )
    out = capsys.readouterr().out
    assert status == 0, out
    contracts = _contracts()
    assert {c["type"] for c in contracts} == {
        "layers",
        "acyclic_siblings",
        "independence",
        "forbidden",
    }
    assert f"Contracts: {len(contracts)} kept, 0 broken." in out


def test_every_module_has_its_place_in_the_pipeline_order():
    (order,) = [c for c in _contracts() if c["name"].startswith("pipeline order")]
    placed = {name.strip() for layer in order["layers"] for name in layer.split("|")}
    present = {f"recgen.{m.name}" for m in pkgutil.iter_modules(recgen.__path__)}
    assert present - placed == set(), "place these in the pipeline-order layers"
    assert placed - present == set(), "these layers name modules that do not exist"
    (on_top,) = [c for c in _contracts() if c["name"].startswith("commands on top")]
    top = {"recgen.__main__", "recgen.cli", "recgen.commands"}
    assert set(on_top["source_modules"]) == present - top
