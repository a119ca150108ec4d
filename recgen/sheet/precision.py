"""The sheet's accuracy/cost dial: every precision plan of a fixed-point variant.

Per plan (residue treatment per section, :mod:`recgen.fixedpoint.plans`, and the
cost-first plan ``fold``, :mod:`recgen.fixedpoint.costfirst`): the
predicted RMS rounding error in output LSB beside the estimated Cortex-M4F
instructions per sample (:func:`recgen.fixedpoint.dial.estimated_m4f_instructions`,
fitted to emulated counts; ``benchmarks/results_plans.md`` has the emulated
figures of the lab filters), with the plan the C runs and recgen's default
marked, so the engineer sees what a ``[precision]`` budget would buy. With
``recgen build --core cortex-m4f`` the plan in the C also carries its measured
cost (emulated ``_process``, :mod:`recgen.cortexm.oncore`) beside the estimate.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from recgen.fixedpoint.dial import estimated_m4f_instructions
from recgen.fixedpoint.formats import is_folded
from recgen.fixedpoint.plans import all_plans, default_plan, dial_plans, plan_of, predicted_rms_lsb

if TYPE_CHECKING:
    from recgen.fixedpoint.formats import Implementation

__all__ = ["precision_rows"]


def precision_rows(
    impl: Implementation, measured: Mapping[str, Any] | None = None
) -> list[dict[str, str]]:
    """Rows of the dial for ``impl`` (fixed point only; empty for float variants).

    ``measured``: this filter's ``--core cortex-m4f`` entry of the verify report, whose
    instructions per sample go beside the estimate of the plan in the C.
    """
    if not impl.is_fixed:
        return []
    used = plan_of(impl)
    if is_folded(impl):
        # the cost-first plan's own words: its row, then the treatments of those words
        # (recgen's default plan has other words, so no row is marked default)
        plans = [(used, impl)] + [r for r in all_plans(impl) if set(r[0]) != {"plain"}]
        default = None
    else:
        plans = dial_plans(impl)
        default = default_plan(impl)
    return [
        {
            "plan": " + ".join(plan),
            "error": f"{predicted_rms_lsb(im):.3g}",
            "cost": f"{estimated_m4f_instructions(im):.0f}",
            "measured": f"{measured['process_instructions_per_sample']:.1f}"
            if measured and plan == used and "skipped" not in measured
            else "",
            "mark": ", ".join(
                m for m, on in (("in the C", plan == used), ("default", plan == default)) if on
            ),
        }
        for plan, im in plans
    ]
