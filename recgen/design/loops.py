"""Loop vetting by successive closure (thesis 8.1): REC loop, inner, then outer speed loop.

Topology (thesis fig. 8-1): the torque reference ``v`` passes the pure delay
into the delay-free plant (torque lag and mechanics); the REC adds its
correction ``R(s) tau_s`` to ``v``; the inner speed regulator adds
``N(s) K3 (u_o - w_m)`` (``N`` the notch, at the regulator output); the outer
regulator makes ``u_o`` from ``w_ref - w_m``. Every loop runs through the
delay, so cutting the loop *at the delay* leaves one rational system ``M``
(delay output ``u_d`` in, torque reference ``v`` out) for each closure stage.

* Pade model (as the thesis' root loci): closing ``M`` through the configured
  Pade approximation gives the closed-loop poles, stability and damping.
* Exact delay: the closed-loop characteristic function is the quasi-polynomial
  ``f(s) = det(sI - A_M - exp(-s Td) B_M C_M)`` (retarded type, no poles);
  its right-half-plane roots are counted by the argument principle along the
  imaginary axis, ``Z = n/2 - arg f |_0^inf / pi``. Gain, phase, delay and
  modulus margins of each loop come from its frequency response with
  ``exp(-jw Td)``, on a dense grid with refined crossings, never from Pade.

Where the two disagree (Pade stable, exact unstable) or the exact margins
are small, the loop is flagged.

The building blocks are public for the robustness sweeps and the sheet's root
loci: :func:`stage_matrices` assembles a stage's :class:`DelayCut`,
:func:`pade_closed` closes it through the Pade delay, :func:`stage_poles`
gives its poles.

The code sits in three modules, one per concern: :mod:`recgen.design.loop_plant`
(the plant and the delay cuts), :mod:`recgen.design.delay_margins` (exact-delay
margins and root counts) and :mod:`recgen.design.loop_vetting` (the successive
closure and its verdicts). This module gathers their names, the way they are
imported (``from recgen.design.loops import vet_loop``).
"""

from __future__ import annotations

from recgen.design.delay_margins import (
    MAX_PHASE_POINTS,
    Margins,
    loop_margins,
    rhp_roots_exact_delay,
)
from recgen.design.loop_plant import (
    DelayCut,
    Plant,
    pade_closed,
    plant_model,
    stage_matrices,
    stage_poles,
)
from recgen.design.loop_vetting import (
    MARGINAL_GAIN_DB,
    MARGINAL_MODULUS,
    MARGINAL_PHASE_DEG,
    LoopResult,
    Peak,
    ResonantPair,
    Stage,
    _rates,  # noqa: F401 (recgen.vetting's rate list)
    rigid_body_target,
    vet_drive,
    vet_loop,
    vet_multimass,
)

__all__ = [
    "MARGINAL_GAIN_DB",
    "MARGINAL_PHASE_DEG",
    "MARGINAL_MODULUS",
    "Plant",
    "Margins",
    "ResonantPair",
    "Peak",
    "Stage",
    "LoopResult",
    "plant_model",
    "DelayCut",
    "stage_matrices",
    "pade_closed",
    "stage_poles",
    "loop_margins",
    "rhp_roots_exact_delay",
    "MAX_PHASE_POINTS",
    "vet_loop",
    "vet_drive",
    "vet_multimass",
    "rigid_body_target",
]
