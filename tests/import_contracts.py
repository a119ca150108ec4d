"""An import-linter contract type of this repository: every name has one home.

import-linter sees modules, not names, so this contract reads the source
(``ast``) of every module in the graph and refuses

* a private name (``_x``, not ``__x__``) taken from another package: by
  ``from recgen.a import _x``, ``import recgen.a._x`` or ``a._x`` on an
  imported module. A package is a top-level room of the root (``recgen.sheet``
  with everything under it; a loose module such as ``recgen.pipeline`` is a
  room of its own). A name another package needs is public in its home;
* a re-export outside a package face: a module's ``__all__`` may list a name
  it imports only if the module is a package ``__init__`` and the name comes
  from inside that package. So a name is importable from its home module and
  its own package's face, never from a third place;
* a shim: a module whose body is nothing but imports (and a docstring or
  ``__all__``).

Registered in pyproject.toml (``contract_types``); import-linter puts the
current directory on ``sys.path``, so run ``lint-imports`` (or
tests/test_layers.py) from the repository root.
"""

from __future__ import annotations

import ast
import importlib.util
from pathlib import Path
from typing import Any

import grimp
from importlinter import Contract, ContractCheck, fields, output


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _room(module: str) -> str:
    """The top-level package (or loose module) of the root that holds ``module``."""
    return ".".join(module.split(".")[:2])


class _Source:
    """One module's parsed source: where it is, whether it is a package face."""

    def __init__(self, module: str, root_dir: Path):
        parts = module.split(".")[1:]
        package = root_dir.joinpath(*parts, "__init__.py")
        self.is_face = package.is_file()
        self.path = package if self.is_face else root_dir.joinpath(*parts).with_suffix(".py")
        self.module = module
        self.tree = ast.parse(self.path.read_text(encoding="utf-8"), str(self.path))

    def absolute(self, node: ast.ImportFrom) -> str:
        """The module a ``from ... import`` names, relative imports resolved."""
        if not node.level:
            return node.module or ""
        base = self.module.split(".")
        if not self.is_face:
            base = base[:-1]
        base = base[: len(base) - (node.level - 1)]
        return ".".join(base + ([node.module] if node.module else []))


class OneHomePerNameContract(Contract):
    """No private names across packages, no re-exports outside package faces, no shims.

    Configuration options:

        - root_package: the package whose modules are checked (e.g. ``recgen``).
    """

    type_name = "one_home_per_name"

    root_package = fields.StringField()

    def check(self, graph: grimp.ImportGraph, verbose: bool, **kwargs: Any) -> ContractCheck:
        root = str(self.root_package)
        spec = importlib.util.find_spec(root)
        assert spec is not None and spec.submodule_search_locations, root
        root_dir = Path(list(spec.submodule_search_locations)[0])
        modules = {m for m in graph.modules if m == root or m.startswith(root + ".")}
        problems: list[str] = []
        for module in sorted(modules):
            src = _Source(module, root_dir)
            problems += _private_imports(src, modules, root)
            problems += _reexports(src)
        return ContractCheck(kept=not problems, metadata={"problems": problems})

    def render_broken_contract(self, check: ContractCheck) -> None:
        for line in check.metadata["problems"]:
            output.print_error(line, bold=False)
            output.new_line()


def _module_aliases(src: _Source, modules: set[str]) -> dict[str, str]:
    """Local name -> module, for every name in ``src`` bound to a module of the graph."""
    aliases: dict[str, str] = {}
    for node in ast.walk(src.tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name in modules and a.asname:
                    aliases[a.asname] = a.name
                elif a.name in modules:  # ``import recgen.x`` binds ``recgen``
                    aliases[a.name.split(".")[0]] = a.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom):
            base = src.absolute(node)
            for a in node.names:
                if f"{base}.{a.name}" in modules:
                    aliases[a.asname or a.name] = f"{base}.{a.name}"
    return aliases


def _dotted(node: ast.expr) -> list[str] | None:
    """``a.b.c`` as ["a", "b", "c"] (None for anything but names and attributes)."""
    if isinstance(node, ast.Name):
        return [node.id]
    if isinstance(node, ast.Attribute):
        head = _dotted(node.value)
        return None if head is None else [*head, node.attr]
    return None


def _private_imports(src: _Source, modules: set[str], root: str) -> list[str]:
    """Every private name ``src`` takes from a module in another package."""
    here = _room(src.module)
    found: list[tuple[int, str, str]] = []
    for node in ast.walk(src.tree):
        if isinstance(node, ast.ImportFrom):
            base = src.absolute(node)
            if base.split(".")[0] == root and _room(base) != here:
                found += [(node.lineno, base, a.name) for a in node.names if _private(a.name)]
        elif isinstance(node, ast.Import):
            for a in node.names:
                parts = a.name.split(".")
                for i, part in enumerate(parts[1:], start=1):
                    if _private(part) and _room(a.name) != here and parts[0] == root:
                        found.append((node.lineno, ".".join(parts[:i]), part))
    aliases = _module_aliases(src, modules)
    for node in ast.walk(src.tree):
        if isinstance(node, ast.Attribute) and _private(node.attr):
            chain = _dotted(node.value)
            if not chain or chain[0] not in aliases:
                continue
            target = ".".join([aliases[chain[0]], *chain[1:]])
            if target in modules and _room(target) != here:
                found.append((node.lineno, target, node.attr))
    return [
        f"{src.module}:{line} uses {name}, private to {_room(base)} (in {base}): "
        f"make it public in its home, or move the code that needs it"
        for line, base, name in sorted(set(found))
    ]


def _top_level_imports(tree: ast.Module) -> dict[str, tuple[int, str]]:
    """Name -> (line, module) of every name the module's own body imports."""
    out: dict[str, tuple[int, str]] = {}
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.module != "__future__":
            for a in node.names:
                out[a.asname or a.name] = (node.lineno, "." * node.level + (node.module or ""))
        elif isinstance(node, ast.Import):
            for a in node.names:
                out[a.asname or a.name.split(".")[0]] = (node.lineno, a.name)
    return out


def _declared_all(tree: ast.Module) -> list[str]:
    """The names of ``__all__`` (assigned, or extended with ``+=``)."""
    names: list[str] = []
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets
        ):
            names = list(ast.literal_eval(node.value))
        elif (
            isinstance(node, ast.AugAssign)
            and isinstance(node.target, ast.Name)
            and node.target.id == "__all__"
        ):
            names += list(ast.literal_eval(node.value))
    return names


def _is_shim(tree: ast.Module) -> bool:
    """True when the body holds imports and nothing of its own (docstring and __all__ aside)."""
    own = False
    for node in tree.body:
        if isinstance(node, ast.Import | ast.ImportFrom):
            continue
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant):
            continue  # docstring
        if isinstance(node, ast.Assign | ast.AugAssign) and "__all__" in ast.dump(node):
            continue
        own = True
    return not own and any(
        isinstance(n, ast.ImportFrom) and n.module != "__future__" or isinstance(n, ast.Import)
        for n in tree.body
    )


def _reexports(src: _Source) -> list[str]:
    """The names ``src`` re-exports where only its package face may, and a shim module."""
    if _is_shim(src.tree) and not src.is_face:
        return [f"{src.module} only re-exports: import its names from their homes"]
    imported = _top_level_imports(src.tree)
    problems = []
    for name in _declared_all(src.tree):
        if name not in imported:
            continue
        line, origin = imported[name]
        inside = origin.startswith(".") or origin.startswith(src.module + ".")
        if src.is_face and inside:
            continue
        where = "a module that is not a package face" if not src.is_face else "a face"
        problems.append(
            f"{src.module}:{line} re-exports {name} (from {origin}) in {where}: "
            f"import {name} from its home instead"
        )
    return problems
