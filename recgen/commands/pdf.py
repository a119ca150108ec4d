"""``recgen pdf DIR [-o FILE] [--paper {A4,Letter}]``: the sheet of a build as a PDF to sign."""

from __future__ import annotations

import argparse
from pathlib import Path

from recgen.core.errors import EXIT_OK, InputError

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``pdf`` sub-parser."""
    p = subparsers.add_parser(
        "pdf",
        help="print a build's sheet.html to PDF with headless Chromium (the sheet to sign)",
        description="Print DIR/sheet.html (a folder written by 'recgen build') to PDF with the "
        "system chromium. The technician summary is page 1, the sign-off block the last page.",
    )
    p.add_argument("directory", metavar="DIR", help="folder written by recgen build")
    p.add_argument(
        "-o",
        "--output",
        metavar="FILE",
        default=None,
        help="PDF file (default: DIR.pdf beside DIR)",
    )
    p.add_argument(
        "--paper", choices=("A4", "Letter"), default="A4", help="paper size (default A4)"
    )
    from recgen.io.progress import add_quiet_argument

    add_quiet_argument(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Check DIR and FILE, print, say where."""
    from recgen.io.atomic import check_file_target, path_errors
    from recgen.io.progress import Progress
    from recgen.sheet.pdf import find_chromium, is_recgen_pdf, print_pdf

    folder = Path(args.directory)
    html = folder / "sheet.html"
    if not html.is_file():
        raise InputError(f"{folder} holds no sheet.html: pass a folder written by recgen build")
    out = Path(args.output) if args.output else folder.resolve().with_suffix(".pdf")
    target = check_file_target(out, is_recgen_pdf)
    find_chromium()  # no browser: exit 2 before anything
    progress = Progress(total=1, command="pdf", quiet=getattr(args, "quiet", False))
    with (
        progress.stage("print the sheet in headless Chromium"),
        path_errors(target, "choose another -o file"),  # e.g. a full disk at the last write
    ):
        data = print_pdf(html, target, args.paper)
    print(f"recgen pdf: wrote {target} ({len(data)} bytes, {args.paper})")
    return EXIT_OK
