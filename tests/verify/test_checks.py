"""Each verification check is one function returning a typed, frozen Check.

The checks that compare header numbers or counts are exercised here on
hand-built subjects (no compiler): the measured value and the bound are the
numbers written into the stand-ins, the verdict follows the pass rule of
recgen.verify.run, and a failure carries the one sentence of
recgen.verify.results. The numeric checks (response, limit cycle, steady
start) run on the real lab build in tests/verify/test_verify_lab.py.
"""

from __future__ import annotations

import dataclasses
import json
from types import SimpleNamespace

import numpy as np
import pytest

from recgen.verify import filter_checks as fc
from recgen.verify import run
from recgen.verify.results import CHANGE, MEANING, Check, make_check, sentence
from recgen.verify.subject import StimulusRun, Subject

TS, IN_FS, OUT_FS = 1e-3, 2.0, 1.0


def subject(variant="q31", crc=0x1234ABCD, table=None, **header) -> Subject:
    """A subject whose reference and compiled copies are stand-ins holding header numbers."""
    ref = SimpleNamespace(sample_time=TS, input_full_scale=IN_FS, output_full_scale=OUT_FS)
    values = dict(sample_time_s=TS, input_full_scale_pu=IN_FS, output_full_scale_pu=OUT_FS)
    values.update(header)
    table = crc if table is None else table  # what <prefix>_coeff_crc32() returned
    copies = (
        SimpleNamespace(coeff_crc32=crc, table_crc32=table, **values),
        SimpleNamespace(coeff_crc32=crc, table_crc32=table, **values),
    )
    entry = SimpleNamespace(name="lab_15hp_notch", source="lab_15hp_notch.c", crc32=0x1234ABCD)
    return Subject(entry, variant, ref, copies, 1000)


def stimulus_run(**changes) -> StimulusRun:
    base = dict(
        per_kind={
            "random": {"max_abs_error": 1e-9, "rms_error": 2e-10, "nodes_over_bound": []},
            "worst_case": {"max_abs_error": 3e-9, "rms_error": 1e-10, "nodes_over_bound": []},
        },
        disagree=(),
        bit_exact=True,
        mismatches=0,
        bounds_hold=True,
        reach={"s0.acc": 0.97, "out": 0.5},
        float_diff=0.0,
    )
    base.update(changes)
    return StimulusRun(**base)


def test_check_is_frozen_and_its_record_is_plain_json():
    c = make_check(
        "f", "q15", "fr", False, "w", measured=np.float64(0.75), bound=0.5, formula="x <= 0.5"
    )
    assert isinstance(c, Check) and c.verdict is False
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.verdict = True  # type: ignore[misc]
    d = c.as_dict()
    assert set(d) == {"name", "measured", "bound", "formula", "verdict", "sentence"}
    assert type(d["measured"]) is float and d["measured"] == 0.75
    assert d["sentence"] == sentence("f", "q15", "fr", "w", MEANING["fr"], CHANGE["fr"])
    json.dumps(d)  # no numpy scalar left
    ok = make_check("f", "q15", "fr", np.True_, "w", measured=np.int64(3), bound=0)
    assert ok.verdict is True and ok.sentence == "" and type(ok.as_dict()["measured"]) is int


def test_crc32_measures_the_header_against_the_manifest():
    good = fc.crc32(subject())
    assert good.verdict and good.measured == good.bound == 0x1234ABCD
    header = fc.crc32(subject(crc=0x0BADF00D, table=0x1234ABCD))  # only the #define
    assert not header.verdict and header.measured == header.bound == 0x1234ABCD
    assert "0x0badf00d is not the manifest's 0x1234abcd" in header.sentence
    assert header.sentence.startswith("lab_15hp_notch [q31] crc32: ")
    edited = fc.crc32(subject(table=0x0BADF00D))  # the compiled table computes another
    assert not edited.verdict and edited.measured == 0x0BADF00D and edited.bound == 0x1234ABCD
    assert "is 0x0badf00d, the manifest's 0x1234abcd" in edited.sentence
    assert "lab_15hp_notch.c differs from its manifest: regenerate or restore" in edited.sentence
    none = fc.crc32(
        Subject(
            SimpleNamespace(name="f", source="f.c", crc32=1),
            "q31",
            None,
            (SimpleNamespace(coeff_crc32=1, table_crc32=None),),
            10,
        )
    )
    assert not none.verdict and "f.c has no f_coeff_crc32()" in none.sentence


def test_defines_measure_the_relative_difference():
    assert fc.defines(subject()).measured == 0.0
    # 1 ms against 1.000001 ms: relative difference 1e-6 / 1.000001, above 1e-12.
    bad = fc.defines(subject(sample_time_s=TS * (1 + 1e-6)))
    assert not bad.verdict and bad.bound == 1e-12
    assert bad.measured == pytest.approx(1e-6 / (1 + 1e-6), rel=1e-9)
    tiny = fc.defines(subject(output_full_scale_pu=OUT_FS * (1 + 1e-14)))
    assert tiny.verdict and tiny.measured == pytest.approx(1e-14, rel=0.05)


def test_counting_checks():
    s = subject()
    assert fc.compilers_agree(s, stimulus_run()).verdict
    split = fc.compilers_agree(s, stimulus_run(disagree=("chirp", "steps")))
    assert not split.verdict and split.measured == 2 and split.bound == 0
    over = {"nodes_over_bound": ["s1.acc"], "max_abs_error": 0.0, "rms_error": 0.0}
    held = fc.bounds_hold(s, stimulus_run(bounds_hold=False, per_kind={"steps": over}))
    assert not held.verdict and held.measured == 1 and "node(s) s1.acc" in held.sentence
    wrong = fc.bit_exact(
        s,
        stimulus_run(
            bit_exact=False,
            mismatches=17,
            per_kind={"chirp": {"bit_exact": False}, "random": {"bit_exact": True}},
        ),
    )
    assert not wrong.verdict and wrong.measured == 17
    assert "integer model's on the chirp stimulus" in wrong.sentence


def test_worst_case_reach_against_its_threshold():
    s = subject()
    reached = fc.worst_case_reach(s, stimulus_run())
    assert reached.verdict and reached.measured == 0.97 and reached.bound == fc.WORST_CASE_REACH
    short = fc.worst_case_reach(s, stimulus_run(reach={"out": 0.5}))
    assert not short.verdict and "reached only 0.5 of the proved bound" in short.sentence
    assert not fc.worst_case_reach(s, stimulus_run(reach={})).verdict  # nothing measured


def test_stimulus_run_summary():
    r = stimulus_run()
    assert r.worst_kind == "worst_case" and r.max_abs == 3e-9 and r.rms == 2e-10
    assert r.worst_reach == 0.97


def test_filter_result_records_each_check_once_in_order():
    res = run.FilterResult("x", "q15", "x.h", [])
    s = subject("q15", crc=1)
    for check in (fc.crc32(s), fc.defines(s)):
        res.record(check)
    assert res.checks == {"crc32": False, "defines": True}
    assert [c.name for c in res.records] == ["crc32", "defines"]
    assert res.failures == [res.records[0].sentence] and not res.passed
    d = res.as_dict()
    assert [c["name"] for c in d["check_records"]] == list(d["checks"])
    assert [c["verdict"] for c in d["check_records"]] == list(d["checks"].values())
