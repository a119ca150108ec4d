"""Headless chromium's command-line flags, shared by test_browser and test_pdf.

No sandbox, GPU, network or first-run work: the sheet is a local file, printed
or scripted in a throw-away profile.
"""

from __future__ import annotations

__all__ = ["ARGS"]

ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
    "--disable-sync",
]
