"""A whole ``recgen simulate`` session: scenarios x compensations, metrics, files.

:func:`simulate_runs` runs every requested scenario with every requested
compensation (the compiled C of one variant in the loop, or ``ideal``: the
continuous linear model). A run streams: it is simulated in chunks of whole
frames (:func:`recgen.simulate.runner.run_chunks`), and each chunk goes to
the metrics (:class:`recgen.simulate.meter.RunMeter`), the plots' thinned
points and the run's files, written to a scratch folder as the chunks
finish (:mod:`recgen.simulate.sinks`); no run's trace is held whole, so a
session's memory does not grow with its durations. The command moves the
files into its output folder in one atomic step.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import tempfile
from collections.abc import Callable, Iterator, Mapping
from contextlib import AbstractContextManager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from recgen import __version__
from recgen.core.errors import DesignError
from recgen.core.names import MANIFEST
from recgen.core.scenarios import (
    BUILTIN_SCENARIOS,
    COMPENSATIONS,
    Scenario,
    SimSettings,
    scenario_by_name,
    settings_of,
)
from recgen.design.sensors import sensor_hint, sensor_resolutions
from recgen.io import swap
from recgen.simulate.ideal import run_ideal
from recgen.simulate.meter import RunMeter, noise_band
from recgen.simulate.outputs import metrics_json, run_stem
from recgen.simulate.plots import PlotCollector
from recgen.simulate.runner import (
    check_filter_rates,
    check_session_memory,
    design_filters,
    frame_steps,
    prepare,
    prepare_plan,
    run_chunks,
)
from recgen.simulate.scenario_loop import RunError, scenario_runs
from recgen.simulate.sinks import LogCsvSink, NpzSink, TraceCsvSink, npz_every

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    from recgen.core.drive import Drive
    from recgen.design.sensors import SensorResolution
    from recgen.simulate.plots import PlotRun
    from recgen.simulate.runner import DesignedFilters

#: The command's progress: ``stage(label)`` times the step in its block.
Stage = Callable[[str], AbstractContextManager[object]]
#: One streamed run: (metrics, ripple figures, PlotRun, CSV path, .npz path).
StreamedRun = tuple[dict[str, Any], dict[str, Any], "PlotRun", Path, Path]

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
    """What a session produced: JSON run objects, each run's plot data, the files to write.

    ``files`` maps names to text, or to the path of a file the run streamed into
    the session's scratch folder (``scratch``); :meth:`close` removes the folder.
    """

    runs: list[dict[str, Any]]
    plots: list[PlotRun]
    files: dict[str, str | bytes | Path]
    scratch: tempfile.TemporaryDirectory[str] | None = None

    def close(self) -> None:
        if self.scratch is not None:
            self.scratch.cleanup()
            self.scratch = None


def _scratch() -> tempfile.TemporaryDirectory[str]:
    """The session's scratch folder in TMPDIR (``recgen-sim-<pid>-*``: swept once dead)."""
    root = Path(tempfile.gettempdir())
    swap.sweep_scratch(root, "sim")
    with swap.scratch_errors(root, "the simulation's streamed traces"):
        return tempfile.TemporaryDirectory(prefix=swap.scratch_prefix("sim"))


def simulate_runs(
    drive: Drive,
    scenarios: tuple[str, ...] | None = None,
    compensations: tuple[str, ...] = COMPENSATIONS,
    variant: str = "f64",
    ideal: bool = False,
    trace_dir: str = ".",
    designed: DesignedFilters | None = None,
    stage: Stage | None = None,
    chunk_steps: int | None = None,
) -> Session:
    """Run and measure every scenario x compensation; stream the files (not yet in place).

    ``stage``: a context-manager factory ``stage(label)`` timing each step for the
    command's progress lines (:class:`recgen.io.progress.Progress`'s ``stage``); None: silent.
    ``chunk_steps``: plant steps per chunk (default :data:`recgen.simulate.runner.CHUNK_STEPS`).
    """

    stage = stage or (lambda label: contextlib.nullcontext())

    settings = settings_of(drive)
    names = scenarios or default_scenarios(settings)
    check_filter_rates(drive, settings, compensations)  # bad rates fail before the design
    scs = [scenario_by_name(settings, n) for n in names]
    check_session_memory(settings, scs, compensations, ideal, chunk_steps)
    if designed is None and any(c != "off" for c in compensations):
        # only the filters asked for (compensation off needs no design)
        with stage("design and implement the filters"):
            designed = design_filters(drive, tuple(c for c in compensations if c != "off"))
    session = Session([], [], {}, _scratch())
    try:
        _run_all(
            session,
            drive,
            names,
            compensations,
            variant,
            ideal,
            trace_dir,
            designed,
            stage,
            chunk_steps,
        )
    except BaseException:
        session.close()
        raise
    return session


def _run_all(
    session: Session,
    drive: Drive,
    names: tuple[str, ...],
    compensations: tuple[str, ...],
    variant: str,
    ideal: bool,
    trace_dir: str,
    designed: DesignedFilters | None,
    stage: Stage,
    chunk_steps: int | None,
) -> None:
    """Every run of the session in turn, its files streamed, its figures into ``session``."""

    settings = settings_of(drive)
    assert session.scratch is not None
    folder = Path(session.scratch.name)
    details: list[dict[str, Any]] = []
    total = len(names) * len(compensations)

    def one(sc: Scenario, comp: str) -> StreamedRun:
        stem = run_stem(sc.name, comp, variant, ideal)
        with stage(f"run {len(session.runs) + 1}/{total}: {sc.name}, {comp}"):
            return _stream_run(
                drive, sc, comp, variant, ideal, settings, designed, folder / stem, chunk_steps
            )

    for cell in scenario_runs(settings, names, compensations, one, policy="raise"):
        assert not isinstance(cell.result, RunError)  # the "raise" policy hands none back
        metrics, ripple, plot, csv_path, npz_path = cell.result
        stem = run_stem(cell.scenario.name, cell.compensation, variant, ideal)
        csv_name, npz_name = f"{stem}.csv", f"{stem}.npz"
        session.files[csv_name] = csv_path
        session.files[npz_name] = npz_path
        run = {
            "scenario": cell.scenario.name,
            "compensation": cell.compensation,
            "variant": "continuous" if ideal else variant,
            **metrics,
            "trace": f"{trace_dir.rstrip('/')}/{csv_name}",
        }
        session.runs.append(run)
        session.plots.append(plot)
        # file names relative to the folder: the folder can move (stdout has the paths)
        details.append({**run, "trace": csv_name, "npz": npz_name, **ripple})
    session.files["metrics.json"] = metrics_json(details)
    session.files[MANIFEST] = folder_manifest(drive, session.files)


def _stream_run(
    drive: Drive,
    sc: Scenario,
    comp: str,
    variant: str,
    ideal: bool,
    settings: SimSettings,
    designed: DesignedFilters | None,
    base: Path,
    chunk_steps: int | None,
) -> StreamedRun:
    """(metrics, ripple figures, PlotRun, CSV path, .npz path) of one run, streamed."""

    st = ideal_settings(settings) if ideal else settings
    steps, step, frame, chunks = _chunks_of(
        drive, sc, comp, variant, ideal, settings, designed, chunk_steps
    )
    w0 = drive.mechanics.resonance
    band = noise_band(drive)
    csv_path = base.with_name(f"{base.name}.csv")
    csv: LogCsvSink | TraceCsvSink
    if sc.excitation == "prbs":
        # what the drive's trace recorder logs, in identify's columns
        csv = LogCsvSink(csv_path, st, steps)
    else:
        csv = TraceCsvSink(csv_path, step)
    npz = NpzSink(base.with_name(f"{base.name}.npz"), npz_every(st, steps))
    meter = RunMeter(sc, steps, step, frame, w0, band, str(base.parent))
    plot = PlotCollector(sc, comp, steps, step)
    try:
        try:
            for k0, cols in chunks:
                for sink in (csv, npz, meter, plot):
                    sink.feed(k0, cols)
        except BaseException as exc:
            csv.discard()
            npz.discard()
            if isinstance(exc, DesignError):  # diverged: a coarse sensor is named with its fix
                raise DesignError(f"{exc}{sensor_clause(drive, designed)}") from None
            raise
        metrics = meter.metrics()
        noise_rms = metrics.get("torque_reference_noise_rms_pu") or 0.0
        return (
            metrics,
            meter.ripple(),
            plot.result(meter.noise_columns(), noise_rms),
            csv.close(),
            npz.close(),
        )
    finally:
        meter.close()


def sensors_of(drive: Drive, designed: DesignedFilters | None) -> tuple[SensorResolution, ...]:
    """The sensors of a run in loop terms (:func:`recgen.design.sensors.sensor_resolutions`).

    From the drive's own ``[simulation]`` and the run's REC (``designed``, the
    A/D's gain), so a run names the sensors it ran with.
    """

    rec = None
    if designed is not None:
        try:
            rec = designed.filter_stage("rec").continuous
        except (KeyError, AttributeError):
            rec = None
    return sensor_resolutions(drive, rec)


def sensor_clause(drive: Drive, designed: DesignedFilters | None) -> str:
    """The sensors' limit-cycle clause (recgen.design.sensors) for a failure's advice.

    '' when no sensor of the run is coarse.
    """

    return sensor_hint(sensors_of(drive, designed))


def _chunks_of(
    drive: Drive,
    sc: Scenario,
    comp: str,
    variant: str,
    ideal: bool,
    settings: SimSettings,
    designed: DesignedFilters | None,
    chunk_steps: int | None,
) -> tuple[int, float, int, Iterator[tuple[int, dict[str, NDArray[np.float64]]]]]:
    """(steps, plant step, frame steps, chunks) of one run: the full loop in chunks, or the
    ideal one (the continuous model runs whole: one chunk)."""

    if ideal:
        st = ideal_settings(settings)
        sci = dataclasses.replace(sc, backlash=None, ripple=False)
        inp, _ = prepare(drive, st, sci, comp, designed, "f64")
        role = None if comp == "off" else comp
        ss = None
        if role is not None and designed is not None:
            ss = designed.filter_stage(role).continuous.state_space()
        tr = run_ideal(inp, ss, role)
        return tr.time.size, tr.step, tr.frame_steps, iter([(0, tr.columns)])
    plan, impl, source = prepare_plan(drive, settings, sc, comp, designed, variant)
    chunks = run_chunks(plan, impl, source, designed, variant, "c", chunk_steps)
    return plan.steps, plan.plant.step, frame_steps(plan), chunks


def folder_manifest(drive: Drive, files: Mapping[str, str | bytes | os.PathLike[str]]) -> str:
    """A recgen manifest (the folder can be replaced by the next run, like generate's)."""

    def digest(v: str | bytes | os.PathLike[str]) -> str:
        if isinstance(v, os.PathLike):  # a streamed file: hashed in blocks
            h = hashlib.sha256()
            with open(v, "rb") as fh:
                while block := fh.read(1 << 23):
                    h.update(block)
            return h.hexdigest()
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
