"""``recgen cmake-dir``: where the CMake helpers, toolchain files and linker scripts are.

From a wheel they sit in ``recgen/_data`` (with the CMake project's
``CMakeLists.txt`` and the C runtime beside them); in a checkout in the
repository. A firmware build uses the printed folder as
``--toolchain $(recgen cmake-dir)/arm-none-eabi.cmake`` or
``list(APPEND CMAKE_MODULE_PATH ...)``; ``add_subdirectory`` takes its parent.
"""

from __future__ import annotations

import argparse

from recgen.core.errors import EXIT_OK, InputError

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``cmake-dir`` sub-parser."""
    p = subparsers.add_parser(
        "cmake-dir",
        help="print the folder of recgen's CMake helpers and toolchain files",
        description="Print the folder holding recgen.cmake, recgen_package.cmake and the "
        "toolchain files (arm-none-eabi.cmake, host-m32.cmake); its parent is the CMake "
        "project (CMakeLists.txt, c_runtime/, targets/ with the linker scripts).",
    )
    p.add_argument(
        "--json", action="store_true", help="print cmake_dir, project_dir and targets_dir as JSON"
    )
    from recgen.io.progress import add_quiet_argument

    add_quiet_argument(p)  # accepted on every command; this one prints no progress lines
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Print the folder (or the three folders as JSON)."""
    from recgen.io.resources import cmake_dir, data_dir

    try:
        cmake, targets = cmake_dir(), data_dir("targets")
    except FileNotFoundError as exc:
        raise InputError(f"{exc}: reinstall recgen from a complete wheel or checkout") from None
    if args.json:
        record = {
            "command": "cmake-dir",
            "cmake_dir": str(cmake),
            "project_dir": str(cmake.parent),
            "targets_dir": str(targets),
        }
        from recgen.io.jsonout import print_json

        print_json(record)
    else:
        print(cmake)
    return EXIT_OK
