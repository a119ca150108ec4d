"""``recgen build`` end to end on the bundled lab drive (the README's main job).

Runs once per session into tmp_path_factory (design, generate, compile with
gcc/clang, verify, sheet: about 15 s). The sheet's integers and CRCs are
checked against the generated C, parsed from its coefficient tables and
``#define <PREFIX>_COEFF_CRC32`` lines, and the CRC recomputed with zlib
over the little-endian words.
"""

from __future__ import annotations

import csv
import io
import json
import re
import shutil
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

from recgen.cli import main

VARIANTS = ("f64", "f32", "q31", "q15")
ARTEFACTS = (
    "design.json",
    "verify.json",
    "coefficients.csv",
    "coefficients.json",
    "sheet.html",
    "sheet.md",
    "build.json",
)
_TABLE = re.compile(
    r"static const (?P<ctype>\w+) (?P<name>\w+)_coeff\[\d+\] = \{(?P<body>.*?)\};", re.S
)
_DEFINE = re.compile(r"#define (?P<prefix>\w+)_COEFF_CRC32 0x(?P<crc>[0-9A-Fa-f]{8})UL?")


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    if shutil.which("gcc") is None and shutil.which("clang") is None:
        pytest.skip("gcc/clang not found: install gcc or clang")
    out = tmp_path_factory.mktemp("build") / "lab"
    rc = main(["build", "-o", str(out)])
    return rc, out


def _c_tables(out):
    """{(prefix, variant): (words, crc from the #define)} parsed from the generated C."""
    tables = {}
    for v in VARIANTS:
        for c_file in sorted((out / v).glob("*.c")):
            text = c_file.read_text()
            header = c_file.with_suffix(".h").read_text()
            m = _TABLE.search(text)
            assert m, c_file
            body = re.sub(r"/\*.*?\*/", "", m.group("body"), flags=re.S)
            words = [w.strip() for w in body.split(",") if w.strip()]
            d = _DEFINE.search(header)
            assert d and d.group("prefix").lower() == m.group("name")
            tables[(m.group("name"), v)] = (m.group("ctype"), words, int(d.group("crc"), 16))
    return tables


def test_exit_0_and_every_artefact(built):
    rc, out = built
    assert rc == 0
    for name in ARTEFACTS:
        assert (out / name).is_file(), name
    for v in VARIANTS:
        for f in (
            "lab_15hp_rec.h",
            "lab_15hp_rec.c",
            "lab_15hp_notch.h",
            "lab_15hp_notch.c",
            "manifest.json",
        ):
            assert (out / v / f).is_file(), f"{v}/{f}"
    record = json.loads((out / "build.json").read_text())
    assert record["passed"] and record["variants"] == list(VARIANTS)
    verify = json.loads((out / "verify.json").read_text())
    assert verify["passed"] and len(verify["filters"]) == 8
    assert json.loads((out / "design.json").read_text())["ok"]
    assert "PASS" in (out / "sheet.md").read_text()


def test_sheet_integers_and_crcs_equal_the_c(built):
    _, out = built
    rows = list(csv.DictReader(io.StringIO((out / "coefficients.csv").read_text())))
    html = (out / "sheet.html").read_text()
    md = (out / "sheet.md").read_text()
    tables = _c_tables(out)
    assert len(tables) == 8
    for (prefix, v), (_ctype, words, crc) in tables.items():
        mine = [r for r in rows if r["filter"] == prefix and r["variant"] == v]
        assert len(mine) == len(words)
        if v in ("q31", "q15"):
            ints = [int(w) for w in words]
            assert [int(r["integer"]) for r in mine] == ints
            data = np.asarray(ints, dtype="<i4").tobytes()
        else:
            vals = [float(w.rstrip("fF")) for w in words]
            assert [float(r["value"]) for r in mine] == vals
            data = np.asarray(vals, dtype="<f8" if v == "f64" else "<f4").tobytes()
        assert zlib.crc32(data) == crc  # the C's #define is the CRC of its own table
        assert {r["table_crc32"] for r in mine} == {f"0x{crc:08X}"}
        for text in (html, md):
            assert f"0x{crc:08X}" in text
        if v in ("q31", "q15"):
            for w in words:
                assert f">{w}<" in html and f"| {w} |" in md


def test_rebuild_replaces_the_folder(built):
    _, out = built
    # a second build into the same folder replaces it (atomic), with identical files
    first = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    rc = main(["build", "-o", str(out), "--variant", "q15"])
    assert rc == 0
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == ["q15"]
    again = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    for name in ("q15/lab_15hp_rec.c", "q15/lab_15hp_notch.h", "q15/manifest.json"):
        assert again[Path(name)] == first[Path(name)]


def test_bad_input_exits_2_without_traceback(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[drive]\nname = "x"\n')
    proc = subprocess.run(
        [sys.executable, "-m", "recgen", "build", str(bad), "-o", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "o").exists()
    proc = subprocess.run(
        [sys.executable, "-m", "recgen", "build", "--variant", "q7", "-o", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and "q7" in proc.stderr
