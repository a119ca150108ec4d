"""FMI 2.0 and 3.0 co-simulation source FMUs of a generated filter (docs/fmu.md).

One FMU per filter, variant and FMI version: ``modelDescription.xml``,
``sources/`` with the variant's generated C of that filter, recgen's runtime
header and a small FMI wrapper (templates/fmu_fmi2.c.j2, fmu_fmi3.c.j2 around
fmu_core.c.j2), and for FMI 3 ``sources/buildDescription.xml``. No binaries:
the importing tool compiles the sources with its own FMI headers, so none
ship here. The FMU reads everything from the variant folder's manifest (the
typed :class:`recgen.manifest.Manifest`) and the files it lists, so
``recgen fmu DIR`` and ``recgen build`` make the same bytes. The archive is
deterministic: sorted entries, one fixed timestamp, fixed permissions.
"""

from __future__ import annotations

import hashlib
import io
import zipfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any
from xml.sax.saxutils import escape

from recgen import __version__
from recgen.codegen.emit import environment
from recgen.core.errors import InputError
from recgen.core.formats import format_of
from recgen.core.names import MANIFEST
from recgen.manifest import Manifest, ManifestFilter, manifest_from_text

__all__ = [
    "FMI_VERSIONS",
    "FMU_FOLDER",
    "fmu_name",
    "filter_fmu",
    "folder_fmus",
    "build_fmus",
    "zip_bytes",
    "source_fmu",
    "variable",
    "guid_of",
]

#: The FMI versions written: "2" (FMI 2.0) and "3" (FMI 3.0).
FMI_VERSIONS = ("2", "3")
#: The folder of a ``recgen build`` that holds the FMUs (``fmi2/`` and ``fmi3/`` inside).
FMU_FOLDER = "fmu"
#: Every entry's timestamp (the zip format's earliest), so a rebuild is byte-identical.
_EPOCH = (1980, 1, 1, 0, 0, 0)
#: Seconds of the default experiment (DefaultExperiment stopTime).
_STOP_TIME = 1.0


def fmu_name(drive: str, entry: ManifestFilter, variant: str) -> str:
    """``<drive>_<filter>_<variant>.fmu`` (the filter is its role: rec or notch)."""
    role = entry.role or entry.name.removeprefix(f"{drive}_")
    return f"{drive}_{role}_{variant}.fmu"


def zip_bytes(entries: Mapping[str, bytes]) -> bytes:
    """A zip of ``entries`` that depends on nothing but them: sorted, one timestamp, deflated."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=_EPOCH)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3  # unix, so the permissions below are read
            info.external_attr = 0o644 << 16
            zf.writestr(info, entries[name], compresslevel=9)
    return buf.getvalue()


@dataclass(frozen=True)
class _Interface:
    """What the wrapper and the model description say about one filter's interface."""

    entry: ManifestFilter
    variant: str
    drive: str

    @property
    def fixed(self) -> bool:
        return format_of(self.variant).is_fixed

    @property
    def ctype(self) -> str:
        return format_of(self.variant).c_type

    @property
    def model_identifier(self) -> str:
        return f"{self.entry.name}_{self.variant}"

    @property
    def bypass(self) -> str:
        """A REC adds to the torque reference (disabled: 0); a notch is in series (u passes)."""
        return "zero" if self.entry.role == "rec" else "input"

    def word_scale(self) -> float:
        return format_of(self.variant).code_scale

    def words_text(self, full_scale: float) -> str:
        if not self.fixed:
            return "per unit, the C type's own values"
        per_pu = self.word_scale() / full_scale
        return f"{self.ctype} words, {per_pu!r} per pu"

    def output_limit(self) -> float | None:
        """Largest |y| the C can deliver while enabled (clamp and/or full scale), None if open."""
        impl = self.entry.implementation
        word = getattr(impl, "clamp_word", None) if impl is not None else None
        lim = None
        if self.entry.output_clamp is not None:
            if word is not None and impl is not None and self.fixed:
                lim = float(word) / float(impl.output_scale)
            elif word is not None:
                lim = float(word)
            else:
                lim = float(self.entry.output_clamp)
        if self.fixed:
            fs = self.entry.output_full_scale
            lim = fs if lim is None else min(lim, fs)
        return lim


def _range(lo: float, hi: float) -> str:
    return f' min="{lo!r}" max="{hi!r}"'


def _attr(text: str) -> str:
    """``text`` escaped for an XML attribute."""
    return escape(text, {'"': "&quot;"})


def variable(
    name: str,
    vr: int,
    causality: str,
    description: str,
    *,
    kind: str = "Real",
    start: str | None = None,
    unit: str | None = None,
    value_range: str = "",
) -> dict[str, Any]:
    """One model variable as the modelDescription templates render it (FMI 2 and 3)."""
    fmi3 = {"Real": "Float64", "Boolean": "Boolean"}[kind]
    independent = causality == "independent"
    return {
        "name": name,
        "vr": vr,
        "index": vr + 1,  # FMI 2 ModelStructure indexes: the variables are in vr order
        "causality": causality,
        "variability": "continuous" if independent else "discrete",
        "initial": "exact" if causality == "output" else None,
        "description": _attr(description),
        "fmi2_type": kind,
        "fmi3_type": fmi3,
        "start": start,
        "unit": unit,
        "range": value_range,
    }


def _variables(ctx: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The FMU's five variables (time, u, enable, init_steady, y) in value-reference order."""
    return [
        variable("time", 0, "independent", "simulation time", unit="s"),
        variable(
            "u", 1, "input", ctx["u_description"], start="0", unit="pu", value_range=ctx["u_range"]
        ),
        variable("enable", 2, "input", ctx["enable_description"], kind="Boolean", start="true"),
        variable(
            "init_steady", 3, "input", ctx["init_steady_description"], kind="Boolean", start="false"
        ),
        variable(
            "y", 4, "output", ctx["y_description"], start="0", unit="pu", value_range=ctx["y_range"]
        ),
    ]


def _context(
    ifc: _Interface, fmi: str, wrapper: str, sources: list[str], guid: str
) -> dict[str, Any]:
    """Every string the templates render (the templates hold no decisions)."""
    e = ifc.entry
    ifs, ofs = e.input_full_scale, e.output_full_scale
    lim = ifc.output_limit()
    bypass_text = (
        "0 (the REC's share of the torque reference is off)"
        if ifc.bypass == "zero"
        else "u itself (the notch is bypassed)"
    )
    fixed_note = (
        f" rounded half to even and saturated to the {ifc.ctype} range"
        if ifc.fixed
        else f" converted to {ifc.ctype}"
    )
    ctx = {
        "core_template": "fmu_core.c.j2",
        "version": __version__,
        "fmi": fmi,
        "wrapper": wrapper,
        "sources": sources,
        "prefix": e.name,
        "header": e.header,
        "source": e.source,
        "variant": ifc.variant,
        "model_identifier": ifc.model_identifier,
        "guid": guid,
        "ctype": ifc.ctype,
        "fixed": ifc.fixed,
        "sample_time": repr(float(e.sample_time)),
        "stop_time": repr(_STOP_TIME),
        "input_full_scale": repr(float(ifs)),
        "output_full_scale": repr(float(ofs)),
        "bypass": ifc.bypass,
        "bypass_text": bypass_text,
        "description": _attr(
            f"recgen {e.role or 'filter'} {e.name}, variant {ifc.variant}: one doStep of "
            f"{e.sample_time!r} s is one sample of the firmware (u[k] set at t_k, y[k] read "
            f"at t_k + T); coefficient CRC-32 0x{e.crc32:08X}"
        ),
        "u_description": (
            f"filter input u[k], pu; full scale +-{ifs!r} pu ({ifc.words_text(ifs)}),{fixed_note}"
        ),
        "y_description": (
            f"filter output y[k], pu, available after the step from t_k; full scale "
            f"+-{ofs!r} pu ({ifc.words_text(ofs)})"
            + ("" if lim is None else f"; limited to +-{lim!r} pu")
            + f"; 0 before the first step; {bypass_text} while enable is false"
        ),
        "enable_description": (
            f"true: the filter runs; false: it is held and y is {bypass_text}; the first "
            "step with enable true restarts it (see init_steady)"
        ),
        "init_steady_description": (
            f"read when the filter (re)starts: true starts it from {e.name}_init_steady(u) "
            f"(bumpless), false from {e.name}_init (zero state)"
        ),
        "u_range": _range(-float(ifs), float(ifs)),
        "y_range": "" if lim is None else _range(-lim, lim),
    }
    ctx["variables"] = _variables(ctx)
    if ifc.fixed:
        word_min, word_max = format_of(ifc.variant).word_range
        ctx.update(
            word_scale=repr(ifc.word_scale()),
            word_min=str(word_min),
            word_max=str(word_max),
        )
    return ctx


def guid_of(model_identifier: str, texts: Iterable[str]) -> str:
    """A GUID that names these sources: the sha256 of the identifier, recgen's version and C."""
    h = hashlib.sha256(f"{model_identifier}|{__version__}".encode())
    for text in texts:
        h.update(b"\0" + text.encode("utf-8"))
    d = h.hexdigest()
    return f"{{{d[:8]}-{d[8:12]}-{d[12:16]}-{d[16:20]}-{d[20:32]}}}"


def filter_fmu(
    record: Manifest, entry: ManifestFilter, files: Mapping[str, str], fmi: str
) -> bytes:
    """The source FMU of one filter of a variant folder.

    Parameters
    ----------
    record : Manifest
        The variant folder's manifest (:func:`recgen.manifest.load_manifest`).
    entry : ManifestFilter
        The filter, one of ``record.filters``.
    files : Mapping of str to str
        The folder's texts by file name: at least the filter's header and source
        and the runtime headers the manifest lists.
    fmi : str
        ``"2"`` (FMI 2.0) or ``"3"`` (FMI 3.0).

    Returns
    -------
    bytes
        The ``.fmu`` (a deterministic zip).
    """
    if fmi not in FMI_VERSIONS:
        raise InputError(f"--fmi {fmi!r} is unknown: use 2 or 3")
    ifc = _Interface(entry, record.variant, record.drive or "")
    wrapper = f"{ifc.model_identifier}_fmi{fmi}.c"
    copied = [entry.header, entry.source, *record.runtime]
    missing = [n for n in copied if n not in files]
    if missing:
        raise InputError(
            f"{record.variant}: {', '.join(missing)} missing from the folder: "
            "regenerate it with 'recgen generate'"
        )
    guid = guid_of(ifc.model_identifier, (files[n] for n in copied))
    ctx = _context(ifc, fmi, wrapper, [wrapper, entry.source], guid)
    return source_fmu(fmi, ctx, {n: files[n] for n in copied})


def source_fmu(fmi: str, ctx: Mapping[str, Any], copied: Mapping[str, str]) -> bytes:
    """A source FMU (zip bytes): ``copied`` into ``sources/``, the wrapper and the XML.

    ``ctx`` is the templates' context: ``wrapper`` (its file name), ``sources``
    (the files to compile), ``core_template`` (the core the wrapper includes),
    ``variables`` (:func:`variable`) and the model's names and step.
    """
    env = environment()
    entries = {f"sources/{n}": text.encode("utf-8") for n, text in copied.items()}
    entries[f"sources/{ctx['wrapper']}"] = (
        env.get_template(f"fmu_fmi{fmi}.c.j2").render(ctx).encode("utf-8")
    )
    entries["modelDescription.xml"] = (
        env.get_template(f"fmu_model_fmi{fmi}.xml.j2").render(ctx).encode("utf-8")
    )
    if fmi == "3":
        entries["sources/buildDescription.xml"] = (
            env.get_template("fmu_build_fmi3.xml.j2").render(ctx).encode("utf-8")
        )
    return zip_bytes(entries)


def folder_fmus(
    record: Manifest, files: Mapping[str, str], fmi_versions: Iterable[str] = FMI_VERSIONS
) -> dict[str, bytes]:
    """The source FMUs of every filter of one variant folder.

    Parameters
    ----------
    record : Manifest
        The variant folder's manifest.
    files : Mapping of str to str
        The folder's texts by file name (see :func:`filter_fmu`).
    fmi_versions : iterable of str, optional
        ``"2"``, ``"3"`` or both (the default).

    Returns
    -------
    dict of str to bytes
        ``{"fmi<N>/<drive>_<filter>_<variant>.fmu": zip bytes}``.
    """
    out = {}
    for fmi in fmi_versions:
        for entry in record.filters:
            name = fmu_name(record.drive or "", entry, record.variant)
            out[f"fmi{fmi}/{name}"] = filter_fmu(record, entry, files, fmi)
    return out


def build_fmus(variant_files: Mapping[str, Mapping[str, str]]) -> dict[str, bytes]:
    """``{"fmu/fmi<N>/<name>.fmu": bytes}`` for ``recgen build``: every variant it emitted.

    ``variant_files`` is ``{variant: {file name: text}}`` as the variant folders are
    written; each folder's ``manifest.json`` text is read back like a folder on disk.
    """
    out = {}
    for variant in sorted(variant_files):
        files = variant_files[variant]
        record = manifest_from_text(files[MANIFEST], f"{variant}/{MANIFEST}")
        for name, data in folder_fmus(record, files).items():
            out[f"{FMU_FOLDER}/{name}"] = data
    return out
