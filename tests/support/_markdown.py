"""A GitHub-flavoured Markdown block checker for the generated sheet.md (test helper)."""

from __future__ import annotations

import re

__all__ = ["gfm_problems"]

_DELIM = re.compile(r"^\|(\s*:?-{3,}:?\s*\|)+\s*$")
_PIPE = re.compile(r"(?<!\\)\|")


def _cells(line: str) -> int:
    """Cells of a GFM table row: unescaped pipes split (in code spans too, as GFM does)."""
    return len(_PIPE.split(line.strip())) - 2


def _inline_problems(line: str) -> list[str]:
    """Unescaped ``*`` outside code spans and ``**bold**``, or a raw HTML-looking ``<x``."""
    text = re.sub(r"`[^`]*`", "", line)
    text = re.sub(r"\*\*[^*\s][^*]*\*\*", "", text)
    out = []
    if re.search(r"(?<!\\)\*", text):
        out.append("unescaped *")
    if re.search(r"(?<!\\)<[A-Za-z/!]", text):
        out.append("raw <tag")
    return out


def gfm_problems(md: str) -> list[str]:
    """Block-structure problems a GitHub-flavoured Markdown renderer would show.

    A table needs a blank line before it (it cannot interrupt a paragraph), a
    delimiter row, the header's cell count on every row and a blank line after
    (a text line would become a row). Headings and lists stand between blank
    lines; code fences are closed; no stray emphasis or HTML in plain text.
    """
    lines = md.split("\n")
    problems = []
    fence = False
    i = 0
    prev = ""
    while i < len(lines):
        line = lines[i]
        where = f"line {i + 1}: {line[:60]!r}"
        if line.startswith("```"):
            fence = not fence
            prev = line
            i += 1
            continue
        if fence:
            i += 1
            continue
        if line.startswith("|"):
            if i + 1 >= len(lines) or not _DELIM.match(lines[i + 1]):
                problems.append(f"{where}: table row without a header + delimiter row")
                i += 1
                continue
            if prev.strip():
                problems.append(f"{where}: table not preceded by a blank line")
            n = _cells(line)
            if _cells(lines[i + 1]) != n:
                problems.append(f"{where}: delimiter row has {_cells(lines[i + 1])} cells, not {n}")
            j = i + 2
            while j < len(lines) and lines[j].startswith("|"):
                if _cells(lines[j]) != n:
                    problems.append(f"line {j + 1}: {_cells(lines[j])} cells, header has {n}")
                problems += [f"line {j + 1}: {x}" for x in _inline_problems(lines[j])]
                j += 1
            if j < len(lines) and lines[j].strip():
                problems.append(f"line {j + 1}: text directly after a table joins it")
            prev = lines[j - 1]
            i = j
            continue
        if line.startswith("#"):
            if not re.match(r"^#{1,6} \S", line):
                problems.append(f"{where}: heading needs '# ' and text")
            if i > 0 and prev.strip():
                problems.append(f"{where}: heading not preceded by a blank line")
            if i + 1 < len(lines) and lines[i + 1].strip():
                problems.append(f"{where}: heading not followed by a blank line")
        elif line.startswith("- "):
            if prev.strip() and not prev.startswith("- "):
                problems.append(f"{where}: list not preceded by a blank line")
            nxt = lines[i + 1] if i + 1 < len(lines) else ""
            if nxt.strip() and not nxt.startswith("- "):
                problems.append(f"{where}: list not followed by a blank line")
        problems += [f"{where}: {x}" for x in _inline_problems(line)]
        prev = line
        i += 1
    if fence:
        problems.append("unclosed code fence")
    return problems
