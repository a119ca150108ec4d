"""manifest.json: the published schema, a generated manifest against it, the typed reader.

The committed docs/manifest.schema.json must equal what recgen.manifest
generates; jsonschema (the reference validator) must accept every manifest
``recgen generate`` wrote (conftest's session folder) and refuse a foreign
key. The reader's typed record is checked against the folder's own C: the
CRC recomputed from the read-back Implementation must be the header's
``<PREFIX>_COEFF_CRC32``, and the typed coefficient rows must be the C
table's words. A manifest from an older schema or a newer recgen: exit 2
with the fix.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from _crc import table_crc

from recgen.cli import main
from recgen.manifest import JSON_SCHEMA, MANIFEST_SCHEMA_VERSION, json_schema_text, load_manifest

jsonschema = pytest.importorskip("jsonschema", reason="jsonschema is not installed")

ROOT = Path(__file__).resolve().parents[2]
COMMITTED = ROOT / "docs" / "manifest.schema.json"
VARIANTS = ("f64", "f32", "q31", "q15")


def test_committed_schema_is_current():
    assert COMMITTED.read_text() == json_schema_text(), (
        "docs/manifest.schema.json is stale: python -m recgen.manifest > docs/manifest.schema.json"
    )


def test_generated_manifests_validate(lab_generate):
    jsonschema.Draft202012Validator.check_schema(JSON_SCHEMA)
    validator = jsonschema.Draft202012Validator(JSON_SCHEMA)
    for v in VARIANTS:
        manifest = json.loads((lab_generate / v / "manifest.json").read_text())
        assert [e.message for e in validator.iter_errors(manifest)] == []
        assert manifest["manifest_schema"] == MANIFEST_SCHEMA_VERSION
        assert not validator.is_valid({**manifest, "extra": 1})
        assert not validator.is_valid({k: x for k, x in manifest.items() if k != "manifest_schema"})
        assert not validator.is_valid({**manifest, "manifest_schema": MANIFEST_SCHEMA_VERSION + 1})


def test_reader_gives_the_typed_record_of_the_c(lab_generate):
    for v in VARIANTS:
        m = load_manifest(lab_generate / v)
        assert m.variant == v and len(m.filters) == 2
        for f in m.filters:
            impl = f.implementation
            header = (lab_generate / v / f.header).read_text()
            crc = re.search(r"_COEFF_CRC32\s+0x([0-9A-Fa-f]{8})", header)
            assert crc is not None, f.header
            dtype = {"f64": "<f8", "f32": "<f4"}.get(v, "<i4")
            rows = impl.table_rows()
            words = np.asarray([r.word for r in rows], dtype=dtype)
            assert table_crc(v, list(words)) == int(crc.group(1), 16) == f.crc32
            assert np.all(np.abs(f.poles) < 1.0) and f.zeros.dtype == complex


def test_table_rows_stand_for_their_words(lab_generate):
    """Fixed point: every coefficient's value is its word / 2**fraction bits; shifts add to 31."""
    for v in ("q31", "q15"):
        for f in load_manifest(lab_generate / v).filters:
            impl = f.implementation
            rows = impl.table_rows()
            assert len(rows) == 6 * len(impl.sections) + 2
            for r in rows:
                if r.q_format is None:
                    assert r.name in ("shift", "gain_shift") and r.value == r.word
                    continue
                ints, frac = (int(x) for x in r.q_format[1:].split("."))
                assert ints + frac == 31 and r.shift == ints and r.frac_bits == frac
                assert r.value == r.word / 2.0**frac
            designed = [r.designed for r in rows if r.section == "s0" and r.q_format]
            sec = impl.sections[0]
            assert designed == [*sec.design_b, *sec.design_a]


def _edited(lab_generate, tmp_path, edit) -> Path:
    d = tmp_path / "q31"
    shutil.copytree(lab_generate / "q31", d)
    m = json.loads((d / "manifest.json").read_text())
    edit(m)
    (d / "manifest.json").write_text(json.dumps(m))
    return d


@pytest.mark.parametrize(
    ("edit", "says"),
    [
        (lambda m: m.pop("manifest_schema"), "written by an older recgen (no manifest_schema"),
        (lambda m: m.update(manifest_schema=0), "manifest_schema = 0 is from an older recgen"),
        (lambda m: m.update(manifest_schema=99), "manifest_schema = 99 is newer"),
        (lambda m: m.update(recgen_version="999.0.0"), "written by recgen 999.0.0, newer"),
    ],
    ids=["no-schema", "older-schema", "newer-schema", "newer-recgen"],
)
def test_other_manifest_versions_refused_exit_2(lab_generate, tmp_path, capsys, edit, says):
    d = _edited(lab_generate, tmp_path, edit)
    assert main(["verify", str(d)]) == 2
    err = capsys.readouterr().err
    assert says in err and "regenerate the folder with 'recgen generate'" in err


def test_one_filter_io_per_filter_and_a_disagreeing_copy_refused(lab_generate, tmp_path, capsys):
    """The entry and its implementation share one FilterIO when read back; a hand edit that
    makes the implementation's sample time differ from the entry's is refused, exit 2."""
    m = load_manifest(lab_generate / "q31")
    assert all(f.implementation.io is f.io for f in m.filters)

    def edit(man):
        man["filters"][0]["implementation"]["sample_time"] *= 2.0

    d = _edited(lab_generate, tmp_path, edit)
    assert main(["verify", str(d)]) == 2
    err = capsys.readouterr().err
    assert "filters[0]" in err and "differ from the entry's" in err, err


def test_the_writer_writes_what_it_is_given():
    """No drive, no analysis: the gaps in the entry are the given ones, whatever they are."""
    from _arith_cases import REAL

    from recgen.discrete import FrequencyDifference, discretize, to_sos
    from recgen.fixedpoint import implement, quantisation_report
    from recgen.manifest import FilterFacts, manifest_dict

    cf = REAL["lab15_rec"]()
    df = discretize(cf)
    impl = implement(to_sos(df), "q31")
    gap = FrequencyDifference(w_max=1.0, max_db=2.0, w_at_max_db=3.0, max_deg=4.0, w_at_max_deg=5.0)
    quantised = quantisation_report(impl, df)
    facts = FilterFacts("x_rec", cf, df, impl, gap, quantised)
    d = manifest_dict(
        drive="x", design_sha256="ab" * 32, variant="q31", filters=[facts], files={}, runtime=[]
    )
    (entry,) = d["filters"]
    assert (d["drive"], entry["name"], entry["header"], entry["crc32"]) == (
        "x",
        "x_rec",
        "x_rec.h",
        impl.crc32,
    )
    assert entry["discretisation"] == {
        "w_max_rad_s": 1.0,
        "max_db": 2.0,
        "w_at_max_db_rad_s": 3.0,
        "max_deg": 4.0,
        "w_at_max_deg_rad_s": 5.0,
    }
    assert entry["quantisation"]["max_pole_radius"] == quantised.max_pole_radius
    assert len(entry["quantisation"]["rows"]) == len(quantised.rows)
