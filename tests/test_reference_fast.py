"""The fast paths of the exact model (recgen.fixedpoint.reference) against plain definitions.

* a DF1 section against the arithmetic written out in Python integers
  (acc = b0 x + b1 x1 + b2 x2 - a1 y1 - a2 y2, y = sat32(floor((acc + 2**(q-1)) / 2**q))),
  including words large enough that the output saturates (the per-sample
  saturating loop takes over);
* a long single signal cut into blocks (run side by side, each checked
  against its predecessor's state) against the same signal run straight,
  outputs, node peaks and final state bit for bit, fixed and float.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from recgen import stimuli
from recgen.commands.common import load_drive
from recgen.fixedpoint import implement, reference, simulate, zero_state
from recgen.pipeline import make_build


@pytest.fixture(scope="module")
def cascades():
    return {fs.role: fs.cascade for fs in make_build(load_drive(None), vet=False).filters}


def _python_df1(sec, x: list[int]) -> list[int]:
    b0, b1, b2 = sec.b
    a1, a2 = sec.a
    q = sec.q
    x1 = x2 = y1 = y2 = 0
    out = []
    for v in x:
        acc = b0 * v + b1 * x1 + b2 * x2 - a1 * y1 - a2 * y2
        y = max(-(2**31), min(2**31 - 1, (acc + (1 << (q - 1))) >> q))
        x2, x1, y2, y1 = x1, v, y1, y
        out.append(y)
    return out


@pytest.mark.parametrize("gain", [1, 3])
def test_df1_section_is_the_integer_arithmetic(cascades, gain):
    impl = implement(cascades["notch"], "q15")  # one plain section (no residue feedback)
    sec = impl.sections[0]
    assert not sec.feedback
    sec = dataclasses.replace(sec, b=tuple(gain * c for c in sec.b))  # gain 3: saturates
    rng = np.random.default_rng(7)
    x = rng.integers(-(2**31), 2**31, 3000).astype(np.int64)
    x[1000:1400] = 2**31 - 1  # a full-scale step: the scaled section leaves int32
    st = np.zeros((len(impl.state_layout), 1), np.int64)
    y, _ = reference._df1_section(sec, x[:, None].copy(), st, None, "s0")
    want = _python_df1(sec, [int(v) for v in x])
    assert y[:, 0].tolist() == want
    assert (max(want) == 2**31 - 1) == (gain == 3)


@pytest.mark.parametrize(("role", "variant"), [("rec", "q31"), ("notch", "q31"), ("rec", "f32")])
def test_blocks_equal_the_straight_run(cascades, role, variant, monkeypatch):
    impl = implement(cascades[role], variant)
    n = 30_000
    x = impl.to_word(stimuli.stimulus("random", n, impl.sample_time) * impl.input_full_scale)
    x = x[None, :]
    assert reference._block_plan(impl, n, 1) is not None  # this signal is cut into blocks
    trace = impl.is_fixed
    st_b = zero_state(impl, 1)
    got = simulate(impl, x, state=st_b, trace=trace)
    monkeypatch.setattr(reference, "BLOCK_COLUMNS", 1)  # one block: the straight run
    assert reference._block_plan(impl, n, 1) is None
    st_s = zero_state(impl, 1)
    want = simulate(impl, x, state=st_s, trace=trace)
    if trace:
        (got, peaks_b), (want, peaks_s) = got, want
        assert peaks_b.keys() == peaks_s.keys()
        for k in peaks_s:
            assert np.array_equal(peaks_b[k], peaks_s[k]), k
    assert np.array_equal(got.view(np.uint8), want.view(np.uint8))
    assert np.array_equal(st_b.view(np.uint8), st_s.view(np.uint8))
