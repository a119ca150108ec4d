"""ContinuousFilter.state_space: the one zpk -> real state-space realisation, against scipy."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as sig

from recgen.core.filters import ContinuousFilter, FilterIO, real_groups


def _filt(zeros, poles, gain) -> ContinuousFilter:
    return ContinuousFilter(tuple(zeros), tuple(poles), gain, FilterIO("rec", 1e-3, 2.0, 1.0))


def _response(ss, w: np.ndarray) -> np.ndarray:
    """C (jwI - A)^-1 B + D by one linear solve per frequency (independent of the code)."""
    a, b, c, d = ss
    n = a.shape[0]
    return np.array([(c @ np.linalg.solve(1j * x * np.eye(n) - a, b) + d)[0, 0] for x in w])


CASES = [
    # zeros, poles, gain: REC-like (zero at 0, real RHP zero, complex pair, DC block)
    ((0j, -185.0, 830.0), (-377.0, -184.0 + 312.0j, -184.0 - 312.0j, -100.0), -275.3),
    # complex zero pair and real zeros over five poles (odd order)
    (
        (-3.0, -50.0 + 200.0j, -50.0 - 200.0j, 0.0),
        (-10.0, -20.0, -100 + 300j, -100 - 300j, -700),
        12.5,
    ),
    # biquad notch, proper with a direct term
    ((-0.0 + 285.0j, -0.0 - 285.0j), (-57.0 + 279.2j, -57.0 - 279.2j), 1.0),
    # first-order lag
    ((), (-300.0,), 300.0),
]


@pytest.mark.parametrize(("zeros", "poles", "gain"), CASES)
def test_state_space_matches_scipy_zpk(zeros, poles, gain):
    """Frequency response within 1e-10 (relative) of scipy's freqs_zpk; poles to 1e-12."""
    f = _filt(zeros, poles, gain)
    ss = f.state_space()
    n = len(poles)
    assert ss.a.shape == (n, n) and ss.b.shape == (n, 1) and ss.c.shape == (1, n)
    assert ss.d.shape == (1, 1)
    w = np.geomspace(0.1, 1e4, 200)
    _, ref = sig.freqs_zpk(zeros, poles, gain, worN=w)
    assert np.max(np.abs(_response(ss, w) - ref) / np.abs(ref)) < 1e-10
    key = lambda z: (round(z.real, 6), z.imag)  # noqa: E731
    got = sorted(np.linalg.eigvals(ss.a), key=key)
    assert got == pytest.approx(sorted((complex(p) for p in poles), key=key), rel=1e-12)


def test_state_space_sections_are_at_most_second_order():
    """The realisation is block lower-triangular with blocks of size 1 or 2 (cascade)."""
    f = _filt(*CASES[1])
    a = f.state_space().a
    assert np.all(np.triu(a, 2) == 0.0)  # nothing above the first superdiagonal
    assert np.count_nonzero(np.diag(a, 1)) <= 2  # only inside the two 2x2 companion blocks


def test_static_gain_and_dc():
    """No poles: d is the gain; and the DC gain of a realisation equals H(0) in zpk form."""
    ss = _filt((), (), -2.5).state_space()
    assert ss.a.shape == (0, 0) and ss.d[0, 0] == -2.5
    f = _filt(*CASES[1])
    a, b, c, d = f.state_space()
    assert float((d - c @ np.linalg.solve(a, b))[0, 0]) == pytest.approx(f.dc_gain, rel=1e-12)


def test_refuses_improper_or_non_real():
    with pytest.raises(ValueError, match="improper"):
        _filt((-1.0, -2.0), (-3.0,), 1.0).state_space()
    with pytest.raises(ValueError, match="conjugate"):
        _filt((), (-1.0 + 2.0j, -3.0), 1.0).state_space()
    with pytest.raises(ValueError, match="conjugate"):
        real_groups([-1.0 + 2.0j, -1.0 - 2.5j])


def test_one_filter_io_through_every_stage():
    """The FilterIO made with the design is the very object each later form carries."""
    from _arith_cases import lab_rec

    from recgen.discrete import discretize, to_sos
    from recgen.fixedpoint import implement

    cf = lab_rec()
    df = discretize(cf)
    cascade = to_sos(df)
    impl = implement(cascade, "q31")
    assert df.io is cf.io and cascade.io is cf.io and impl.io is cf.io
    assert (impl.role, impl.sample_time, impl.prewarp) == ("rec", 1e-3, cf.io.prewarp)
    other = implement(cascade, "q31", output_full_scale=2.0)  # a derived io, the rest kept
    assert other.io == FilterIO("rec", 1e-3, 2.0, 2.0, cf.output_clamp, cf.prewarp)
    assert set(impl.to_dict()) >= {"role", "sample_time", "input_full_scale", "output_clamp"}
    assert "prewarp" not in impl.to_dict() and "io" not in impl.to_dict()


def test_filter_io_numbers_are_floats():
    """Whole numbers given to FilterIO come out as floats (the manifest writes 2.0, not 2)."""
    io = FilterIO("notch", 1, 2, 1, 1, 300)
    assert all(
        type(v) is float
        for v in (io.sample_time, io.input_full_scale, io.output_full_scale, io.output_clamp)
    )
    assert type(io.prewarp) is float and FilterIO("rec", 1e-3, 2.0, 1.0).output_clamp is None
