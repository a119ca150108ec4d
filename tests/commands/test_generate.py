"""``recgen generate``: layout, manifest, reproducibility, bad input leaving nothing behind."""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
import re
import subprocess
from pathlib import Path

import pytest
from _crc import table_crc

from recgen.cli import main
from recgen.io.resources import example_config
from recgen.verify.build import STRICT_FLAGS, find_compiler

LAB = example_config("lab_15hp").read_text()


def _tree(path: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()
    }


@pytest.fixture(scope="module")
def two_runs(lab_generate, lab_generate_vectors):
    """Two independent ``generate --variant all`` runs of the lab drive (conftest, shared).

    The second also wrote ``--test-vectors``; nothing else may differ.
    """
    return [lab_generate, lab_generate_vectors]


def test_says_how_many_files_and_lists_each(tmp_path, capsys):
    """ "wrote N files" and then exactly N names: the files on disk (issue 9 item 8)."""
    out = tmp_path / "lab"
    assert main(["generate", "--variant", "q15", "--test-vectors", "-o", str(out), "-q"]) == 0
    lines = capsys.readouterr().out.splitlines()
    n = int(re.match(r"recgen generate: wrote (\d+) files", lines[0]).group(1))
    listed = [x.strip() for x in lines[1:]]
    assert len(listed) == n == len(_tree(out))
    assert sorted(listed) == sorted(_tree(out))


def test_byte_identical_twice(two_runs):
    """The same config generates byte-identical files (C, runtime, manifests) twice."""
    a, b = (_tree(p) for p in two_runs)
    assert sorted(b) == sorted([*a, *[f"{v}/test_vectors.c" for v in ("f32", "f64", "q15", "q31")]])
    assert len(a) == 4 * 6
    for name in a:
        if name.endswith("manifest.json"):  # the second also lists test_vectors.c
            mb = json.loads(b[name])
            assert mb["files"].pop("test_vectors.c")
            assert json.loads(a[name]) == mb
        else:
            assert a[name] == b[name], name


def test_layout_and_manifest(two_runs):
    """One folder per variant; the manifest names every file with its sha256 and the contract."""
    out = two_runs[0]
    assert sorted(p.name for p in out.iterdir()) == ["f32", "f64", "q15", "q31"]
    for v in ("f64", "f32", "q31", "q15"):
        d = out / v
        m = json.loads((d / "manifest.json").read_text())
        assert m["variant"] == v and len(m["design_sha256"]) == 64
        assert m["recgen_version"] == importlib.metadata.version("recgen")  # installed dist
        names = {"lab_15hp_rec.h", "lab_15hp_rec.c", "lab_15hp_notch.h", "lab_15hp_notch.c",
                 "recgen_runtime.h"}  # fmt: skip
        assert set(m["files"]) == names
        for name, digest in m["files"].items():
            assert hashlib.sha256((d / name).read_bytes()).hexdigest() == digest
        assert [f["name"] for f in m["filters"]] == ["lab_15hp_rec", "lab_15hp_notch"]
        for f in m["filters"]:
            for key in ("header", "source", "crc32", "sample_time_s", "input_full_scale_pu",
                        "output_full_scale_pu", "implementation", "discrete"):  # fmt: skip
                assert key in f, key
            assert f["sample_time_s"] == 1e-3
            # banner carries version + design sha, and no timestamp-like text
            head = (d / f["header"]).read_text()
            assert m["design_sha256"] in head
            assert m["recgen_version"] in head
            assert f"0x{f['crc32']:08X}" in head


def _crc_from_impl(d: dict) -> int:
    """CRC-32 of the coefficient table rebuilt from the Implementation dict by struct.pack."""
    fixed = d["variant"] in ("q31", "q15")
    words: list = []
    for s in d["sections"]:
        words += list(s["b"]) + list(s["a"]) + [s["shift"] if fixed else s["dc_gain"]]
    words.append(d["output_gain"])
    if fixed:
        words.append(d["output_shift"])
    return table_crc(d["variant"], words)


def test_manifest_crc_matches_table(two_runs):
    """The manifest's crc32 is zlib.crc32 of the header word and the table it describes."""
    for v in ("f64", "f32", "q31", "q15"):
        m = json.loads((two_runs[0] / v / "manifest.json").read_text())
        for f in m["filters"]:
            assert f["crc32"] == _crc_from_impl(f["implementation"])


def test_single_variant_is_flat_and_replaced(tmp_path, capsys):
    """One variant writes straight into DIR; a second run replaces it (stale output goes),
    but a file the user added makes the folder theirs: refused, exit 2, untouched."""
    out = tmp_path / "one"
    assert main(["generate", "--variant", "q15", "--test-vectors", "-o", str(out)]) == 0
    assert (out / "test_vectors.c").is_file()
    assert main(["generate", "--variant", "q15", "-o", str(out)]) == 0
    assert "manifest.json" in {p.name for p in out.iterdir()}
    assert not (out / "test_vectors.c").exists()  # written by the first run only
    assert [p.name for p in tmp_path.iterdir()] == ["one"]
    assert "lab_15hp_rec.c" in capsys.readouterr().out
    (out / "notes.txt").write_text("mine")
    before = sorted(p.name for p in out.iterdir())
    assert main(["generate", "--variant", "q15", "-o", str(out)]) == 2
    assert "notes.txt" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == before


def _config(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "drive.toml"
    p.write_text(text)
    return p


def _fails(args, capsys) -> tuple[int, str]:
    rc = main(args)
    return rc, capsys.readouterr().err


def test_bad_drive_name_exit_2(tmp_path, capsys):
    """A drive name that is not a C identifier: exit 2, named field, nothing written."""
    cfg = _config(tmp_path, LAB.replace('name = "lab_15hp"', 'name = "lab-15hp"'))
    out = tmp_path / "out"
    rc, err = _fails(["generate", str(cfg), "--variant", "all", "-o", str(out)], capsys)
    assert rc == 2 and "name" in err and "C identifier" in err
    assert not out.exists()


def test_pole_beyond_nyquist_exit_1(tmp_path, capsys):
    """rec.sample_time 5 ms puts the REC's fast pole (~810 rad/s) beyond pi/T = 628 rad/s."""
    text = LAB.replace('sample_time = "1 ms"\ntarget', 'sample_time = "5 ms"\ntarget')
    assert text != LAB
    # the file's design_delay (8 ms) covers a 1 ms REC's budget, not a 5 ms one's (7.4 +
    # 2.5 ms): without it the design takes the budget's total (issue 20)
    text = text.replace('design_delay = "8 ms"', '# design_delay = "8 ms"', 1)
    cfg = _config(tmp_path, text)
    out = tmp_path / "out"
    rc, err = _fails(["generate", str(cfg), "--variant", "f64", "-o", str(out)], capsys)
    assert rc == 1 and "Nyquist" in err and "sample_time" in err
    assert "Traceback" not in err
    assert not out.exists()


def test_quantised_pole_leaving_unit_circle_exit_1(tmp_path, capsys):
    """A 0.03 rad/s notch with 1e-5 damping at 1 ms: pole radius 1 - 3e-10 quantises onto 1."""
    text = LAB.replace('frequency = "285 rad/s"', 'frequency = "0.03 rad/s"')
    text = text.replace("denominator_damping = 0.2", "denominator_damping = 0.00001")
    cfg = _config(tmp_path, text)
    out = tmp_path / "out"
    # f64 alone is realisable; asking for all variants must fail as a whole
    rc, err = _fails(["generate", str(cfg), "--variant", "all", "-o", str(out)], capsys)
    assert rc == 1 and "unit circle" in err
    assert not out.exists()


def test_unwritable_output_exit_2(tmp_path, capsys):
    """-o below a regular file cannot be created: exit 2, message names the path."""
    (tmp_path / "file").write_text("")
    out = tmp_path / "file" / "lab"
    rc, err = _fails(["generate", "--variant", "f64", "-o", str(out)], capsys)
    assert rc == 2 and str(out) in err and "-o DIR" in err
    assert (tmp_path / "file").read_text() == ""


def test_foreign_output_dir_untouched(tmp_path, capsys):
    """An existing folder not written by recgen is refused (exit 2) and left as it was."""
    out = tmp_path / "home"
    out.mkdir()
    (out / "notes.txt").write_text("keep")
    rc, err = _fails(["generate", "--variant", "f64", "-o", str(out)], capsys)
    assert rc == 2 and "not written by recgen" in err
    assert _tree(out) == {"notes.txt": b"keep"}


def test_unknown_variant_exit_2(tmp_path, capsys):
    """--variant q7: exit 2 listing the choices."""
    rc, err = _fails(["generate", "--variant", "q7", "-o", str(tmp_path / "x")], capsys)
    assert rc == 2 and "q7" in err and "q15" in err
    assert not (tmp_path / "x").exists()


def test_test_vectors_program_passes(tmp_path):
    """--test-vectors adds test_vectors.c; compiled with the filters it passes (exit 0)."""
    if find_compiler("gcc") is None:
        pytest.skip("gcc not found: install gcc")
    out = tmp_path / "tv"
    assert main(["generate", "--variant", "q15", "--test-vectors", "-o", str(out)]) == 0
    m = json.loads((out / "manifest.json").read_text())
    assert "test_vectors.c" in m["files"]
    exe = tmp_path / "tv_exe"
    srcs = [str(out / n) for n in ("test_vectors.c", "lab_15hp_rec.c", "lab_15hp_notch.c")]
    res = subprocess.run(
        ["gcc", *STRICT_FLAGS, f"-I{out}", *srcs, "-o", str(exe)], capture_output=True, text=True
    )
    assert res.returncode == 0, res.stderr
    run = subprocess.run([str(exe)], capture_output=True, text=True)
    assert run.returncode == 0, run.stdout


def test_manifest_reports_discretisation_and_quantisation(two_runs):
    """CT vs DT gap of the lab notch up to 2 w0 against scipy's prewarped bilinear transform,
    and the quantised poles beside the designed ones."""
    import math

    import numpy as np
    from scipy import signal

    manifest = json.loads((two_runs[0] / "q31" / "manifest.json").read_text())
    notch = next(f for f in manifest["filters"] if f["role"] == "notch")
    disc = notch["discretisation"]
    w0 = 285.0
    t = 1e-3
    s_zeros = np.roots([1.0, 0.0, w0**2])  # zn = 0
    s_poles = np.roots([1.0, 2 * 0.2 * w0, w0**2])
    fs_warp = w0 / (2.0 * math.tan(w0 * t / 2.0))  # prewarp at the notch frequency
    z, p, k = signal.bilinear_zpk(s_zeros, s_poles, 1.0, fs_warp)
    w = np.geomspace(disc["w_max_rad_s"] / 1000.0, disc["w_max_rad_s"], 4000)
    _, hc = signal.freqs_zpk(s_zeros, s_poles, 1.0, worN=w)
    _, hd = signal.freqz_zpk(z, p, k, worN=w * t)
    floor = 1e-5 * max(np.abs(hc).max(), np.abs(hd).max())
    ddb = np.abs(20 * np.log10(np.maximum(np.abs(hd), floor) / np.maximum(np.abs(hc), floor)))
    lab_w0 = 292.086  # twice the lab resonance is the upper end
    assert disc["w_max_rad_s"] == pytest.approx(2 * lab_w0, rel=1e-5)
    assert disc["max_db"] == pytest.approx(ddb.max(), abs=1e-3)
    quant = notch["quantisation"]
    poles = [r for r in quant["rows"] if r["kind"] == "pole"]
    assert len(poles) == 2 and quant["ok"]
    radius = float(np.abs(p).max())
    assert quant["max_pole_radius"] == pytest.approx(radius, abs=1e-7)
    for r in poles:
        assert r["designed_radius"] == pytest.approx(radius, rel=1e-9)
        assert r["quantised_damping"] == pytest.approx(r["designed_damping"], abs=1e-6)
