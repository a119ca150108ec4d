"""The docs list everything (issue 27): every command in docs/commands.md's tables, every
drive-file section in docs/config.md's contents line, and every heading it links exists."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from recgen.config import SECTIONS

DOCS = Path(__file__).resolve().parents[2] / "docs"


def _commands() -> dict[str, argparse.ArgumentParser]:
    from recgen.cli import _build_parser

    parser = _build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(sub.choices)


def _anchor(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    text = heading.strip().lower().replace("`", "")
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def _anchors(md: str) -> set[str]:
    return {_anchor(h) for h in re.findall(r"^#+ (.+)$", md, re.M)}


def test_every_command_is_in_the_command_table_and_json_table():
    md = (DOCS / "commands.md").read_text(encoding="utf-8")
    table = md[: md.index("## Exit statuses")]
    listed = set(re.findall(r"^\| \[`recgen ([a-z-]+)`\]", table, re.M))
    commands = _commands()
    assert listed == set(commands)
    json_rows = set(re.findall(r"^\| `recgen ([a-z-]+) --json`", md, re.M))
    with_json = {
        name
        for name, p in commands.items()
        if any("--json" in a.option_strings for a in p._actions)
    }
    assert json_rows == with_json
    anchors = _anchors(md)
    for name in commands:
        assert f"recgen-{name}" in anchors, name


def test_every_section_is_in_the_config_contents_line():
    md = (DOCS / "config.md").read_text(encoding="utf-8")
    contents = md[md.index("Contents:") : md.index("## Values and units")]
    linked = re.findall(r"\]\(#([^)]+)\)", contents)
    for section in SECTIONS:
        assert any(a == section or a.startswith(f"{section}-") for a in linked), section
    anchors = _anchors(md)
    for anchor in linked:
        assert anchor in anchors, anchor
