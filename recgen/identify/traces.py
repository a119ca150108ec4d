"""Read a measured drive trace (CSV) and refuse data that cannot be identified.

The CSV has one header line of column names, each optionally followed by its
unit in brackets (``time [s]``, ``shaft_torque [pu]``, ``motor_speed
[rpm]``); lines starting with ``#`` before the header are comments. Without
a unit a column is per unit (time in seconds). A unit may also be given
with the column flag (``--speed "w_m [rpm]"``), which overrides the header.
Physical torque and speed units need the drive's bases (from the
``--closed-loop`` drive file). Every check names the column and the file
line and says what to do: too short, NaN or infinity, time not increasing,
sampling jitter over :data:`JITTER_LIMIT`, an empty or unknown unit, and
samples stuck at a rail (:data:`SATURATION_RUN` equal extreme samples in a
row: a clipped A/D or a torque limit, which no linear fit may see).

The motor-side motion signal may be a speed (default), an acceleration
(vibration data: ``motor_acceleration [rad/s^2]``, per unit ``[pu/s]``) or a
position (an encoder: ``motor_position [rad]``, per unit ``[pu*s]``), each
converted with the speed base (:data:`OUTPUT_KINDS`); the FRF turns it into
the speed's (:mod:`recgen.identify.frf`). A trace without a time column
takes ``sample_time`` (``--sample-time``); with both they must agree. The
shaft torque is optional when its column is not named: a trace of the
excitation and one motion signal fits the modes from the speed alone.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import NoReturn

import numpy as np
from numpy.typing import NDArray

from recgen.core.errors import InputError
from recgen.core.units import QuantityError, convert

__all__ = [
    "ROLES",
    "DEFAULT_COLUMNS",
    "OUTPUT_KINDS",
    "SAMPLE_TIME_AGREEMENT",
    "JITTER_LIMIT",
    "SATURATION_RUN",
    "MIN_SAMPLES",
    "Trace",
    "ColumnSpec",
    "parse_column",
    "read_trace",
    "prbs_amplitude",
    "Hold",
    "torque_hold",
]

#: The signals a trace holds, in the order they are looked up.
ROLES = ("time", "input", "torque", "speed", "excitation", "load_speed")
#: Default column names (``excitation``, ``load_speed``: optional, used when present).
DEFAULT_COLUMNS = {
    "time": "time",
    "input": "torque_reference",
    "torque": "shaft_torque",
    "speed": "motor_speed",
    "excitation": "excitation",
    "load_speed": "load_speed",
}
#: The motion signal's kinds: its default column name and the per-unit unit it is read in.
OUTPUT_KINDS = {
    "speed": ("motor_speed", "pu"),
    "acceleration": ("motor_acceleration", "pu/s"),
    "position": ("motor_position", "pu*s"),
}
#: Largest relative difference between --sample-time and the time column's median step.
SAMPLE_TIME_AGREEMENT = 0.01
_REQUIRED = ("time", "input", "torque", "speed")
_FLAG = {"time": "--time", "input": "--input", "torque": "--torque", "speed": "--speed"}
_KIND = {
    "time": "time",
    "input": "torque",
    "torque": "torque",
    "speed": "speed",
    "excitation": "torque",
    "load_speed": "speed",
}
#: Largest deviation of one sample interval from the median, as a share of it.
JITTER_LIMIT = 0.05
#: This many equal samples in a row at a column's maximum or minimum count as saturated.
SATURATION_RUN = 8
_MIN_LEVELS = 32
#: Fewer samples cannot hold a frequency response worth fitting.
MIN_SAMPLES = 256
#: Largest trace file read (bytes): 100 MB is about 1.8 million rows of 4 columns, far more
#: than the few PRBS periods an identification needs (10^5 rows); the parse takes ~10 x this.
MAX_TRACE_BYTES = 100_000_000
#: Sample intervals a drive's trace recorder logs at: 10 us (100 kHz) to 1 s.
SAMPLE_TIME_RANGE = (1e-5, 1.0)
#: Per-unit factor of one unit of a physical column (1 rpm / speed_base): beyond, a typo.
UNIT_FACTOR_RANGE = (1e-9, 1e9)
_SNIFF_BYTES = 65536
_CHUNK_ROWS = 65536

_HEADER = re.compile(r"^\s*(?P<name>[^\[\]]*?)\s*(?:\[(?P<unit>[^\[\]]*)\])?\s*$")
_TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6}


@dataclass(frozen=True)
class ColumnSpec:
    """A column name and the unit given with it (None: not given)."""

    name: str
    unit: str | None


def parse_column(text: str, where: str) -> ColumnSpec:
    """Split ``"name [unit]"``; an empty name or empty brackets are refused."""
    m = _HEADER.match(text)
    if m is None or not m.group("name"):
        raise InputError(f"{where} {text!r}: write a column name, optionally with [unit]")
    unit = m.group("unit")
    if unit is not None and not unit.strip():
        raise InputError(
            f"{where} {text!r}: the brackets hold no unit; write e.g. "
            f"'{m.group('name')} [pu]' or leave the brackets out (per unit)"
        )
    return ColumnSpec(m.group("name"), unit.strip() if unit is not None else None)


@dataclass(frozen=True)
class Trace:
    """A checked trace, uniformly sampled, in per unit (time in seconds).

    ``input`` is the torque reference the drive's torque regulator received
    (the excitation plus, in closed loop, the speed regulator's output);
    ``excitation`` is the injected sequence alone when the trace logs it.
    ``columns`` maps each role to the header it came from.
    """

    source: str
    sample_time: float
    time: NDArray[np.float64]
    input: NDArray[np.float64]
    torque: NDArray[np.float64] | None
    speed: NDArray[np.float64]
    excitation: NDArray[np.float64] | None
    load_speed: NDArray[np.float64] | None
    columns: dict[str, str]
    jitter: float
    #: what the motion column held (:data:`OUTPUT_KINDS`; ``speed`` holds it as read, in
    #: per unit, the FRF turns it into the speed's); ``torque`` is None without a shaft
    #: torque sensor
    output_kind: str = "speed"

    @property
    def has_torque(self) -> bool:
        return self.torque is not None

    @property
    def duration(self) -> float:
        """Record length in seconds (samples times the sample time)."""
        return self.time.size * self.sample_time


_PER_UNIT = {
    "acceleration": ("pu/s", "pu / s"),
    "position": ("pu*s", "pu s", "pu * s"),
}
_MOTION_WORDS = {
    "acceleration": ("an acceleration", "[pu/s] or a physical unit such as [rad/s^2]", "*s"),
    "position": ("a position", "[pu*s] or a physical unit such as [rad] or [rev]", "/s"),
}


def _motion_scale(
    kind: str, unit: str | None, column: str, where: str, bases: Mapping[str, float]
) -> float:
    """Factor from an acceleration or position column's unit to per unit (speed per
    second, speed times second): the unit times or over a second must be a speed."""
    noun, example, op = _MOTION_WORDS[kind]
    if unit is None or unit in _PER_UNIT[kind]:
        return 1.0
    if unit.replace(" ", "") in ("%/s", "%*s"):
        return 0.01
    if unit in ("pu", "%"):
        raise InputError(
            f"{where}: column {column!r} is {noun} (--output-kind {kind}) in [{unit}], a unit "
            f"of speed; write {example}"
        )
    try:
        si = convert(f"1 ({unit}){op}", "speed")
    except QuantityError:
        raise InputError(
            f"{where}: column {column!r} unit [{unit}] is not {noun} (--output-kind {kind}); "
            f"write {example}"
        ) from None
    base = bases.get("speed_base")
    if base is None:
        raise InputError(
            f"{where}: column {column!r} is in [{unit}], which needs the drive's speed_base: "
            "give --closed-loop DRIVE.toml with [drive] speed_base, or log per unit"
        )
    return si / base


def _scale(
    role: str,
    unit: str | None,
    column: str,
    where: str,
    bases: Mapping[str, float],
    output_kind: str = "speed",
) -> float:
    """Factor from the column's unit to per unit (seconds for time)."""
    if role == "speed" and output_kind != "speed":
        return _motion_scale(output_kind, unit, column, where, bases)
    kind = _KIND[role]
    if kind == "time":
        if unit is None:
            return 1.0
        if unit in _TIME_UNITS:
            return _TIME_UNITS[unit]
        raise InputError(
            f"{where}: column {column!r} has the unit [{unit}]; time takes [s], [ms] or [us]"
        )
    if unit is None or unit == "pu":
        return 1.0
    if unit == "%":
        return 0.01
    base_name = "torque_base" if kind == "torque" else "speed_base"
    try:
        si = convert(f"1 {unit}", kind)
    except QuantityError as exc:
        raise InputError(
            f"{where}: column {column!r} unit [{unit}]: {exc}; or write [pu] or [%]"
        ) from None
    base = bases.get(base_name)
    if base is None:
        raise InputError(
            f"{where}: column {column!r} is in [{unit}], which needs the drive's {base_name}: "
            f"give --closed-loop DRIVE.toml with [drive] {base_name}, or log per unit"
        )
    factor = si / base
    low, high = UNIT_FACTOR_RANGE
    if not (math.isfinite(factor) and low <= factor <= high):
        raise InputError(
            f"{where}: column {column!r} unit [{unit}] is {factor:.6g} pu per logged unit "
            f"(with [drive] {base_name}); a unit must be positive and within {low:g} to "
            f"{high:g} pu: write the plain unit (e.g. [rpm], [N*m]), [pu] or [%]"
        )
    return factor


def _first_bad(values: NDArray[np.float64]) -> int | None:
    """Index of the first non-finite value, or None."""
    bad = np.flatnonzero(~np.isfinite(values))
    return int(bad[0]) if bad.size else None


def _saturated_at(values: NDArray[np.float64]) -> int | None:
    """Start index of the first run of :data:`SATURATION_RUN` samples at the max or min.

    A column of fewer than :data:`_MIN_LEVELS` distinct values is a coarse sensor (a pulse
    tach at low speed): its flat top is one quantum, not a rail, and is not judged.
    """
    if np.unique(values).size < _MIN_LEVELS:
        return None
    for rail in (values.max(), values.min()):
        at = np.concatenate([[False], values == rail, [False]]).astype(np.int8)
        edges = np.flatnonzero(np.diff(at))
        starts, ends = edges[::2], edges[1::2]
        long = np.flatnonzero(ends - starts >= SATURATION_RUN)
        if long.size:
            return int(starts[long[0]])
    return None


def _read_text(path: Path) -> str:
    """The file's text, after its first bytes showed it is text and its size is bounded."""
    try:
        with open(path, "rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            if size > MAX_TRACE_BYTES:
                raise InputError(
                    f"{path}: the trace holds {size / 1e6:.4g} MB, over the "
                    f"{MAX_TRACE_BYTES / 1e6:g} MB a trace may hold (about 1.8 million rows of "
                    "4 columns); cut the record to a few PRBS periods or log at a lower rate"
                )
            head = fh.read(_SNIFF_BYTES)
            _check_text(path, head)
            rest = fh.read(MAX_TRACE_BYTES + 1 - len(head))  # a device or pipe has no size
            if len(head) + len(rest) > MAX_TRACE_BYTES:
                raise InputError(
                    f"{path}: more than {MAX_TRACE_BYTES / 1e6:g} MB of data, the most a trace "
                    "may hold; give a regular CSV file of a few PRBS periods"
                )
    except FileNotFoundError:
        raise InputError(f"{path}: no such trace file; give the path of a CSV file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a folder; give the path of a CSV file") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read the trace ({exc}); give a UTF-8 CSV file") from None
    try:
        return (head + rest).decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(
            f"{path}: byte {exc.start} is not UTF-8 text ({exc.reason}); give a UTF-8 CSV file"
        ) from None


def _check_text(path: Path, head: bytes) -> None:
    """Refuse a binary file (a NUL byte, or bytes that are not UTF-8) from its first bytes."""
    nul = head.find(b"\0")
    if nul >= 0:
        raise InputError(
            f"{path}: not a text file (a NUL byte at offset {nul}); give a UTF-8 CSV trace"
        )
    try:
        head.decode("utf-8")
    except UnicodeDecodeError as exc:
        if exc.start < len(head) - 3:  # not merely a character cut at the end of the sniff
            raise InputError(
                f"{path}: not a text file (byte {exc.start} is not UTF-8); give a UTF-8 CSV trace"
            ) from None


def _read_table(path: Path) -> tuple[list[str], NDArray[np.float64], int]:
    """Header cells, the data as floats, and the file line of the first data row."""
    lines = _read_text(path).splitlines()  # the text itself is not kept
    head = 0
    while head < len(lines) and (not lines[head].strip() or lines[head].lstrip().startswith("#")):
        head += 1
    if head == len(lines):
        raise InputError(f"{path}: the file holds no header line; write the column names first")
    header = [cell.strip() for cell in lines[head].split(",")]
    rows = [line for line in lines[head + 1 :] if line.strip()]
    first_line = head + 2
    if not rows:
        raise InputError(
            f"{path}: the file holds the header line {head + 1} but no data rows; log at "
            f"least {MIN_SAMPLES} samples under it"
        )
    chunks = []
    for start in range(0, len(rows), _CHUNK_ROWS):  # in chunks: the split strings stay small
        try:
            chunk = np.array([row.split(",") for row in rows[start : start + _CHUNK_ROWS]], float)
        except ValueError:
            _explain_bad_row(path, header, lines, head)
        if chunk.ndim != 2 or chunk.shape[1] != len(header):
            _explain_bad_row(path, header, lines, head)
        chunks.append(chunk)
    data = np.concatenate(chunks) if len(chunks) > 1 else chunks[0]
    if data.ndim != 2 or data.shape[1] != len(header):
        raise InputError(f"{path}: every data row must hold {len(header)} values")
    return header, data, first_line


def _explain_bad_row(path: Path, header: list[str], lines: list[str], head: int) -> NoReturn:
    """Raise the InputError naming the first data row that is not a row of numbers."""
    for i, row in enumerate(lines[head + 1 :]):
        if not row.strip():
            continue
        cells = row.split(",")
        if len(cells) != len(header):
            raise InputError(
                f"{path} line {head + 2 + i}: {len(cells)} values for {len(header)} "
                "columns; give one value per column"
            )
        for name, cell in zip(header, cells, strict=True):
            try:
                float(cell)
            except ValueError:
                raise InputError(
                    f"{path} line {head + 2 + i}: column {name!r} holds {cell.strip()!r}, "
                    "not a number; fix or remove the row"
                ) from None
    raise InputError(f"{path}: the data rows are not a table of numbers")


def read_trace(
    path: str | Path,
    columns: dict[str, str | None] | None = None,
    bases: dict[str, float | None] | None = None,
    output_kind: str = "speed",
    sample_time: float | None = None,
) -> Trace:
    """Read and check a trace; raise :class:`InputError` naming column and line.

    Parameters
    ----------
    path
        The CSV file.
    columns
        Role -> column text from the flags (``"name"`` or ``"name [unit]"``);
        missing or None roles take :data:`DEFAULT_COLUMNS`.
    bases
        ``torque_base`` (N m) and ``speed_base`` (rad/s) for physical units.
    output_kind
        What the motion column holds: ``speed``, ``acceleration`` or ``position``
        (:data:`OUTPUT_KINDS`; its default column name follows).
    sample_time
        Seconds between samples (``--sample-time``): the time column is then optional,
        and one that is there must agree (:data:`SAMPLE_TIME_AGREEMENT`).
    """
    if output_kind not in OUTPUT_KINDS:
        raise InputError(f"--output-kind {output_kind}: give one of {', '.join(OUTPUT_KINDS)}")
    if sample_time is not None and not (math.isfinite(sample_time) and sample_time > 0.0):
        raise InputError(f"--sample-time {sample_time!r}: give a positive time such as '1 ms'")
    path = Path(path)
    columns = columns or {}
    known = {k: v for k, v in (bases or {}).items() if v is not None}
    header, data, first_line = _read_table(path)
    found = _header_columns(path, header)
    if data.shape[0] < MIN_SAMPLES:
        raise InputError(
            f"{path}: {data.shape[0]} samples; an identification needs at least {MIN_SAMPLES} "
            "(record several PRBS periods)"
        )
    values, names = _role_columns(
        path, data, first_line, found, columns, known, output_kind, sample_time
    )
    if "time" not in values:  # --sample-time, no time column: the log's own clock
        assert sample_time is not None  # _role_columns refused a missing time column without
        values["time"] = np.arange(data.shape[0], dtype=np.float64) * sample_time
    t = values["time"]
    jitter = _check_clock(path, data, first_line, found, names, t, sample_time)
    _check_saturation(path, first_line, values, names)
    if "time" in names or sample_time is None:
        sample_time = float((t[-1] - t[0]) / (t.size - 1))
    return Trace(
        source=str(path),
        sample_time=float(sample_time),
        time=t,
        input=values["input"],
        torque=values.get("torque"),
        speed=values["speed"],
        excitation=values.get("excitation"),
        load_speed=values.get("load_speed"),
        columns=names,
        jitter=jitter,
        output_kind=output_kind,
    )


def _header_columns(path: Path, header: list[str]) -> dict[str, tuple[int, str | None]]:
    """Column name -> (index, header unit); a name given twice is ambiguous and refused."""
    found: dict[str, tuple[int, str | None]] = {}
    for i, cell in enumerate(header):
        spec = parse_column(cell, f"{path} header column {i + 1}")
        if spec.name in found:
            raise InputError(f"{path}: the header names column {spec.name!r} twice; rename one")
        found[spec.name] = (i, spec.unit)
    return found


def _role_columns(
    path: Path,
    data: NDArray[np.float64],
    first_line: int,
    found: dict[str, tuple[int, str | None]],
    columns: dict[str, str | None],
    bases: Mapping[str, float],
    output_kind: str,
    sample_time: float | None,
) -> tuple[dict[str, NDArray[np.float64]], dict[str, str]]:
    """Each role's column in per unit and the header it came from: a required one missing,
    or a non-finite sample, is refused with the column and line."""
    values: dict[str, NDArray[np.float64]] = {}
    names: dict[str, str] = {}
    defaults = dict(DEFAULT_COLUMNS, speed=OUTPUT_KINDS[output_kind][0])
    signal = {"speed": f"motor {output_kind}"}
    for role in ROLES:
        given = columns.get(role)
        flag = _FLAG.get(role)
        where = flag if flag is not None else f"the {role} column"
        spec = parse_column(given, where) if given is not None else ColumnSpec(defaults[role], None)
        if spec.name not in found:
            optional = role not in _REQUIRED or (
                not given and (role == "torque" or (role == "time" and sample_time is not None))
            )  # no shaft torque sensor; no time column with --sample-time
            if optional:
                continue
            hint = f"name it with {flag} COL" if flag else ""
            if role == "time":
                hint += " or give --sample-time (e.g. '1 ms') for a trace without one"
            raise InputError(
                f"{path}: no column {spec.name!r} for the {signal.get(role, role)} signal "
                f"(columns: {', '.join(repr(n) for n in found)}); {hint}"
            )
        index, header_unit = found[spec.name]
        unit = spec.unit if spec.unit is not None else header_unit
        column = data[:, index]
        bad = _first_bad(column)
        if bad is not None:
            raise InputError(
                f"{path} line {first_line + bad}: column {spec.name!r} is {float(column[bad])!r}; "
                "remove the row or interpolate the sample"
            )
        values[role] = column * _scale(role, unit, spec.name, str(path), bases, output_kind)
        names[role] = spec.name
    return values, names


def _check_clock(
    path: Path,
    data: NDArray[np.float64],
    first_line: int,
    found: dict[str, tuple[int, str | None]],
    names: dict[str, str],
    t: NDArray[np.float64],
    sample_time: float | None,
) -> float:
    """The worst jitter, after refusing a time that does not increase, a sample interval
    no drive logs at, jitter over the limit, or a --sample-time the column contradicts."""
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0.0)
    if bad.size:
        k = int(bad[0]) + 1
        stuck = float(data[k, found[names["time"]][0]])
        raise InputError(
            f"{path} line {first_line + k}: time {stuck!r} does not "
            "increase; sort the rows and drop repeated samples"
        )
    median = float(np.median(dt))
    low, high = SAMPLE_TIME_RANGE
    if not low <= median <= high:
        raise InputError(
            f"{path}: column {names['time']!r} gives a sample interval of {median:.6g} s; a "
            f"drive's trace logs every {low:g} to {high:g} s: check the time column's unit "
            "(a [ms] header on data in seconds reads 1000 times too fast), or give it as "
            "--time 'name [s]'"
        )
    deviation = np.abs(dt - median) / median
    worst = int(np.argmax(deviation))
    jitter = float(deviation[worst])
    if jitter > JITTER_LIMIT:
        raise InputError(
            f"{path} line {first_line + worst + 1}: the sample interval is "
            f"{dt[worst]:.6g} s against {median:.6g} s ({100 * jitter:.1f} % jitter, "
            f"limit {100 * JITTER_LIMIT:.0f} %); log at a fixed rate or resample first"
        )
    if sample_time is not None and abs(median / sample_time - 1.0) > SAMPLE_TIME_AGREEMENT:
        raise InputError(
            f"--sample-time {sample_time * 1e3:.6g} ms disagrees with the time column "
            f"{names['time']!r} of {path} ({median * 1e3:.6g} ms between samples); give the "
            "one that is right: drop --sample-time, or name no time column"
        )
    return jitter


def _check_saturation(
    path: Path, first_line: int, values: dict[str, NDArray[np.float64]], names: dict[str, str]
) -> None:
    """Refuse a measured signal stuck at a rail: no linear fit may see a clipped sensor."""
    for role in ("torque", "speed", "load_speed"):
        if role not in values:
            continue
        at = _saturated_at(values[role])
        if at is not None:
            raise InputError(
                f"{path} line {first_line + at}: column {names[role]!r} sits at its extreme "
                f"for {SATURATION_RUN} or more samples (saturated sensor or A/D); lower the "
                "PRBS amplitude or the gain, or cut the rows out"
            )


def prbs_amplitude(x: NDArray[np.float64]) -> float:
    """The level of a two-level excitation: half the gap between the means above and below
    its mean (a PRBS +/-a gives a; a closed loop's regulator output adds little)."""
    x = np.asarray(x, dtype=float)
    m = float(np.mean(x))
    hi, lo = x[x > m], x[x <= m]
    return 0.5 * float(hi.mean() - lo.mean()) if hi.size and lo.size else 0.0


@dataclass(frozen=True)
class Hold:
    """A torque reference updated more slowly than the log and not in step with it.

    ``samples``: log samples between the drive's updates (5.56 for a 180 Hz task logged
    at 1 kHz); the update rate is ``1 / (samples * sample_time)``.
    """

    samples: float
    sample_time: float

    @property
    def rate_hz(self) -> float:
        return 1.0 / (self.samples * self.sample_time)

    def images_hz(self, harmonics: int = 3) -> list[float]:
        """The update rate's first harmonics folded into 0..Nyquist of the log: where the
        hold's images land in the FRF."""
        fs = 1.0 / self.sample_time
        out: list[float] = []
        for k in range(1, harmonics + 1):
            f = (k * self.rate_hz) % fs
            out.append(min(f, fs - f))
        return sorted(set(round(f, 9) for f in out))

    def sentence(self) -> str:
        fs = 1.0 / self.sample_time
        return (
            f"the torque reference is held for {self.samples:.3g} log samples on average: the "
            f"drive updates it at about {self.rate_hz:.4g} Hz, logged at {fs:.4g} Hz, not in "
            "step (the log cannot show when within a sample it changed, and the hold's images "
            f"at {', '.join(f'{f:.4g}' for f in self.images_hz())} Hz fall in the band)"
        )


def torque_hold(trace: Trace) -> Hold | None:
    """The hold of the torque reference when it is out of step with the log, else None.

    The drive's part of the reference (the input less the logged excitation, or the input
    with the PRBS's own flips set aside) changes every sample when the regulator runs at
    the log rate, every N samples when in step at 1/N of it (exact for the fit: the log
    then holds each value as the drive did), and in runs of mixed lengths (5 and 6 for
    180 Hz at 1 kHz) when out of step. A two-level reference (the PRBS alone, open loop)
    is out of step when its runs are not all multiples of the shortest (a divider).
    """
    x = trace.input if trace.excitation is None else trace.input - trace.excitation
    x = np.asarray(x, dtype=float)
    d = np.diff(x)
    changes = np.flatnonzero(d != 0.0)
    if changes.size < 10:
        return None
    if np.unique(x).size == 2:
        runs = np.diff(changes)
        shortest = int(runs.min())
        if shortest < 2 or np.all(runs % shortest == 0):
            return None
        single = runs[runs < 1.5 * shortest]  # one update interval (the bit kept otherwise)
        return Hold(float(np.mean(single)), trace.sample_time)
    moved = d != 0.0
    if trace.excitation is None:
        flips = np.abs(d) > prbs_amplitude(trace.input)  # the PRBS's own changes
        moved = moved[~flips]
    share = float(np.mean(moved)) if moved.size else 1.0
    if share <= 0.0:
        return None
    samples = 1.0 / share
    if samples < 1.2 or abs(samples - round(samples)) < 0.1:
        return None
    return Hold(samples, trace.sample_time)
