"""Print ``sheet.html`` to PDF with headless Chromium (the sheet to sign).

The system ``chromium`` prints the page itself (``--print-to-pdf``), so no
Python browser driver is needed at run time. The paper size is set by a
``@page { size: ... }`` rule added to a scratch copy of the page; the
sheet's own print styles do the rest (page breaks, repeated table headers).
Chromium stamps the time of printing into the PDF's CreationDate/ModDate;
they are replaced by a fixed date of the same length, so the same sheet
gives the same PDF bytes on the same Chromium.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

from recgen.core.errors import DesignError, InputError
from recgen.io import swap

__all__ = ["PAPERS", "print_pdf", "find_chromium", "normalise_dates", "is_recgen_pdf"]

PAPERS = ("A4", "Letter")
_CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "chrome")
_DATE = re.compile(rb"/(CreationDate|ModDate) \(D:(\d{14})([^)]*)\)")
_FIXED = b"20000101000000"
_ARGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--no-pdf-header-footer",
)


def find_chromium() -> str:
    """Path of a Chromium-family browser, or InputError with the fix."""
    for name in _CHROMIUM_NAMES:
        path = shutil.which(name)
        if path:
            return path
    raise InputError(
        "no chromium found on PATH: install it (Debian: apt install chromium) to print the sheet"
    )


def normalise_dates(pdf: bytes) -> bytes:
    """Replace the print time in the PDF's Info dictionary by a fixed date (same length)."""
    return _DATE.sub(lambda m: b"/" + m.group(1) + b" (D:" + _FIXED + m.group(3) + b")", pdf)


def print_pdf(html: Path, pdf: Path, paper: str = "A4", timeout: float = 120.0) -> bytes:
    """Print ``html`` to ``pdf`` on ``paper``; returns the PDF bytes (written atomically)."""
    if paper not in PAPERS:
        raise InputError(f"--paper {paper!r} is unknown: use {' or '.join(PAPERS)}")
    chromium = find_chromium()
    text = html.read_text(encoding="utf-8")
    page_rule = f"<style>@page {{ size: {paper}; }}</style>"
    text = (
        text.replace("</head>", page_rule + "</head>", 1) if "</head>" in text else page_rule + text
    )

    scratch = Path(tempfile.gettempdir())
    swap.sweep_scratch(scratch, "pdf")  # a killed print's copy and browser profile
    with (
        swap.scratch_errors(scratch, "the printed sheet"),
        tempfile.TemporaryDirectory(prefix=swap.scratch_prefix("pdf")) as tmp,
    ):
        src = Path(tmp) / "sheet.html"
        src.write_text(text, encoding="utf-8")
        out = Path(tmp) / "sheet.pdf"
        cmd = [
            chromium,
            *_ARGS,
            f"--user-data-dir={Path(tmp) / 'profile'}",
            f"--print-to-pdf={out}",
            src.as_uri(),
        ]
        try:
            run = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            raise DesignError(f"chromium did not print {html} within {timeout:g} s") from None
        if run.returncode != 0 or not out.is_file():
            last = (run.stderr.strip().splitlines() or ["no output"])[-1]
            raise DesignError(f"chromium could not print {html}: {last}")
        data = normalise_dates(out.read_bytes())
    _write_bytes(pdf, data)
    return data


def is_recgen_pdf(path: Path) -> bool:
    """A PDF this module wrote (its dates carry the fixed stamp), safe to replace."""
    try:
        head = path.read_bytes()
    except OSError:
        return False
    return head.startswith(b"%PDF") and b"(D:" + _FIXED in head


def _write_bytes(path: Path, data: bytes) -> None:
    """Temporary file beside ``path``, then a rename: never a half-written PDF."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
