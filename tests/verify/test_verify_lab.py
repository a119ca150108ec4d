"""Lab REC and lab notch, all four variants, generated, compiled (gcc, clang) and verified.

Generated once per session and verified once per session (both compilers);
the individual tests read the report. Independent references: scipy's own
bilinear transform for the frequency response, scipy's ``sosfilt`` for the
float64 design, the integer model for bit-exactness (which in turn the C
checks), and the thesis' lab notch numbers.
"""

from __future__ import annotations

import math
import shutil
import subprocess

import numpy as np
import pytest
from _shared import build_group
from _shared_builds import shared_example_build
from scipy import signal

from recgen.cli import main
from recgen.verify.build import STRICT_FLAGS, find_compiler
from recgen.verify.run import find_variant_dirs, verify_directory

VARIANTS = ("f64", "f32", "q31", "q15")


@pytest.fixture(scope="module")
def lab_dir(lab_generate):
    """``recgen generate --variant all`` of the bundled lab drive (conftest, read-only)."""
    return lab_generate


def _filters(report, variant=None):
    return [f for f in report["filters"] if variant is None or f["variant"] == variant]


def test_every_check_passes(lab_report):
    """8 filters (REC + notch x 4 variants), each passing every check of the runner."""
    assert len(lab_report["filters"]) == 8
    for f in lab_report["filters"]:
        assert f["passed"], (f["name"], f["variant"], f["failures"])
    assert lab_report["passed"]


@pytest.mark.parametrize("cc", ["gcc", "clang"])
def test_compiles_under_strict_flags(lab_report, cc):
    """Every variant compiled with the strict flags by gcc and by clang."""
    if find_compiler(cc) is None:
        pytest.skip(f"{cc} not found: install {cc}")
    notes = [n for n in lab_report["compilers"] if n["compiler"] == cc]
    assert sorted(n["variant"] for n in notes) == sorted(VARIANTS)
    for n in notes:
        assert n["status"] == "ok", n.get("log")
        assert set(STRICT_FLAGS) <= set(n["flags"])
        assert "-Werror" in n["flags"] and "-Wconversion" in n["flags"]


@pytest.mark.parametrize("variant", ["q31", "q15"])
def test_fixed_point_bit_exact(lab_report, variant):
    """C == integer model on >= 1e5 samples of each of the five stimulus kinds."""
    for f in _filters(lab_report, variant):
        assert f["bit_exact"] is True
        assert set(f["stimuli"]) == {"random", "steps", "impulses", "chirp", "worst_case"}
        for kind, rec in f["stimuli"].items():
            assert rec["samples"] >= 100_000, kind
            assert rec["bit_exact"], (f["name"], kind, rec.get("first_mismatch"))
        assert f["checks"]["compilers_agree"]


@pytest.mark.parametrize("variant", ["f64", "f32", "q31"])
def test_frequency_response_within_tolerance(lab_report, variant):
    """Sine fits at >= 50 points, 0.5 Hz to 0.45 fs: within 0.01 dB and 0.1 deg."""
    for f in _filters(lab_report, variant):
        fr = f["fr"]
        assert fr["points"] >= 50
        assert fr["f_min_hz"] == pytest.approx(0.5)
        assert fr["f_max_hz"] == pytest.approx(0.45 / 1e-3)
        assert f["fr_max_db_error"] <= 0.01 and f["fr_max_deg_error"] <= 0.1


def test_q15_frequency_response_reported(lab_report):
    """q15 is reported (16-bit data); on the lab filters it is still within 0.01 dB / 0.1 deg."""
    for f in _filters(lab_report, "q15"):
        assert math.isfinite(f["fr_max_db_error"]) and math.isfinite(f["fr_max_deg_error"])
        assert f["fr_max_db_error"] < 0.01 and f["fr_max_deg_error"] < 0.1


def test_overflow_proof_is_tight_and_holds(lab_report):
    """Proved overflow-free; worst-case input reaches >= 90 % of a bound; none exceeds one."""
    for v in ("q31", "q15"):
        for f in _filters(lab_report, v):
            assert f["overflow_free"] is True
            assert f["bounds_hold"] is True
            assert f["worst_case_reach"] >= 0.9
            assert f["headroom_bits"] >= 0.0
            assert f["headroom_bits"] == min(
                h for k, h in f["headroom_bits_per_node"].items() if k != "out"
            )


def test_limit_cycles_and_steady_start(lab_report):
    """q15 settles to <= 1 LSB after a full-scale impulse; init_steady never moves the output."""
    for f in _filters(lab_report):
        lc = f["limit_cycle"]
        assert lc["passed"] and lc["max_pu"] <= lc["bound_pu"]
        if f["variant"] in ("f64", "f32"):  # floats have no LSB: bounds in pu, derived
            assert lc["max_lsb"] is None and f["max_error_lsb"] is None
            assert "R(u)" in lc["formula"]
            for c in f["init_steady"]["cases"]:
                assert 0.0 < c["dc_error_bound_pu"] < 1e-3
                assert c["dc_error_pu"] <= c["dc_error_bound_pu"]
        if f["variant"] == "q15":
            assert lc["bound_lsb"] == 1.0 and lc["max_lsb"] <= 1.0
        if f["variant"] in ("q31", "q15"):
            assert f["init_steady"]["passed"]
            assert all(c["max_deviation_lsb"] == 0.0 for c in f["init_steady"]["cases"])


def test_q15_error_near_output_rounding(lab_report):
    """q15 RMS error vs float64 within 2x the output-rounding floor (1/sqrt(12) = 0.289 LSB)."""
    floor = 1.0 / math.sqrt(12.0)
    for f in _filters(lab_report, "q15"):
        assert f["stimuli"]["random"]["rms_error_lsb"] < 2.0 * floor


def _scipy_notch_response(freqs_hz):
    """Lab notch discretised by scipy (bilinear_zpk at the prewarped fs): independent of recgen."""
    w, t = 285.0, 1e-3
    z = [1j * w, -1j * w]
    p = np.roots([1.0, 2 * 0.2 * w, w * w])
    fs = w / (2.0 * math.tan(w * t / 2.0))
    zd, pd, kd = signal.bilinear_zpk(z, p, 1.0, fs)
    _, h = signal.freqz_zpk(zd, pd, kd, worN=np.asarray(freqs_hz), fs=1.0 / t)
    return h


def test_notch_response_matches_scipy_bilinear(lab_dir, tmp_path):
    """The compiled f64 notch's sine-fit response equals scipy's bilinear notch to 1e-6 dB."""
    from recgen.verify import checks
    from recgen.verify.build import FilterApi, compile_filters

    if find_compiler("gcc") is None:
        pytest.skip("gcc not found: install gcc")
    src = lab_dir / "f64"
    b = compile_filters(
        src, [FilterApi("lab_15hp_notch", "f64", "lab_15hp_notch.h", "lab_15hp_notch.c")], tmp_path
    )
    f = b.filters["lab_15hp_notch"]
    freqs = checks.fr_frequencies(1e-3, 50)
    meas = checks.sine_fit_response(f.run, freqs, 1e-3, np.ones(freqs.size), 2000)
    err = checks.fr_errors(meas, _scipy_notch_response(freqs), freqs)
    assert err.max_db < 1e-6 and err.max_deg < 1e-5


def test_both_headers_in_one_file(lab_dir, tmp_path):
    """A user file including both filters' headers compiles, links and runs, per variant."""
    ccs = [c for c in ("gcc", "clang") if find_compiler(c)]
    if not ccs:
        pytest.skip("no C compiler found: install gcc")
    types = {"f64": "double", "f32": "float", "q31": "int32_t", "q15": "int16_t"}
    for v in VARIANTS:
        d = lab_dir / v
        main_c = tmp_path / f"main_{v}.c"
        t = types[v]
        main_c.write_text(
            "#include <stddef.h>\n#include <stdint.h>\n"
            '#include "lab_15hp_rec.h"\n#include "lab_15hp_notch.h"\n'
            "int main(void) {\n"
            "    lab_15hp_rec_state_t r; lab_15hp_notch_state_t n;\n"
            f"    {t} x[4] = {{0, 1, 0, 0}}; {t} y[4];\n"
            "    lab_15hp_rec_init(&r); lab_15hp_notch_init_steady(&n, x[0]);\n"
            "    lab_15hp_rec_process(&r, x, y, 4);\n"
            "    (void)lab_15hp_notch_step(&n, y[0]);\n"
            "    return 0;\n}\n"
        )
        for cc in ccs:
            exe = tmp_path / f"main_{v}_{cc}"
            cmd = [cc, *STRICT_FLAGS, f"-I{d}", str(main_c), str(d / "lab_15hp_rec.c"),
                   str(d / "lab_15hp_notch.c"), "-o", str(exe)]  # fmt: skip
            res = subprocess.run(cmd, capture_output=True, text=True, check=False)
            assert res.returncode == 0, res.stderr
            assert subprocess.run([str(exe)], check=False).returncode == 0


def test_verify_cli_json_contract(lab_dir, capsys):
    """``recgen verify DIR --json`` exits 0 and carries the contract's fields per filter."""
    import json

    if find_compiler("gcc") is None:
        pytest.skip("gcc not found: install gcc")
    rc = main(["verify", str(lab_dir / "q15"), "--json", "--cc", "gcc", "--samples", "4000"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0
    keys = {"name", "variant", "bit_exact", "samples", "max_abs_error", "rms_error",
            "rms_error_lsb", "fr_max_db_error", "fr_max_deg_error", "overflow_free",
            "headroom_bits", "headroom_bits_per_node", "limit_cycle", "init_steady",
            "compilers"}  # fmt: skip
    assert [f["name"] for f in out["filters"]] == ["lab_15hp_rec", "lab_15hp_notch"]
    for f in out["filters"]:
        assert keys <= set(f)
        assert f["variant"] == "q15" and f["samples"] == 5 * 4000


def test_verify_catches_a_changed_coefficient(lab_dir, tmp_path, capsys):
    """Editing one coefficient in the emitted C: verify exits 1 (files, CRC and bit-exact fail)."""
    if find_compiler("gcc") is None:
        pytest.skip("gcc not found: install gcc")
    d = tmp_path / "q15"
    shutil.copytree(lab_dir / "q15", d)
    c = d / "lab_15hp_notch.c"
    text = c.read_text()
    i = text.index("static const int32_t")
    j = text.index("\n", text.index("{", i)) + 1  # first table line
    line_end = text.index("\n", j)
    line = text[j:line_end]
    num = line.strip().split(",")[0]
    new = str(int(num) + 1)
    c.write_text(text[:j] + line.replace(num, new, 1) + text[line_end:])
    rc = main(["verify", str(d), "--cc", "gcc", "--samples", "2000"])
    out, err = capsys.readouterr()
    assert rc == 1
    assert "files:" in out and "bit_exact" in out
    # each failure is one sentence on stderr: filter, variant, check, what, meaning, change
    failed = [x for x in err.splitlines() if x.startswith("recgen verify: FAILED: ")]
    assert failed and all(x.endswith(".") and "{" not in x for x in failed)
    bit = next(x for x in failed if "lab_15hp_notch [q15] bit_exact:" in x)
    # the edit's consequence, naming the file, never a bug report; the REC is not failed
    assert "lab_15hp_notch.c differs from its manifest: regenerate or restore" in bit
    assert not any("recgen bug" in x or "lab_15hp_rec" in x for x in failed)


def test_find_variant_dirs(lab_dir):
    """The parent folder yields its four variant folders in name order."""
    assert [vd.manifest["variant"] for vd in find_variant_dirs(lab_dir)] == sorted(VARIANTS)


@build_group("mill_stand")
def test_mill_q31_verifies_with_negative_output_gain(tmp_path_factory):
    """Mill REC (DC block, negative output-stage gain): limit-cycle bound from |gain|, passes."""
    if find_compiler("gcc") is None:
        pytest.skip("gcc not found: install gcc")
    # the q31 folder of the session's mill-stand build (tests/support/_shared_builds.py), verified
    # again here on its own with gcc
    _, out = shared_example_build(tmp_path_factory, "mill_stand")
    report = verify_directory(out / "q31", compilers=("gcc",), samples=2000)
    for f in report["filters"]:
        assert f["passed"], f["failures"]
        lc = f["limit_cycle"]
        # q31 with every residue carried on: the output rounding (1/2) plus 2**-q terms
        # scaled by |gain| (a negative gain taken as is would pull it below 1/2)
        assert 0.5 <= lc["rounding_error_bound_lsb"] <= 0.501
        assert lc["max_lsb"] <= lc["bound_lsb"]


def test_verify_bad_directory_exit_2(tmp_path, capsys):
    """DIR without a manifest (or too few samples): exit 2 with a message, no traceback."""
    assert main(["verify", str(tmp_path)]) == 2
    assert "manifest.json" in capsys.readouterr().err
    assert main(["verify", str(tmp_path / "missing")]) == 2
    assert "not a directory" in capsys.readouterr().err
    assert main(["verify", str(tmp_path), "--samples", "10"]) == 2
    assert "--samples" in capsys.readouterr().err


def test_rec_response_matches_scipy_bilinear(lab_dir, tmp_path):
    """The compiled f64 lab REC's sine-fit response equals scipy's prewarped bilinear transform
    of the designed zpk (the REC whose poles test_rec holds to the thesis) to 1e-6 dB / 1e-5 deg.

    The report's own fr check compares against recgen's discretisation; this one does not.
    """
    from recgen.commands.common import load_drive
    from recgen.design.rec import design_rec
    from recgen.verify import checks
    from recgen.verify.build import FilterApi, compile_filters

    if find_compiler("gcc") is None:
        pytest.skip("gcc not found: install gcc")
    cf = design_rec(load_drive(None)).filter
    t, wp = cf.sample_time, cf.prewarp
    assert t == 1e-3 and wp == pytest.approx(292.09, abs=0.01)  # prewarped at w0
    zd, pd, kd = signal.bilinear_zpk(cf.zeros, cf.poles, cf.gain, wp / (2.0 * math.tan(wp * t / 2)))
    freqs = checks.fr_frequencies(t, 50)
    _, ref = signal.freqz_zpk(zd, pd, kd, worN=freqs, fs=1.0 / t)
    amp = np.full(freqs.size, 0.3 / np.max(np.abs(ref)))  # peak output 0.3 pu < 0.67 clamp
    src = lab_dir / "f64"
    b = compile_filters(
        src, [FilterApi("lab_15hp_rec", "f64", "lab_15hp_rec.h", "lab_15hp_rec.c")], tmp_path
    )
    meas = checks.sine_fit_response(b.filters["lab_15hp_rec"].run, freqs, t, amp, 2000)
    err = checks.fr_errors(meas, ref, freqs)
    assert err.max_db < 1e-6 and err.max_deg < 1e-5
    # and the DC end keeps the estimator-dynamics REC's gain -k y(0) = -0.55 x -0.51 (thesis)
    assert ref[0].real == pytest.approx(0.55 * 0.51, rel=0.03)


def test_text_report_floats_in_pu_and_no_overflow_claim(lab_report):
    """Float blocks: overflow n/a (as the sheet says), bounds in pu, not a word the type lacks."""
    from recgen.verify.report import to_text

    text = to_text(lab_report)
    blocks = text.split("\n\n")
    floats = [b for b in blocks if b.startswith(("lab_15hp_rec [f", "lab_15hp_notch [f"))]
    assert len(floats) == 4
    for b in floats:
        assert "overflow: n/a (float)" in b and "proved free" not in b
        assert "LSB" not in b and "unit roundoff u" in b
    fixed = [b for b in blocks if "[q31]" in b.splitlines()[0]]
    assert fixed and all("overflow: proved free yes" in b for b in fixed)
