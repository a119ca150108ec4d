"""Reading a drive file: bytes -> TOML -> validated sections -> one per-unit :class:`Drive`.

:func:`load_config` refuses what is not a small UTF-8 text file;
:func:`parse_config` reads the TOML, validates each section against its
model (:mod:`.sections`), converts them (:mod:`.mechanics`, :mod:`.convert`)
and raises every problem found at once (:mod:`.problems`).
"""

from __future__ import annotations

import dataclasses
import difflib
import os
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

from recgen.config.convert import _chart, _notch, _rec, _speed_regulator, _torque_regulator
from recgen.config.fields import _Section
from recgen.config.mechanics import _foreign_keys, _multimass, _two_inertia, mechanics_form
from recgen.config.precision import PrecisionSection
from recgen.config.problems import _Problems, _show, _validate
from recgen.config.sections import (
    _SECTION_HINTS,
    MECHANICS_FORMS,
    REQUIRED_SECTIONS,
    SECTION_MODELS,
    SECTIONS,
    ChartSection,
    DriveSection,
    MultiMassMechanics,
    NotchSection,
    RecSection,
    SpeedRegulatorSection,
    TorqueRegulatorSection,
)
from recgen.config.simulation import SimulationSection, parse_simulation
from recgen.config.sweep import SweepSection, parse_sweep
from recgen.core.drive import Budget, Drive, MultiMass, SpeedRegulator, TorqueRegulator, TwoInertia
from recgen.core.errors import InputError
from recgen.core.limits import check_derived
from recgen.core.scenarios import SimSettings

_Model = TypeVar("_Model", bound=_Section)

#: Largest drive file read (the bundled ones are a few kB).
MAX_CONFIG_BYTES = 1_000_000
#: Longest line read (tomllib takes seconds for a dotted key thousands of parts deep).
MAX_LINE_LENGTH = 2000


def _flatten(raw: dict[str, Any]) -> dict[str, str]:
    """``{"section.key": "text as written"}`` for the coefficient sheet."""
    out: dict[str, str] = {}

    def walk(prefix: str, value: Any) -> None:
        if isinstance(value, dict):
            for key, sub in value.items():
                walk(f"{prefix}.{key}" if prefix else str(key), sub)
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            for i, sub in enumerate(value):
                walk(f"{prefix}[{i}]", sub)
        elif isinstance(value, str):
            out[prefix] = value
        else:
            out[prefix] = _show(value)

    walk("", raw)
    return dict(sorted(out.items()))


def parse_config(text: str, path_label: str = "<config>") -> Drive:
    """Validate a drive file's text and convert it to a per-unit :class:`Drive`.

    Parameters
    ----------
    text : str
        The drive file's TOML text.
    path_label : str, optional
        Names the file in messages (default ``"<config>"``).

    Returns
    -------
    Drive
        The drive in per unit, with ``source`` holding every value as written.

    Raises
    ------
    InputError
        Listing every problem found, one line each
        (``<file>: [section] key = value: what was expected``).
    """
    return parse_sections(_read_toml(text, path_label), path_label)


def parse_sections(raw: Mapping[str, Any], path_label: str = "<dict>") -> Drive:
    """Validate a drive given as ``{section: {key: value}}`` (what ``tomllib`` reads).

    The same checks and messages as :func:`parse_config` (``recgen.load`` takes a dict).

    Parameters
    ----------
    raw : Mapping
        The drive file's sections, each a mapping of keys to TOML values.
    path_label : str, optional
        Names the source in messages (default ``"<dict>"``).

    Returns
    -------
    Drive
        The drive in per unit.

    Raises
    ------
    InputError
        Listing every problem found, one line each.
    """
    raw = _plain_sections(raw, path_label)
    problems = _Problems(path_label)
    tables = _section_tables(problems, raw)
    sections = {
        name: _validate(problems, name, model, tables.get(name, {}))
        for name, model in SECTION_MODELS.items()
    }
    drive_sec = _section(sections, "drive", DriveSection)
    if drive_sec is not None and drive_sec.name is None and "drive" in tables:
        problems.add("[drive] name", 'missing: expected a C identifier, e.g. "lab_15hp"')
    mechanics, multimass = _mechanics(problems, tables, drive_sec)
    tr, sr = _regulators(problems, sections, tables)
    rec_sec = _section(sections, "rec", RecSection)
    notch_sec = _section(sections, "notch", NotchSection)
    rec = None
    if rec_sec is not None:
        rec = _rec(problems, rec_sec, mechanics, tr)
    notch = None
    if notch_sec is not None:
        notch = _notch(problems, notch_sec, mechanics, "notch" in tables)
    # [precision]: recgen.fixedpoint.dial
    precision = _precision(_section(sections, "precision", PrecisionSection))
    simulation = None  # [simulation]: recgen simulate (recgen.config.simulation)
    simulation_sec = _section(sections, "simulation", SimulationSection)
    if simulation_sec is not None and "simulation" in tables:
        simulation = parse_simulation(problems, simulation_sec)
    # [chart]: recgen.design.control_chart
    chart = _chart(_section(sections, "chart", ChartSection))
    sweep = None  # [sweep]: recgen sweep (recgen.config.sweep)
    sweep_sec = _section(sections, "sweep", SweepSection)
    if sweep_sec is not None and "sweep" in tables:
        sweep = parse_sweep(problems, sweep_sec)
    check_derived(problems.add, mechanics, rec, notch)  # ranges of several keys together
    sr, simulation, config_warnings = _speed_period(problems, sr, simulation)
    problems.raise_if_any()
    assert drive_sec is not None and mechanics is not None and tr is not None
    assert drive_sec.name is not None  # recorded as missing above otherwise
    assert sr is not None and rec is not None and notch is not None
    return Drive(
        name=drive_sec.name,
        mechanics=mechanics,
        torque_regulator=tr,
        speed_regulator=sr,
        rec=rec,
        notch=notch,
        torque_base=drive_sec.torque_base,
        speed_base=drive_sec.speed_base,
        pole_pairs=drive_sec.pole_pairs,
        multimass=multimass,
        precision=precision,
        config_path=path_label,
        source=_flatten(raw),
        simulation=simulation,
        config_warnings=config_warnings,
        chart=chart,
        sweep=sweep,
    )


#: Plant rate of the simulation when ``[simulation] plant_rate`` is not given (Hz).
_DEFAULT_PLANT_RATE_HZ = SimSettings.plant_rate_hz


def _plain_sections(raw: Mapping[str, Any], path_label: str) -> dict[str, Any]:
    """``raw`` as plain dicts and lists, refused when it is no mapping or nested so deep that
    no drive file could mean it."""
    if not isinstance(raw, Mapping):
        raise InputError(
            f"{path_label}: a drive is {{section: {{key: value}}}}, not {type(raw).__name__}"
        )
    try:
        return {key: _plain(value, 1) for key, value in raw.items()}
    except RecursionError:  # tables nested thousands deep (a dotted key of 50000 parts)
        raise InputError(
            f"{path_label}: tables nested too deeply: a drive file is [section] key = value, "
            "at most a few levels deep"
        ) from None


def _section(
    sections: Mapping[str, _Section | None], name: str, model: type[_Model]
) -> _Model | None:
    """Section ``name`` as its model (:data:`SECTION_MODELS`), None where missing or invalid."""
    section = sections[name]
    assert section is None or isinstance(section, model)
    return section


def _regulators(
    problems: _Problems, sections: Mapping[str, _Section | None], tables: Mapping[str, Any]
) -> tuple[TorqueRegulator | None, SpeedRegulator | None]:
    """The torque and speed regulators (None where their table is missing or invalid);
    the speed regulator's defaults follow the torque regulator's."""
    tr = None
    tr_sec = _section(sections, "torque_regulator", TorqueRegulatorSection)
    if tr_sec is not None and "torque_regulator" in tables:
        tr = _torque_regulator(problems, tr_sec)
    sr = None
    sr_sec = _section(sections, "speed_regulator", SpeedRegulatorSection)
    if sr_sec is not None and "speed_regulator" in tables:
        sr = _speed_regulator(problems, sr_sec, tr)
    return tr, sr


def _speed_period(
    problems: _Problems, sr: SpeedRegulator | None, simulation: SimSettings | None
) -> tuple[SpeedRegulator | None, SimSettings | None, tuple[str, ...]]:
    """One speed-loop rate: ``[speed_regulator] sample_time`` or the deprecated simulation key.

    ``[simulation] speed_regulator_rate`` alone still sets the regulator's period
    (for the design's vetting too, with a deprecation warning); both given and
    disagreeing is refused. A period that is given must be a whole number of the
    simulation's plant steps. Returns (speed regulator, settings, warnings).
    """
    warnings: list[str] = []
    if sr is None:
        return sr, simulation, ()
    given = sr.sample_time
    rate_hz = None if simulation is None else simulation.speed_regulator_rate_hz
    if simulation is not None and rate_hz is not None:
        simulation = dataclasses.replace(simulation, speed_regulator_rate_hz=None)
        old = 1.0 / rate_hz
        if sr.sample_time is None:
            sr = dataclasses.replace(sr, sample_time=old)
            warnings.append(
                f"[simulation] speed_regulator_rate is deprecated: its {rate_hz:.9g} Hz is now "
                "the speed regulator's period for design, vetting and simulation alike; write "
                f'[speed_regulator] sample_time = "{rate_hz:.9g} Hz" instead'
            )
        elif abs(old - sr.sample_time) > 1e-9 * sr.sample_time:
            problems.add(
                "[simulation] speed_regulator_rate",
                f"is deprecated and disagrees with [speed_regulator] sample_time = "
                f"{sr.sample_time * 1e3:.6g} ms ({1.0 / sr.sample_time:.9g} Hz): the speed loop "
                "has one rate; remove speed_regulator_rate and keep [speed_regulator] sample_time",
                f"{rate_hz:.9g} Hz",
            )
        else:
            warnings.append(
                "[simulation] speed_regulator_rate is deprecated (it repeats "
                "[speed_regulator] sample_time): remove it"
            )
    if given is not None:
        plant_hz = _DEFAULT_PLANT_RATE_HZ if simulation is None else simulation.plant_rate_hz
        steps = given * plant_hz
        if abs(steps - round(steps)) > 1e-6 * steps or round(steps) < 1:
            problems.add(
                "[speed_regulator] sample_time",
                f"is not a whole number of the simulation's plant steps ([simulation] "
                f"plant_rate {plant_hz:.9g} Hz: {steps:.6g} steps): give the rate exactly "
                '(e.g. "180 Hz") or a plant_rate it divides',
                f"{given * 1e3:.6g} ms",
            )
    return sr, simulation, tuple(warnings)


#: Levels of a caller's mapping copied into plain dicts: sections, keys, tables in arrays
#: (``[[mechanics.spring]]``) and their values; deeper values are refused by the schema.
_PLAIN_DEPTH = 6


def _plain(value: Any, depth: int = 0) -> Any:
    """Mappings as dicts down to :data:`_PLAIN_DEPTH` (a caller's dict is never changed)."""
    if depth >= _PLAIN_DEPTH:
        return value
    if isinstance(value, Mapping):
        return {k: _plain(v, depth + 1) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v, depth + 1) for v in value]
    return value


def _precision(section: PrecisionSection | None) -> tuple[tuple[str, Budget], ...]:
    """The validated ``[precision]`` budgets by role (those given only)."""
    if section is None:
        return ()
    out = []
    for role in ("rec", "notch"):
        err, cost = getattr(section, f"{role}_error_lsb"), getattr(section, f"{role}_cost")
        if err is not None or cost is not None:
            out.append((role, Budget(error_lsb=err, cost=cost)))
    return tuple(out)


def _read_toml(text: str, path_label: str) -> dict[str, Any]:
    """The TOML document, or one InputError saying why the text is not a drive file."""
    longest = max(text.splitlines() or [""], key=len)
    if len(longest) > MAX_LINE_LENGTH:  # tomllib is quadratic in a dotted key's depth
        raise InputError(
            f"{path_label}: not a drive file: line {text.splitlines().index(longest) + 1} has "
            f"{len(longest)} characters (at most {MAX_LINE_LENGTH} are read); a drive file is "
            "[section] headers with short key = value lines"
        )
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(
            f"{path_label}: not valid TOML: {exc}: fix the syntax there "
            "(key = value lines under [section] headers, text and quantities in quotes, "
            'e.g. speed_base = "150 rpm")'
        ) from None
    except (RecursionError, ValueError) as exc:  # arrays/tables nested thousands deep, huge ints
        what = (
            "arrays or tables nested too deeply"
            if isinstance(exc, RecursionError)
            else "a number too long"
        )
        raise InputError(
            f"{path_label}: not a drive file: it holds {what} to read; a drive file is "
            "[section] headers with key = value lines"
        ) from None


def _section_tables(problems: _Problems, raw: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The known sections that are tables; unknown, non-table and missing ones recorded."""
    for key in raw:
        if key not in SECTIONS:
            close = difflib.get_close_matches(str(key), SECTIONS, n=1, cutoff=0.6)
            hint = (
                f"did you mean [{close[0]}]?"
                if close
                else "expected " + ", ".join(f"[{s}]" for s in SECTIONS)
            )
            problems.add(f"[{key}]", f"unknown section; {hint}")
        elif not isinstance(raw[key], dict):
            problems.add(f"[{key}]", "expected a table ([section] followed by key = value lines)")
    for section in REQUIRED_SECTIONS:
        if section not in raw:
            problems.add(f"[{section}]", f"missing section: add it, {_SECTION_HINTS[section]}")
    return {s: raw[s] for s in SECTIONS if isinstance(raw.get(s), dict)}


def _mechanics(
    problems: _Problems, tables: dict[str, dict[str, Any]], drive_sec: DriveSection | None
) -> tuple[TwoInertia | None, MultiMass | None]:
    """``[mechanics]`` validated in its form, as (two-inertia model, multi-mass or None)."""
    if "mechanics" not in tables:
        return None, None
    form = mechanics_form(tables["mechanics"])
    model = MECHANICS_FORMS[form]
    mech_sec = _validate(problems, "mechanics", model, tables["mechanics"], _foreign_keys(form))
    if mech_sec is None:
        return None, None
    if form != "multi-mass":
        return _two_inertia(problems, form, mech_sec, drive_sec), None
    assert isinstance(mech_sec, MultiMassMechanics)
    result = _multimass(problems, mech_sec, drive_sec)
    if result is None:
        return None, None
    multimass, mechanics = result
    return mechanics, multimass


def load_config(path: str | os.PathLike[str]) -> Drive:
    """Read and validate the drive file at ``path`` (see :func:`parse_config`).

    Parameters
    ----------
    path : str or os.PathLike
        A drive ``.toml`` file: a regular, UTF-8 text file of at most
        :data:`MAX_CONFIG_BYTES` bytes (a leading byte-order mark is ignored).

    Returns
    -------
    Drive
        The validated drive in per unit.

    Raises
    ------
    InputError
        When the file cannot be read or is not a drive file, naming the file
        and the fix; or listing every problem of its contents.
    """
    label = str(path)
    file = Path(path)
    if "\x00" in label:  # the OS refuses it (Python raises ValueError): a user's typo
        raise InputError(
            f"{label!r}: a path cannot hold a NUL byte; give the path of a drive .toml file"
        )
    try:
        if file.exists() and not file.is_dir() and not file.is_file():
            raise InputError(
                f"{label}: not a regular file (a device or pipe); give the path of a drive "
                ".toml file"
            )
        if file.is_file() and file.stat().st_size > MAX_CONFIG_BYTES:
            raise InputError(
                f"{label}: {file.stat().st_size} bytes is too large for a drive file "
                f"(at most {MAX_CONFIG_BYTES}); give the path of a drive .toml file"
            )
        data = file.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{label}: no such file; give the path of a drive .toml file") from None
    except IsADirectoryError:
        raise InputError(f"{label}: is a directory; give the path of a drive .toml file") from None
    except OSError as exc:
        raise InputError(
            f"{label}: cannot read: {exc.strerror}; give the path of a readable drive .toml file"
        ) from None
    if b"\0" in data:
        raise InputError(
            f"{label}: not a text file (it holds NUL bytes); give the path of a drive .toml file"
        )
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{label}: not UTF-8 text; save the drive file as UTF-8") from None
    # A byte-order mark (Windows editors write one) is not part of the TOML text.
    return parse_config(text.removeprefix("\ufeff"), label)
