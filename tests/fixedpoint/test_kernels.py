"""The compiled exact model (recgen.fixedpoint.kernels via simulate) against plain definitions.

* fixed point: seeded random sections (plain, residue feedback, residue
  carried in, output residue, clamp; words large enough that outputs
  saturate) against the C arithmetic written out below in Python integers,
  outputs, node peaks and final state;
* floats: the DF2T recursion in numpy float32 / float64 scalars (every
  product and sum rounded on its own), bit for bit, and no fused
  multiply-add in the compiled machine code;
* rows are independent and a signal cut into calls (state carried) equals
  the signal in one call.

The compiled C itself is compared with simulate in tests/codegen/test_emit.py.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from recgen.commands.common import load_drive
from recgen.core.errors import InputError
from recgen.fixedpoint import SectionImpl, implement, simulate, steady_state, zero_state
from recgen.pipeline import make_build

I32 = (-(2**31), 2**31 - 1)


@pytest.fixture(scope="module")
def cascades():
    return {fs.role: fs.cascade for fs in make_build(load_drive(None), vet=False).filters}


def _rs(v: int, q: int) -> int:
    """floor((v + 2**(q-1)) / 2**q): Python's >> is the floor for any sign."""
    return (v + (1 << (q - 1))) >> q


def _sat(v: int, lo: int, hi: int) -> int:
    return max(lo, min(hi, v))


def _python_fixed(impl, x: list[int]):
    """The q31/q15 C of one row from zero state: outputs, node peaks, final state words."""
    bits = impl.word_bits
    top = 2 ** (bits - 1)
    secs = impl.sections
    st = [dict.fromkeys(("x1", "x2", "y1", "y2", "e1", "e2", "r1", "r2"), 0) for _ in secs]
    pk: dict[str, int] = {}

    def keep(node, v):
        pk[node] = max(pk.get(node, 0), abs(v))

    out = []
    for w in x:
        v = w * 65536 if bits == 16 else w
        r = 0
        for i, sec in enumerate(secs):
            (b0, b1, b2), (a1, a2), q, s = sec.b, sec.a, sec.q, st[i]
            acc = b0 * v
            keep(f"s{i}.acc1", acc)
            acc += b1 * s["x1"]
            keep(f"s{i}.acc2", acc)
            acc += b2 * s["x2"]
            keep(f"s{i}.acc3", acc)
            if sec.input_residue:
                fr = b0 * r + b1 * s["r1"] + b2 * s["r2"]
                keep(f"s{i}.ffr", fr)
                acc += _rs(fr, secs[i - 1].q)
                keep(f"s{i}.acc3r", acc)
            acc -= a1 * s["y1"]
            keep(f"s{i}.acc4", acc)
            acc -= a2 * s["y2"]
            keep(f"s{i}.acc5", acc)
            if sec.feedback:
                fb = a1 * s["e1"] + a2 * s["e2"]
                keep(f"s{i}.fb", fb)
                acc -= _rs(fb, q)
                keep(f"s{i}.acc6", acc)
            wide = _rs(acc, q)
            keep(f"s{i}.y", wide)
            e = acc - wide * 2**q
            y = _sat(wide, *I32)
            s["x2"], s["x1"], s["y2"], s["y1"] = s["x1"], v, s["y1"], y
            if sec.feedback:
                s["e2"], s["e1"] = s["e1"], e
            if sec.input_residue:
                s["r2"], s["r1"] = s["r1"], r
            v, r = y, e
        prod = v * impl.output_gain
        keep("out.prod", prod)
        if impl.output_residue:
            rg = r * impl.output_gain
            keep("out.res", rg)
            prod += _rs(rg, secs[-1].q)
            keep("out.prod2", prod)
        o = _rs(prod, impl.output_q)
        keep("out", o)
        o = _sat(o, -top, top - 1)
        if impl.clamp_word is not None:
            o = _sat(o, -impl.clamp_word, impl.clamp_word)
        out.append(o)
    return out, pk, st


def _random_section(rng, feedback, input_residue) -> SectionImpl:
    """Words of a random section: shift 0..2, sum |c| up to the generator's 2**32 - 2."""
    shift = int(rng.integers(0, 3))
    c = rng.uniform(-1.0, 1.0, 5)
    c *= rng.uniform(0.3, 1.0) * (2**32 - 2) / np.sum(np.abs(c))
    w = [int(v) for v in np.clip(np.trunc(c), -(2**31), 2**31 - 1)]
    return SectionImpl(
        b=tuple(w[:3]),
        a=tuple(w[3:]),
        shift=shift,
        dc_gain=0.0,
        design_b=(0.0, 0.0, 0.0),
        design_a=(0.0, 0.0),
        feedback=feedback,
        input_residue=input_residue,
    )


# (variant, per section (feedback, input_residue), output_residue, clamp)
_CASES = [
    ("q31", [(False, False)], False, None),
    ("q15", [(False, False), (False, False)], False, 12000),
    ("q31", [(True, False)], True, None),
    ("q31", [(True, False), (True, True), (False, False)], False, 2**30),
    ("q31", [(False, False), (True, False), (True, True)], True, None),
    ("q15", [(True, False), (True, True)], True, None),
]


@pytest.mark.parametrize("case", range(len(_CASES)))
def test_fixed_point_is_the_integer_arithmetic(cascades, case):
    variant, flags, out_res, clamp = _CASES[case]
    rng = np.random.default_rng(100 + case)
    base = implement(cascades["rec"], variant)
    secs = tuple(_random_section(rng, fb, ir) for fb, ir in flags)
    gain = int(rng.integers(-(2**31), 2**31))
    impl = dataclasses.replace(
        base, sections=secs, output_gain=gain, output_residue=out_res, clamp_word=clamp
    )
    bits = impl.word_bits
    rows, n = 2, 700
    x = rng.integers(-(2 ** (bits - 1)), 2 ** (bits - 1), (rows, n))
    x[:, 100:160] = 2 ** (bits - 1) - 1  # full-scale runs: saturation in every section
    x[:, 300:330] = -(2 ** (bits - 1))
    x = x.astype(np.int16 if bits == 16 else np.int32)
    state = zero_state(impl, rows)
    y, peaks = simulate(impl, x, state=state, trace=True)
    saturated = 0
    for j in range(rows):
        want, want_pk, want_st = _python_fixed(impl, [int(v) for v in x[j]])
        assert y[j].tolist() == want
        assert peaks.keys() == want_pk.keys()
        for node, v in want_pk.items():
            assert int(peaks[node][j]) == v, node
        layout = impl.state_layout
        for i in range(len(secs)):
            got = [int(state[i, k, j]) for k in range(len(layout))]
            assert got == [want_st[i][name] for name in layout], i
        saturated += sum(want_pk[f"s{i}.y"] > I32[1] for i in range(len(secs)))
    assert saturated  # the saturating path was taken


@pytest.mark.parametrize("variant", ["f32", "f64"])
def test_float_is_df2t_rounded_per_operation(cascades, variant):
    impl = implement(cascades["rec"], variant)
    t = np.float32 if variant == "f32" else np.float64
    clamp = t(impl.clamp_word)
    rng = np.random.default_rng(5)
    x = rng.uniform(-1.2, 1.2, 1500).astype(t)
    x[:40] = t(-0.0)  # signed zeros: the first-order form must match here too
    coef = [tuple(t(c) for c in (*s.b, *s.a)) for s in impl.sections]
    # A section whose stored b2 and a2 are both exactly 0 runs the first-order
    # form (recgen_df2t_*_step1): its 0*x - 0*y is skipped, not computed, since
    # under IEEE rules it can be -0 (or NaN) and change s1's signed zero. The
    # lab REC's first-order high-pass is such a section, so both forms run here.
    first = [b2 == 0 and a2 == 0 for (_, _, b2, _, a2) in coef]
    assert first == [impl.first_order(i) for i in range(len(coef))]
    assert any(first) and not all(first)
    st = [[t(0), t(0)] for _ in coef]
    want = []
    with np.errstate(all="ignore"):
        for v in x:
            for s, (b0, b1, b2, a1, a2), one in zip(st, coef, first, strict=True):
                y = b0 * v + s[0]
                if one:
                    s[0] = b1 * v - a1 * y
                else:
                    s[0] = b1 * v - a1 * y + s[1]
                    s[1] = b2 * v - a2 * y
                v = y
            v = v * t(impl.output_gain)
            want.append(clamp if v > clamp else (-clamp if v < -clamp else v))
    got = simulate(impl, x)
    assert got.dtype == t
    assert np.array_equal(got.view(np.uint8), np.array(want, t).view(np.uint8))


def test_float_kernels_have_no_fused_multiply_add():
    """Without fastmath LLVM keeps a*b + c as two roundings, even for a CPU with FMA.

    The DF2T step (the only multiply-adds) is compiled afresh: cached code
    cannot be inspected.
    """
    import numba

    from recgen.fixedpoint import kernels

    def step(coef, s, x):
        return kernels._df2t_step(coef, 0, s, x) + kernels._df2t_step1(coef, 0, s, x)

    fresh = numba.njit(step)
    for t in (np.float32, np.float64):
        fresh(np.ones((1, 5), t), np.zeros((1, 2), t), t(1))
    for sig in fresh.signatures:
        asm = fresh.inspect_asm(sig)
        assert re.search(r"\bv?muls[sd]", asm)  # the products are there
        assert not re.search(r"\bvfn?m(add|sub)", asm)


@pytest.mark.parametrize("variant", ["q31", "f32"])
def test_rows_and_calls_are_independent(cascades, variant):
    impl = implement(cascades["rec"], variant)
    rng = np.random.default_rng(9)
    x = impl.to_word(rng.uniform(-1.0, 1.0, (3, 900)) * impl.input_full_scale)
    x0 = x[:, 0]
    fixed = impl.is_fixed
    st_all = steady_state(impl, x0)
    y_all = simulate(impl, x, state=st_all, trace=fixed)
    for j in range(3):
        st = steady_state(impl, x0[j : j + 1])
        cuts = ((0, 1), (1, 400), (400, 900))
        parts = [simulate(impl, x[j, a:b], state=st, trace=fixed) for a, b in cuts]
        if fixed:
            ys = np.concatenate([p[0] for p in parts])
            for node, v in y_all[1].items():
                assert int(v[j]) == max(int(p[1][node][0]) for p in parts), node
            assert np.array_equal(ys, y_all[0][j])
        else:
            assert np.concatenate(parts).tobytes() == y_all[j].tobytes()
        assert st[:, :, 0].tobytes() == st_all[:, :, j].tobytes()


def test_a_state_of_the_wrong_shape_is_refused(cascades):
    impl = implement(cascades["notch"], "q31")
    with pytest.raises(InputError, match="state"):
        simulate(impl, np.zeros((2, 10), np.int32), state=zero_state(impl, 3))
