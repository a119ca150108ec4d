"""A run's files written as its chunks finish: the trace CSV, the logged CSV, the .npz.

Each sink takes the run's columns chunk by chunk (:meth:`feed`, in order from
step 0) and writes to a file in the session's scratch folder; the command
moves the finished files into its atomic output tree
(:func:`recgen.io.atomic.write_tree`), so a failed run still leaves nothing
half-written. The bytes are those of :func:`recgen.simulate.outputs.trace_csv`,
:func:`recgen.simulate.tracelog.log_csv` and
:func:`recgen.simulate.outputs.trace_npz` on the whole trace (the same rows,
the same deflate stream), except that a run longer than
:data:`~recgen.simulate.runner.NPZ_FULL_STEPS` plant steps keeps every log sample in its .npz
instead of every plant step (``time_s`` holds the times).
"""

from __future__ import annotations

import io
import zipfile
from pathlib import Path
from typing import IO

import numpy as np

from recgen.core.scenarios import SimSettings
from recgen.simulate.loop import EXTRA_COLUMNS, TRACE_COLUMNS
from recgen.simulate.outputs import _decimation
from recgen.simulate.runner import NPZ_FULL_STEPS, NoiseStream, log_step
from recgen.simulate.tracelog import _LOG_NOISE_STREAM, _UNITS, LOG_COLUMNS, logged_columns

__all__ = ["TraceCsvSink", "LogCsvSink", "NpzSink", "npz_every"]

#: Bytes copied from a column's spill into the zip at a time.
_COPY_BLOCK = 1 << 23


def _every(k0: int, n: int, every: int) -> slice:
    """The chunk positions of the steps that are whole multiples of ``every``."""
    return slice((-k0) % every, n, every)


def _savetxt(fh: IO[str], columns: list[np.ndarray]) -> None:
    if columns and columns[0].size:
        np.savetxt(fh, np.column_stack(columns), fmt="%.9g", delimiter=",")


class TraceCsvSink:
    """:func:`~recgen.simulate.outputs.trace_csv` written row block by row block."""

    def __init__(self, path: Path, step: float) -> None:
        self.path = path
        self._every = _decimation(step)
        self._fh = path.open("w", encoding="utf-8", newline="\n")
        self._fh.write(",".join(TRACE_COLUMNS) + "\n")

    def feed(self, k0: int, cols: dict[str, np.ndarray]) -> None:
        pick = _every(k0, cols["time_s"].size, self._every)
        _savetxt(self._fh, [cols[c][pick] for c in TRACE_COLUMNS])

    def close(self) -> Path:
        self._fh.close()
        return self.path

    def discard(self) -> None:
        """Close the file of a run that failed (the session's scratch folder goes with it)."""
        self._fh.close()


class LogCsvSink:
    """:func:`~recgen.simulate.tracelog.log_csv` (what the drive's recorder logs), streamed."""

    def __init__(self, path: Path, settings: SimSettings, steps: int) -> None:
        self.path = path
        self._settings = settings
        self._every = log_step(settings)
        self._period = self._every * settings.plant_step
        size = len(range(0, steps, self._every))
        self._noise = NoiseStream.of(settings, size, self._period, _LOG_NOISE_STREAM)
        self._done = 0
        self._fh = path.open("w", encoding="utf-8", newline="\n")
        self._fh.write(",".join(f"{c} [{_UNITS.get(c, 'pu')}]" for c in LOG_COLUMNS) + "\n")

    def feed(self, k0: int, cols: dict[str, np.ndarray]) -> None:
        pick = _every(k0, cols["time_s"].size, self._every)
        size = cols["sensed_torque_pu"][pick].size
        noise, drop = self._noise.take(size)
        logged = logged_columns(cols, pick, noise, drop, self._done, self._period, self._settings)
        self._done += size
        _savetxt(self._fh, [logged[c] for c in LOG_COLUMNS])

    def close(self) -> Path:
        self._fh.close()
        return self.path

    def discard(self) -> None:
        """Close the file of a run that failed (the session's scratch folder goes with it)."""
        self._fh.close()


def npz_every(settings: SimSettings, steps: int) -> int:
    """Plant steps between the .npz's samples: 1, or the log step for a long run."""
    return 1 if steps <= NPZ_FULL_STEPS else log_step(settings)


class NpzSink:
    """:func:`~recgen.simulate.outputs.trace_npz`: each column spilled raw, zipped at the end."""

    def __init__(self, path: Path, every: int = 1) -> None:
        self.path = path
        self._every = every
        self._names = TRACE_COLUMNS + EXTRA_COLUMNS
        self._spills = {name: path.with_name(f"{path.name}.{name}.raw") for name in self._names}
        self._files = {name: p.open("wb") for name, p in self._spills.items()}
        self._size = 0

    def feed(self, k0: int, cols: dict[str, np.ndarray]) -> None:
        pick = _every(k0, cols["time_s"].size, self._every)
        for name in self._names:
            values = np.ascontiguousarray(cols[name][pick], dtype=np.float64)
            self._files[name].write(values.tobytes())
        self._size += len(range(cols["time_s"].size)[pick])

    def discard(self) -> None:
        """Close the spills of a run that failed (the session's scratch folder goes with it)."""
        for fh in self._files.values():
            fh.close()

    def close(self) -> Path:
        """Zip the columns (fixed timestamps, deflated: the whole-trace writer's bytes)."""
        for fh in self._files.values():
            fh.close()
        with zipfile.ZipFile(self.path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            for name in self._names:
                self._zip_column(zf, name)
                self._spills[name].unlink()
        return self.path

    def _zip_column(self, zf: zipfile.ZipFile, name: str) -> None:
        head = io.BytesIO()
        header = {
            "descr": np.lib.format.dtype_to_descr(np.dtype(np.float64)),
            "fortran_order": False,
            "shape": (self._size,),
        }
        np.lib.format.write_array_header_1_0(head, header)
        info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
        info.compress_type = zipfile.ZIP_DEFLATED
        info.external_attr = 0o644 << 16
        info.file_size = head.tell() + 8 * self._size  # writestr's zip64 choice from the size
        with zf.open(info, mode="w") as dest, self._spills[name].open("rb") as src:
            dest.write(head.getvalue())
            while block := src.read(_COPY_BLOCK):
                dest.write(block)
