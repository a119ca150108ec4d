"""JSON Schema of the drive file, generated from the pydantic models of :mod:`recgen.config`.

Published as ``docs/drive.schema.json`` so that TOML editors (taplo, VS Code
"Even Better TOML") complete keys and flag unknown ones. The models validate
*after* unit parsing (a quantity such as ``"150 rpm"`` becomes an SI float in
a before-validator), so pydantic's own schema would say ``number`` where the
file holds text; :func:`drive_schema` rewrites those fields to what the file
may hold: a quantity is text with units (or a plain per-unit number), a
per-unit value a number (or text in seconds where the field takes seconds).
Unit conversion, ranges and cross-field rules stay recgen's job
(``recgen inspect`` reports them); the schema covers keys and value shapes.

Regenerate with ``python -m recgen.schema > docs/drive.schema.json``; a test
fails when the committed file is stale.
"""

from __future__ import annotations

import copy
import json
import sys
import typing
from types import CellType
from typing import Any

from pydantic import BaseModel

from recgen import config

__all__ = ["drive_schema", "schema_text", "SCHEMA_ID"]

SCHEMA_ID = "https://recgen.invalid/drive.schema.json"
_TEXT_OR_NUMBER = [{"type": "string"}, {"type": "number"}]


def _input_shape(model: type[BaseModel], name: str) -> dict[str, Any] | None:
    """What the file may hold for a field whose before-validator converts it, or None."""
    field = model.model_fields[name]
    for meta in field.metadata:
        func = getattr(meta, "func", None)
        if func is None:  # not a validator
            continue
        qual = getattr(func, "__qualname__", "")
        if qual.startswith("_quantity."):
            return {"anyOf": copy.deepcopy(_TEXT_OR_NUMBER)}
        if qual.startswith("_period."):  # a time or a rate, always with its unit
            return {"type": "string"}
        if qual.startswith("_number."):
            seconds = any(
                c.cell_contents is True for c in (func.__closure__ or ()) if _is_bool_cell(c)
            )
            return {"anyOf": copy.deepcopy(_TEXT_OR_NUMBER)} if seconds else {"type": "number"}
        if qual in ("_ltr_q", "_derate"):
            return {"anyOf": [{"type": "number"}, {"const": "auto"}]}
        if qual == "_rate_pair":
            return {
                "type": "array",
                "minItems": 2,
                "maxItems": 2,
                "items": {"anyOf": copy.deepcopy(_TEXT_OR_NUMBER)},
            }
    if name == "other_rates":
        return {
            "type": "array",
            "items": {
                "type": "array",
                "minItems": 2,
                "maxItems": 2,
                "items": {"anyOf": copy.deepcopy(_TEXT_OR_NUMBER)},
            },
        }
    return None


def _is_bool_cell(cell: CellType) -> bool:
    try:
        return isinstance(cell.cell_contents, bool)
    except ValueError:  # empty cell
        return False


def _drop_null(prop: dict[str, Any]) -> dict[str, Any]:
    """TOML has no null: ``anyOf [X, null]`` -> X, and no ``default: null``."""
    options = prop.get("anyOf")
    if options is not None:
        rest = [o for o in options if o.get("type") != "null"]
        if len(rest) == 1:
            prop = {**{k: v for k, v in prop.items() if k != "anyOf"}, **rest[0]}
        else:
            prop = {**prop, "anyOf": rest}
    if prop.get("default", 0) is None:
        prop = {k: v for k, v in prop.items() if k != "default"}
    return prop


def _nested_models(model: type[BaseModel]) -> dict[str, type[BaseModel]]:
    """The models nested in ``model``'s fields, by class name, wherever they are defined."""
    found: dict[str, type[BaseModel]] = {}
    todo = [f.annotation for f in model.model_fields.values()]
    while todo:
        t = todo.pop()
        if isinstance(t, type) and issubclass(t, BaseModel):
            if t.__name__ not in found:
                found[t.__name__] = t
                todo.extend(f.annotation for f in t.model_fields.values())
        else:
            todo.extend(typing.get_args(t))
    return found


def _section(model: type[BaseModel], defs: dict[str, Any]) -> dict[str, Any]:
    """Schema of one table; nested models go to ``defs`` under their class name."""
    raw = model.model_json_schema(ref_template="#/$defs/{model}")
    nested = _nested_models(model)
    for name in raw.pop("$defs", {}):
        defs[name] = _section(nested[name], defs)
    props: dict[str, Any] = {}
    for name, prop in raw.get("properties", {}).items():
        prop = _drop_null(prop)
        shape = _input_shape(model, name)
        if shape is not None:
            keep = {k: prop[k] for k in ("description", "title") if k in prop}
            prop = {**keep, **shape}
        props[name] = prop
    out = {
        "type": "object",
        "additionalProperties": False,
        "description": (model.__doc__ or "").strip().splitlines()[0],
        "properties": props,
    }
    return out


def drive_schema() -> dict[str, Any]:
    """The whole drive file: one property per section; [mechanics] is one of its forms."""
    defs: dict[str, Any] = {}
    props: dict[str, Any] = {}
    for name in config.SECTIONS:
        if name == "mechanics":
            forms = []
            for form, model in config.MECHANICS_FORMS.items():
                defs[model.__name__] = _section(model, defs)
                forms.append({"$ref": f"#/$defs/{model.__name__}", "description": form})
            props[name] = {"description": "[mechanics]: one of its four forms", "anyOf": forms}
        else:
            props[name] = _section(config.SECTION_MODELS[name], defs)
    return {
        "$schema": "http://json-schema.org/draft-07/schema#",
        "$id": SCHEMA_ID,
        "title": "recgen drive file",
        "description": "One drive per TOML file (docs/config.md); quantities are text with units.",
        "type": "object",
        "additionalProperties": False,
        "required": list(config.REQUIRED_SECTIONS),
        "properties": props,
        "$defs": dict(sorted(defs.items())),
    }


def schema_text() -> str:
    """The committed file's text: sorted keys, two-space indent, final newline."""
    return json.dumps(drive_schema(), indent=2, sort_keys=True) + "\n"


if __name__ == "__main__":  # pragma: no cover
    sys.stdout.write(schema_text())
