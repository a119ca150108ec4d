"""Locate the data folders (templates, C runtime, examples).

In a wheel they are mapped into ``recgen/_data`` by the build backend; in a
source checkout (editable install, tests run from the repository) they sit
next to the package. :func:`data_dir` finds either, through
``importlib.resources`` first.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = [
    "data_dir",
    "templates_dir",
    "c_runtime_dir",
    "examples_dir",
    "example_config",
    "cmake_dir",
]

_NAMES = ("templates", "c_runtime", "examples", "cmake", "targets")


def data_dir(name: str) -> Path:
    """Return the folder ``name`` (templates, c_runtime, examples, cmake, targets)."""
    if name not in _NAMES:
        raise ValueError(f"unknown data folder {name!r}")
    packaged = resources.files("recgen") / "_data" / name
    if packaged.is_dir():
        return Path(str(packaged))
    checkout = Path(__file__).resolve().parents[2] / name
    if checkout.is_dir():
        return checkout
    raise FileNotFoundError(f"recgen data folder {name!r} is missing from this installation")


def templates_dir() -> Path:
    return data_dir("templates")


def c_runtime_dir() -> Path:
    return data_dir("c_runtime")


def examples_dir() -> Path:
    return data_dir("examples")


def cmake_dir() -> Path:
    """CMake helpers and toolchain files; ``../targets`` holds the linker scripts."""
    return data_dir("cmake")


def example_config(name: str = "lab_15hp") -> Path:
    """Path of a bundled example drive file, e.g. ``lab_15hp`` or ``mill_stand``."""
    path = examples_dir() / f"{name}.toml"
    if not path.is_file():
        raise FileNotFoundError(f"no bundled example {name!r}")
    return path
