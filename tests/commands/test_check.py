"""``recgen check``: identical 0; drift 1 (files, lines, coefficients, CRCs); bad input 2.

One committed folder (lab drive, f32 only, no test vectors: small) is
generated per session; every case works on a copy. The drifted drive moves
the notch's denominator damping from 0.2 to 0.25, so the notch's CRC and
its five float coefficients must change and the REC's must not; the new
notch coefficients are computed independently (scipy bilinear, f32
rounding) and must be what check reports as new. The pre-commit case runs
the repository's own hook definition (.pre-commit-hooks.yaml) as a
``repo: local`` hook in a scratch git repository (offline).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from _crc import table_crc
from cinfra import require
from scipy import signal

from recgen.cli import main

ROOT = Path(__file__).resolve().parents[2]
LAB = ROOT / "examples" / "lab_15hp.toml"


@pytest.fixture(scope="session")
def committed(lab_f32) -> Path:
    """The lab's f32 folder (conftest.py ``lab_f32``, shared with test_cmake_package)."""
    return lab_f32


@pytest.fixture()
def work(committed, tmp_path) -> Path:
    dst = tmp_path / "fw"
    shutil.copytree(committed, dst)
    return dst


def _drifted(tmp_path: Path) -> Path:
    text = LAB.read_text()
    assert "denominator_damping = 0.2 " in text
    cfg = tmp_path / "lab_drift.toml"
    cfg.write_text(text.replace("denominator_damping = 0.2 ", "denominator_damping = 0.25 "))
    return cfg


def _check(capsys, *argv) -> tuple[int, dict]:
    status = main(["check", *argv, "--json"])
    return status, json.loads(capsys.readouterr().out)


def test_identical_exits_0(work, capsys):
    (work / "CMakeLists.txt").write_text("# the user's own file\n")
    status, rep = _check(capsys, str(LAB), str(work))
    assert status == 0 and rep["identical"] and rep["files"] == [] and rep["crc"] == []
    assert rep["ignored"] == ["CMakeLists.txt"] and rep["variants"] == ["f32"]


def test_drift_names_files_coefficients_and_crcs(work, tmp_path, capsys):
    status, rep = _check(capsys, str(_drifted(tmp_path)), str(work))
    assert status == 1 and not rep["identical"]
    changed = {f["path"] for f in rep["files"]}
    assert {"lab_15hp_notch.c", "lab_15hp_notch.h", "manifest.json"} <= changed
    crc = {c["filter"]: c for c in rep["crc"]}
    assert set(crc) == {"lab_15hp_notch"}  # the REC did not change
    committed = json.loads((work / "manifest.json").read_text())
    old_crc = next(f["crc32"] for f in committed["filters"] if f["name"] == "lab_15hp_notch")
    assert crc["lab_15hp_notch"]["old"] == f"0x{old_crc:08X}" != crc["lab_15hp_notch"]["new"]
    # independent: the notch at 285 rad/s, zn 0, z0 0.25, 1 ms, prewarped, as f32 words
    w, t = 285.0, 1e-3
    k = w / math.tan(w * t / 2)
    z, p, g = signal.bilinear_zpk([1j * w, -1j * w], np.roots([1, 2 * 0.25 * w, w * w]), 1.0, k / 2)
    b, a = signal.zpk2tf(z, p, g)
    new = {c["name"]: c["new"] for c in rep["coefficients"] if c["filter"] == "lab_15hp_notch"}
    assert set(new) == {"b0", "b1", "b2", "a1", "a2"}
    assert new["a1"] == float(np.float32(a[1])) and new["a2"] == float(np.float32(a[2]))
    assert new["b1"] / new["b0"] == pytest.approx(b[1] / b[0], rel=1e-6)
    diff = next(f for f in rep["files"] if f["path"] == "lab_15hp_notch.c")
    assert diff["changed_lines"] >= 2 and any(x.startswith("-") for x in diff["diff"][2:])


def test_edited_and_missing_files(work, capsys):
    c_file = work / "lab_15hp_rec.c"
    c_file.write_text(c_file.read_text().replace("{", "{ /* edited */", 1))
    (work / "recgen_runtime.h").unlink()
    status, rep = _check(capsys, str(LAB), str(work))
    by = {f["path"]: f for f in rep["files"]}
    assert status == 1 and by["recgen_runtime.h"]["status"] == "missing"
    assert (
        by["lab_15hp_rec.c"]["status"] == "changed" and by["lab_15hp_rec.c"]["changed_lines"] == 2
    )
    assert rep["crc"] == [] and rep["coefficients"] == []
    assert main(["check", str(LAB), str(work)]) == 1
    text = capsys.readouterr().out
    assert "missing: recgen_runtime.h" in text and "DRIFT" in text


def test_bad_input_exits_2(work, tmp_path, capsys):
    assert main(["check", str(LAB), str(tmp_path / "nowhere")]) == 2
    assert "is not a folder" in capsys.readouterr().err
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["check", str(LAB), str(empty)]) == 2
    assert "holds no manifest.json" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text("[drive]\nnmae = 1\n")
    assert main(["check", str(bad), str(work)]) == 2
    (work / "manifest.json").write_text("{not json")
    assert main(["check", str(LAB), str(work)]) == 2
    assert "cannot be read as JSON" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("edit", "said"),
    [
        ({"files": 5}, "files is not an object of {file name: sha256}"),
        ({"filters": 7}, "filters is empty or not a list"),
        ({"filters": [{"name": "lab_15hp_rec", "implementation": 5}]}, "filters[0] lacks"),
    ],
)
def test_hand_edited_manifest_exits_2_naming_the_field(work, capsys, edit, said):
    """The shape verify relies on, checked by the one manifest reader (was a traceback)."""
    path = work / "manifest.json"
    path.write_text(json.dumps({**json.loads(path.read_text()), **edit}))
    assert main(["check", str(LAB), str(work)]) == 2
    err = capsys.readouterr().err
    assert said in err and "Traceback" not in err


def _hook_config(drive: str, folder: str) -> str:
    """The repository's hook definition, as a ``repo: local`` hook (language system: offline)."""
    text = (ROOT / ".pre-commit-hooks.yaml").read_text()
    hook = {}
    for line in text.splitlines():
        if line.startswith(("- ", "  ")) and ":" in line:
            key, _, value = line.strip("- ").partition(":")
            hook[key.strip()] = value.strip()
    assert hook["id"] == "recgen-check" and hook["entry"] == "recgen check"
    return (
        "repos:\n  - repo: local\n    hooks:\n"
        f"      - id: {hook['id']}\n        name: {hook['name']}\n"
        f"        entry: {hook['entry']}\n        language: system\n"
        f"        pass_filenames: {hook['pass_filenames']}\n"
        f"        always_run: {hook['always_run']}\n"
        f"        args: [{drive}, {folder}]\n"
    )


def test_pre_commit_hook_in_scratch_repo(committed, tmp_path):
    pytest.importorskip("pre_commit", reason="pre-commit is not installed (pip install pre-commit)")
    require("git")
    repo = tmp_path / "repo"
    shutil.copytree(committed, repo / "fw")
    shutil.copy(LAB, repo / "drive.toml")
    (repo / ".pre-commit-config.yaml").write_text(_hook_config("drive.toml", "fw"))
    bindir = str(Path(sys.executable).parent)
    env = {
        **os.environ,
        "PATH": bindir + os.pathsep + os.environ.get("PATH", ""),
        "PRE_COMMIT_HOME": str(tmp_path / "cache"),
        "GIT_CONFIG_GLOBAL": os.devnull,
        "GIT_AUTHOR_NAME": "t",
        "GIT_AUTHOR_EMAIL": "t@example.invalid",
        "GIT_COMMITTER_NAME": "t",
        "GIT_COMMITTER_EMAIL": "t@example.invalid",
    }

    def run(*cmd):
        return subprocess.run(cmd, cwd=repo, env=env, capture_output=True, text=True, timeout=300)

    assert run("git", "init", "-q").returncode == 0
    assert run("git", "add", "-A").returncode == 0
    pre_commit = [sys.executable, "-m", "pre_commit", "run", "--all-files"]
    ok = run(*pre_commit)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert "recgen check" in ok.stdout and "Passed" in ok.stdout
    text = (repo / "drive.toml").read_text()
    (repo / "drive.toml").write_text(
        text.replace("denominator_damping = 0.2 ", "denominator_damping = 0.25 ")
    )
    assert run("git", "add", "-A").returncode == 0
    bad = run(*pre_commit)
    assert bad.returncode == 1 and "Failed" in bad.stdout and "CRC-32 lab_15hp_notch" in bad.stdout


def test_generate_json_names_what_was_written(committed, tmp_path, capsys):
    out = tmp_path / "g"
    assert main(["generate", str(LAB), "--variant", "f32", "-o", str(out), "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["command"] == "generate" and rec["directory"] == str(out)
    manifest = json.loads((out / "manifest.json").read_text())
    assert rec["design_sha256"] == manifest["design_sha256"] and rec["variants"] == ["f32"]
    assert {f["name"]: f["crc32"] for f in rec["filters"]} == {
        f["name"]: f"0x{f['crc32']:08X}" for f in manifest["filters"]
    }
    for name, digest in rec["files"].items():
        assert hashlib.sha256((out / name).read_bytes()).hexdigest() == digest
    assert sorted(rec["files"]) == sorted(p.name for p in out.iterdir())


def test_one_edited_word_is_listed_with_file_line_and_crc(work, capsys):
    """One LSB of one table word: check names that word (file, line, old, new) and the CRC
    the edited table computes (zlib over the header word and the words, independently)."""
    c_file = work / "lab_15hp_rec.c"
    lines = c_file.read_text().splitlines(keepends=True)
    at = next(i for i, line in enumerate(lines) if "/* s0 b1 = " in line)
    literal = lines[at].split(",")[0].strip()
    value = float.fromhex(literal.removesuffix("f"))
    edited = float(np.nextafter(np.float32(value), np.float32(np.inf)))
    lines[at] = lines[at].replace(literal, float(edited).hex() + "f", 1)
    c_file.write_text("".join(lines))
    status, rep = _check(capsys, str(LAB), str(work))
    assert status == 1 and [f["path"] for f in rep["files"]] == ["lab_15hp_rec.c"]
    assert rep["coefficients"] == [
        {
            "filter": "lab_15hp_rec",
            "variant": "f32",
            "file": "lab_15hp_rec.c",
            "line": at + 1,
            "section": "s0",
            "name": "b1",
            "old": edited,
            "new": value,
        }
    ]
    manifest = json.loads((work / "manifest.json").read_text())
    rec = next(f for f in manifest["filters"] if f["name"] == "lab_15hp_rec")
    words = _table_words(c_file.read_text())
    (crc,) = rep["crc"]
    assert crc["filter"] == "lab_15hp_rec" and crc["new"] == crc["manifest"]
    assert crc["new"] == f"0x{rec['crc32']:08X}" != crc["old"]
    assert crc["old"] == f"0x{table_crc('f32', words):08X}"


def _table_words(text: str) -> list[float]:
    body = text.split("_coeff[", 1)[1].split("= {", 1)[1].split("};", 1)[0]
    rows = body.strip().splitlines()
    return [float.fromhex(row.split(",")[0].strip().removesuffix("f")) for row in rows]
