"""Where the overflow proof makes a section's saturation test dead code.

Every fixed-point section rounds its accumulator and saturates the result to
int32 (``recgen_round_sat_i32`` and its residue form), and the reference model
(:mod:`recgen.fixedpoint.kernels`) does the same. Where
:func:`~recgen.fixedpoint.bounds.analyse_bounds` proves a section's rounded
output inside int32 for every input within full scale, that saturation can
never act: the generator then emits the step without the test
(``recgen_df1*_i32_step_nosat``), which gives the same words for every input
and costs fewer instructions on a 32-bit core. This module is the one place
that reads the proof for that choice (the template only renders the helper
names); docs/arithmetic.md ("Saturation the proof removes") gives the argument.

A section qualifies when

* its bound and the bound of every section before it are within int32 (the
  linear model behind a bound holds only while no earlier section
  saturates), and
* it and every section before it have ``a1 + a2 <= 0``: then ``init_steady``
  sets an exact fixed point of the step (docs/arithmetic.md), the state a
  constant input held forever leaves, so the bounds (the l1 norm of the
  responses, an infinite past included) cover the samples after
  ``init_steady`` too. With ``a1 + a2 > 0`` the steady state is only
  rounded, not reachable, and the saturating step is kept.

The output stage keeps its saturation: only there may a signal exceed full
scale (the output gain), and on every bundled drive it can.
"""

from __future__ import annotations

from dataclasses import dataclass

from recgen.fixedpoint.bounds import analyse_bounds
from recgen.fixedpoint.formats import Implementation

__all__ = ["SaturationProof", "saturation_proof"]


@dataclass(frozen=True)
class SaturationProof:
    """Which roundings the bound analysis proves can never saturate.

    Attributes
    ----------
    sections : tuple of bool
        Per section: True when its rounded output is proved inside int32
        (emit the step without the saturation test).
    """

    sections: tuple[bool, ...]


def saturation_proof(impl: Implementation) -> SaturationProof:
    """Read ``impl``'s bound analysis for the dead saturation tests.

    The analysis is run here on ``impl`` itself (a few milliseconds), so the
    proof always belongs to the words and plan being emitted.
    """
    if not impl.is_fixed:
        raise ValueError(f"variant {impl.variant}: saturation proofs are for fixed point only")
    rep = analyse_bounds(impl)
    proved, ok = [], True
    for i, sec in enumerate(impl.sections):
        y = rep.node(f"s{i}.y")
        accs = [nb for nb in rep.nodes if nb.name.startswith(f"s{i}.") and nb.kind == "acc"]
        steady_fixed_point = int(sec.a[0]) + int(sec.a[1]) <= 0
        # the accumulator test is defensive: the coefficient sum rule already keeps every
        # accumulator within int64 (docs/arithmetic.md), so only y and a1 + a2 decide
        ok = (
            ok
            and y.bound <= y.limit
            and all(nb.bound <= nb.limit for nb in accs)
            and steady_fixed_point
        )
        proved.append(ok)
    return SaturationProof(tuple(proved))
