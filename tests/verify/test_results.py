"""A failed verification check reads as one sentence (recgen.verify.results)."""

from __future__ import annotations

import pytest

from recgen.verify import run
from recgen.verify.results import CHANGE, MEANING, make_check, pu_text, sentence


def test_pu_text_in_pu_and_lsb():
    assert pu_text(7.5e-15) == "7.5e-15 pu"
    assert pu_text(2.0**-31 * 3, 2.0**-31) == "1.4e-09 pu (3 LSB)"
    assert pu_text(None) == "n/a"


@pytest.mark.parametrize("check", sorted(MEANING))
def test_every_check_fails_with_a_sentence(check):
    res = run.FilterResult("mill_stand_notch", "f64", "mill_stand_notch.h", [])
    what = "measured 1e-3 pu against the bound 1e-4 pu"
    res.record(make_check(res.name, res.variant, check, False, what))
    (msg,) = res.failures
    assert msg.startswith(f"mill_stand_notch [f64] {check}: measured 1e-3 pu")
    assert MEANING[check] in msg and CHANGE[check].rstrip(".") in msg
    assert msg.endswith(".") and msg.count("\n") == 0 and "{" not in msg
    assert not res.passed


def test_passing_check_adds_nothing():
    res = run.FilterResult("x", "q15", "x.h", [])
    res.record(make_check(res.name, res.variant, "fr", True, "unused"))
    assert res.failures == [] and res.passed


def test_sentence_joins_the_parts():
    assert sentence("f", "q31", "c", "w", "m", "do x.") == "f [q31] c: w; m. do x."
