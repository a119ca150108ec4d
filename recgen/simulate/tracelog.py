"""The trace a drive records during a PRBS test: ``recgen identify``'s columns at the log rate.

A ``[[simulation.scenario]]`` with ``excitation = "prbs"`` plays the PRBS of
:mod:`recgen.identify.prbs` (the generator ``recgen prbs`` writes into the
drive's C) at the torque reference, one value per log sample, held over the
plant steps between them. Its run's CSV is what the drive's trace recorder
would write every ``1 / log_rate``: the torque reference, the shaft torque
through the ``[simulation]`` torque sensor (its lag, then A/D noise, spikes,
dropouts and quantisation, drawn from the seed apart from the REC's own
A/D), the motor speed the tach delivered (what the speed regulator used),
and the excitation alone, under the column names ``recgen identify`` reads
by default (:data:`recgen.identify.traces.DEFAULT_COLUMNS`).
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from recgen.core.scenarios import SimSettings
from recgen.simulate.loop import adc
from recgen.simulate.runner import _noise, log_step

if TYPE_CHECKING:
    from recgen.simulate.loop import Traces

__all__ = ["LOG_COLUMNS", "log_columns", "log_csv", "logged_columns"]

#: The logged signals, in order, each per unit (time in s).
LOG_COLUMNS = ("time", "torque_reference", "shaft_torque", "motor_speed", "excitation")
_UNITS = {"time": "s"}
#: Seed stream of the logger's A/D noise (the REC's A/D draws stream 0).
_LOG_NOISE_STREAM = 1


def log_columns(traces: Traces, settings: SimSettings) -> dict[str, NDArray[np.float64]]:
    """:data:`LOG_COLUMNS` of a run, every log sample from t = 0."""

    n_log = log_step(settings)
    cols = traces.columns
    pick = slice(0, None, n_log)
    size = cols["sensed_torque_pu"][pick].size
    noise, drop = _noise(settings, size, n_log * traces.step, _LOG_NOISE_STREAM)
    return logged_columns(cols, pick, noise, drop, 0, n_log * traces.step, settings)


def logged_columns(
    cols: Mapping[str, NDArray[np.float64]],
    pick: slice,
    noise: NDArray[np.float64],
    drop: NDArray[np.uint8],
    first: int,
    period: float,
    settings: SimSettings,
) -> dict[str, NDArray[np.float64]]:
    """:data:`LOG_COLUMNS` at the plant steps ``pick`` of ``cols``, log samples ``first`` on:
    the logger's A/D reading of the sensed torque (its noise and dropouts given), the rest
    as the loop had them. The whole-trace log and the streamed one both read it."""
    sensed = cols["sensed_torque_pu"][pick]
    reading = np.where(drop.astype(bool), 0.0, sensed + noise)
    shaft = np.array([adc(float(v), settings.adc_bits, settings.adc_full_scale) for v in reading])
    return {
        "time": np.arange(first, first + sensed.size) * period,
        "torque_reference": cols["torque_reference_pu"][pick],
        "shaft_torque": shaft,
        "motor_speed": cols["measured_speed_pu"][pick],
        "excitation": cols["injection_pu"][pick],
    }


def log_csv(traces: Traces, settings: SimSettings) -> str:
    """The logged trace as CSV text: a ``name [unit]`` header, ``%.9g`` values."""
    cols = log_columns(traces, settings)
    buf = io.StringIO()
    buf.write(",".join(f"{c} [{_UNITS.get(c, 'pu')}]" for c in LOG_COLUMNS) + "\n")
    np.savetxt(buf, np.column_stack([cols[c] for c in LOG_COLUMNS]), fmt="%.9g", delimiter=",")
    return buf.getvalue()
