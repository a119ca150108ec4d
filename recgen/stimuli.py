"""Test signals for the compiled filters, in units of the input full scale.

Every generator returns float64 samples in ``[-1, 1]`` (1 = input full
scale); :func:`to_codes` turns them into the integer codes of a fixed-point
variant (round to nearest, saturate), or the float type of a float variant.
All are deterministic: fixed seeds, no clock. Both the golden vectors
(:mod:`recgen.codegen.test_vectors`) and verification (:mod:`recgen.verify`)
drive the filters with them, so they sit below both.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from recgen.core.formats import format_of

__all__ = [
    "SEED",
    "KINDS",
    "random",
    "steps",
    "impulses",
    "chirp",
    "repeat_to",
    "to_codes",
    "from_codes",
    "code_scale",
    "stimulus",
    "stimulus_batch",
]

#: Seed of the random stimulus (fixed: reports are reproducible).
SEED = 20010615

#: The stimulus kinds :func:`stimulus` knows, in report order.
KINDS = ("random", "steps", "impulses", "chirp", "worst_case")


def random(n: int, seed: int = SEED) -> np.ndarray:
    """Uniform white noise over the full scale (every code equally likely)."""
    rng = np.random.default_rng(seed)
    return rng.uniform(-1.0, 1.0, n)


def steps(n: int, hold: int = 1000) -> np.ndarray:
    """Full-scale steps: +1, -1, 0, +1, +0.5, -1, -0.5, 0 held ``hold`` samples each.

    Includes the +1 -> -1 reversal (largest step a sensor can deliver) and
    returns to zero, so the filter's step and release both show.
    """
    levels = np.array([1.0, -1.0, 0.0, 1.0, 0.5, -1.0, -0.5, 0.0])
    idx = (np.arange(n) // hold) % levels.size
    return levels[idx]


def impulses(n: int, spacing: int = 1000) -> np.ndarray:
    """Full-scale impulses of alternating sign every ``spacing`` samples."""
    x = np.zeros(n)
    pos = np.arange(0, n, spacing)
    x[pos] = np.where(np.arange(pos.size) % 2 == 0, 1.0, -1.0)
    return x


def chirp(n: int, sample_time: float, f0: float = 0.5, f1_ratio: float = 0.45) -> np.ndarray:
    """Logarithmic full-scale sweep from ``f0`` Hz to ``f1_ratio * fs``, repeated.

    One sweep lasts ``min(n, 20 s)``; phase is continuous within a sweep.
    """
    fs = 1.0 / sample_time
    f1 = f1_ratio * fs
    length = int(min(n, round(20.0 * fs)))
    t = np.arange(length) * sample_time
    dur = length * sample_time
    k = np.log(f1 / f0) / dur
    phase = 2.0 * np.pi * f0 * (np.expm1(k * t)) / k
    return repeat_to(np.sin(phase), n)


def repeat_to(seq: np.ndarray, n: int) -> np.ndarray:
    """Tile ``seq`` until it holds ``n`` samples."""
    seq = np.asarray(seq, dtype=float)
    if seq.size == 0:
        raise ValueError("cannot repeat an empty sequence")
    reps = -(-n // seq.size)
    return np.tile(seq, reps)[:n]


def code_scale(variant: str) -> float:
    """Codes per unit of full scale: 2**31 for q31, 2**15 for q15, 1 for floats."""
    return format_of(variant).code_scale


def to_codes(x: np.ndarray, variant: str) -> np.ndarray:
    """Full-scale units -> the variant's sample type (round to nearest, saturate)."""
    x = np.asarray(x, dtype=np.float64)
    fmt = format_of(variant)
    if not fmt.is_fixed:
        return x.astype(np.dtype(fmt.dtype))
    lo, hi = fmt.word_range
    codes: NDArray[np.float64] = np.clip(np.rint(x * fmt.code_scale), lo, hi)
    return codes.astype(np.dtype(fmt.dtype))


def from_codes(y: np.ndarray, variant: str) -> np.ndarray:
    """The variant's samples -> float64 full-scale units."""
    return np.asarray(y, dtype=np.float64) / code_scale(variant)


def stimulus(
    kind: str, n: int, sample_time: float, worst_case: np.ndarray | None = None
) -> np.ndarray:
    """The ``n``-sample stimulus ``kind`` (one of :data:`KINDS`), full-scale units.

    ``worst_case`` is the sign sequence (or full-scale sequence) from the
    bound analysis, tiled to ``n``; without it that kind is not available.
    """
    first: NDArray[np.float64] = stimulus_batch(kind, 1, n, sample_time, worst_case)[0]
    return first


def stimulus_batch(
    kind: str,
    rows: int,
    length: int,
    sample_time: float,
    worst_case: np.ndarray | None = None,
) -> np.ndarray:
    """``rows`` different realisations of ``kind``, each ``length`` samples, shape (rows, length).

    Each row is run from a fresh filter state, so the reference model can
    simulate all rows at once (it is vectorised over the batch). Rows differ:
    random uses seeds ``SEED + row``; steps rotate the level sequence and
    vary the hold (400-1400 samples); impulses vary the spacing; the chirp
    splits 0.5 Hz to 0.45 fs into ``rows`` contiguous log bands; the worst
    case is rotated by a row-dependent offset.
    """
    if rows < 1 or length < 1:
        raise ValueError("rows and length must be positive")
    out = np.empty((rows, length))
    if kind == "random":
        for r in range(rows):
            out[r] = random(length, SEED + r)
    elif kind == "steps":
        for r in range(rows):
            out[r] = np.roll(steps(length + 1400 * 8, hold=400 + (r * 397) % 1001), -r * 400)[
                :length
            ]
    elif kind == "impulses":
        for r in range(rows):
            out[r] = impulses(length, spacing=600 + (r * 211) % 900)
    elif kind == "chirp":
        f0, f1 = 0.5, 0.45 / sample_time
        edges = np.geomspace(f0, f1, rows + 1)
        for r in range(rows):
            out[r] = _sweep(length, sample_time, edges[r], edges[r + 1])
    elif kind == "worst_case":
        if worst_case is None:
            raise ValueError("the worst-case stimulus needs the bound analysis' sequence")
        seq = np.asarray(worst_case, dtype=float)
        for r in range(rows):
            out[r] = repeat_to(np.roll(seq, -((r * 7919) % seq.size)), length)
    else:
        raise ValueError(f"unknown stimulus kind {kind!r}; expected one of {', '.join(KINDS)}")
    return out


def _sweep(n: int, sample_time: float, fa: float, fb: float) -> np.ndarray:
    """One full-scale log sweep from ``fa`` to ``fb`` Hz over ``n`` samples."""
    t = np.arange(n) * sample_time
    dur = max(n * sample_time, sample_time)
    k = float(np.log(fb / fa) / dur)
    return np.sin(2.0 * np.pi * fa * np.expm1(k * t) / k)
