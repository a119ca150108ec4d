"""Where verification's reference runs :mod:`recgen.fixedpoint`: simulate and bound.

Kept narrow on purpose (the manifest reader, :mod:`recgen.manifest`, rebuilds
the Implementation), so a change in the fixed-point API changes few files.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from recgen.fixedpoint import Implementation, analyse_bounds
from recgen.fixedpoint import simulate as _simulate

__all__ = [
    "simulate",
    "simulate_traced",
    "worst_case",
    "bounds",
]


def simulate(impl: Implementation, codes: np.ndarray) -> np.ndarray:
    """Model output for input ``codes`` ((n,) or (batch, n)) from the zero state."""
    return np.asarray(_simulate(impl, codes))


def simulate_traced(impl: Implementation, codes: np.ndarray) -> tuple[np.ndarray, dict[str, int]]:
    """Model output and the peak |value| of every node over all rows (fixed point)."""
    y, peaks = _simulate(impl, codes, trace=True)
    return y, {k: int(np.max(v)) if np.size(v) else 0 for k, v in peaks.items()}


def worst_case(impl: Implementation) -> NDArray[np.float64]:
    """Concatenated worst-case sign sequences (+-1 = full scale) of every section and the output.

    The critical node (least headroom) comes first; each sequence drives its
    node to the proved bound at its last sample when started from rest.
    """
    rep = analyse_bounds(impl)
    names = [rep.critical_node] + [
        nb.name
        for nb in rep.nodes
        if nb.kind in ("section", "output") and nb.name != rep.critical_node
    ]
    seqs = []
    for name in names:
        h = rep._responses[name]
        nz = np.flatnonzero(np.abs(h) > 1e-15 * np.max(np.abs(h)))
        length = int(nz[-1]) + 1 if nz.size else 1
        seqs.append(rep.worst_case_input(name, length).astype(float))
    return np.concatenate(seqs)


def bounds(impl: Implementation) -> tuple[bool, dict[str, float], dict[str, int | float], float]:
    """(overflow proved impossible, headroom bits per node, bound per node, least headroom).

    The least headroom is over the accumulators and section outputs; the
    output word may exceed full scale by design (the D/A saturates), so it
    is not an overflow and not counted.
    """
    rep = analyse_bounds(impl)
    return (
        bool(rep.overflow_free),
        rep.headroom_bits_per_node(),
        {nb.name: nb.bound for nb in rep.nodes},
        float(rep.min_headroom_bits),
    )
