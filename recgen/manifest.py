"""``manifest.json``: a variant folder's record, its schema, its writer and its reader.

The manifest is the :class:`recgen.core.record.Build` of one variant folder,
serialised: per filter the names of its files, the coefficient CRC, the
continuous and discrete zpk, the Implementation dict (the integer model) and
the discretisation and quantisation gaps. ``recgen verify`` rebuilds both of
its references from it without the drive file, so this one module owns

- the schema: :data:`MANIFEST_SCHEMA_VERSION` (the ``manifest_schema`` key)
  and :data:`JSON_SCHEMA`, published as ``docs/manifest.schema.json``;
- the writer: :func:`manifest_text` from what the pipeline computed
  (:class:`FilterFacts` per filter) and the folder's files;
- the reader: :func:`load_manifest` -> :class:`Manifest`, typed (the
  Implementation through :meth:`Implementation.from_dict`, the discrete zpk
  as complex arrays), refusing with exit 2 and the fix whatever it cannot
  use: a hand-edited, truncated or foreign file, an older manifest schema,
  or a newer recgen (a later version, runtime ABI or Implementation schema:
  this recgen cannot know what the newer one's C does).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from recgen import __version__
from recgen.core.errors import InputError
from recgen.core.filters import CarriesIO, FilterIO
from recgen.core.names import CMSIS_VARIANTS, MANIFEST, RUNTIME_ABI, VARIANTS, c_identifier_problem
from recgen.fixedpoint import Implementation

if TYPE_CHECKING:
    from recgen.core.filters import ContinuousFilter
    from recgen.discrete import DiscreteFilter, FrequencyDifference
    from recgen.fixedpoint import QuantisationReport

__all__ = [
    "MANIFEST_SCHEMA_VERSION",
    "JSON_SCHEMA",
    "json_schema_text",
    "Manifest",
    "ManifestFilter",
    "FilterFacts",
    "manifest_dict",
    "manifest_text",
    "load_manifest",
    "read_manifest",
    "is_cmsis_manifest",
    "is_cmsis_folder",
    "manifest_from_text",
    "manifest_problem",
    "version_tuple",
    "zpk_to_json",
    "zpk_from_json",
]

#: The manifest format this recgen writes and reads (``manifest_schema``); raise it
#: whenever a key is added, removed or changes meaning, and regenerate the JSON Schema.
MANIFEST_SCHEMA_VERSION = 1

_FIX = "regenerate the folder with 'recgen generate'"
_ABI = re.compile(r"#define\s+RECGEN_RUNTIME_ABI\s+(\d+)")
_ENTRY_KEYS = (
    "name",
    "header",
    "source",
    "crc32",
    "sample_time_s",
    "input_full_scale_pu",
    "output_full_scale_pu",
    "discrete",
)

# --------------------------------------------------------------------------- schema
_NUMBER_OR_NULL = {"type": ["number", "null"]}
_COMPLEX = {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2}
_ZPK = {
    "type": "object",
    "description": "zeros and poles as [re, im] pairs, and the gain",
    "required": ["zeros", "poles", "gain"],
    "additionalProperties": False,
    "properties": {
        "zeros": {"type": "array", "items": _COMPLEX},
        "poles": {"type": "array", "items": _COMPLEX},
        "gain": {"type": "number"},
    },
}
_SHA256 = {"type": "string", "pattern": "^[0-9a-f]{64}$"}
_FILE = {"type": "string", "minLength": 1, "pattern": r"^[^/\\][^\\]*$"}
_FILTER_PROPERTIES: dict[str, Any] = {
    "name": {"type": "string", "description": "C prefix <drive>_<role>"},
    "role": {"enum": ["rec", "notch"]},
    "header": _FILE,
    "source": _FILE,
    "crc32": {"type": "integer", "minimum": 0, "maximum": 4294967295},
    "sample_time_s": {"type": "number", "exclusiveMinimum": 0},
    "input_full_scale_pu": {"type": "number", "exclusiveMinimum": 0},
    "output_full_scale_pu": {"type": "number", "exclusiveMinimum": 0},
    "output_clamp_pu": _NUMBER_OR_NULL,
    "structure": {"enum": ["df1", "df2t"]},
    "sections": {"type": "integer", "minimum": 0},
    "norm": {"type": "string"},
    "prewarp_rad_s": _NUMBER_OR_NULL,
    "continuous": _ZPK,
    "discrete": _ZPK,
    "implementation": {
        "type": "object",
        "description": "recgen.fixedpoint.Implementation.to_dict(): the integer model",
        "required": ["schema", "variant", "sections"],
    },
    "discretisation": {"type": "object", "description": "CT vs DT gap up to 2 w0"},
    "quantisation": {"type": "object", "description": "designed vs quantised roots"},
}
_FILTER = {
    "type": "object",
    "description": "one filter of the folder: its files, CRC, designs and Implementation",
    "required": [*_ENTRY_KEYS, "role", "implementation"],
    "additionalProperties": False,
    "properties": _FILTER_PROPERTIES,
}
_WORDS = {"type": "array", "items": {"type": "number"}, "minItems": 5}
_CMSIS = {
    "type": "object",
    "description": "the filter as CMSIS-DSP coefficients (recgen.cmsis, docs/cmsis.md)",
    "required": [
        "kernel", "num_stages", "post_shift", "coefficients", "input_scale", "output_scale",
    ],
    "additionalProperties": False,
    "properties": {
        "kernel": {
            "enum": [
                "arm_biquad_cascade_df1_q31", "arm_biquad_cascade_df1_q15",
                "arm_biquad_cascade_df1_f32",
            ],
            "description": "the CMSIS-DSP function the words are for",
        },
        "instance": {"type": "string", "description": "its instance type"},
        "num_stages": {"type": "integer", "minimum": 1},
        "post_shift": {"type": "integer", "minimum": 0, "description": "0 for f32"},
        "coefficients": {
            **_WORDS,
            "description": "pCoeffs in CMSIS's order and sign: b0 b1 b2 a1 a2 per stage "
            "(a added in the recursion; q15: b0 0 b1 b2 a1 a2); integer words, or float32 "
            "values",
        },
        "input_scale": {
            "type": "number", "exclusiveMinimum": 0,
            "description": "pu of an input sample value 1.0 (q31: word 2^31, q15: 2^15, f32: 1.0)",
        },
        "output_scale": {
            "type": "number", "exclusiveMinimum": 0,
            "description": "pu of an output sample value 1.0",
        },
        "output_shift": {
            "type": "integer", "minimum": 0,
            "description": "output_scale = output_full_scale_pu * 2^output_shift (fixed point)",
        },
        "proof": {
            "type": "array",
            "description": "per stage: bounds (words) of its output and its int64 accumulator",
        },
        "headroom_bits": {**_NUMBER_OR_NULL, "description": "smallest margin of the proof"},
        "model": {"type": "string", "description": "the kernel paths the words are proved for"},
    },
}  # fmt: skip
_CMSIS_FILTER = {
    "type": "object",
    "description": "one filter of a CMSIS-DSP folder (variant cmsis_*): its wrapper and words",
    "required": [
        "name", "role", "header", "source", "sample_time_s", "input_full_scale_pu",
        "output_full_scale_pu", "discrete", "cmsis",
    ],
    "additionalProperties": False,
    "properties": {
        key: _FILTER_PROPERTIES[key]
        for key in (
            "name", "role", "header", "source", "sample_time_s", "input_full_scale_pu",
            "output_full_scale_pu", "output_clamp_pu", "continuous", "discrete",
        )
    }
    | {"cmsis": _CMSIS},
}  # fmt: skip
#: The JSON Schema of ``manifest.json`` (draft 2020-12), published as docs/manifest.schema.json.
JSON_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": "https://recgen.invalid/manifest.schema.json",
    "title": "recgen variant folder manifest",
    "description": "manifest.json of a folder written by recgen generate or recgen build "
    "(one variant); generated from recgen.manifest.JSON_SCHEMA.",
    "type": "object",
    "required": [
        "manifest_schema",
        "recgen_version",
        "design_sha256",
        "drive",
        "variant",
        "filters",
        "runtime",
        "runtime_sources",
        "files",
    ],
    "additionalProperties": False,
    "properties": {
        "manifest_schema": {"const": MANIFEST_SCHEMA_VERSION},
        "recgen_version": {"type": "string", "pattern": r"^\d+(\.\d+)*"},
        "design_sha256": {**_SHA256, "description": "the drive's identity (values, no path)"},
        "drive": {"type": "string"},
        "variant": {"enum": list(VARIANTS + CMSIS_VARIANTS)},
        "filters": {"type": "array", "minItems": 1, "items": {"anyOf": [_FILTER, _CMSIS_FILTER]}},
        "runtime": {"type": "array", "items": _FILE},
        "runtime_sources": {"type": "array", "items": _FILE},
        "files": {
            "type": "object",
            "description": "sha256 of every other file of the folder",
            "additionalProperties": _SHA256,
        },
    },
}


def json_schema_text() -> str:
    """docs/manifest.schema.json: :data:`JSON_SCHEMA`, sorted keys, newline-terminated."""
    return json.dumps(JSON_SCHEMA, indent=2, sort_keys=True) + "\n"


# --------------------------------------------------------------------------- writer
def zpk_to_json(zeros: Iterable[complex], poles: Iterable[complex], gain: float) -> dict[str, Any]:
    """zpk as JSON lists (``[re, im]`` pairs), exactly round-tripping."""

    def pairs(values: Iterable[complex]) -> list[list[float]]:
        return [[float(complex(v).real), float(complex(v).imag)] for v in values]

    return {"zeros": pairs(zeros), "poles": pairs(poles), "gain": float(gain)}


def zpk_from_json(
    d: Mapping[str, Any],
) -> tuple[NDArray[np.complex128], NDArray[np.complex128], float]:
    """Inverse of :func:`zpk_to_json`."""
    z = np.array([complex(a, b) for a, b in d["zeros"]], dtype=complex)
    p = np.array([complex(a, b) for a, b in d["poles"]], dtype=complex)
    return z, p, float(d["gain"])


@dataclass(frozen=True, eq=False)
class FilterFacts:
    """What the manifest records of one filter in one variant, computed before it is written.

    The pipeline makes these (:func:`recgen.pipeline.emit_variant`): the
    writer only serialises what it is given, it designs and analyses nothing.
    """

    prefix: str  # C prefix <drive>_<role> (the role is the implementation's io.role)
    continuous: ContinuousFilter
    discrete: DiscreteFilter
    implementation: Implementation
    discretisation: FrequencyDifference  # CT vs DT gap (recgen.discrete.ct_dt_difference)
    quantisation: QuantisationReport  # designed vs quantised roots (quantisation_report)


def _discretisation_json(d: FrequencyDifference) -> dict[str, float]:
    """CT vs DT magnitude and phase gap up to ``d.w_max`` (twice the drive's resonance)."""
    return {
        "w_max_rad_s": d.w_max,
        "max_db": d.max_db,
        "w_at_max_db_rad_s": d.w_at_max_db,
        "max_deg": d.max_deg,
        "w_at_max_deg_rad_s": d.w_at_max_deg,
    }


def _quantisation_json(rep: QuantisationReport) -> dict[str, Any]:
    """Designed vs quantised poles and zeros (radius, damping, frequency) of one variant."""
    rows = [
        {
            "section": r.section,
            "kind": r.kind,
            "designed": [r.designed.real, r.designed.imag],
            "quantised": [r.quantised.real, r.quantised.imag],
            "designed_radius": r.designed_radius,
            "quantised_radius": r.quantised_radius,
            "designed_damping": r.designed_damping,
            "quantised_damping": r.quantised_damping,
            "designed_frequency_rad_s": r.designed_frequency,
            "quantised_frequency_rad_s": r.quantised_frequency,
        }
        for r in rep.rows
    ]
    return {
        "max_pole_radius": rep.max_pole_radius,
        "min_margin_ratio": rep.min_margin_ratio,
        "ok": rep.ok,
        "rows": rows,
    }


def _io_json(io: FilterIO) -> dict[str, Any]:
    """A filter's :class:`~recgen.core.filters.FilterIO` under the entry's keys (with units)."""
    return {
        "role": io.role,
        "sample_time_s": io.sample_time,
        "input_full_scale_pu": io.input_full_scale,
        "output_full_scale_pu": io.output_full_scale,
        "output_clamp_pu": io.output_clamp,
        "prewarp_rad_s": io.prewarp,
    }


def _io_from_json(entry: Mapping[str, Any]) -> FilterIO:
    """Inverse of :func:`_io_json` (no role in an entry: ``""``, the name tells it)."""
    return FilterIO(
        role=entry.get("role") or "",
        sample_time=entry["sample_time_s"],
        input_full_scale=entry["input_full_scale_pu"],
        output_full_scale=entry["output_full_scale_pu"],
        output_clamp=entry.get("output_clamp_pu"),
        prewarp=entry.get("prewarp_rad_s"),
    )


def _filter_entry(fr: FilterFacts) -> dict[str, Any]:
    """The ``filters[]`` entry of one filter."""
    impl, cf, df = fr.implementation, fr.continuous, fr.discrete
    return {
        "name": fr.prefix,
        "header": f"{fr.prefix}.h",
        "source": f"{fr.prefix}.c",
        "crc32": impl.crc32,
        **_io_json(impl.io),
        "structure": impl.structure,
        "sections": len(impl.sections),
        "norm": impl.norm,
        "continuous": zpk_to_json(cf.zeros, cf.poles, cf.gain),
        "discrete": zpk_to_json(df.zeros, df.poles, df.gain),
        "implementation": impl.to_dict(),
        "discretisation": _discretisation_json(fr.discretisation),
        "quantisation": _quantisation_json(fr.quantisation),
    }


def manifest_dict(
    *,
    drive: str,
    design_sha256: str,
    variant: str,
    filters: Sequence[FilterFacts],
    files: Mapping[str, str],
    runtime: Iterable[str],
) -> dict[str, Any]:
    """The manifest of ``variant``'s folder of drive ``drive``: ``files`` are its other files."""
    return {
        "manifest_schema": MANIFEST_SCHEMA_VERSION,
        "recgen_version": __version__,
        "design_sha256": design_sha256,
        "drive": drive,
        "variant": variant,
        "filters": [_filter_entry(fr) for fr in filters],
        "runtime": sorted(runtime),
        "runtime_sources": [],
        "files": {
            name: hashlib.sha256(text.encode("utf-8")).hexdigest()
            for name, text in sorted(files.items())
        },
    }


def manifest_text(**given: Any) -> str:
    """:func:`manifest_dict` (same keywords) as deterministic JSON text (sorted keys, newline)."""
    d = manifest_dict(**given)
    return json.dumps(d, indent=2, sort_keys=True) + "\n"


# --------------------------------------------------------------------------- reader
@dataclass(frozen=True, eq=False)
class ManifestFilter(CarriesIO):
    """One ``filters[]`` entry, typed: what verify needs of a filter.

    ``io.role`` is ``""`` for an entry without a role (the name then tells it).
    """

    name: str
    io: FilterIO
    header: str
    source: str
    crc32: int
    zeros: NDArray[np.complex128]  # discrete design (bilinear, unquantised)
    poles: NDArray[np.complex128]
    gain: float
    implementation: Implementation | None
    discretisation: Mapping[str, Any] | None = None
    quantisation: Mapping[str, Any] | None = None


@dataclass(frozen=True, eq=False)
class Manifest:
    """A variant folder's manifest, read back and checked."""

    manifest_schema: int
    recgen_version: str
    design_sha256: str | None
    drive: str | None
    variant: str
    filters: tuple[ManifestFilter, ...]
    runtime: tuple[str, ...]
    runtime_sources: tuple[str, ...]
    files: Mapping[str, str]


def read_filter(entry: Mapping[str, Any]) -> ManifestFilter:
    """One ``filters[]`` entry -> :class:`ManifestFilter` (raises on a malformed field)."""
    z, p, k = zpk_from_json(entry["discrete"])
    io = _io_from_json(entry)
    impl = None
    if entry.get("implementation") is not None:
        impl = Implementation.from_dict(entry["implementation"], io.prewarp)
        if impl.io != io:
            raise ValueError(
                "its implementation's role, sample time, full scales or clamp differ from the "
                "entry's: regenerate the folder (recgen generate)"
            )
        impl = dataclasses.replace(impl, io=io)  # one FilterIO per filter, as generated
    return ManifestFilter(
        name=entry["name"],
        io=io,
        header=entry["header"],
        source=entry["source"],
        crc32=int(entry["crc32"]),
        zeros=z,
        poles=p,
        gain=k,
        implementation=impl,
        discretisation=entry.get("discretisation"),
        quantisation=entry.get("quantisation"),
    )


def version_tuple(text: object) -> tuple[int, ...] | None:
    """``"1.2.3"`` (optionally with a suffix such as ``.dev1``) -> ``(1, 2, 3)``; None if not."""
    if not isinstance(text, str):
        return None
    m = re.match(r"^(\d+)(?:\.(\d+))?(?:\.(\d+))?", text)
    if not m:
        return None
    return tuple(int(g) for g in m.groups() if g is not None)


#: This recgen's own version as numbers (what a manifest's recgen_version is compared with).
_OWN_VERSION = version_tuple(__version__) or (0,)


def _file_name(value: object) -> bool:
    """A relative file name inside the folder (no absolute path, no '..')."""
    if not isinstance(value, str) or not value:
        return False
    p = PurePosixPath(value)
    return not p.is_absolute() and ".." not in p.parts and "\\" not in value


def _implementation_schema() -> int:
    """The newest Implementation dict schema this recgen reads (the dataclass default)."""
    schema = next(f.default for f in dataclasses.fields(Implementation) if f.name == "schema")
    assert isinstance(schema, int)  # the field's default: a whole number, always
    return schema


def _entry_problem(i: int, entry: Any) -> str | None:
    """Why filters[i] cannot be verified (None when it can)."""
    if not isinstance(entry, dict):
        return f"filters[{i}] is not an object"
    missing = [k for k in _ENTRY_KEYS if k not in entry]
    if missing:
        return f"filters[{i}] lacks {', '.join(missing)}"
    name = entry["name"]
    if c_identifier_problem(name, max_length=64) is not None:
        return f"filters[{i}].name = {name!r} is not a C identifier"
    for key in ("header", "source"):
        if not _file_name(entry[key]):
            return f"filters[{i}].{key} = {entry[key]!r} is not a file name inside the folder"
    impl = entry.get("implementation")
    if impl is not None and not isinstance(impl, dict):
        return f"filters[{i}].implementation is not an object"
    schema = (impl or {}).get("schema", 1)
    ours = _implementation_schema()
    if not isinstance(schema, int) or schema > ours:
        return (
            f"filters[{i}].implementation.schema = {schema!r}, this recgen reads "
            f"{ours} (verify it with the recgen that wrote it)"
        )
    return None


def _schema_problem(manifest: Mapping[str, Any]) -> str | None:
    """Why the manifest's ``manifest_schema`` is not the one this recgen reads."""
    theirs = manifest.get("manifest_schema")
    if theirs is None:
        return (
            f"written by an older recgen (no manifest_schema; this recgen reads manifest_schema "
            f"{MANIFEST_SCHEMA_VERSION})"
        )
    if not isinstance(theirs, int) or isinstance(theirs, bool):
        return f"manifest_schema = {theirs!r} is not a whole number"
    if theirs > MANIFEST_SCHEMA_VERSION:
        return (
            f"manifest_schema = {theirs} is newer than this recgen reads "
            f"({MANIFEST_SCHEMA_VERSION}): verify it with the recgen that wrote it"
        )
    if theirs < MANIFEST_SCHEMA_VERSION:
        return (
            f"manifest_schema = {theirs} is from an older recgen (this recgen reads "
            f"{MANIFEST_SCHEMA_VERSION})"
        )
    return None


def _runtime_problem(folder: Path, manifest: Mapping[str, Any]) -> str | None:
    """A runtime header whose ABI is not this recgen's."""
    for name in manifest.get("runtime", []) if isinstance(manifest.get("runtime"), list) else []:
        path = folder / name if _file_name(name) else None
        if path is None or not path.is_file() or not name.endswith(".h"):
            continue
        m = _ABI.search(path.read_text(encoding="utf-8", errors="replace"))
        if m and int(m.group(1)) != RUNTIME_ABI:
            return (
                f"{name} has RECGEN_RUNTIME_ABI {m.group(1)}, this recgen's runtime ABI is "
                f"{RUNTIME_ABI} (verify it with the recgen that wrote it)"
            )
    return None


def _problem_or_record(folder: Path, manifest: Any, *, versions: bool = True) -> str | Manifest:
    """Why ``manifest`` cannot be verified by this recgen, or else its typed record.

    ``versions=False`` checks the shape only, not which recgen, schema or runtime
    ABI wrote it (``recgen check`` compares a folder an older recgen wrote).
    """
    if not isinstance(manifest, dict):
        return "not a JSON object"
    if "filters" not in manifest:
        return "not a recgen manifest (no 'filters')"
    theirs = manifest.get("recgen_version")
    their_version = version_tuple(theirs)
    if their_version is None:
        return f"recgen_version = {theirs!r} is not a version"
    if versions and their_version > _OWN_VERSION:
        return (
            f"written by recgen {theirs}, newer than this recgen {__version__} "
            "(verify it with that recgen)"
        )
    problem = _schema_problem(manifest) if versions else None
    if problem is not None:
        return problem
    variant = manifest.get("variant")
    if variant in CMSIS_VARIANTS:
        return (
            f"variant = {variant!r} is a CMSIS-DSP coefficient folder, which recgen verify "
            "does not compile (it needs CMSIS-DSP): its words are checked by recgen's tests "
            "against the cmsisdsp wheel and on the emulated Cortex-M4F (docs/cmsis.md); "
            "verify recgen's own variant folders beside it"
        )
    if variant not in VARIANTS:
        return f"variant = {variant!r} is unknown (expected one of {', '.join(VARIANTS)})"
    filters = manifest["filters"]
    if not isinstance(filters, list) or not filters:
        return "filters is empty or not a list: there is nothing to verify"
    typed = []
    for i, entry in enumerate(filters):
        problem = _entry_problem(i, entry)
        if problem is not None:
            return problem
        try:
            typed.append(read_filter(entry))
        except Exception as exc:  # any malformed field: a message, not a traceback
            what = f"{type(exc).__name__}: {exc}"
            return f"filters[{i}] ({entry['name']}) cannot be read by this recgen ({what})"
    files = manifest.get("files", {})
    if not isinstance(files, dict) or not all(isinstance(v, str) for v in files.values()):
        return "files is not an object of {file name: sha256}"
    for name in files:
        if not _file_name(name):
            return f"files lists {name!r}, which is not a file name inside the folder"
    sources = manifest.get("runtime_sources", [])
    if not isinstance(sources, list) or not all(_file_name(s) for s in sources):
        return "runtime_sources is not a list of file names inside the folder"
    problem = _runtime_problem(folder, manifest) if versions else None
    if problem is not None:
        return problem
    runtime = manifest.get("runtime", [])
    return Manifest(
        manifest_schema=manifest.get("manifest_schema", 0),
        recgen_version=str(theirs),
        design_sha256=manifest.get("design_sha256"),
        drive=manifest.get("drive"),
        variant=variant,
        filters=tuple(typed),
        runtime=tuple(r for r in runtime if isinstance(r, str))
        if isinstance(runtime, list)
        else (),
        runtime_sources=tuple(sources),
        files=dict(files),
    )


def manifest_problem(folder: Path, manifest: Any, *, versions: bool = True) -> str | None:
    """Why ``manifest`` (read from ``folder``) cannot be verified by this recgen, or None.

    ``versions=False``: its shape only (see :func:`_problem_or_record`).
    """
    found = _problem_or_record(folder, manifest, versions=versions)
    return found if isinstance(found, str) else None


def _parse(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror}): {_FIX}") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: not UTF-8 text, so not a recgen manifest: {_FIX}") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: not valid JSON ({exc}): {_FIX}") from None


def read_manifest(folder: Path) -> tuple[dict[str, Any], Manifest]:
    """(the parsed JSON, the typed :class:`Manifest`) of ``folder/manifest.json``.

    Raises InputError (exit 2) naming the file, what is wrong and the fix.
    """
    path = Path(folder) / MANIFEST
    raw = _parse(path)
    found = _problem_or_record(Path(folder), raw)
    if isinstance(found, str):
        fix = "" if is_cmsis_manifest(raw) else f": {_FIX}"  # a CMSIS folder is no mistake
        raise InputError(f"{path}: {found}{fix}")
    return raw, found


def is_cmsis_manifest(manifest: Any) -> bool:
    """Whether a parsed manifest is a CMSIS-DSP folder's (variant ``cmsis_*``, recgen.cmsis)."""
    return isinstance(manifest, dict) and manifest.get("variant") in CMSIS_VARIANTS


def is_cmsis_folder(folder: Path) -> bool:
    """Whether ``folder/manifest.json`` is a CMSIS-DSP folder's (unreadable: False)."""
    try:
        return is_cmsis_manifest(json.loads((Path(folder) / MANIFEST).read_text("utf-8")))
    except (OSError, ValueError):
        return False


def manifest_from_text(text: str, where: str = MANIFEST) -> Manifest:
    """The typed manifest of ``text``, a manifest.json not (yet) on disk (``recgen build``).

    The checks are :func:`read_manifest`'s; ``where`` names it in the message.
    """
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{where}: not valid JSON ({exc}): {_FIX}") from None
    found = _problem_or_record(Path(where).parent, raw)
    if isinstance(found, str):
        raise InputError(f"{where}: {found}: {_FIX}")
    return found


def load_manifest(folder: Path) -> Manifest:
    """The typed ``folder/manifest.json`` (see :func:`read_manifest`)."""
    return read_manifest(folder)[1]


if __name__ == "__main__":  # python -m recgen.manifest > docs/manifest.schema.json
    import sys

    sys.stdout.write(json_schema_text())
