"""A CMSIS-DSP variant folder: ``<prefix>_cmsis_<kind>.{h,c}`` per filter and ``manifest.json``.

The C declares the kernel's instance, the coefficient array (CMSIS's order
and sign, :mod:`recgen.cmsis.realise`) and the state, and wraps the init and
the kernel; CMSIS-DSP itself is the user's (docs/cmsis.md says which sources
and flags). ``manifest.json`` has recgen's manifest layout with one
``cmsis`` object per filter: ``kernel``, ``num_stages``, ``post_shift``,
``coefficients``, ``input_scale``, ``output_scale`` (the binding contract,
docs/manifest.schema.json) and the proof's figures.
"""

from __future__ import annotations

import hashlib
import json
from typing import TYPE_CHECKING, Any

import numpy as np

from recgen.cmsis.realise import CmsisFilter, realise
from recgen.codegen.emit import c_literal, environment
from recgen.core.errors import DesignError
from recgen.core.formats import format_of
from recgen.core.names import MANIFEST
from recgen.manifest import MANIFEST_SCHEMA_VERSION, zpk_to_json

if TYPE_CHECKING:
    from recgen.core.record import Build, FilterRecord

__all__ = ["cmsis_name", "render_cmsis", "cmsis_entry", "emit_cmsis_variant", "realise_build"]

_ROLE_TEXT = {"rec": "Resonance compensator (REC)", "notch": "Notch filter"}


def cmsis_name(prefix: str, variant: str) -> str:
    """C name (file stem, symbol prefix) of a filter's wrapper: ``<prefix>_cmsis_q31`` etc.

    The variant is in the name, so one firmware can link two CMSIS variants.
    """
    return f"{prefix}_{variant}"


def _word_literal(value: int | float, cf: CmsisFilter) -> str:
    if cf.kernel.bits == 0:
        return c_literal(value, "float")
    return c_literal(value, "int32_t")


def _pu_text(value: float) -> str:
    return repr(float(value))


def render_cmsis(cf: CmsisFilter, recgen_version: str, design_sha256: str) -> dict[str, str]:
    """``{<name>.h, <name>.c}`` of one realised filter."""
    name = cmsis_name(cf.prefix, cf.variant)
    k = cf.kernel
    per = k.stage_words
    words = np.asarray(cf.coefficients, dtype=object).reshape(cf.num_stages, per)
    rows = [", ".join(_word_literal(v, cf) for v in row) + "," for row in words]
    fixed = k.bits > 0
    note = ""
    if fixed and cf.output_shift:
        ofs = _pu_text(cf.output_full_scale)
        note = f" (recgen's output full scale {ofs} pu times 2^{cf.output_shift})"
    ctx = dict(
        name=name,
        NAME=name.upper(),
        guard=f"{name.upper()}_H",
        recgen_version=recgen_version,
        design_sha256=design_sha256,
        role_text=_ROLE_TEXT.get(cf.role, cf.role),
        function=k.function,
        init=k.init,
        instance=k.instance,
        ctype=k.ctype,
        variant=cf.variant,
        own_variant=format_of(cf.variant).counterpart,
        fixed=fixed,
        input_word={32: "word 2^31", 16: "word 2^15", 0: "1.0f"}[k.bits],
        input_scale_text=_pu_text(cf.input_scale),
        output_scale_text=_pu_text(cf.output_scale),
        output_note=note,
        clamp_text=repr(cf.output_clamp) if cf.output_clamp is not None else "",
        sample_time_literal=c_literal(cf.sample_time, "double"),
        num_stages=cf.num_stages,
        post_shift=cf.post_shift,
        input_scale_literal=c_literal(cf.input_scale, "double"),
        output_scale_literal=c_literal(cf.output_scale, "double"),
        output_shift=cf.output_shift,
        layout="b0, 0, b1, b2, a1, a2" if per == 6 else "b0, b1, b2, a1, a2",
        coeff_count=len(cf.coefficients),
        coeff_rows=rows,
        state_count=4 * cf.num_stages,
    )
    env = environment()
    return {
        f"{name}.h": env.get_template("cmsis_filter.h.j2").render(**ctx),
        f"{name}.c": env.get_template("cmsis_filter.c.j2").render(**ctx),
    }


def cmsis_entry(cf: CmsisFilter) -> dict[str, Any]:
    """The manifest's ``cmsis`` object of one filter (docs/manifest.schema.json)."""
    return {
        "kernel": cf.kernel.function,
        "instance": cf.kernel.instance,
        "num_stages": cf.num_stages,
        "post_shift": cf.post_shift,
        "coefficients": list(cf.coefficients),
        "input_scale": cf.input_scale,
        "output_scale": cf.output_scale,
        "output_shift": cf.output_shift,
        "proof": [
            {key: p[key] for key in ("stage", "output_bound", "output_limit", "acc_bound")}
            for p in cf.proof
        ],
        "headroom_bits": cf.headroom_bits,
        "model": "scalar kernels of Cortex-M0 to M7 (no Helium)",
    }


def realise_build(build: Build, variant: str) -> list[tuple[FilterRecord, CmsisFilter]]:
    """``(FilterRecord, CmsisFilter)`` of every filter of ``build`` in ``variant``."""
    return [(fr, realise(fr.cascade, variant, fr.prefix)) for fr in build.filters]


def _filter_entry(fr: FilterRecord, cf: CmsisFilter) -> dict[str, Any]:
    name = cmsis_name(fr.prefix, cf.variant)
    cfl, df = fr.continuous, fr.discrete
    return {
        "name": fr.prefix,
        "role": fr.role,
        "header": f"{name}.h",
        "source": f"{name}.c",
        "sample_time_s": cf.sample_time,
        "input_full_scale_pu": fr.cascade.input_full_scale,
        "output_full_scale_pu": fr.cascade.output_full_scale,
        "output_clamp_pu": cf.output_clamp,
        "continuous": zpk_to_json(cfl.zeros, cfl.poles, cfl.gain),
        "discrete": zpk_to_json(df.zeros, df.poles, df.gain),
        "cmsis": cmsis_entry(cf),
    }


def emit_cmsis_variant(build: Build, variant: str, recgen_version: str) -> dict[str, str]:
    """{file name: text} of one CMSIS variant folder (raises DesignError when unprovable)."""
    files: dict[str, str] = {}
    entries = []
    for fr, cf in realise_build(build, variant):
        files.update(render_cmsis(cf, recgen_version, build.drive_sha256))
        entries.append(_filter_entry(fr, cf))
    if not entries:
        raise DesignError(f"{variant}: the build has no filter to emit")
    manifest = {
        "manifest_schema": MANIFEST_SCHEMA_VERSION,
        "recgen_version": recgen_version,
        "design_sha256": build.drive_sha256,
        "drive": build.drive.name,
        "variant": variant,
        "filters": entries,
        "runtime": [],
        "runtime_sources": [],
        "files": {
            n: hashlib.sha256(t.encode("utf-8")).hexdigest() for n, t in sorted(files.items())
        },
    }
    files[MANIFEST] = json.dumps(manifest, indent=2, sort_keys=True) + "\n"
    return files
