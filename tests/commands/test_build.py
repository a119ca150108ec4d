"""``recgen build`` end to end on the bundled lab drive (the README's main job).

Two builds per test run (the session fixture ``lab_build`` of conftest.py,
shared by every xdist worker): one into ``first/lab``, and one into a
different folder that already holds a copy of the first build with a
hand-edited ``sheet.md`` (so it also shows that a build folder is replaced
whole). The sheet's integers and CRCs are
checked against the generated C, parsed from its coefficient tables and
``#define <PREFIX>_COEFF_CRC32`` lines, and the CRC recomputed with zlib
over the little-endian words; the measured-from-C frequency response in
verify.json against the discrete design rebuilt from coefficients.csv alone.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import re
import subprocess
import sys
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest
from _crc import table_crc
from _markdown import gfm_problems

from recgen.cli import main
from recgen.core.errors import InputError
from recgen.io.atomic import write_tree
from recgen.io.resources import example_config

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
#: Files that must be byte-identical across builds (all of them: wall times go to stderr).
REPRODUCIBLE = ARTEFACTS
_TABLE = re.compile(
    r"static const (?P<ctype>\w+) (?P<name>\w+)_coeff\[\d+\] = \{(?P<body>.*?)\};", re.S
)
_DEFINE = re.compile(r"#define (?P<prefix>\w+)_COEFF_CRC32 0x(?P<crc>[0-9A-Fa-f]{8})UL?")


@pytest.fixture(scope="module")
def builds(lab_build):
    return lab_build


@pytest.fixture(scope="module")
def built(builds):
    return builds["rc_first"], Path(builds["first"])


def _c_tables(out):
    """{(prefix, variant): (words, crc from the #define)} parsed from the generated C."""
    tables = {}
    for v in VARIANTS:
        for c_file in sorted((out / v).glob("*.c")):
            if c_file.name == "test_vectors.c":  # the golden-vector program, no table
                continue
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


def _c_float(word: str) -> float:
    """A C floating constant, decimal or C99 hexadecimal (``0x1.8p-1``), ``f`` suffix or not."""
    text = word.strip().strip("()").rstrip("fF")
    return float.fromhex(text) if "0x" in text.lower() else float(text)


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
            vals = [_c_float(w) for w in words]
            assert [float(r["value"]) for r in mine] == vals
            data = np.asarray(vals, dtype="<f8" if v == "f64" else "<f4").tobytes()
        # the C's #define is the CRC of the header word and its own table
        assert table_crc(v, ints if v in ("q31", "q15") else vals) == crc
        assert zlib.crc32(data) != crc  # the header word is part of it
        assert {r["table_crc32"] for r in mine} == {f"0x{crc:08X}"}
        for text in (html, md):
            assert f"0x{crc:08X}" in text
        if v in ("q31", "q15"):
            for w in words:
                assert f">{w}<" in html and f"| {w} |" in md


def _tree(path: Path) -> dict[str, bytes]:
    return {p.relative_to(path).as_posix(): p.read_bytes() for p in path.rglob("*") if p.is_file()}


def test_two_builds_in_different_folders_are_byte_identical(builds):
    first, second = Path(builds["first"]), Path(builds["second"])
    assert builds["rc_second"] == 0
    a, b = _tree(first), _tree(second)
    assert sorted(a) == sorted(b)
    for name in a:  # every file, build.json included: wall times go to stderr only
        assert a[name] == b[name], name
    ra = json.loads(a["build.json"])
    assert "stage_seconds" not in ra
    # build.json's sha256s are those of the files on disk
    for name, digest in ra["files"].items():
        assert hashlib.sha256(a[name]).hexdigest() == digest, name


def _texts(tree: dict[str, bytes]):
    """(name, text) of every file; an FMU (a zip) by each of its members."""
    for name, data in sorted(tree.items()):
        if name.endswith(".fmu"):
            with zipfile.ZipFile(io.BytesIO(data)) as zf:
                for member in sorted(zf.namelist()):
                    yield f"{name}:{member}", zf.read(member).decode("utf-8")
        else:
            yield name, data.decode("utf-8")


def test_no_absolute_paths_in_the_output(builds):
    first = Path(builds["first"])
    config = Path(example_config("lab_15hp"))
    needles = {str(Path(builds["root"])), str(config.parent), str(Path.cwd()), "/tmp/"}
    for name, text in _texts(_tree(first)):
        for needle in needles:
            assert needle not in text, (name, needle)
    # the config by file name and the sha256 of its text instead
    digest = hashlib.sha256(config.read_bytes()).hexdigest()
    for name in ("sheet.html", "sheet.md"):
        text = (first / name).read_text()
        assert "lab_15hp.toml" in text and digest in text


def test_rebuild_replaces_an_earlier_build(builds):
    # the second build went into a folder holding a copy of the first with sheet.md edited:
    # build.json lists every file, so recgen replaced it whole (no edit left)
    assert builds["rc_second"] == 0
    first, second = Path(builds["first"]), Path(builds["second"])
    assert (second / "sheet.md").read_bytes() == (first / "sheet.md").read_bytes()
    assert not [p for p in second.parent.iterdir() if p.name.startswith(".")]


def _build_folder(path: Path, files: dict[str, str]) -> None:
    record = {"command": "recgen build", "files": {n: "0" * 64 for n in files}}
    for name, text in files.items():
        (path / name).parent.mkdir(parents=True, exist_ok=True)
        (path / name).write_text(text)
    (path / "build.json").write_text(json.dumps(record))


def test_write_tree_accepts_a_build_folder_and_refuses_foreign_files(tmp_path):
    out = tmp_path / "out"
    _build_folder(out, {"sheet.md": "old", "q15/manifest.json": "{}", "q15/x.c": ""})
    write_tree(out, {"build.json": "{}", "sheet.md": "new"})
    assert sorted(p.name for p in out.iterdir()) == ["build.json", "sheet.md"]
    # a file the record does not list (the user's, or a CMake tree) makes it foreign
    mine = tmp_path / "mine"
    _build_folder(mine, {"sheet.md": "old"})
    (mine / "notes.txt").write_text("keep")
    with pytest.raises(InputError, match="notes.txt"):
        write_tree(mine, {"sheet.md": "new"})
    assert (mine / "notes.txt").read_text() == "keep" and (mine / "sheet.md").read_text() == "old"
    # a build.json that is not a recgen build record does not count
    fake = tmp_path / "fake"
    fake.mkdir()
    (fake / "build.json").write_text('{"name": "my project"}')
    with pytest.raises(InputError, match="not written by recgen"):
        write_tree(fake, {"sheet.md": "new"})
    assert (fake / "build.json").read_text() == '{"name": "my project"}'


def test_foreign_output_folder_exits_2_before_any_work(tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    (out / "thesis.txt").write_text("keep")
    assert main(["build", "-o", str(out)]) == 2
    assert "not written by recgen" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["thesis.txt"]


def _csv_response(rows: list[dict], w: np.ndarray, ts: float) -> np.ndarray:
    """pu -> pu response of the f64 table, from the CSV's numbers alone (numpy, no scipy)."""
    zinv = np.exp(-1j * w * ts)
    h = np.ones_like(zinv)
    for sec in sorted({r["section"] for r in rows if r["section"].startswith("s")}):
        c = {r["name"]: float(r["value"]) for r in rows if r["section"] == sec}
        h *= (c["b0"] + c["b1"] * zinv + c["b2"] * zinv**2) / (
            1.0 + c["a1"] * zinv + c["a2"] * zinv**2
        )
    return h * float(next(r["value"] for r in rows if r["section"] == "out"))


def test_measured_points_sit_on_the_discrete_curve(built):
    _, out = built
    rows = list(csv.DictReader(io.StringIO((out / "coefficients.csv").read_text())))
    report = json.loads((out / "verify.json").read_text())
    # recgen verify's tolerances (dB, deg): f64/f32/q31 0.01 / 0.1, q15 0.5 / 3
    tol = {"f64": (0.01, 0.1), "f32": (0.01, 0.1), "q31": (0.01, 0.1), "q15": (0.5, 3.0)}
    seen = set()
    for f in report["filters"]:
        pts = f["fr_measured"]
        mine = [r for r in rows if r["filter"] == f["name"] and r["variant"] == "f64"]
        ts = float(mine[0]["sample_time_s"])
        f_hz = np.asarray(pts["f_hz"])
        assert len(f_hz) == 60 and f_hz[0] == pytest.approx(0.5)
        assert f_hz[-1] == pytest.approx(0.45 / ts)
        np.testing.assert_allclose(pts["w_rad_s"], 2 * math.pi * f_hz, rtol=1e-15)
        ref = _csv_response(mine, 2 * math.pi * f_hz, ts)
        h = 10 ** (np.asarray(pts["mag_db"]) / 20) * np.exp(1j * np.radians(pts["phase_deg"]))
        use = np.abs(ref) >= 1e-3 * np.max(np.abs(ref))  # a notch's null has no dB / phase
        assert np.count_nonzero(use) >= 55
        db = np.abs(20 * np.log10(np.abs(h[use] / ref[use])))
        deg = np.abs(np.degrees(np.angle(h[use] / ref[use])))
        t_db, t_deg = tol[f["variant"]]
        assert db.max() <= t_db and deg.max() <= t_deg, (f["name"], f["variant"])
        # and the report's own summary is the same comparison
        assert f["fr_max_db_error"] <= t_db
        seen.add((f["name"], f["variant"]))
    assert len(seen) == 8
    html = (out / "sheet.html").read_text()
    assert html.count("measured from the compiled C") == 2  # both filters' Bode captions


def test_sheet_md_is_well_formed_markdown(built):
    _, out = built
    md = (out / "sheet.md").read_text()
    assert gfm_problems(md) == []
    # the tables a field engineer reads are there
    for heading in ("## 1 Design inputs", "### Campbell table", "#### Coefficients, variant"):
        assert heading in md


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


def test_build_json_is_build_json_plus_where(builds):
    """``--json`` prints build.json's record and the folder and sheet paths, nothing else."""
    printed = json.loads((Path(builds["root"]) / "second.json").read_text())
    second = Path(builds["second"])
    record = json.loads((second / "build.json").read_text())
    assert printed.pop("directory") == str(second)
    assert printed.pop("sheet") == str(second / "sheet.html")
    assert printed == record and printed["command"] == "recgen build"
    vendor = {f"vendor_{f}.csv" for f in ("sinamics", "rockwell", "beckhoff", "abb")}
    assert vendor <= set(record["files"])
