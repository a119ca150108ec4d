"""``[sweep] build_draws``: the small sweep ``recgen build`` runs beside its time simulation.

Serially in the build's process, on the ``[sweep]`` scenario with all three
compensations, the build's own filters in the loop (its Implementations, so
nothing is designed again; f64 when built, else the first variant built).
It adds ``sweep.json`` (the summary of ``recgen sweep``) and
``sweep_draws.csv`` (its per-draw table) to the build folder. It judges
nothing: the exceedance probability and its interval are the answer.
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

from recgen.core.scenarios import scenario_by_name, settings_of
from recgen.sweep.draws import make_draws, quantities_of
from recgen.sweep.engine import draw_rows, remember_design
from recgen.sweep.summary import columns_of, summarise, table_csv, table_rows

if TYPE_CHECKING:
    from recgen.core.record import Build
    from recgen.core.scenarios import SweepSettings

__all__ = ["build_sweep"]

_COMPENSATIONS = ("off", "notch", "rec")


def build_sweep(build: Build, spec: SweepSettings) -> dict[str, str]:
    """{file name: text} of the build's sweep of ``spec.build_draws`` draws."""
    drive = build.drive
    settings = settings_of(drive)
    scenario = scenario_by_name(settings, spec.scenario)
    variant = "f64" if "f64" in build.variants else build.variants[0]
    remember_design(drive, build)
    quantities = quantities_of(spec, settings)
    done = {
        d.index: draw_rows(drive, settings, scenario, _COMPENSATIONS, variant, d)
        for d in make_draws(spec.seed, spec.build_draws, quantities)
    }
    rows = table_rows(done, _COMPENSATIONS, spec.torque_rating)
    record = {
        "command": "recgen build (sweep)",
        "drive": drive.name,
        "draws": spec.build_draws,
        "seed": spec.seed,
        "scenario": scenario.name,
        "variant": variant,
        "quantities": [
            {"name": q.name, "distribution": q.distribution, "spread": q.spread} for q in quantities
        ],
        "torque_rating_pu": spec.torque_rating,
        "summary": summarise(rows, _COMPENSATIONS, spec.torque_rating),
    }
    return {
        "sweep.json": json.dumps(record, indent=2, sort_keys=True) + "\n",
        "sweep_draws.csv": table_csv(rows, columns_of(quantities)),
    }
