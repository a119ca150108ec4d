"""One draw of a sweep: the perturbed plant in closed loop with each compensation.

The filters and the speed regulator stay as designed on the nominal drive
(the firmware and the commissioned gains do not know the plant's spread);
the plant gets the draw's factors: the torque path's bandwidth and delay,
the mechanics (two-inertia: K, L, J1, J2; multi-mass: every shaft's K and L,
inertia 0 by the motor factor, the others by the load factor), the backlash
gap and the A/D noise, and its own sensor-noise sequence (``seed``).

The nominal design (:func:`recgen.simulate.runner.design_filters`) is made
once per process and drive (keyed by the drive's sha256), and the kernel
with each filter compiled once per process
(:mod:`recgen.simulate.kernel`'s cache, keyed the same way): a worker
compiles the drive's C once, whatever the number of draws it runs.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from recgen.core.drive import drive_sha256
from recgen.core.errors import DesignError
from recgen.simulate.metrics import run_metrics
from recgen.simulate.runner import DesignedFilters, design_filters, run_scenario
from recgen.sweep.draws import Draw

if TYPE_CHECKING:
    from recgen.core.drive import Drive
    from recgen.core.record import Build
    from recgen.core.scenarios import Scenario, SimSettings

__all__ = [
    "METRICS",
    "Row",
    "RunMetrics",
    "SweepJob",
    "designed_for",
    "remember_design",
    "perturbed",
    "simulate_draw",
    "draw_rows",
]

#: One line of the per-draw table: draw, compensation, ``<quantity>_factor`` per swept
#: quantity, the metrics and the verdicts. JSON-shaped: journalled as JSON and read back.
Row = dict[str, Any]
#: One run's :data:`METRICS` (None: the run has no such value) and ``diverged``.
RunMetrics = dict[str, float | bool | None]
#: What every draw of a sweep shares: (drive, settings, scenario, compensations, variant).
SweepJob = tuple["Drive", "SimSettings", "Scenario", tuple[str, ...], str]

#: Per-draw metric columns (recgen.simulate.metrics.run_metrics' names, plus the verdicts).
METRICS = (
    "peak_shaft_torque_pu",
    "taf",
    "settle_cycles",
    "settle_s",
    "effective_damping",
    "speed_droop_pu",
    "recovery_s",
    "rate_clamp_s",
    "torque_limit_s",
    "dac_clamp_s",
    "backlash_s",
)
_DESIGNED: dict[tuple[str, tuple[str, ...]], DesignedFilters] = {}


def designed_for(drive: Drive, roles: tuple[str, ...]) -> DesignedFilters:
    """The nominal design's filters of ``drive`` (made once per process and drive)."""
    key = (drive_sha256(drive), tuple(sorted(roles)))
    if key not in _DESIGNED:
        _DESIGNED[key] = design_filters(drive, key[1])
    return _DESIGNED[key]


def remember_design(drive: Drive, build: Build) -> None:
    """Use ``build``'s filters (a :class:`recgen.core.record.Build`) for the draws of ``drive``."""
    designed = DesignedFilters.of(build)
    for roles in (("notch", "rec"), ("notch",), ("rec",)):
        _DESIGNED[(drive_sha256(drive), roles)] = designed


def perturbed(drive: Drive, settings: SimSettings, draw: Draw) -> tuple[Drive, SimSettings]:
    """(drive, settings) of the draw's plant (the regulator and filters are not touched)."""
    f = draw.factor
    tr = drive.torque_regulator
    tr = dataclasses.replace(
        tr, bandwidth=tr.bandwidth * f("torque_bandwidth"), delay=tr.delay * f("delay")
    )
    m = drive.mechanics
    mech = dataclasses.replace(
        m,
        motor_inertia=m.motor_inertia * f("motor_inertia"),
        load_inertia=m.load_inertia * f("load_inertia"),
        stiffness=m.stiffness * f("stiffness"),
        damping=m.damping * f("damping"),
    )
    mm = drive.multimass
    if mm is not None:
        springs = tuple(
            dataclasses.replace(
                s, stiffness=s.stiffness * f("stiffness"), damping=s.damping * f("damping")
            )
            for s in mm.springs
        )
        inertias = tuple(
            j * (f("motor_inertia") if i == 0 else f("load_inertia"))
            for i, j in enumerate(mm.inertias)
        )
        mm = dataclasses.replace(mm, springs=springs, inertias=inertias)
    plant = dataclasses.replace(drive, torque_regulator=tr, mechanics=mech, multimass=mm)
    sim = dataclasses.replace(
        settings,
        backlash=tuple(b * f("backlash") for b in settings.backlash),
        adc_noise=settings.adc_noise * f("adc_noise"),
        seed=draw.noise_seed,
    )
    return plant, sim


def simulate_draw(
    drive: Drive,
    settings: SimSettings,
    scenario: Scenario,
    compensation: str,
    variant: str,
    draw: Draw,
    designed: DesignedFilters | None,
) -> RunMetrics:
    """Metrics of one run (``diverged`` True and the metrics None when it ran away)."""
    plant, sim = perturbed(drive, settings, draw)
    try:
        traces = run_scenario(
            plant,
            scenario,
            compensation=compensation,
            variant=variant,
            settings=sim,
            designed=designed,
            regulator_drive=drive,
        )
    except DesignError:  # the run diverged: a result of the draw, not an error
        return {**dict.fromkeys(METRICS), "diverged": True}
    m = run_metrics(traces, scenario, plant.mechanics.resonance)
    return {**{k: m[k] for k in METRICS}, "diverged": False}


def draw_rows(
    drive: Drive,
    settings: SimSettings,
    scenario: Scenario,
    compensations: Sequence[str],
    variant: str,
    draw: Draw,
) -> list[Row]:
    """One row per compensation of ``draw``: its factors, metrics and verdicts."""
    roles = tuple(c for c in compensations if c != "off")
    designed = designed_for(drive, roles) if roles else None
    rows: list[Row] = []
    for comp in compensations:
        m = simulate_draw(drive, settings, scenario, comp, variant, draw, designed)
        zeta = m["effective_damping"]
        settled = m["settle_cycles"] is not None
        rows.append(
            {
                "draw": draw.index,
                "compensation": comp,
                **{f"{name}_factor": value for name, value in draw.factors},
                **m,
                "settled": settled,
                "stable": not m["diverged"] and (settled or (zeta is not None and zeta > 0.0)),
            }
        )
    return rows
