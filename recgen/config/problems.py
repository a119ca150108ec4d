"""Problem collection: every problem of one file gathered, then raised as one error.

:class:`_Problems` records ``<file>: [section] key = value: message`` lines
and raises them together, in section order, as one
:class:`recgen.core.errors.InputError`; :func:`_validate` turns pydantic's
errors into those lines (a "did you mean" for a misspelt key, the field's
example for a missing one).
"""

from __future__ import annotations

import difflib
import re
from typing import Any

from pydantic import BaseModel, ValidationError

from recgen.config.fields import _Section
from recgen.config.sections import SECTIONS
from recgen.core.errors import InputError


class _Problems:
    """Collects every problem of one file; raises them as one InputError."""

    def __init__(self, label: str) -> None:
        self.label = label
        self.lines: list[str] = []

    def add(self, where: str, message: str, value: Any = None) -> None:
        """Record ``<file>: <where> = <value>: <message>``."""
        shown = "" if value is None else f" = {_show(value)}"
        self.lines.append(f"{self.label}: {where}{shown}: {message}")

    def _order(self, line: str) -> int:
        """Report problems in section order (unknown sections last)."""
        section = re.split(r"[\].]", line[len(self.label) + 2 :].lstrip("["), maxsplit=1)[0]
        return SECTIONS.index(section) if section in SECTIONS else len(SECTIONS)

    def raise_if_any(self) -> None:
        """Raise the collected problems as one InputError (one line each)."""
        if not self.lines:
            return
        if len(self.lines) == 1:
            raise InputError(self.lines[0])
        lines = sorted(self.lines, key=self._order)
        head = f"{len(lines)} problems in {self.label}:"
        raise InputError("\n  ".join([head, *lines]))


def _show(value: Any) -> str:
    """A config value as the user wrote it."""
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, dict):
        return "{...}"
    if isinstance(value, list):
        return "[" + ", ".join(_show(v) for v in value) + "]"
    if isinstance(value, int) and abs(value) >= 10**20:  # a 400-digit integer: say so
        return f"{str(value)[:12]}... ({len(str(abs(value)))} digits)"
    return repr(value)


def _where(section: str, loc: tuple[Any, ...]) -> str:
    """``[section] key`` for a pydantic location; tables of arrays get a number."""
    if section == "mechanics" and len(loc) >= 2 and isinstance(loc[1], int):
        rest = ".".join(str(p) for p in loc[2:])
        return f"[[{section}.{loc[0]}]] #{loc[1] + 1}" + (f" {rest}" if rest else "")
    return f"[{section}] " + "".join(
        f"[{p + 1}]" if isinstance(p, int) else (f".{p}" if i else str(p))
        for i, p in enumerate(loc)
    )


def _model_at(model: type[BaseModel], loc: tuple[Any, ...]) -> type[BaseModel]:
    """The (nested) model that owns the last key of ``loc``."""
    current = model
    for part in loc[:-1]:
        if isinstance(part, int):
            continue
        field = current.model_fields.get(str(part))
        if field is None:
            break
        nested = _nested_model(field.annotation)
        if nested is None:
            break
        current = nested
    return current


def _nested_model(annotation: Any) -> type[BaseModel] | None:
    """The BaseModel inside ``list[Model] | None`` and the like."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in getattr(annotation, "__args__", ()) or ():
        found = _nested_model(arg)
        if found is not None:
            return found
    return None


def _suggest(key: str, known: list[str]) -> str:
    """``did you mean 'x'?`` or the list of known keys."""
    close = difflib.get_close_matches(key, known, n=1, cutoff=0.6)
    if close:
        return f"unknown key; did you mean '{close[0]}'?"
    return "unknown key; expected one of " + ", ".join(known)


def _validate(
    problems: _Problems,
    section: str,
    model: type[_Section],
    data: dict[str, Any],
    foreign: dict[str, str] | None = None,
) -> _Section | None:
    """Validate one section; record pydantic's errors readably; None if any."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        for err in exc.errors(include_url=False):
            loc = tuple(err["loc"])
            where = _where(section, loc)
            kind = err["type"]
            if kind == "extra_forbidden":
                key = str(loc[-1])
                if foreign and len(loc) == 1 and key in foreign:
                    message = foreign[key]
                else:
                    owner = _model_at(model, loc)
                    message = _suggest(key, list(owner.model_fields))
                problems.add(where, message)
                continue
            if kind == "missing":
                owner = _model_at(model, loc)
                field = owner.model_fields.get(str(loc[-1]))
                desc = field.description if field is not None and field.description else ""
                problems.add(where, f"missing: expected {desc}".rstrip(": "))
                continue
            message = err["msg"]
            ctx = err.get("ctx") or {}
            if kind in ("too_short", "too_long"):
                bound = ctx.get("min_length") if kind == "too_short" else ctx.get("max_length")
                word = "at least" if kind == "too_short" else "at most"
                message = f"expected {word} {bound} items, got {ctx.get('actual_length')}"
            elif kind in ("model_type", "dict_type", "model_attributes_type"):
                message = "expected a table (key = value lines under a [[...]] header)"
            elif kind == "literal_error":
                message = message.replace("Input should be", "expected")
            elif kind.startswith(("greater", "less")):
                message = message.replace("Input should be", "expected a value")
            elif kind.startswith(("int_", "bool_", "string_", "list_", "too_", "model_")):
                message = message.replace("Input should be", "expected")
            problems.add(where, message, err.get("input"))
        return None


def _require(problems: _Problems, section: str, values: _Section, keys: tuple[str, ...]) -> bool:
    """Record each of ``keys`` that is None as missing; True when all are present."""
    ok = True
    for key in keys:
        if getattr(values, key) is None:
            desc = type(values).model_fields[key].description or ""
            problems.add(f"[{section}] {key}", f"missing: expected {desc}".rstrip(": "))
            ok = False
    return ok
