"""One drive identity: the sha256 of the drive's per-unit values, never of a path.

The bundled lab drive file is copied to two folders of different depth; the
two Drives must name the same build (``drive_sha256``), and everything made
from them must be byte-identical: the generated C with its banner, the
manifests and golden vectors, and design.json (whose ``input_sha256`` is the
same identity as the manifests' ``design_sha256``).
"""

from __future__ import annotations

import json

import pytest

from recgen.config import load_config
from recgen.core.drive import drive_sha256
from recgen.design import Design, Robustness, design_notch, design_rec
from recgen.io.resources import example_config
from recgen.pipeline import design_sha256, generate_files


@pytest.fixture(scope="module")
def two_drives(tmp_path_factory):
    text = example_config("lab_15hp").read_bytes()
    root = tmp_path_factory.mktemp("identity")
    paths = [root / "a" / "deep" / "folder" / "lab_15hp.toml", root / "b" / "lab_15hp.toml"]
    for p in paths:
        p.parent.mkdir(parents=True)
        p.write_bytes(text)
    return [load_config(p) for p in paths]


def test_the_identity_leaves_the_path_out(two_drives):
    a, b = two_drives
    assert a.config_path != b.config_path
    assert drive_sha256(a) == drive_sha256(b) == design_sha256(a)
    assert len(drive_sha256(a)) == 64


def test_a_changed_value_changes_the_identity(two_drives):
    a, _ = two_drives
    other = load_config(example_config("mill_stand"))
    assert drive_sha256(other) != drive_sha256(a)


def test_generated_files_are_identical_at_both_paths(two_drives):
    a, b = two_drives
    files_a = generate_files(a, ("f64", "q15"), test_vectors=True)
    files_b = generate_files(b, ("f64", "q15"), test_vectors=True)
    assert files_a == files_b
    sha = drive_sha256(a)
    assert f"Design input sha256: {sha}" in files_a["q15/lab_15hp_rec.c"]
    assert json.loads(files_a["f64/manifest.json"])["design_sha256"] == sha


def test_design_json_carries_the_same_identity(two_drives):
    a, b = two_drives
    rec, notch = design_rec(a), design_notch(a)
    docs = [Design(d, rec, notch, (), (), Robustness(0.2, ()), (), ()).to_json() for d in (a, b)]
    assert docs[0] == docs[1]
    assert json.loads(docs[0])["input_sha256"] == drive_sha256(a)
