"""``recgen pdf``: the lab build's sheet as a PDF to sign (Chromium print, read back with poppler).

Uses the lab build shared with tests/commands/test_build.py. Checks: page 1 is the
technician summary and nothing else, with every CRC-32 of the coefficient
tables; the PDF text holds every CRC and every integer coefficient; the
sign-off block is at the end; no page is blank; and, in Chromium's print
layout of the same page at the A4 text width, no table is wider than the
page (none is clipped).
"""

from __future__ import annotations

import csv
import io
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from _chromium import ARGS
from cinfra import require

from recgen.cli import main
from recgen.sheet.pdf import normalise_dates

#: A4 (210 mm) minus the sheet's 12 mm side margins, in CSS pixels (96 per inch).
A4_TEXT_PX = (210 - 24) / 25.4 * 96


def _need(tool: str) -> None:
    require(tool)


@pytest.fixture(scope="module")
def printed(tmp_path_factory, lab_build):
    _need("chromium")
    _need("pdftotext")
    _need("pdfinfo")
    out = Path(lab_build["first"])
    pdf = tmp_path_factory.mktemp("pdf") / "lab.pdf"
    assert main(["pdf", str(out), "-o", str(pdf)]) == 0
    info = subprocess.run(["pdfinfo", str(pdf)], capture_output=True, text=True, check=True).stdout
    pages = int(re.search(r"^Pages:\s+(\d+)", info, re.M).group(1))

    def text(first: int, last: int) -> str:
        cmd = ["pdftotext", "-layout", "-f", str(first), "-l", str(last), str(pdf), "-"]
        return subprocess.run(cmd, capture_output=True, text=True, check=True).stdout

    rows = list(csv.DictReader(io.StringIO((out / "coefficients.csv").read_text())))
    return out, pdf, pages, text, rows


def test_page_one_is_the_technician_summary(printed):
    _, _, pages, text, rows = printed
    assert pages >= 4
    first = text(1, 1)
    assert first.lstrip().startswith("Technician summary: lab_15hp")
    assert "Coefficient sheet" not in first  # the sheet proper starts on page 2
    for crc in {r["table_crc32"] for r in rows}:
        assert crc in first
    assert "lab_15hp_notch_coeff_crc32()" in first and "p1658 = 45.35916 Hz" in first
    assert text(2, 2).lstrip().startswith("Coefficient sheet: lab_15hp")


def test_every_crc_and_integer_table_is_in_the_text(printed):
    _, _, pages, text, rows = printed
    whole = text(1, pages)
    for r in rows:
        assert r["table_crc32"] in whole
        if r["integer"]:
            assert r["integer"] in whole, r
    per_page = [text(i, i) for i in range(1, pages + 1)]
    assert all(p.strip() for p in per_page), "a blank page"
    tail = "".join(per_page[-3:])
    assert "Sign-off" in tail and tail.count("Signature") == 2 and "As found" in tail


def test_no_table_is_clipped(printed):
    out, *_ = printed
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright not installed")
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path=shutil.which("chromium"), headless=True, args=ARGS
        )
        try:
            page = browser.new_page(viewport={"width": int(A4_TEXT_PX), "height": 1000})
            page.emulate_media(media="print")
            page.goto((out / "sheet.html").as_uri())
            tables = page.evaluate("() => document.querySelectorAll('table').length")
            wide = page.evaluate(
                """() => [...document.querySelectorAll('table')]
                .map(t => ({id: (t.closest('section') || {}).id, caption: t.caption ?
                  t.caption.textContent.slice(0, 60) : t.className,
                  right: t.getBoundingClientRect().right, sw: t.scrollWidth,
                  cw: t.clientWidth}))
                .filter(t => t.right > document.documentElement.clientWidth + 0.5
                  || t.sw > t.cw + 1)"""
            )
        finally:
            browser.close()
    assert tables >= 20, tables  # the lab sheet has dozens: none found would prove nothing
    assert wide == []


def test_pdf_dates_are_fixed_and_bad_input_exits_2(tmp_path, capsys):
    raw = b"<</CreationDate (D:20261217185710+00'00')\n/ModDate (D:20261217185711+00'00')>>"
    fixed = normalise_dates(raw)
    assert len(fixed) == len(raw) and b"2026" not in fixed and fixed.count(b"D:20000101000000") == 2
    assert main(["pdf", str(tmp_path)]) == 2
    assert "holds no sheet.html" in capsys.readouterr().err
    (tmp_path / "sheet.html").write_text("<html></html>")
    mine = tmp_path / "mine.pdf"
    mine.write_text("the user's file")
    assert main(["pdf", str(tmp_path), "-o", str(mine)]) == 2
    assert mine.read_text() == "the user's file"
