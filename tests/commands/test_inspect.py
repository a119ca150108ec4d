"""``recgen inspect``: tables, JSON, exit statuses, and a non-editable install."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from recgen.cli import main
from recgen.io.resources import example_config

REPO = Path(__file__).resolve().parents[2]

REQUIRED = (
    "resonance_rad_s",
    "antiresonance_rad_s",
    "inertia_pu_s",
    "motor_inertia_pu_s",
    "load_inertia_pu_s",
    "damping_ratio",
    "ripple_gain",
    "resonant_gain",
    "departure_angle_deg",
    "departure_angle_no_delay_deg",
    "significant_time_lag_s",
)

# Thesis table 5-1/5-2 numbers (in-lbf units) and 150 rpm base: hand values
_J1, _J2, _K, _TB = 87.7, 36.9, 2_215_800.0, 6593.0
_WB = 150.0 * 2.0 * math.pi / 60.0
_W0 = math.sqrt(_K * (_J1 + _J2) / (_J1 * _J2))

# A tree (motor, pinion stand, two spindles, two roll sets) in per unit
TREE_J = {
    "motor": 0.30,
    "pinion": 0.12,
    "top_spindle": 0.02,
    "top_rolls": 0.25,
    "bottom_spindle": 0.02,
    "bottom_rolls": 0.25,
}
TREE_K = (
    ("motor", "pinion", 2500.0),
    ("pinion", "top_spindle", 900.0),
    ("top_spindle", "top_rolls", 1400.0),
    ("pinion", "bottom_spindle", 900.0),
    ("bottom_spindle", "bottom_rolls", 1400.0),
)


def _tree_toml() -> str:
    lines = [
        "[drive]",
        'name = "tree_mill"',
        'speed_base = "250 rpm"',
        "[mechanics]",
        "mode = 1",
    ]
    for name, j in TREE_J.items():
        lines += ["[[mechanics.inertia]]", f'name = "{name}"', f"inertia_pu = {j}"]
        if name != "motor":
            lines.append("gear_ratio = 0.58")
        if name.endswith("rolls"):
            lines.append("load_share = 0.5")
    for k, (a, b, stiff) in enumerate(TREE_K):
        lines += ["[[mechanics.spring]]", f'between = ["{a}", "{b}"]', f"stiffness_pu = {stiff}"]
        if k == 0:
            lines += ["gear_ratio = 1.0", "sensor = true"]
    lines += [
        "[torque_regulator]",
        'bandwidth = "200 rad/s"',
        'delay = "8 ms"',
        "pade_order = 1",
        "[speed_regulator]",
        'type = "conventional"',
        'inner = "20 rad/s"',
        'outer = "10 rad/s"',
    ]
    return "\n".join(lines) + "\n"


def _run(argv: list[str], capsys) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_default_drive_is_the_lab_and_json_has_every_key(capsys):
    code, out, err = _run(["inspect", "--json"], capsys)
    assert code == 0, err
    data = json.loads(out)  # ONE object
    assert isinstance(data, dict)
    assert set(REQUIRED) <= set(data)
    assert data["drive"] == "lab_15hp"
    assert data["inertia_pu_s"] == pytest.approx(_WB * (_J1 + _J2) / _TB, rel=1e-9)
    assert data["resonance_rad_s"] == pytest.approx(_W0, rel=1e-9)
    assert data["antiresonance_rad_s"] == pytest.approx(math.sqrt(_K / _J2), rel=1e-9)
    assert data["ripple_gain"] == pytest.approx(36.9 / 124.6, rel=1e-12)
    stl = math.radians(90.0 - math.degrees(math.atan(_W0 / 200.0))) / _W0
    assert data["significant_time_lag_s"] == pytest.approx(stl, rel=1e-9)
    assert data["departure_angle_no_delay_deg"] == pytest.approx(124.4, abs=0.05)
    assert "natural_frequencies_hz" not in data
    # deterministic: the same text twice
    assert _run(["inspect", "--json"], capsys)[1] == out


def test_mill_json_has_null_for_the_infinite_resonant_gain(capsys):
    code, out, _ = _run(["inspect", str(example_config("mill_stand")), "--json"], capsys)
    assert code == 0
    assert '"resonant_gain": null' in out
    data = json.loads(out)
    assert data["resonance_rad_s"] == pytest.approx(114.0, rel=1e-12)
    assert data["antiresonance_rad_s"] == pytest.approx(69.0, rel=1e-12)
    assert data["inertia_pu_s"] == pytest.approx(0.71, rel=1e-12)


def test_text_shows_per_unit_values_beside_the_config_text(capsys):
    code, out, _ = _run(["inspect", str(example_config("lab_15hp"))], capsys)
    assert code == 0
    line = next(x for x in out.splitlines() if x.strip().startswith("motor inertia J1"))
    assert "87.7 lbf*in*s^2" in line
    assert f"{_WB * _J1 / _TB:.6g}" in line
    res = next(x for x in out.splitlines() if x.strip().startswith("resonance w0"))
    assert f"{_W0:.6g}" in res and f"{_W0 / (2 * math.pi):.6g}" in res  # rad/s and Hz
    for label in ("ripple gain", "significant time lag", "departure angle, no delay"):
        assert label in out


def test_multimass_drive_prints_modes_and_json_lists_frequencies(tmp_path, capsys):
    cfg = tmp_path / "tree.toml"
    cfg.write_text(_tree_toml())
    code, out, err = _run(["inspect", str(cfg), "--json"], capsys)
    assert code == 0, err
    data = json.loads(out)
    names = list(TREE_J)
    jm = np.diag(list(TREE_J.values()))
    km = np.zeros((6, 6))
    for a, b, k in TREE_K:
        i, j = names.index(a), names.index(b)
        km[i, i] += k
        km[j, j] += k
        km[i, j] -= k
        km[j, i] -= k
    ref = np.sqrt(np.clip(scipy.linalg.eigh(km, jm, eigvals_only=True), 0, None)) / (2 * math.pi)
    hz = data["natural_frequencies_hz"]
    assert hz[0] == 0.0
    assert np.allclose(hz[1:], ref[1:], rtol=1e-10)
    # the lowest mode is the roll sets beating against each other: invisible, so mode 1 is next
    assert data["modes"][1]["visible_at_motor"] is False
    assert data["resonance_rad_s"] == pytest.approx(2 * math.pi * ref[2], rel=1e-9)
    assert data["inertia_pu_s"] == pytest.approx(sum(TREE_J.values()), rel=1e-12)
    code, text, _ = _run(["inspect", str(cfg)], capsys)
    assert code == 0
    for heading in ("Natural frequencies", "Mode shapes per inertia", "Modal twist per shaft"):
        assert heading in text
    assert "Equivalent two-inertia model of mode 2" in text


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        (None, "no such file"),
        ("[drive]\nname = 'x'\n", "[mechanics]"),
        (
            example_config("lab_15hp")
            .read_text()
            .replace('"87.7 lbf*in*s^2"', '"-87.7 lbf*in*s^2"'),
            "motor_inertia",
        ),
    ],
)
def test_bad_input_exits_2_with_a_message_and_no_traceback(tmp_path, content, needle):
    path = tmp_path / "bad.toml"
    if content is not None:
        path.write_text(content)
    proc = subprocess.run(
        [sys.executable, "-m", "recgen", "inspect", str(path), "--json"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 2
    assert proc.stdout == ""  # nothing half-written
    assert needle in proc.stderr
    assert "Traceback" not in proc.stderr


@pytest.mark.slow
def test_non_editable_install_runs_inspect_from_another_directory(tmp_path):
    """Build from a copy of the tree, install into a fresh venv, run the console script."""
    src = tmp_path / "src"
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".ruff_cache")
    for name in ("recgen", "templates", "c_runtime", "examples", "cmake", "targets"):
        if (REPO / name).is_dir():  # a missing one makes the build fail, as it should
            shutil.copytree(REPO / name, src / name, ignore=ignore)
    for name in ("pyproject.toml", "README.md", "CMakeLists.txt"):
        shutil.copy2(REPO / name, src / name)
    env_dir = tmp_path / "venv"
    # no pip of its own (ensurepip costs seconds): this environment's pip drives the new
    # venv's interpreter (pip --python), so the wheel is built and installed by that venv
    venv.EnvBuilder(system_site_packages=False, with_pip=False).create(env_dir)
    bindir = env_dir / ("Scripts" if os.name == "nt" else "bin")
    py = bindir / "python"
    # recgen's dependencies from this test run's environment (never the base interpreter's
    # site-packages): its folders go on the new venv's path after the venv's own, so the
    # installed recgen wins over an editable checkout (whose finder is not loaded this way)
    purelib = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True, text=True, check=True,
    ).stdout.strip()  # fmt: skip
    ours = dict.fromkeys(sysconfig.get_paths()[k] for k in ("purelib", "platlib"))
    (Path(purelib) / "recgen_test_deps.pth").write_text("".join(f"{d}\n" for d in ours))
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    wheels = tmp_path / "wheels"
    pip = [sys.executable, "-m", "pip", "--python", str(py)]
    build = [*pip, "wheel", "--no-deps", "-q", "-w", str(wheels), str(src)]
    has_backend = subprocess.run([str(py), "-c", "import hatchling"], env=env, check=False)
    if has_backend.returncode == 0:  # the new venv's own view, not this process's
        build.insert(len(pip) + 1, "--no-build-isolation")  # offline when the backend is at hand
    proc = subprocess.run(
        build, capture_output=True, text=True, cwd=tmp_path, env=env, timeout=300, check=False
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    (wheel,) = wheels.glob("recgen-*.whl")
    with zipfile.ZipFile(wheel) as zf:
        names = zf.namelist()
    for folder in ("templates", "c_runtime", "examples", "cmake", "targets"):
        shipped = {n.removeprefix(f"recgen/_data/{folder}/") for n in names}
        expected = {
            p.relative_to(src / folder).as_posix() for p in (src / folder).rglob("*") if p.is_file()
        }
        assert expected <= shipped, (folder, sorted(expected - shipped))
    assert "recgen/_data/examples/lab_15hp.toml" in names
    assert "recgen/_data/CMakeLists.txt" in names  # the CMake project beside its helpers
    proc = subprocess.run(
        # --ignore-installed: a non-editable recgen among the borrowed packages is not
        # "already satisfied" (nor uninstalled from the test environment)
        [*pip, "install", "--no-deps", "--ignore-installed", "-q", str(wheel)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    where = subprocess.run(
        [str(py), "-c", "import recgen, recgen.io.resources as r; print(recgen.__file__);"
         "print(r.example_config('mill_stand'))"],
        capture_output=True, text=True, cwd=elsewhere, env=env, timeout=60, check=True,
    ).stdout.split()  # fmt: skip
    assert Path(where[0]).is_relative_to(env_dir), where  # the installed copy, not the checkout
    assert Path(where[1]).is_relative_to(env_dir), where
    cmake_dir = subprocess.run(
        [str(bindir / "recgen"), "cmake-dir"],
        capture_output=True, text=True, cwd=elsewhere, env=env, timeout=60, check=True,
    ).stdout.strip()  # fmt: skip
    assert Path(cmake_dir).is_relative_to(env_dir), cmake_dir
    assert (Path(cmake_dir) / "arm-none-eabi.cmake").is_file()
    assert (Path(cmake_dir).parent / "targets" / "sections.ld").is_file()
    proc = subprocess.run(
        [str(bindir / "recgen"), "inspect", where[1], "--json"],
        capture_output=True,
        text=True,
        cwd=elsewhere,
        env=env,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert set(REQUIRED) <= set(data)
    assert data["resonance_rad_s"] == pytest.approx(114.0, rel=1e-12)
    assert data["resonant_gain"] is None
    # and the default drive (bundled lab example) without a CONFIG
    proc = subprocess.run(
        [str(bindir / "recgen"), "inspect", "--json"],
        capture_output=True,
        text=True,
        cwd=elsewhere,
        env=env,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["inertia_pu_s"] == pytest.approx(
        _WB * (_J1 + _J2) / _TB, rel=1e-9
    )
