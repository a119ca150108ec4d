"""Overflow proof: bounds against traced peaks of the exact model under worst-case inputs."""

from __future__ import annotations

import numpy as np
import pytest
from _arith_cases import ALL
from scipy import signal

from recgen.discrete import discretize, to_sos
from recgen.discrete.sos import DEFAULT_TARGET
from recgen.fixedpoint import analyse_bounds, implement, simulate


@pytest.mark.parametrize("variant", ["q31", "q15"])
@pytest.mark.parametrize("name", sorted(ALL))
def test_worst_case_reaches_bound_and_nothing_exceeds_it(name, variant):
    """The worst-case sequence drives each node to >= 90 % of its bound; no trace exceeds one.

    Residue nodes (kind "residue": ``fb``, ``ffr``, ``out.res``) are bounded by
    the residue range, not by the input; no input sequence is designed for them,
    so they are only checked not to exceed the bound.
    """
    impl = implement(to_sos(discretize(ALL[name]())), variant)
    rep = analyse_bounds(impl)
    assert rep.overflow_free
    n = 3000
    xs = [rep.worst_case_words(nb.name, n) for nb in rep.nodes]
    rng = np.random.default_rng(3)
    top = 2 ** (impl.word_bits - 1)
    xs.append(rng.integers(-top, top, n).astype(xs[0].dtype))
    _, peaks = simulate(impl, np.stack(xs), trace=True)
    for i, nb in enumerate(rep.nodes):
        assert np.max(peaks[nb.name]) <= nb.bound, nb.name
        if nb.kind != "residue":
            assert peaks[nb.name][i] >= 0.9 * nb.bound, nb.name
    crit = rep.node(rep.critical_node)
    assert crit.headroom_bits > 0.0


def test_section_bound_equals_l1_target_times_full_scale():
    """Independent: L1 of the scaled first section (scipy sosfilt) x 2^31, plus rounding terms."""
    impl = implement(to_sos(discretize(ALL["mill_rec"]())), "q31")
    rep = analyse_bounds(impl)
    sec = impl.sections[0]
    row = np.array([[*sec.real_b(), 1.0, *sec.real_a()]])
    x = np.zeros(20000)
    x[0] = 1.0
    l1 = np.sum(np.abs(signal.sosfilt(row, x)))
    assert l1 == pytest.approx(DEFAULT_TARGET, rel=1e-6)
    b = rep.node("s0.y").bound
    assert 2**31 * l1 <= b <= 2**31 * l1 + 200  # + rounding noise gain x 1/2 LSB
    assert rep.min_headroom_bits == pytest.approx(-np.log2(DEFAULT_TARGET), abs=1e-3)


@pytest.mark.parametrize("variant", ["f32", "f64"])
@pytest.mark.parametrize("name", sorted(ALL))
def test_float_bounds_report_type_limits(name, variant):
    """Headroom = log2(type max / (IFS x max L1 of the partial cascades)), L1 by scipy sosfilt."""
    impl = implement(to_sos(discretize(ALL[name]())), variant)
    rep = analyse_bounds(impl)
    assert rep.overflow_free
    rows = np.array([[*s.real_b(), 1.0, *s.real_a()] for s in impl.sections])
    x = np.zeros(20000)
    x[0] = 1.0
    l1 = max(np.sum(np.abs(signal.sosfilt(rows[: i + 1], x))) for i in range(len(rows)))
    fmax = float(np.finfo(np.float32 if variant == "f32" else np.float64).max)
    expect = np.log2(fmax / (impl.input_full_scale * l1))
    assert rep.min_headroom_bits == pytest.approx(expect, abs=1e-6)  # the bound's margin 1e-9 b
    assert rep.min_headroom_bits < (128 if variant == "f32" else 1024)


def _old_rounding_bound(impl) -> float:
    """The former bound: every section's rounding through its own poles (1/A) and later ones."""
    rows = [[*s.real_b(), 1.0, *s.real_a()] for s in impl.sections]
    delta = np.zeros(100_000)
    delta[0] = 1.0
    total = 0.5
    for i in range(len(rows)):
        h = signal.lfilter([1.0], [1.0, *rows[i][4:]], delta)
        if i + 1 < len(rows):
            h = signal.sosfilt(np.array(rows[i + 1 :]), h)
        total += 0.5 * np.sum(np.abs(h)) * abs(impl.output_gain) / 2.0**impl.output_q
    return float(total)


@pytest.mark.parametrize("variant", ["q31", "q15"])
@pytest.mark.parametrize("name", ["lab_notch", "mill_notch", "mill_rec"])
def test_rounding_bound_holds_and_is_tight(name, variant):
    """|model - exact linear output| <= rounding_bound_lsb, and the bound is reached (>= 95 %).

    The exact linear output is scipy ``sosfilt`` of the stored words (float64,
    a few 1e-6 LSB off near z = 1). q31 with residues carried leaves the output rounding (1/2)
    alone, where the former 1/A bound said 63 (lab notch) to 222 LSB (mill notch).
    """
    from recgen.verify.checks import rounding_bound_lsb

    impl = implement(to_sos(discretize(ALL[name]())), variant, output_clamp=None)
    u = np.random.default_rng(1).uniform(-1.0, 1.0, (4, 20_000)) * impl.input_full_scale
    peak = np.max(np.abs(signal.sosfilt(impl.design_sos(), u, axis=-1)))
    x = impl.to_word(u * min(1.0, 0.95 * impl.output_full_scale / peak))  # no saturation
    lin = signal.sosfilt(impl.quantised_sos(), impl.input_from_word(x), axis=-1)
    dev = float(np.max(np.abs(simulate(impl, x) - lin * impl.output_scale)))
    bound = rounding_bound_lsb(impl)
    old = _old_rounding_bound(impl)
    print(f"{name} {variant}: max deviation {dev:.4f} LSB, bound {bound:.4f} (1/A bound {old:.3f})")
    assert dev <= bound + 2e-5
    assert dev >= 0.95 * bound
    if variant == "q31":
        assert bound < 0.5 + 1e-3 < 10.0 < old
