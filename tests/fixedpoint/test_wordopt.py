"""f32 coefficient words chosen for the smallest impulse-response error (recgen.fixedpoint.wordopt).

The reference point is computed here without recgen's optimiser: nearest
float32 rounding of the designed sections (numpy), their response with
scipy, and an independent local search over float32 ulps (``np.nextafter``)
of the same words under the same structure rules. The optimiser solves the
joint closest-vector problem, so it must land at least as close to the
design as any such search that moves one word at a time (coordinate
descent) or every word within +-2 ulps (a full box, for the notches with
their few free words).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from _arith_cases import ALL, REAL
from scipy import signal

from recgen.discrete import discretize, to_sos
from recgen.fixedpoint import implement
from recgen.fixedpoint.quantize import quantisation_report

CASES = {
    "lab15_rec": REAL["lab15_rec"],
    "mill_rec": ALL["mill_rec"],
    "mill_notch": ALL["mill_notch"],
}
#: Relative tie margin: the same words give the same error here (one evaluation path); other
#: words within 1e-9 of it are equally good (float64 sosfilt is good to ~1e-13 relative).
SLACK = 1e-9


def _impl(name: str, variant: str = "f32"):
    return implement(to_sos(discretize(CASES[name]())), variant)


def _design(impl) -> np.ndarray:
    return np.array([[*s.design_b, 1.0, *s.design_a] for s in impl.sections])


def _nearest(rows: np.ndarray) -> np.ndarray:
    """Nearest float32 words [b0 b1 b2 a1 a2] per section, as float64."""
    return rows[:, [0, 1, 2, 4, 5]].astype(np.float32).astype(float)


def _stored(impl) -> np.ndarray:
    return np.array([[*s.b, *s.a] for s in impl.sections], dtype=float)


def _length(rows: np.ndarray) -> int:
    """Samples until the slowest designed pole has decayed to 1e-13."""
    r = max(np.max(np.abs(np.roots([1.0, *row[4:]]))) for row in rows)
    return int(np.ceil(np.log(1e-13) / np.log(r))) * len(rows)


def _error(words: np.ndarray, h_design: np.ndarray) -> float:
    sos = np.ascontiguousarray(np.column_stack([words[:, :3], np.ones(len(words)), words[:, 3:]]))
    delta = np.zeros(len(h_design))
    delta[0] = 1.0
    return float(np.linalg.norm(signal.sosfilt(sos, delta) - h_design))


def _groups(w: np.ndarray) -> list[list[tuple[int, int]]]:
    """Per free word, the (index, sign) of every word that moves with it (rounding's ties)."""
    tied: dict[int, tuple[int, int]] = {}
    for j, src in ((2, 0), (1, 0), (3, 1), (4, 2)):  # zeros on the circle; notch b1 == a1
        if w[j] != 0 and abs(w[j]) == abs(w[src]):
            root, sign = tied.get(src, (src, 1))
            tied[j] = (root, sign * int(np.sign(w[j]) * np.sign(w[src])))
    return [
        [(j, 1)] + [(k, s) for k, (root, s) in tied.items() if root == j]
        for j in range(5)
        if w[j] != 0 and j not in tied
    ]


def _moved(words: np.ndarray, i: int, group: list[tuple[int, int]], k: int) -> np.ndarray:
    """``words`` with free word ``group[0]`` of section ``i`` moved ``k`` ulps, its ties along."""
    out = words.copy()
    j0 = group[0][0]
    v = np.float32(words[i, j0])
    for _ in range(abs(k)):
        v = np.nextafter(v, np.float32(np.inf if k > 0 else -np.inf))
    for j, sign in group:
        out[i, j] = sign * float(v)
    return out


def _coordinate_descent(words: np.ndarray, h_design: np.ndarray) -> float:
    """Best error of single-word moves of +-1, +-2 ulps from ``words``, repeated to a standstill."""
    groups = [_groups(w) for w in words]
    best = _error(words, h_design)
    improved = True
    while improved:
        improved = False
        for i, gs in enumerate(groups):
            for g in gs:
                for k in (-2, -1, 1, 2):
                    cand = _moved(words, i, g, k)
                    e = _error(cand, h_design)
                    if e < best * (1.0 - 1e-12):
                        words, best, improved = cand, e, True
    return best


@pytest.fixture(scope="module")
def built() -> dict:
    out = {}
    for name in CASES:
        impl = _impl(name)
        rows = _design(impl)
        delta = np.zeros(_length(rows))
        delta[0] = 1.0
        out[name] = (impl, rows, signal.sosfilt(rows, delta))
    return out


@pytest.mark.parametrize("name", ["lab15_rec", "mill_rec"])
def test_rec_words_beat_coordinate_descent_over_ulps(built, name):
    """REC: closer than nearest rounding, and than the best one-word-at-a-time ulp search."""
    impl, rows, h = built[name]
    plain = _error(_nearest(rows), h)
    local = _coordinate_descent(_nearest(rows), h)
    ours = _error(_stored(impl), h)
    print(f"{name}: ||h_q - h_d|| nearest {plain:.3e}, ulp descent {local:.3e}, ours {ours:.3e}")
    assert local < plain  # the search found something: the comparison is not vacuous
    assert ours <= local * (1.0 + SLACK)


def test_notch_words_best_in_the_2_ulp_box(built):
    """Notch (zn 0.1: b1 == a1 tied, 4 free words): no choice within +-2 ulps of each is closer."""
    impl, rows, h = built["mill_notch"]
    near = _nearest(rows)
    (groups,) = [_groups(w) for w in near]
    assert len(groups) == 4
    ours = _error(_stored(impl), h)
    best = np.inf
    for steps in itertools.product(range(-2, 3), repeat=len(groups)):
        cand = near
        for g, k in zip(groups, steps, strict=True):
            cand = _moved(cand, 0, g, k)
        best = min(best, _error(cand, h))
    print(f"mill notch: nearest {_error(near, h):.3e}, box best {best:.3e}, ours {ours:.3e}")
    assert ours <= best * (1.0 + SLACK)


@pytest.mark.parametrize("name", sorted(CASES))
def test_structure_kept_and_words_are_float32(built, name):
    """Zero words stay zero, tied words stay tied; every stored value is a float32."""
    impl, rows, _ = built[name]
    near = _nearest(rows)
    for sec, w, n in zip(impl.sections, _stored(impl), near, strict=True):
        assert all(float(np.float32(v)) == v for v in (*w, sec.dc_gain))
        assert np.array_equal(w == 0.0, n == 0.0)
        for j, src in ((2, 0), (1, 0), (3, 1), (4, 2)):
            if n[j] != 0 and abs(n[j]) == abs(n[src]):
                assert w[j] == w[src] * np.sign(n[j]) * np.sign(n[src]), (j, src)
        dc = (w[0] + w[1] + w[2]) / (1.0 + w[3] + w[4])  # the DC gain of the stored words
        assert sec.dc_gain == float(np.float32(dc))
    assert impl.output_gain == 1.0
    assert quantisation_report(impl).ok


def test_lab_rec_first_order_section_keeps_its_form(built):
    """The REC's first-order section: b2 == a2 == 0 and b0 == b1 (zero at z = -1) as designed."""
    impl, rows, _ = built["lab15_rec"]
    assert rows[0, 2] == 0.0 and rows[0, 5] == 0.0
    sec = impl.sections[0]
    assert impl.first_order(0)
    assert sec.b[2] == 0.0 and sec.a[1] == 0.0 and sec.b[0] == sec.b[1]


def test_deterministic_and_f64_keeps_nearest(built):
    """The same cascade gives the same words; f64 stores the designed values themselves."""
    impl = built["lab15_rec"][0]
    again = _impl("lab15_rec")
    assert [(s.b, s.a, s.dc_gain) for s in again.sections] == [
        (s.b, s.a, s.dc_gain) for s in impl.sections
    ]
    f64 = _impl("lab15_rec", "f64")
    assert np.array_equal(_stored(f64), _design(f64)[:, [0, 1, 2, 4, 5]])
