"""The package's import layering, enforced with import-linter (contracts in pyproject.toml).

One contract per rule: the pipeline order as layers (no stage imports a
later one, the shared names at the bottom), no circles between sibling
modules, commands on top, the shared names (roles, variants, C identifier
rules) needing nothing but the errors, independence of the config reader
from the drive's users, rendering that never designs, a sheet that never
re-runs the loop models, verification that never re-designs, a ground
floor without heavy libraries, a command line that loads them only when
a command runs, and one home per name (tests/import_contracts.py: no
private name taken across packages, re-exports only in a package's own
face, no shim modules). A broken contract prints the offending import chain.

Beside the contracts: imports sit at the top of a module, where a reader sees what it
needs; only the command line imports inside functions (a command loads its libraries
when it runs), and an optional dependency is imported where it is used.
"""

from __future__ import annotations

import ast
import pkgutil
import tomllib
from pathlib import Path

import grimp
from importlinter.cli import lint_imports

import recgen
from tests.import_contracts import OneHomePerNameContract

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
        "one_home_per_name",
    }
    assert f"Contracts: {len(contracts)} kept, 0 broken." in out


#: Packages that group modules of different floors (shared values, files): their modules
#: are placed one by one, not the package as a whole.
GROUPS = ("core", "io")


def _floor_modules() -> set[str]:
    """The top-level modules and packages, with each group's modules in place of the group."""
    present = set()
    for m in pkgutil.iter_modules(recgen.__path__):
        if m.name in GROUPS:
            group = Path(recgen.__path__[0]) / m.name
            present |= {f"recgen.{m.name}.{s.name}" for s in pkgutil.iter_modules([str(group)])}
        else:
            present.add(f"recgen.{m.name}")
    return present


def test_every_module_has_its_place_in_the_pipeline_order():
    (order,) = [c for c in _contracts() if c["name"].startswith("pipeline order")]
    placed = {name.strip() for layer in order["layers"] for name in layer.split("|")}
    present = _floor_modules()
    assert present - placed == set(), "place these in the pipeline-order layers"
    assert placed - present == set(), "these layers name modules that do not exist"
    (on_top,) = [c for c in _contracts() if c["name"].startswith("commands on top")]
    top = {"recgen.__main__", "recgen.cli", "recgen.commands"}
    assert set(on_top["source_modules"]) == present - top


#: A package that breaks every rule of the one-home contract once, beside code that keeps them.
_FAKE = {
    "__init__.py": "",
    "a/__init__.py": 'from fake.a.core import VALUE\n\n__all__ = ["VALUE"]\n',  # own face: kept
    "a/core.py": "VALUE = 1\n\n\ndef _helper():\n    return 2\n",
    "a/inner.py": "from fake.a.core import _helper\n\nX = _helper()\n",  # same package: kept
    "b.py": "from fake.a.core import _helper\n\nY = _helper()\n",
    "c.py": "from fake.a import core\n\n\ndef f():\n    return core._helper()\n",
    "d.py": 'from fake.a.core import VALUE\n\n__all__ = ["VALUE", "g"]\n\n\ndef g():\n    pass\n',
    "shim.py": '"""Re-exports."""\n\nfrom fake.a.core import VALUE  # noqa: F401\n',
}


def test_the_one_home_contract_refuses_private_names_reexports_and_shims(tmp_path, monkeypatch):
    for rel, text in _FAKE.items():
        (tmp_path / "fake" / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / "fake" / rel).write_text(text)
    monkeypatch.syspath_prepend(str(tmp_path))
    graph = grimp.build_graph("fake", cache_dir=None)
    contract = OneHomePerNameContract("one home", {}, {"root_package": "fake"})
    check = contract.check(graph, verbose=False)
    problems = check.metadata["problems"]
    assert not check.kept
    assert [p.split(" ")[0] for p in problems] == ["fake.b:1", "fake.c:5", "fake.d:1", "fake.shim"]
    assert "uses _helper, private to fake.a" in problems[0]
    assert "re-exports VALUE (from fake.a.core)" in problems[2]


PACKAGE = PYPROJECT.parent / "recgen"

#: Where imports may sit inside functions: the command line, which imports a command's
#: modules (and so their libraries) only when that command runs (tests/commands/test_cli.py).
LAZY_HOMES = ("recgen/cli.py", "recgen/commands/")

#: The optional dependencies (pyproject's test extra, not the package's dependencies),
#: imported where they are used so that recgen runs without them:
#: (module, imported name) -> why it may be absent and who handles its absence.
OPTIONAL_IMPORTS = {
    # the Cortex-M emulator: `recgen verify --core` asks find_spec("unicorn") first and
    # refuses with an InputError (recgen.cortexm.oncore.run_on_cores); benchmarks and tests
    # that emulate skip without it
    ("recgen/cortexm/emulator.py", "unicorn"): "emulated Cortex-M cores",
    ("recgen/cortexm/emulator.py", "unicorn.arm_const"): "emulated Cortex-M cores",
    # unicorn.unicorn is where Uc and UcError are defined (the package face re-exports them
    # without __all__, so a strict type checker does not see them there)
    ("recgen/cortexm/emulator.py", "unicorn.unicorn.Uc"): "emulated Cortex-M cores",
    ("recgen/cortexm/oncore.py", "unicorn.unicorn.UcError"): "emulated Cortex-M cores",
    # the PyPI CMSIS-DSP wheel, the host reference of the emulated CMSIS kernels: only the
    # CMSIS tests call it, and they skip without the wheel
    ("recgen/cortexm/cmsis.py", "cmsisdsp"): "the CMSIS-DSP wheel's kernels",
}


def _imports_in_functions(source: str) -> list[tuple[int, str]]:
    """(line, module.name) of every import statement inside a function body."""
    found = []
    for func in ast.walk(ast.parse(source)):
        if not isinstance(func, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        for stmt in func.body:  # nested defs are walked on their own
            for node in _walk_outside_defs(stmt):
                if isinstance(node, ast.Import):
                    found += [(node.lineno, a.name) for a in node.names]
                elif isinstance(node, ast.ImportFrom):
                    module = "." * node.level + (node.module or "")
                    found += [(node.lineno, f"{module}.{a.name}") for a in node.names]
    return found


def _walk_outside_defs(node: ast.AST) -> list[ast.AST]:
    """``node`` and what it contains, without descending into nested functions."""
    if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
        return []
    return [node, *(n for child in ast.iter_child_nodes(node) for n in _walk_outside_defs(child))]


def _in_function_imports() -> dict[tuple[str, str], int]:
    """(path, imported name) -> line, over the package outside the CLI."""
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).as_posix()
        if not rel.startswith(LAZY_HOMES):
            for line, name in _imports_in_functions(path.read_text(encoding="utf-8")):
                out[(rel, name)] = line
    return out


def test_the_walker_finds_imports_in_functions_only():
    source = (
        "import os\n\n\ndef f():\n    import json\n\n    def g():\n"
        "        from .a import b\n\n    if os:\n        from x.y import z\n"
    )
    assert sorted(_imports_in_functions(source)) == [(5, "json"), (8, ".a.b"), (11, "x.y.z")]


def test_imports_sit_at_the_top_outside_the_command_line():
    """An import inside a function hides a dependency; outside the CLI only optional ones may."""
    found = _in_function_imports()
    hidden = [
        f"{path}:{line} {name}"
        for (path, name), line in found.items()
        if (path, name) not in OPTIONAL_IMPORTS
    ]
    assert not hidden, "move to the module's top: " + "; ".join(hidden)
    assert set(OPTIONAL_IMPORTS) <= set(found), "allowed imports no longer inside a function"


def test_the_allowed_in_function_imports_are_optional_dependencies():
    project = tomllib.loads(PYPROJECT.read_text())["project"]
    required = {dep.split(">")[0].split("[")[0].split("=")[0] for dep in project["dependencies"]}
    optional = {
        dep.split(">")[0].split("[")[0].split("=")[0]
        for deps in project["optional-dependencies"].values()
        for dep in deps
    }
    for _, name in OPTIONAL_IMPORTS:
        distribution = name.split(".")[0]
        assert distribution in optional and distribution not in required, name
