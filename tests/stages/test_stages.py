"""The typed reports of recgen.stages: verify.json byte for byte through VerifyReport."""

from __future__ import annotations

import math

from recgen.stages import FilterVerification, VerifyReport
from recgen.verify.report import to_json


def _report() -> dict:
    ran = {
        "name": "lab_rec",
        "variant": "q31",
        "header": "lab_rec.h",
        "compilers": ["gcc"],
        "passed": False,
        "samples": 4000,
        "bit_exact": True,
        "max_abs_error": 1.5e-9,
        "max_error_lsb": 3,
        "rms_error": math.nan,
        "overflow_free": True,
        "headroom_bits": 2.5,
        "limit_cycle": {"passed": True, "max_lsb": 0, "bound_lsb": 1.0},
        "checks": {"bit_exact": True, "fr": False},
        "check_records": [],
        "failures": ["lab_rec [q31] fr: off by 0.2 dB"],
    }
    unchecked = {"name": "lab_notch", "variant": "f32", "passed": False, "failures": []}
    return {
        "directory": "/tmp/x",
        "filters": [ran, unchecked],
        "compilers": [{"compiler": "gcc", "status": "ok", "version": "gcc 12", "variant": "q31"}],
        "variants": [{"path": "/tmp/x/q31", "variant": "q31", "design_sha256": "ab"}],
        "passed": False,
    }


def test_the_report_gives_back_the_json_it_was_read_from():
    report = _report()
    typed = VerifyReport.from_dict(report)
    assert typed.to_json() == to_json(report)
    ran, unchecked = typed.filters
    assert ran.samples == 4000 and ran.limit_cycle is not None and ran.limit_cycle.passed
    assert unchecked.samples is None and unchecked.limit_cycle is None
    assert typed.failures == (
        "lab_rec [q31] fr: off by 0.2 dB",
        "lab_notch [f32]: a verification check failed",
    )


def test_a_build_report_names_its_folders_by_variant_and_cores_fail_it():
    typed = VerifyReport.from_dict(_report()).relocated(".")
    assert typed.as_dict()["directory"] == "."
    assert [v["path"] for v in typed.as_dict()["variants"]] == ["q31"]
    with_cores = typed.with_cores([{"core": "cortex-m4f"}], ["lab_rec [q31] differs"])
    assert with_cores.failures[-1] == "lab_rec [q31] differs"
    assert with_cores.as_dict()["cortex_m"] == [{"core": "cortex-m4f"}]


def test_a_verification_that_did_not_run_says_why():
    report = VerifyReport.not_run("no variant could be generated")
    assert report.to_json() == to_json({"reason": "no variant could be generated"})
    assert not report.ran and report.failures == ()


def test_a_passing_filter_has_no_failure_sentence():
    f = FilterVerification({"name": "x", "variant": "f64", "passed": True})
    assert f.failure_sentences == ()
