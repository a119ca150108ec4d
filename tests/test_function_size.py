"""No function of the package over 80 lines (issue 22): a reader sees a function whole.

Complexity is held by ruff's C901 (max-complexity 20, pyproject.toml) in the README's
``ruff check .``; length has no ruff rule, so it is counted here from the syntax tree,
from a function's ``def`` line to its last line, docstring included.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "recgen"
MAX_LINES = 80


def _lengths(source: str) -> list[tuple[int, str, int]]:
    nodes = ast.walk(ast.parse(source))
    funcs = (n for n in nodes if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)))
    return [(f.lineno, f.name, f.end_lineno - f.lineno + 1) for f in funcs]


def test_the_counter_counts_def_to_last_line():
    body = "\n".join(f"    x{i} = {i}" for i in range(81))
    (only,) = _lengths(f'def f():\n    """Doc."""\n{body}\n')
    assert only == (1, "f", 83)


def test_no_function_is_over_80_lines():
    long = [
        f"{path.relative_to(PACKAGE.parent)}:{line} {name} ({n} lines)"
        for path in sorted(PACKAGE.rglob("*.py"))
        for line, name, n in _lengths(path.read_text(encoding="utf-8"))
        if n > MAX_LINES
    ]
    assert not long, "split into named helpers: " + "; ".join(long)
