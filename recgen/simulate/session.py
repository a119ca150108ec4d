"""A whole ``recgen simulate`` session: scenarios x compensations, metrics, files.

:func:`simulate_runs` runs every requested scenario with every requested
compensation (the compiled C of one variant in the loop, or ``ideal``: the
continuous linear model), computes the metrics and renders every output
file in memory; the command writes them in one atomic step.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json

from recgen import __version__
from recgen.core.errors import DesignError
from recgen.core.names import MANIFEST
from recgen.core.scenarios import (
    BUILTIN_SCENARIOS,
    COMPENSATIONS,
    Scenario,
    SimSettings,
    scenario_by_name,
)
from recgen.simulate.metrics import ripple_metrics, run_metrics
from recgen.simulate.outputs import metrics_json, run_stem, trace_csv, trace_npz

__all__ = [
    "ideal_settings",
    "default_scenarios",
    "simulate_runs",
    "sensor_clause",
    "folder_manifest",
    "sensors_of",
    "Session",
]


def ideal_settings(settings: SimSettings) -> SimSettings:
    """The same plant step and rates with every nonlinearity and sensor effect off."""
    return dataclasses.replace(
        settings,
        tach="ideal",
        torque_sensor_bandwidth=None,
        adc_bits=None,
        adc_noise=0.0,
        spike_rate=0.0,
        dropout_rate=0.0,
        torque_limit=None,
        rate_limit=None,
        torque_regulator_order=1,
        backlash=(),
    )


def default_scenarios(settings: SimSettings) -> tuple[str, ...]:
    """Built-in scenario names, then the configured ones that are not built-in."""
    names = [s.name for s in BUILTIN_SCENARIOS]
    names += [s.name for s in settings.scenarios if s.name not in names]
    return tuple(names)


@dataclasses.dataclass
class Session:
    """What a session produced: JSON run objects, traces per run and files to write."""

    runs: list[dict]
    traces: dict[str, object]
    files: dict[str, str | bytes]


def simulate_runs(
    drive,
    scenarios: tuple[str, ...] | None = None,
    compensations: tuple[str, ...] = COMPENSATIONS,
    variant: str = "f64",
    ideal: bool = False,
    trace_dir: str = ".",
    designed=None,
    stage=None,
) -> Session:
    """Run and measure every scenario x compensation; render the files (not written).

    ``stage``: a context-manager factory ``stage(label)`` timing each step for the
    command's progress lines (:class:`recgen.io.progress.Progress`'s ``stage``); None: silent.
    """
    import contextlib

    stage = stage or (lambda label: contextlib.nullcontext())
    from recgen.core.scenarios import settings_of
    from recgen.simulate.runner import check_budget, check_filter_rates, design_filters
    from recgen.simulate.tracelog import log_csv

    settings = settings_of(drive)
    names = scenarios or default_scenarios(settings)
    check_filter_rates(drive, settings, compensations)  # bad rates fail before the design
    check_budget(settings, [scenario_by_name(settings, n) for n in names], compensations)
    if designed is None and any(c != "off" for c in compensations):
        # only the filters asked for (compensation off needs no design)
        with stage("design and implement the filters"):
            designed = design_filters(drive, tuple(c for c in compensations if c != "off"))
    w0 = drive.mechanics.resonance
    band = (2.0 * drive.speed_regulator.outer, 3.0 * w0)  # the sampled vetting's
    runs, traces, files = [], {}, {}
    for name in names:
        sc: Scenario = scenario_by_name(settings, name)
        for comp in compensations:
            st = ideal_settings(settings) if ideal else settings
            with stage(f"run {len(runs) + 1}/{len(names) * len(compensations)}: {name}, {comp}"):
                tr = _one_run(drive, sc, comp, variant, ideal, settings, designed)
            stem = run_stem(name, comp, variant, ideal)
            csv_name = f"{stem}.csv"
            if sc.excitation == "prbs":
                # what the drive's trace recorder logs, in identify's columns
                files[csv_name] = log_csv(tr, st)
            else:
                files[csv_name] = trace_csv(tr)
            files[f"{stem}.npz"] = trace_npz(tr)
            run = {
                "scenario": name,
                "compensation": comp,
                "variant": "continuous" if ideal else variant,
                **run_metrics(tr, sc, w0, band),
                "trace": f"{trace_dir.rstrip('/')}/{csv_name}",
            }
            runs.append(run)
            traces[stem] = (sc, comp, tr)
    detail = []
    for run, (stem, (sc, _comp, tr)) in zip(runs, traces.items(), strict=True):
        # file names relative to the folder: the folder can move (stdout has the paths)
        extra = {"trace": f"{stem}.csv", "npz": f"{stem}.npz", **ripple_metrics(tr, sc, w0)}
        detail.append({**run, **extra})
    files["metrics.json"] = metrics_json(detail)
    files[MANIFEST] = folder_manifest(drive, files)
    return Session(runs, traces, files)


def sensors_of(drive, designed) -> tuple:
    """The sensors of a run in loop terms (:func:`recgen.design.sensors.sensor_resolutions`).

    From the drive's own ``[simulation]`` and the run's REC (``designed``, the
    A/D's gain), so a run names the sensors it ran with.
    """
    from recgen.design.sensors import sensor_resolutions

    rec = None
    if designed is not None:
        try:
            rec = designed.filter_stage("rec").continuous
        except (KeyError, AttributeError):
            rec = None
    return sensor_resolutions(drive, rec)


def sensor_clause(drive, designed) -> str:
    """The sensors' limit-cycle clause (recgen.design.sensors) for a failure's advice.

    '' when no sensor of the run is coarse.
    """
    from recgen.design.sensors import sensor_hint

    return sensor_hint(sensors_of(drive, designed))


def _one_run(drive, sc: Scenario, comp: str, variant: str, ideal: bool, settings, designed):
    """The traces of one scenario and compensation: the full loop, or the ideal one."""
    from recgen.simulate.ideal import run_ideal
    from recgen.simulate.runner import prepare, run_scenario

    if ideal:
        st = ideal_settings(settings)
        sci = dataclasses.replace(sc, backlash=None, ripple=False)
        inp, _ = prepare(drive, st, sci, comp, designed, "f64")
        role = None if comp == "off" else comp
        ss = None if role is None else designed.filter_stage(role).continuous.state_space()
        return run_ideal(inp, ss, role)
    try:
        return run_scenario(
            drive, sc, compensation=comp, variant=variant, settings=settings, designed=designed
        )
    except DesignError as exc:  # diverged: a coarse sensor is named with its fix
        raise DesignError(f"{exc}{sensor_clause(drive, designed)}") from None


def folder_manifest(drive, files: dict) -> str:
    """A recgen manifest (the folder can be replaced by the next run, like generate's)."""

    def digest(v):
        return hashlib.sha256(v if isinstance(v, bytes) else v.encode("utf-8")).hexdigest()

    return (
        json.dumps(
            {
                "recgen_version": __version__,
                "command": "recgen simulate",
                "drive": drive.name,
                "files": {k: digest(v) for k, v in sorted(files.items())},
            },
            indent=2,
            sort_keys=True,
        )
        + "\n"
    )
