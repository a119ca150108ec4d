"""Tests mirror the package (issue 22): recgen/<pkg>/<m>.py is tested by tests/<pkg>/test_<m>.py.

A test file's name starts with what it tests: ``test_<m>.py`` or ``test_<m>_<aspect>.py``
for a module ``m`` of the mirrored package (or ``<pkg>`` itself, for a test of the package
as a whole), so a renamed or moved module fails here until its tests follow. tests/toplevel/
mirrors the loose modules at the top of recgen/, tests/commands/ the command line
(recgen.commands and recgen.cli). Two feature folders test what is not a module:
tests/docs/ (README.md and the pages in docs/) and tests/firmware/ (the C outside Python:
the CMake project, the cross targets, c_runtime). Every package of recgen has its folder.
At the top of tests/ sit only the checks of the package as a whole, conftest.py (the
session builds), import_contracts.py (registered in pyproject.toml), support/ (helpers,
on the path) and data/ (drive files several folders read). tests/README.md says the same.
"""

from __future__ import annotations

import pkgutil
from pathlib import Path

import recgen

TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent

#: Files at the top of tests/: the whole-package checks and the collection's own files.
TOP_FILES = {
    "__init__.py",
    "conftest.py",
    "import_contracts.py",
    "README.md",
    "test_layers.py",
    "test_function_size.py",
    "test_layout.py",
}
#: Folders at the top of tests/ that hold no tests.
TOP_DIRS = {"support", "data", "__pycache__"}
#: Feature folders: what each test name may start with, and the repository path it tests.
FIRMWARE = {
    "firmware": "CMakeLists.txt",
    "cmake": "cmake",
    "cross": "targets",
    "runtime": "c_runtime",
}


def _modules(package: Path) -> set[str]:
    return {m.name for m in pkgutil.iter_modules([str(package)])}


def _subjects(package: Path, repo: Path) -> dict[str, set[str]]:
    """Each test folder and the names its test files may start with."""
    packages = {m.name for m in pkgutil.iter_modules([str(package)]) if m.ispkg}
    subjects = {name: _modules(package / name) | {name} for name in packages}
    loose = {m.name for m in pkgutil.iter_modules([str(package)]) if not m.ispkg}
    subjects["toplevel"] = loose - {"cli", "__main__"}
    subjects.setdefault("commands", {"commands"}).update({"cli", "__main__"})
    pages = {p.stem for p in (repo / "docs").glob("*.md")}
    subjects["docs"] = pages | {"docs", "readme"}
    subjects["firmware"] = {name for name, path in FIRMWARE.items() if (repo / path).exists()}
    return subjects


def layout_problems(tests: Path, package: Path, repo: Path) -> list[str]:
    """Every place where tests/ stops mirroring the package, one line each."""
    subjects = _subjects(package, repo)
    problems = []
    for path in sorted(p for p in tests.iterdir() if not p.name.startswith(".")):
        if path.is_file() and path.name not in TOP_FILES and path.suffix == ".py":
            where = "a test folder" if path.name.startswith("test_") else "tests/support/"
            problems.append(f"tests/{path.name}: at the top of tests/; move it to {where}")
        elif path.is_dir() and path.name not in TOP_DIRS | set(subjects):
            problems.append(f"tests/{path.name}/: no package recgen.{path.name} nor a feature")
    for folder, names in sorted(subjects.items()):
        problems += _folder_problems(tests / folder, folder, names)
    return problems


def _folder_problems(folder: Path, name: str, subjects: set[str]) -> list[str]:
    if not folder.is_dir():
        return [f"tests/{name}/: missing; recgen.{name} has no tests"]
    problems = [] if (folder / "__init__.py").is_file() else [f"tests/{name}/__init__.py missing"]
    for test in sorted(folder.rglob("test_*.py")):
        rel = test.relative_to(folder.parent)
        if test.parent != folder:
            problems.append(f"tests/{rel}: below its folder; test files sit in tests/<pkg>/")
            continue
        stem = test.stem.removeprefix("test_")
        if not any(stem == s or stem.startswith(f"{s}_") for s in subjects):
            problems.append(
                f"tests/{rel}: names no module of {name} ({', '.join(sorted(subjects))})"
            )
    return problems


def test_the_tests_mirror_the_package():
    package = Path(recgen.__file__).resolve().parent
    problems = layout_problems(TESTS, package, REPO)
    assert problems == [], "\n".join(problems)


def _touch(root: Path, *paths: str) -> None:
    for rel in paths:
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text("")


def test_the_mirror_check_finds_each_kind_of_stray(tmp_path):
    """A fake repository that breaks each rule once, beside files that keep them."""
    repo = tmp_path
    _touch(repo, "pkg/__init__.py", "pkg/top.py", "pkg/cli.py", "pkg/design/__init__.py")
    _touch(repo, "pkg/design/rec.py", "pkg/design/notch.py", "docs/api.md", "cmake/x.cmake")
    kept = ["design/test_rec.py", "design/test_rec_edge.py", "design/test_design.py"]
    kept += [
        "toplevel/test_top.py",
        "commands/test_cli.py",
        "docs/test_api.py",
        "docs/test_readme.py",
    ]
    kept += ["firmware/test_cmake.py", "support/_helper.py", "conftest.py", "test_layers.py"]
    broken = ["test_flat.py", "_helper.py", "design/test_lqr.py", "design/deep/test_rec.py"]
    broken += ["toplevel/test_gone.py", "firmware/test_cross.py", "stray/test_x.py"]
    inits = [f"{d}/__init__.py" for d in ("design", "toplevel", "commands", "docs", "firmware")]
    _touch(repo / "tests", *kept, *broken, *inits[:-1])
    problems = layout_problems(repo / "tests", repo / "pkg", repo)
    assert [p.split(":")[0].split(" ")[0] for p in problems] == [
        "tests/_helper.py",
        "tests/stray/",
        "tests/test_flat.py",
        "tests/design/deep/test_rec.py",
        "tests/design/test_lqr.py",
        "tests/firmware/__init__.py",
        "tests/firmware/test_cross.py",
        "tests/toplevel/test_gone.py",
    ]
    assert "move it to tests/support/" in problems[0]
    assert "move it to a test folder" in problems[2]
