"""The CMake package, consumed from scratch projects three ways, plus what the sdist ships.

One generated folder (lab drive, f32) and one scratch consumer program:
it runs the notch 5000 samples on a constant 0.25 pu and prints the output
and the CRC define. The notch has unit DC gain (numerator and denominator
share w), so the output must be 0.25 (f32: within 1e-5), and the CRC must
be the manifest's. Consumed by ``add_subdirectory`` (and then nothing may
be forced on the parent: no build type, no CTest, no install rules), by
``FetchContent`` from the local checkout, and by ``find_package`` after
``cmake --install`` of the repository's own build.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import tarfile
from pathlib import Path

import pytest
from cinfra import require

from recgen.cli import main

REPO = Path(__file__).resolve().parents[2]
LAB = REPO / "examples" / "lab_15hp.toml"

MAIN_C = r"""
#include <stdio.h>
#include "lab_15hp_notch.h"

int main(void)
{
    lab_15hp_notch_state_t s;
    float y = 0.0f;
    int i;
    lab_15hp_notch_init(&s);
    for (i = 0; i < 5000; ++i) {
        y = lab_15hp_notch_step(&s, 0.25f);
    }
    printf("%.7f 0x%08lX\n", (double)y, (unsigned long)LAB_15HP_NOTCH_COEFF_CRC32);
    return 0;
}
"""

HEAD = """cmake_minimum_required(VERSION 3.20)
project(consumer C)
"""
TAIL = """add_executable(app main.c)
target_link_libraries(app PRIVATE recgen::filters recgen::runtime)
if(NOT TARGET recgen::filters_f32)
  message(FATAL_ERROR "recgen::filters_f32 missing")
endif()
"""
SUBDIR = (
    HEAD
    + """set(RECGEN_FILTER_DIR "@GEN@" CACHE PATH "")
add_subdirectory("@REPO@" recgen)
# nothing forced on the parent project
if(CMAKE_BUILD_TYPE OR DEFINED CACHE{BUILD_TESTING} OR RECGEN_INSTALL OR RECGEN_BUILD_TESTS)
  message(FATAL_ERROR "recgen forced settings: [${CMAKE_BUILD_TYPE}] ${BUILD_TESTING}")
endif()
"""
    + TAIL
)
FETCH = (
    HEAD
    + """include(FetchContent)
set(RECGEN_FILTER_DIR "@GEN@" CACHE PATH "")
FetchContent_Declare(recgen SOURCE_DIR "@REPO@")
FetchContent_MakeAvailable(recgen)
"""
    + TAIL
)
FIND = (
    HEAD
    + """find_package(recgen 0.1 CONFIG REQUIRED)
if(NOT recgen_FILTERS_VARIANT STREQUAL "f32" OR NOT COMMAND recgen_strict)
  message(FATAL_ERROR "recgenConfig.cmake: variant [${recgen_FILTERS_VARIANT}]")
endif()
"""
    + TAIL
    + "recgen_strict(app)\n"
)


#: Files in which CMake's generators write the compile flags (Ninja, Makefiles).
_RULES = ("build.ninja", "flags.make")


def _run(cmd, cwd=None):
    done = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, f"{' '.join(map(str, cmd))}\n{done.stdout}\n{done.stderr}"
    return done.stdout


@pytest.fixture(scope="module")
def scratch(tmp_path_factory, lab_f32):
    require("cmake", "gcc")
    root = tmp_path_factory.mktemp("cmake-package")
    gen = lab_f32  # the folder tests/commands/test_check.py checks (conftest.py)
    crc = next(f["crc32"] for f in json.loads((gen / "manifest.json").read_text())["filters"]
               if f["role"] == "notch")  # fmt: skip
    return root, gen, crc


def _generator() -> list[str]:
    return ["-G", "Ninja"] if shutil.which("ninja") else []


def _consume(root: Path, name: str, text: str, gen: Path, *args: str) -> str:
    src = root / name
    src.mkdir()
    (src / "main.c").write_text(MAIN_C)
    (src / "CMakeLists.txt").write_text(
        text.replace("@GEN@", str(gen)).replace("@REPO@", str(REPO))
    )
    build = src / "build"
    _run(
        ["cmake", "-S", str(src), "-B", str(build), *_generator(), "-DCMAKE_C_COMPILER=gcc", *args]
    )
    _run(["cmake", "--build", str(build)])
    return _run([str(build / "app")])


def _check_output(out: str, crc: int) -> None:
    y, define = out.split()
    assert abs(float(y) - 0.25) < 1e-5 and define == f"0x{crc:08X}"


def test_add_subdirectory_and_fetchcontent(scratch):
    root, gen, crc = scratch
    _check_output(_consume(root, "subdir", SUBDIR, gen), crc)
    _check_output(_consume(root, "fetch", FETCH, gen), crc)


def test_find_package_after_install(scratch):
    root, gen, crc = scratch
    build, prefix = root / "recgen-build", root / "prefix"
    # docs/cmake.md's recipe as written, on a folder without golden vectors: the library
    # without its tests, said once
    out = _run(["cmake", "-S", str(REPO), "-B", str(build), *_generator(),
                "-DCMAKE_C_COMPILER=gcc", f"-DRECGEN_FILTER_DIR={gen}",
                f"-DCMAKE_INSTALL_PREFIX={prefix}"])  # fmt: skip
    assert " ".join(out.split()).count("has no golden vectors (test_vectors.c)") == 1
    _run(["cmake", "--build", str(build)])
    _run(["cmake", "--install", str(build)])
    cfg = prefix / "lib" / "cmake" / "recgen"
    assert (cfg / "recgenConfig.cmake").is_file() and (cfg / "recgenConfigVersion.cmake").is_file()
    assert (prefix / "include" / "recgen" / "f32" / "lab_15hp_notch.h").is_file()
    assert (build / "recgenTargets.cmake").is_file()  # export() for use from the build tree
    out = _consume(root, "find", FIND, gen, f"-DCMAKE_PREFIX_PATH={prefix}")
    _check_output(out, crc)
    # the consumer compiled against the installed copy, not the generated folder: the
    # generator's rule files hold every include path of the consumer's compile lines
    rules = [p for name in _RULES for p in (root / "find" / "build").rglob(name)]
    assert rules, f"none of {_RULES} under the consumer's build tree"
    assert all(str(gen) not in p.read_text() for p in rules)
    assert any(str(prefix / "include") in p.read_text() for p in rules)


def test_sdist_holds_what_tests_and_cmake_read(tmp_path):
    builders = pytest.importorskip("hatchling.builders.sdist", reason="hatchling not installed")
    (path,) = list(builders.SdistBuilder(str(REPO)).build(directory=str(tmp_path)))
    with tarfile.open(path) as tar:
        names = {n.split("/", 1)[1] for n in tar.getnames() if "/" in n}
    need = ["docs/vendor.md", "docs/drive.schema.json", "targets/startup.c", "CMakeLists.txt"]
    need += ["cmake/recgen.cmake", "cmake/recgenConfig.cmake.in", ".pre-commit-hooks.yaml"]
    need += [".ci/run", "tests/firmware/test_cmake_package.py", "c_runtime/recgen_runtime.h"]
    assert [n for n in need if n not in names] == []
    for folder in ("targets", "cmake", "docs", "examples"):
        for p in (REPO / folder).rglob("*"):
            if p.is_file() and "__pycache__" not in p.parts:
                assert p.relative_to(REPO).as_posix() in names, p


def test_cmake_dir_points_at_helpers_toolchains_and_linker_scripts(capsys):
    assert main(["cmake-dir", "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    cmake, targets = Path(rec["cmake_dir"]), Path(rec["targets_dir"])
    for name in ("recgen.cmake", "recgen_package.cmake", "arm-none-eabi.cmake", "host-m32.cmake"):
        assert (cmake / name).is_file(), name
    assert (targets / "sections.ld").is_file() and (
        Path(rec["project_dir"]) / "CMakeLists.txt"
    ).is_file()
    assert os.path.samefile(targets.parent, rec["project_dir"])


def test_cmake_project_version_is_recgens():
    """recgenConfigVersion.cmake is made from CMakeLists' project() version: it must be ours."""
    import re

    from recgen import __version__

    text = (REPO / "CMakeLists.txt").read_text()
    (version,) = re.findall(r"project\(\s*recgen_c\s+VERSION\s+([0-9.]+)", text)
    assert version == __version__
