"""sheet.html in headless Chromium: no console errors, prints to PDF with the numbers in it.

Chromium is driven by Python playwright with ``executable_path`` set to the
system ``chromium`` (no browser download), a fresh user-data dir and no
network services. The PDF (A4 and Letter) is read back with ``pdftotext``:
every integer coefficient, every float coefficient as printed and every
CRC-32 of the coefficient tables must be in the text.
"""

from __future__ import annotations

import csv
import io
import math
import shutil
import subprocess

import pytest

from recgen.commands.common import load_drive
from recgen.discrete import discretize, to_sos
from recgen.filters import ContinuousFilter
from recgen.fixedpoint.formats import implement
from recgen.sheet.assemble import FilterBuild, SheetInputs, sheet_files
from recgen.stats import drive_statistics

ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
    "--disable-sync",
]


def _pair(w, zeta):
    p = complex(-zeta * w, w * math.sqrt(1.0 - zeta * zeta))
    return p, p.conjugate()


@pytest.fixture(scope="module")
def sheet(tmp_path_factory):
    drive = load_drive(None)
    notch = ContinuousFilter("notch", _pair(285.0, 0.0), _pair(285.0, 0.2), 1.0, 1e-3, 285.0, 2, 2)
    impls = tuple(implement(to_sos(discretize(notch)), v) for v in ("f64", "f32", "q31", "q15"))
    inputs = SheetInputs(
        drive=drive,
        design_sha256="f" * 64,
        variants=("f64", "f32", "q31", "q15"),
        statistics=drive_statistics(drive),
        filters=(FilterBuild("lab_15hp_notch", notch, impls),),
        verification_reason="not run in this test",
    )
    files = sheet_files(inputs)
    out = tmp_path_factory.mktemp("sheet")
    (out / "sheet.html").write_text(files["sheet.html"])
    return out, files


def _print(html_path, pdf_path, paper: str, user_dir) -> list[str]:
    """Load the page, collect console errors, print to PDF; returns the errors."""
    chromium = shutil.which("chromium")
    if chromium is None:
        pytest.skip("chromium not found: install the Debian package chromium")
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright not installed")
    errors: list[str] = []
    with sync_api.sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            str(user_dir), executable_path=chromium, headless=True, args=ARGS
        )
        try:
            page = ctx.new_page()
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on(
                "request",
                lambda r: (
                    errors.append(f"network request {r.url}")
                    if not r.url.startswith(("file:", "data:", "about:"))
                    else None
                ),
            )
            page.goto(html_path.as_uri())
            page.pdf(path=str(pdf_path), format=paper, print_background=True)
        finally:
            ctx.close()
    return errors


@pytest.mark.parametrize("paper", ["A4", "Letter"])
def test_pdf_holds_coefficients_and_crcs(sheet, tmp_path, paper):
    out, files = sheet
    pdf = tmp_path / f"sheet-{paper}.pdf"
    errors = _print(out / "sheet.html", pdf, paper, tmp_path / "profile")
    assert errors == []
    if shutil.which("pdftotext") is None:
        pytest.skip("pdftotext not found: install poppler-utils")
    text = subprocess.run(
        ["pdftotext", "-layout", str(pdf), "-"], capture_output=True, text=True, check=True
    ).stdout
    rows = list(csv.DictReader(io.StringIO(files["coefficients.csv"])))
    assert rows
    for r in rows:
        assert r["table_crc32"] in text
        if r["integer"]:
            assert r["integer"] in text, r
        elif r["q_format"] != "int32":
            assert r["value"] in text, r
    assert "lab_15hp_notch" in text and "f" * 64 in text.replace("\n", "")
