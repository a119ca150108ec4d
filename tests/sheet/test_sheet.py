"""The coefficient sheet from small hand-built inputs (no REC design, no compiler).

The lab notch (285 rad/s, zn 0, z0 0.2, 1 ms, prewarped at 285 rad/s) is
discretised here independently with scipy (bilinear_zpk, zpk2sos) and
quantised by the stated rule (smallest shift s with every word in int32 and
sum |word| <= 2**32 - 1, word = round(c 2**(31-s))); the sheet's CSV, JSON
and HTML must carry exactly those integers and the zlib CRC-32 of their
little-endian int32 bytes.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import re

import jinja2
import numpy as np
import pytest
from _crc import DTYPE, table_crc
from _markdown import gfm_problems
from scipy import signal

from recgen.commands.common import load_drive
from recgen.core.drive_form import drive_sections
from recgen.core.filters import ContinuousFilter, FilterIO
from recgen.design.curves import root_loci, torque_responses
from recgen.design.loop_vetting import vet_drive
from recgen.discrete import discretize, to_sos
from recgen.fixedpoint import implement
from recgen.models.stats import drive_statistics
from recgen.sheet.assemble import FilterBuild, SheetInputs, sheet_files
from recgen.sheet.render import fmt, render_sheet
from recgen.stages import VerifyReport

W_N, Z_N, Z_D, T = 285.0, 0.0, 0.2, 1e-3


def _pair(w: float, zeta: float) -> tuple[complex, complex]:
    p = complex(-zeta * w, w * math.sqrt(1.0 - zeta * zeta))
    return p, p.conjugate()


def _notch() -> ContinuousFilter:
    io = FilterIO("notch", T, 2.0, 2.0, prewarp=W_N)
    return ContinuousFilter(_pair(W_N, Z_N), _pair(W_N, Z_D), 1.0, io)


@pytest.fixture(scope="module")
def build():
    drive = load_drive(None)
    notch = _notch()
    impls = tuple(implement(to_sos(discretize(notch)), v) for v in ("f64", "f32", "q31", "q15"))
    loops = vet_drive(drive, None, 1.0, notch)
    inputs = SheetInputs(
        drive=drive,
        design_sha256="0" * 64,
        variants=("f64", "f32", "q31", "q15"),
        statistics=drive_statistics(drive),
        filters=(FilterBuild("lab_15hp_notch", notch, impls),),
        loops=loops,
        loci=(root_loci(drive, None, 1.0, "none"), root_loci(drive, notch, 1.0, "notch")),
        torque=torque_responses(drive, [lp for lp in loops if lp.configured], {"notch": notch}),
        verification=VerifyReport.not_run("not run in this test"),
    )
    return inputs, sheet_files(inputs)


def _scipy_notch(w: np.ndarray) -> np.ndarray:
    """The lab notch discretised independently: scipy bilinear_zpk, prewarped at 285 rad/s."""
    k = W_N / math.tan(W_N * T / 2.0)  # s = k (z-1)/(z+1)
    z, p, g = signal.bilinear_zpk(_pair(W_N, Z_N), _pair(W_N, Z_D), 1.0, fs=k / 2.0)
    return signal.freqz_zpk(z, p, g, worN=w * T)[1]


def _sheet_response(rows: list[dict], w: np.ndarray, ifs: float, ofs: float) -> np.ndarray:
    """pu -> pu response rebuilt from the CSV's float values alone."""
    zinv = np.exp(-1j * w * T)
    h = np.ones_like(zinv)
    sections = sorted({r["section"] for r in rows if r["section"].startswith("s")})
    for sec in sections:
        c = {r["name"]: float(r["value"]) for r in rows if r["section"] == sec}
        h *= (c["b0"] + c["b1"] * zinv + c["b2"] * zinv**2) / (
            1.0 + c["a1"] * zinv + c["a2"] * zinv**2
        )
    gain = float(next(r["value"] for r in rows if r["section"] == "out" and r["name"] == "gain"))
    fixed = rows[0]["integer"] != ""
    return h * gain * (ofs / ifs if fixed else 1.0)


def test_files_are_the_four_artefacts(build):
    _, files = build
    vendor = [f"vendor_{f}.csv" for f in ("abb", "beckhoff", "rockwell", "sinamics")]
    assert (
        sorted(files)
        == ["coefficients.csv", "coefficients.json", "sheet.html", "sheet.md"] + vendor
    )
    assert "p1658" in files["sheet.html"] and "Filter 1 Bandwidth" in files["sheet.md"]


def test_csv_values_give_the_independent_notch(build):
    _, files = build
    rows = list(csv.DictReader(io.StringIO(files["coefficients.csv"])))
    w = 2 * math.pi * np.geomspace(0.5, 450.0, 200)
    ref = _scipy_notch(w)
    tol = {"f64": 1e-12, "f32": 1e-6, "q31": 1e-7, "q15": 1e-7}  # coefficient quantisation
    for variant, t in tol.items():
        mine = [r for r in rows if r["variant"] == variant]
        h = _sheet_response(mine, w, 2.0, 2.0)
        assert np.max(np.abs(h - ref)) < t * 10, variant  # |H| <= 1: absolute error


def test_csv_integers_are_the_q_format_words(build):
    _, files = build
    rows = list(csv.DictReader(io.StringIO(files["coefficients.csv"])))
    for variant in ("q31", "q15"):
        mine = [r for r in rows if r["variant"] == variant]
        assert [r["name"] for r in mine[:6]] == ["b0", "b1", "b2", "a1", "a2", "shift"]
        for r in mine:
            if r["frac_bits"]:  # a coefficient: word = value * 2**frac exactly
                assert int(r["integer"]) == float(r["value"]) * 2 ** int(r["frac_bits"])
                assert r["q_format"] == f"Q{31 - int(r['frac_bits'])}.{r['frac_bits']}"
                assert -(2**31) <= int(r["integer"]) < 2**31
        ints = [int(r["integer"]) for r in mine]
        crc = table_crc(variant, ints)
        assert {r["table_crc32"] for r in mine} == {f"0x{crc:08X}"}


def test_float_crc_is_over_ieee_bytes(build):
    _, files = build
    rows = list(csv.DictReader(io.StringIO(files["coefficients.csv"])))
    for variant, dtype in (("f64", "<f8"), ("f32", "<f4")):
        mine = [r for r in rows if r["variant"] == variant]
        values = [float(r["value"]) for r in mine]
        assert dtype == DTYPE[variant]
        crc = table_crc(variant, values)
        assert mine[0]["table_crc32"] == f"0x{crc:08X}"


def test_json_matches_csv(build):
    _, files = build
    doc = json.loads(files["coefficients.json"])
    assert doc["drive"] == "lab_15hp" and doc["design_sha256"] == "0" * 64
    rows = list(csv.DictReader(io.StringIO(files["coefficients.csv"])))
    for t in doc["tables"]:
        mine = [r for r in rows if r["variant"] == t["variant"]]
        flat = [c for s in t["sections"] for c in s["coefficients"]]
        assert [c["name"] for c in flat] == [r["name"] for r in mine]
        assert t["crc32"] == mine[0]["table_crc32"]
        assert t["crc32_int"] == int(mine[0]["table_crc32"], 16)


def test_sheet_shows_coefficients_crcs_and_drive_form(build):
    _, files = build
    html, md = files["sheet.html"], files["sheet.md"]
    rows = list(csv.DictReader(io.StringIO(files["coefficients.csv"])))
    for text in (html, md):
        for r in rows:
            if r["integer"]:
                assert f">{r['integer']}<" in text or f"| {r['integer']} |" in text
        for crc in {r["table_crc32"] for r in rows}:
            assert crc in text
        # drive form: 285 rad/s = 45.359 Hz, numerator damping 0, denominator 0.2
        assert fmt(W_N / (2 * math.pi), 5) == "45.359"
        assert "45.359" in text
        assert "SUBTRACTED" in text  # the sign convention is written out
        assert "lab_15hp" in text and "0" * 64 in text
        assert "87.7 lbf*in*s^2" in text  # inputs as written
    # per-unit J1 = 87.7 in-lbf-s^2 * 0.1129848 * w_b / T_b (domain brief)
    j1 = 87.7 * 0.1129848290276167 * (150 * 2 * math.pi / 60) / (6593 * 0.1129848290276167)
    assert fmt(j1, 6) in html


def test_campbell_in_sheet(build):
    _, files = build
    # lab: 150 rpm x 2 pole pairs = 5 Hz at 1 pu; open loop w0 = 46.49 Hz -> x6 at 1.55 pu
    assert "<strong>5&nbsp;Hz</strong>" in files["sheet.html"]
    assert "1.55 pu" in files["sheet.html"]


def test_html_is_self_contained(build):
    _, files = build
    html = files["sheet.html"]
    assert not re.search(r"""(src|href)=["']?(https?:)?//""", html)
    assert "@page" in html and "<script" not in html
    assert html.count("<svg") >= 4  # Bode, z-plane, closed loop, loci
    ids = re.findall(r'\bid="([^"]+)"', html)
    assert len(ids) == len(set(ids))  # plots' ids prefixed: no clashes


def test_deterministic(build):
    inputs, files = build
    again = sheet_files(inputs)
    assert again == files


def test_strict_undefined():
    with pytest.raises(jinja2.UndefinedError):
        render_sheet({"title": "x"})


def test_drive_form_says_what_does_not_fit():
    # -5 s (s + 80) / ((s + 300)(s^2 + 2 0.3 600 s + 600^2)(s + 100)): zero at DC,
    # negative gain, a real pair of poles with one zero
    f = ContinuousFilter(
        (0j, -80 + 0j), (-300 + 0j, *_pair(600.0, 0.3), -100 + 0j), -5.0e5, FilterIO("rec", T, 2, 1)
    )
    sections, gain, notes = drive_sections(f)
    assert len(sections) == 2
    fits = [s for s in sections if s.fits]
    assert not fits or all(s.kind == "lowpass2" for s in fits)
    assert any("zero at DC" in s.note for s in sections)
    assert any("negative gain" in n for n in notes)
    # the lab notch fits exactly: unity DC gain, 45.359 Hz both, damping 0 and 0.2
    (s,) = drive_sections(_notch())[0]
    assert s.fits and s.kind == "general"
    assert s.numerator_hz == pytest.approx(W_N / (2 * math.pi), rel=1e-12)
    assert s.denominator_hz == pytest.approx(W_N / (2 * math.pi), rel=1e-12)
    assert s.numerator_damping == pytest.approx(0.0, abs=1e-12)
    assert s.denominator_damping == pytest.approx(Z_D, rel=1e-12)
    # first-order leftover
    lp = ContinuousFilter((), (-50 + 0j,), 50.0, FilterIO("rec", T, 1, 1))
    (s1,) = drive_sections(lp)[0]
    assert not s1.fits and "first-order leftover" in s1.note


def test_gfm_checker_finds_the_classic_mistakes():
    assert gfm_problems("# T\n\nText\n| a | b |\n|---|---|\n| 1 | 2 |\n") == [
        "line 4: '| a | b |': table not preceded by a blank line"
    ]
    assert gfm_problems("# T\n\n| a | b |\n|---|---|\n| 1 | 2 | 3 |\nmore\n") == [
        "line 5: 3 cells, header has 2",
        "line 6: text directly after a table joins it",
    ]
    assert gfm_problems("x lbf*in*s^2\n") == ["line 1: 'x lbf*in*s^2': unescaped *"]
    assert gfm_problems("**PASS** `a*b` \\*\n\n| a \\| b |\n|---|\n") == []


def test_markdown_is_well_formed(build):
    _, files = build
    assert gfm_problems(files["sheet.md"]) == []


def test_failed_build_sheet_leads_with_the_failures(build):
    # a FAIL sheet: failures (with Markdown specials in them) at the top, still well formed
    inputs, _ = build
    failed = dataclasses.replace(
        inputs,
        failures=("verify x [q15]: fr: 0.9 dB | 4 deg exceed 0.5 dB * 3 deg", "<PREFIX> bad"),
        warnings=("rec loop: least damping 0.19 under rec.damping_floor 0.2",),
        config_name="site_a.toml",
        config_sha256="ab" * 32,
    )
    files = sheet_files(failed)
    md, html = files["sheet.md"], files["sheet.html"]
    assert gfm_problems(md) == []
    head = md.split("## 1 Design inputs")[0]
    assert "**FAIL**" in head and "Do not commission" in head
    assert "- FAILED: verify x \\[q15\\]" not in head  # brackets are left alone
    assert "0.9 dB \\| 4 deg exceed 0.5 dB \\* 3 deg" in head
    assert "rec.damping_floor" in head and "site_a.toml" in head and "ab" * 32 in head
    top = html.split('id="inputs"')[0]
    assert 'class="failbox"' in top and "0.9 dB | 4 deg" in top and "&lt;PREFIX&gt; bad" in top
    assert "Do not commission" in top and "site_a.toml" in top


def _core_entries() -> list[dict]:
    """A ``recgen build --core`` report part: bit-exact, not buildable, and skipped filters."""
    base = {"core": "cortex-m4f", "filter": "lab_15hp_notch", "opt": "-O2",
            "compiler": "arm-none-eabi-gcc (test) 12.2"}  # fmt: skip
    return [
        {**base, "variant": "q31", "bit_exact": True, "samples": 160, "worst_case_inputs": 2,
         "process_instructions_per_sample": 49.53, "process_cycles_per_sample": 56.8,
         "step_instructions_per_call": 58.61, "step_cycles_per_call": 89.8, "code_bytes": 1336},
        {**base, "variant": "f32", "bit_exact": False, "error": "x.c:3: error: expected ';'"},
        {**base, "variant": "f64", "skipped": "not run: the cortex-m4f has a single-precision "
         "FPU only"},
    ]  # fmt: skip


def test_sheet_shows_the_core_run_and_the_measured_dial_cost(build):
    """--core on the sheet: the table, the failed and skipped rows, the dial's measured cell."""
    from recgen.cortexm.oncore import failures
    from recgen.stages import VerifyReport

    inputs, _ = build
    entries = _core_entries()
    report = VerifyReport(passed=False, cortex_m=tuple(entries),
                          cortex_m_failures=tuple(failures(entries)))  # fmt: skip
    files = sheet_files(dataclasses.replace(inputs, verification=report))
    md, html = files["sheet.md"], files["sheet.html"]
    assert gfm_problems(md) == []
    assert "arm-none-eabi-gcc (test) 12.2" in md and "arm-none-eabi-gcc (test) 12.2" in html
    assert "| cortex-m4f | `lab_15hp_notch` | q31 | yes | 58.6 | 89.8 | 49.5 | 56.8 | 1336 |" in md
    assert "| cortex-m4f | `lab_15hp_notch` | f32 | NO (x.c:3: error: expected ';') |" in md
    assert "single-precision FPU only" in md
    assert "lab_15hp_notch [f32] on the cortex-m4f (emulated, -O2): did not cross-compile" in md
    # the dial: the q31 plan in the C carries its measured cost, no other plan does
    q31 = md.split("Accuracy/cost dial, variant `q31`")[1].split("####")[0]
    rows = [ln.split(" | ") for ln in q31.splitlines() if ln.startswith("| ") and "---" not in ln]
    measured = [r for r in rows[1:] if r[3].strip()]  # the measured column, header skipped
    assert len(measured) == 1 and measured[0][3] == "49.5" and "in the C" in measured[0][4]
    assert "M4F instr/sample (measured)" in html


def test_verify_text_reports_the_core_run():
    from recgen.cortexm.oncore import failures
    from recgen.verify.report import to_text

    entries = _core_entries()
    text = to_text({"directory": "d", "compilers": [], "filters": [], "passed": False,
                    "cortex_m": entries, "cortex_m_failures": failures(entries)})  # fmt: skip
    assert "arm-none-eabi-gcc (test) 12.2" in text
    assert "lab_15hp_notch [q31] -O2: bit-exact vs reference model: yes; _step 58.6" in text
    assert "[f32] -O2: FAILED: did not cross-compile or run: x.c:3: error" in text
    assert "[f64]: skipped (not run" in text
    verdict = "FAIL: 0 of 0 filters pass every check; 1 differ on an emulated core"
    assert text.rstrip().endswith(verdict)
