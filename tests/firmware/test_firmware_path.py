"""The README's firmware command on a ``recgen build`` folder, and CMake without vectors.

``recgen build`` writes golden vectors (``test_vectors.c``) into every
variant folder, so the README's third command (CMake configure, build,
CTest) runs one golden test per variant on it; a folder without vectors
builds its library without tests, saying so once. On a Cortex-M with a
single-precision FPU the default variant of ``recgen::filters`` is never f64.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest
from cinfra import require

from recgen.core.names import VARIANTS

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def lab_folder(lab_build) -> Path:
    assert lab_build["rc_first"] == 0
    return Path(lab_build["first"])


def _firmware_command() -> str:
    text = (ROOT / "README.md").read_text()
    return re.findall(r"```sh\n(.*?)```", text, flags=re.S)[2].strip()


def test_build_folder_holds_golden_vectors(lab_folder):
    for v in VARIANTS:
        assert (lab_folder / v / "test_vectors.c").is_file(), v


def test_readme_firmware_command_runs_every_golden_test(lab_folder, tmp_path):
    require("cmake", "gcc")
    cmd = _firmware_command().replace("out/lab_15hp", str(lab_folder))
    cmd = cmd.replace("build/firmware", str(tmp_path / "fw"))
    done = subprocess.run(cmd, shell=True, cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    for v in VARIANTS:
        assert re.search(rf"golden_{v} \.+\s+Passed", done.stdout), v
    # CTest 3 says "100% tests passed, 0 tests failed out of 4", CTest 4 "100% tests passed
    # out of 4" (the PyPI cmake that a test dependency brings into the venv is 4.x)
    assert re.search(
        rf"100% tests passed(, 0 tests failed)? out of {len(VARIANTS)}\b", done.stdout
    ), done.stdout


def _configure(tmp_path: Path, name: str, folder: Path, *args: str):
    return subprocess.run(
        ["cmake", "-S", str(ROOT), "-B", str(tmp_path / name), f"-DRECGEN_FILTER_DIR={folder}",
         *args],
        capture_output=True,
        text=True,
    )  # fmt: skip


def test_configure_without_vectors_builds_the_library_and_says_so_once(lab_folder, tmp_path):
    """docs/ci.md's layout (recgen generate without --test-vectors): tests off, said once."""
    require("cmake", "gcc")
    parent = tmp_path / "gen"
    for v in ("q31", "q15"):
        shutil.copytree(lab_folder / v, parent / v)
        (parent / v / "test_vectors.c").unlink()
    done = _configure(tmp_path, "b", parent)
    assert done.returncode == 0, done.stdout + done.stderr
    out = " ".join(done.stdout.split())
    assert out.count("has no golden vectors (test_vectors.c)") == 1
    assert "golden-vector tests are off" in out and "--test-vectors" in out
    built = subprocess.run(
        ["cmake", "--build", str(tmp_path / "b")], capture_output=True, text=True
    )
    assert built.returncode == 0, built.stdout + built.stderr
    tests = subprocess.run(["ctest", "-N"], cwd=tmp_path / "b", capture_output=True, text=True)
    assert "Total Tests: 0" in tests.stdout


def test_default_variant_on_a_single_precision_fpu_is_never_f64(lab_folder, tmp_path):
    """RECGEN_CPU=cortex-m4f: f32, not the f64 of the host order; f64 alone is refused."""
    require("cmake")
    host = _configure(tmp_path, "host", lab_folder, "-DBUILD_TESTING=OFF")
    assert "recgen::filters is variant 'f64'" in host.stdout, host.stderr
    m4f = _configure(tmp_path, "m4f", lab_folder, "-DBUILD_TESTING=OFF", "-DRECGEN_CPU=cortex-m4f")
    assert "recgen::filters is variant 'f32'" in m4f.stdout, m4f.stderr
    fixed = tmp_path / "fixed"
    for v in ("f64", "q15", "q31"):
        shutil.copytree(lab_folder / v, fixed / v)
    m33 = _configure(tmp_path, "m33", fixed, "-DBUILD_TESTING=OFF", "-DRECGEN_CPU=cortex-m33f")
    assert "recgen::filters is variant 'q31'" in m33.stdout, m33.stderr
    only = tmp_path / "only"
    shutil.copytree(lab_folder / "f64", only / "f64")
    refused = _configure(tmp_path, "only", only, "-DBUILD_TESTING=OFF", "-DRECGEN_CPU=cortex-m4f")
    err = " ".join(refused.stderr.split())
    assert refused.returncode != 0 and "single-precision FPU" in err
    assert "-DRECGEN_FILTERS_VARIANT=f64" in err
    chosen = _configure(
        tmp_path, "chosen", only, "-DBUILD_TESTING=OFF", "-DRECGEN_CPU=cortex-m4f",
        "-DRECGEN_FILTERS_VARIANT=f64",
    )  # fmt: skip
    assert "recgen::filters is variant 'f64'" in chosen.stdout, chosen.stderr
