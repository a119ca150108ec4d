"""The README's set-up commands and .ci/run must not drift apart."""

import importlib.metadata
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _sh_blocks(text: str) -> list[str]:
    return [b.strip() for b in re.findall(r"```sh\n(.*?)```", text, flags=re.S)]


def test_readme_opens_with_two_setup_commands():
    blocks = _sh_blocks((ROOT / "README.md").read_text())
    assert len(blocks) >= 2
    main_job, tests = blocks[0], blocks[1]
    assert "pip install ." in main_job and "recgen" in main_job
    assert "pytest" in tests and "ruff check" in tests and "ruff format --check" in tests


def test_ci_runs_exactly_the_readme_test_command():
    tests = _sh_blocks((ROOT / "README.md").read_text())[1]
    ci_lines = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert tests in ci_lines


def test_python_m_recgen_version():
    out = subprocess.run(
        [sys.executable, "-m", "recgen", "--version"], capture_output=True, text=True, check=True
    )
    # the installed distribution's metadata, not recgen.__version__ that --version prints
    assert out.stdout == f"recgen {importlib.metadata.version('recgen')}\n"


def test_unknown_command_exits_2_without_traceback():
    out = subprocess.run(
        [sys.executable, "-m", "recgen", "frobnicate"], capture_output=True, text=True
    )
    assert out.returncode == 2
    assert "Traceback" not in out.stderr


def test_readme_third_command_builds_and_tests_the_firmware():
    """The third block: CMake on the main job's folder, then its golden tests; CI runs it."""
    blocks = _sh_blocks((ROOT / "README.md").read_text())
    firmware = blocks[2]
    assert "cmake -S . -B" in firmware and "-DRECGEN_FILTER_DIR=out/lab_15hp" in firmware
    assert "cmake --build" in firmware and "ctest --test-dir" in firmware
    ci_lines = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert firmware in ci_lines
    assert blocks[0] in ci_lines  # the folder it builds from


def test_readme_fourth_command_runs_the_filters_on_the_core_and_ci_runs_it():
    """The fourth block: the main job's filters on the emulated Cortex-M4F; CI runs it verbatim."""
    blocks = _sh_blocks((ROOT / "README.md").read_text())
    core = blocks[3]
    assert core.startswith("recgen verify out/lab_15hp --core cortex-m4f")
    ci = (ROOT / ".ci" / "run").read_text()
    assert f"&& {core}" in ci
