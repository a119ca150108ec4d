"""sheet.html in headless Chromium: no console errors, prints to PDF with the numbers in it.

The sheet is the lab drive's real ``recgen build`` output (REC and notch,
four variants, measured-from-C Bode points), shared with tests/commands/test_build.py.
Chromium is driven by Python playwright with ``executable_path`` set to the
system ``chromium`` (no browser download), a fresh user-data dir and no
network services. The PDF (A4 and Letter) is read back with ``pdftotext``:
every integer coefficient, every float coefficient as printed, every CRC-32
of the coefficient tables and the config's sha256 must be in the text.
"""

from __future__ import annotations

import csv
import hashlib
import io
import shutil
import subprocess
from pathlib import Path

import pytest
from _chromium import ARGS
from cinfra import require

from recgen.io.resources import example_config


@pytest.fixture(scope="module")
def sheet(lab_build):
    out = Path(lab_build["first"])
    files = {n: (out / n).read_text() for n in ("sheet.html", "coefficients.csv")}
    return out, files


def _print(html_path, pdf_path, paper: str, user_dir) -> list[str]:
    """Load the page, collect console errors, print to PDF; returns the errors."""
    require("chromium")
    chromium = shutil.which("chromium")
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
    require("pdftotext")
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
    flat = text.replace("\n", "")
    assert "lab_15hp_notch" in text and "lab_15hp_rec" in text
    assert hashlib.sha256(Path(example_config("lab_15hp")).read_bytes()).hexdigest() in flat
    assert "How to use this sheet" in text and "Build status: PASS" in text
