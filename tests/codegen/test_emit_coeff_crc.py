"""``<prefix>_coeff_crc32()``: the CRC the drive computes from the table in memory.

Compiled on the host with the strict flags for every variant of the lab drive: the
function returns ``<PREFIX>_COEFF_CRC32``, which is zlib's CRC-32 over the header word
(format, sections, runtime ABI) and the table (restated in tests/support/_crc.py), so the q31
and q15 REC tables, the same int32 words, read back differently. One LSB edited in a
q31 REC word: the function's value changes, and ``recgen verify`` fails only the REC,
naming its file, never asking for a bug report; the notch passes.
"""

from __future__ import annotations

import json
import re
import shutil

import pytest
from _crc import table_crc

from recgen.cli import main
from recgen.manifest import load_manifest
from recgen.verify.build import FilterApi, compile_filters, find_compiler

VARIANTS = ("f64", "f32", "q31", "q15")


def _compiled(folder, tmp_path):
    m = load_manifest(folder)
    apis = [FilterApi(f.name, m.variant, f.header, f.source) for f in m.filters]
    return m, compile_filters(folder, apis, tmp_path, compiler="gcc")


@pytest.mark.parametrize("variant", VARIANTS)
def test_function_returns_the_define_and_the_independent_crc(lab_generate, tmp_path, variant):
    if find_compiler("gcc") is None:
        pytest.skip("gcc not installed")
    m, build = _compiled(lab_generate / variant, tmp_path)
    for f in m.filters:
        c = build.filters[f.name]
        words = [r.word for r in f.implementation.table_rows()]
        assert c.table_crc32 == c.coeff_crc32 == f.crc32 == table_crc(variant, words)
        header = (lab_generate / variant / f.header).read_text()
        head = re.search(r"_COEFF_HEADER 0x([0-9A-F]{8})UL", header)
        n = len(f.implementation.sections)
        assert int(head.group(1), 16) == {"f64": 1, "f32": 2, "q31": 3, "q15": 4}[variant] | (
            n << 8
        ) | (5 << 16)


def test_no_two_variants_share_a_crc(lab_generate):
    crcs = {}
    for v in VARIANTS:
        for f in load_manifest(lab_generate / v).filters:
            crcs[(f.name, v)] = f.crc32
    assert len(set(crcs.values())) == len(crcs)
    rec_q31 = load_manifest(lab_generate / "q31").filters[0].implementation
    rec_q15 = load_manifest(lab_generate / "q15").filters[0].implementation
    assert rec_q31.coefficient_words() == rec_q15.coefficient_words()  # same words ...
    assert rec_q31.crc32 != rec_q15.crc32  # ... told apart by the header word


def test_edited_word_fails_only_its_filter_naming_the_file(lab_generate, tmp_path, capsys):
    if find_compiler("gcc") is None:
        pytest.skip("gcc not installed")
    folder = tmp_path / "q31"
    shutil.copytree(lab_generate / "q31", folder)
    c_file = folder / "lab_15hp_rec.c"
    text = c_file.read_text()
    m = re.search(r"^    (-?\d+), /\* s0 b1 = ", text, re.M)
    word = int(m.group(1))
    c_file.write_text(text[: m.start(1)] + str(word ^ 1) + text[m.end(1) :])
    _, build = _compiled(folder, tmp_path / "b")
    rec = build.filters["lab_15hp_rec"]
    manifest = load_manifest(folder)
    words = [r.word for r in manifest.filters[0].implementation.table_rows()]
    words[1] ^= 1  # s0 b1
    assert rec.table_crc32 == table_crc("q31", words) != rec.coeff_crc32
    assert main(["verify", str(folder), "--json", "--cc", "gcc"]) == 1
    report = json.loads(capsys.readouterr().out)
    by = {f["name"]: f for f in report["filters"]}
    assert by["lab_15hp_notch"]["passed"] and not by["lab_15hp_rec"]["passed"]
    failures = by["lab_15hp_rec"]["failures"]
    assert failures and all(
        "lab_15hp_rec.c differs from its manifest: regenerate or restore" in s for s in failures
    )
    assert not any("recgen bug" in s for s in failures)
    assert "lab_15hp_notch" not in " ".join(failures)
    assert by["lab_15hp_rec"]["checks"]["crc32"] is False
    (crc,) = [c for c in by["lab_15hp_rec"]["check_records"] if c["name"] == "crc32"]
    assert crc["measured"] == table_crc("q31", words) and crc["bound"] == manifest.filters[0].crc32
