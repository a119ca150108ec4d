"""The published JSON Schema of the drive file: current, and right about real drive files.

The committed docs/drive.schema.json must equal what recgen.schema generates
from the pydantic models now. jsonschema (the reference validator) must
accept every bundled and test drive file and refuse an unknown key, a
misspelt section and a quantity given as a table, as recgen itself does.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from recgen.schema import drive_schema, schema_text

jsonschema = pytest.importorskip("jsonschema", reason="jsonschema is not installed")

ROOT = Path(__file__).resolve().parents[2]
COMMITTED = ROOT / "docs" / "drive.schema.json"
DRIVES = sorted(ROOT.glob("examples/*.toml")) + sorted(ROOT.glob("tests/data/*.toml"))


def test_committed_schema_is_current():
    assert COMMITTED.read_text() == schema_text(), (
        "docs/drive.schema.json is stale: python -m recgen.schema > docs/drive.schema.json"
    )


@pytest.fixture(scope="module")
def validator():
    schema = drive_schema()
    jsonschema.Draft7Validator.check_schema(schema)
    return jsonschema.Draft7Validator(schema)


@pytest.mark.parametrize("path", DRIVES, ids=lambda p: p.name)
def test_drive_files_validate(validator, path):
    errors = [e.message for e in validator.iter_errors(tomllib.loads(path.read_text()))]
    assert errors == []


def test_schema_refuses_what_recgen_refuses(validator):
    good = tomllib.loads((ROOT / "examples" / "lab_15hp.toml").read_text())
    typo = {**good, "drive": {**good["drive"], "speed_bse": "150 rpm"}}
    assert not validator.is_valid(typo)
    assert not validator.is_valid({**good, "notches": {}})
    assert not validator.is_valid({**good, "rec": {**good.get("rec", {}), "sample_time": {"x": 1}}})
    assert not validator.is_valid({k: v for k, v in good.items() if k != "drive"})
    assert not validator.is_valid({**good, "notch": {**good["notch"], "preset": "medium"}})


def test_docs_reference_the_schema():
    text = (ROOT / "docs" / "config.md").read_text()
    assert "drive.schema.json" in text and "#:schema" in text
