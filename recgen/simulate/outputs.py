"""Files of a simulate run: trace CSV and .npz per run, metrics.json, plots.

Everything is deterministic: fixed float formatting in the CSV (``%.9g``),
``.npz`` written through :mod:`zipfile` with a fixed timestamp (numpy's own
writer stamps the current time), SVG plots with a fixed hash salt and no
date. Files are rendered to ``{name: bytes}`` first and written by
:func:`recgen.io.atomic.write_tree` by the caller, so a failed run leaves
nothing half-written.
"""

from __future__ import annotations

import io
import json
import zipfile
from typing import TYPE_CHECKING, Any

import numpy as np

from recgen.simulate.loop import EXTRA_COLUMNS, TRACE_COLUMNS

if TYPE_CHECKING:
    from recgen.simulate.loop import Traces
    from recgen.simulate.verdict import BuildSimulation

__all__ = ["trace_csv", "trace_npz", "run_stem", "metrics_json", "CSV_RATE_HZ"]

#: Rows per second in the CSV (the .npz keeps every plant step).
CSV_RATE_HZ = 2000.0


def run_stem(scenario: str, compensation: str, variant: str, ideal: bool) -> str:
    """``<scenario>_<compensation>_<variant>`` (``..._ideal`` for --ideal)."""
    return f"{scenario}_{compensation}_{'ideal' if ideal else variant}"


def _decimation(step: float) -> int:
    return max(int(round(1.0 / (CSV_RATE_HZ * step))), 1)


def trace_csv(traces: Traces) -> str:
    """Header row and the contract's columns, every ``1 / CSV_RATE_HZ`` s (at most)."""
    d = _decimation(traces.step)
    cols = [traces.columns[c][::d] for c in TRACE_COLUMNS]
    data = np.column_stack(cols)
    buf = io.StringIO()
    buf.write(",".join(TRACE_COLUMNS) + "\n")
    np.savetxt(buf, data, fmt="%.9g", delimiter=",")
    return buf.getvalue()


def trace_npz(traces: Traces) -> bytes:
    """Every column at every plant step, as an uncompressed-per-array .npz (deflated zip)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name in TRACE_COLUMNS + EXTRA_COLUMNS:
            arr = io.BytesIO()
            np.lib.format.write_array(arr, np.ascontiguousarray(traces.columns[name]))
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, arr.getvalue())
    return buf.getvalue()


def _clean(value: Any) -> Any:
    if isinstance(value, float):
        return value if np.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    return value


def metrics_json(runs: list[dict[str, Any]]) -> str:
    """``{"runs": [...]}`` as deterministic JSON text."""
    return json.dumps(_clean({"runs": runs}), indent=2, sort_keys=True, allow_nan=False) + "\n"


def simulation_json(sim: BuildSimulation) -> str:
    """``simulation.json`` of a build: the rule, the verdict and every default run's metrics."""
    body = {
        "rule": sim.rule,
        "passed": sim.passed,
        "variant": sim.variant,
        "failures": list(sim.failures),
        "findings": list(sim.findings),
        "runs": sim.runs,
        "speed_regulator_sample_time_s": sim.speed_period_s,
    }
    return json.dumps(_clean(body), indent=2, sort_keys=True, allow_nan=False) + "\n"
