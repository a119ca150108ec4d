"""The shared stages from a drive file to emitted C, one function per arrow.

::

    load_drive(config) -> Drive
      -> design(drive)            -> {role: ContinuousFilter}   (REC, notch)
      -> discretise(cf)           -> DiscreteFilter, SosCascade  (bilinear, L1 sections)
      -> implement(cascade, v)    -> Implementation              (number format v)
      -> emit_variant(...)        -> {file name: text}           (C, runtime, manifest.json)

``recgen generate`` writes :func:`generate_files` through
:func:`recgen.atomic.write_tree`; ``recgen build`` reuses the same stages.
Everything is computed before anything is written, so a design or
quantisation failure (:class:`~recgen.errors.DesignError`, exit 1) leaves no
output. The manifest carries what ``recgen verify`` needs to rebuild both
references without the config: the Implementation dict (integer model) and
the discrete zpk (float64 design).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

from recgen import __version__
from recgen.drive import Drive, drive_sha256
from recgen.errors import DesignError, InputError
from recgen.filters import ContinuousFilter
from recgen.names import ROLES, VARIANTS

__all__ = [
    "VARIANTS",
    "ROLES",
    "FilterStages",
    "Stages",
    "parse_variants",
    "design_sha256",
    "design",
    "discretise",
    "run_stages",
    "emit_variant",
    "generate_files",
    "default_output_dir",
]

#: Section scaling norm (L1: proves that no section can overflow).
NORM = "l1"


def parse_variants(values: list[str] | None) -> tuple[str, ...]:
    """``--variant`` values (repeatable, ``all``, comma lists) -> variants in canonical order."""
    if not values:
        raise InputError("--variant is required: give f64, f32, q31, q15 or all (repeatable)")
    chosen: set[str] = set()
    for value in values:
        for v in value.split(","):
            v = v.strip().lower()
            if v == "all":
                chosen.update(VARIANTS)
            elif v in VARIANTS:
                chosen.add(v)
            else:
                raise InputError(
                    f"--variant {v!r} is unknown: use one of {', '.join(VARIANTS)} or all"
                )
    return tuple(v for v in VARIANTS if v in chosen)


def design_sha256(drive: Drive) -> str:
    """The drive's identity, :func:`recgen.drive.drive_sha256` (values only, never a path)."""
    return drive_sha256(drive)


def design(drive: Drive) -> dict[str, ContinuousFilter]:
    """Continuous REC and notch of ``drive`` (recgen.design), keyed by role."""
    from recgen.design.notch import design_notch
    from recgen.design.rec import design_rec

    return {"rec": design_rec(drive).filter, "notch": design_notch(drive).filter}


def discretise(cf: ContinuousFilter):
    """Bilinear transform and L1-scaled second-order sections of one filter."""
    from recgen.discrete import discretize, to_sos

    df = discretize(cf)
    return df, to_sos(df, NORM)


@dataclass(frozen=True)
class FilterStages:
    """One filter through every stage: the variant-independent part."""

    prefix: str
    role: str
    continuous: ContinuousFilter
    discrete: object  # recgen.discrete.DiscreteFilter
    cascade: object  # recgen.discrete.SosCascade


@dataclass(frozen=True)
class Stages:
    """A drive's filters, designed and discretised, with the build's name."""

    drive: Drive
    design_sha256: str
    filters: tuple[FilterStages, ...]


def run_stages(drive: Drive) -> Stages:
    """Design and discretise every filter of ``drive`` (raises DesignError on failure)."""
    filters = design(drive)
    out = []
    for role in ROLES:
        cf = filters[role]
        df, cascade = discretise(cf)
        out.append(FilterStages(f"{drive.name}_{role}", role, cf, df, cascade))
    return Stages(drive, design_sha256(drive), tuple(out))


def _zpk_json(zeros, poles, gain) -> dict:
    from recgen.verify.reference import zpk_to_json

    return zpk_to_json(zeros, poles, gain)


def _discretisation_json(cf: ContinuousFilter, df, w_max: float) -> dict:
    """CT vs DT magnitude and phase gap up to ``w_max`` (twice the drive's resonance)."""
    from recgen.discrete import ct_dt_difference

    d = ct_dt_difference(cf, df, w_max)
    return {
        "w_max_rad_s": d.w_max,
        "max_db": d.max_db,
        "w_at_max_db_rad_s": d.w_at_max_db,
        "max_deg": d.max_deg,
        "w_at_max_deg_rad_s": d.w_at_max_deg,
    }


def _quantisation_json(impl, df) -> dict:
    """Designed vs quantised poles and zeros (radius, damping, frequency) of one variant."""
    from recgen.fixedpoint import quantisation_report

    rep = quantisation_report(impl, df)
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


def emit_variant(stages: Stages, variant: str, *, test_vectors: bool = False) -> dict[str, str]:
    """{file name: text} of one variant folder: C files, runtime, manifest.json.

    Fixed-point variants must pass the static overflow proof; a quantised
    pole outside the unit circle (with margin) raises DesignError from
    :func:`recgen.fixedpoint.implement`.
    """
    from recgen.codegen import render_filter, runtime_files
    from recgen.fixedpoint import analyse_bounds, implement
    from recgen.fixedpoint.dial import apply_budget

    files: dict[str, str] = {}
    entries = []
    impls = []
    for fs in stages.filters:
        impl = apply_budget(implement(fs.cascade, variant), stages.drive, fs.role)  # [precision]
        if impl.is_fixed:
            rep = analyse_bounds(impl)
            if not rep.overflow_free:
                raise DesignError(
                    f"{fs.prefix} [{variant}]: the bound analysis cannot prove freedom from "
                    f"overflow at {rep.critical_node} (headroom {rep.min_headroom_bits:.3g} bits): "
                    "add damping, move the filter away from DC, or use a float variant (f32, f64)"
                )
        rendered = render_filter(
            impl, fs.prefix, recgen_version=__version__, design_sha256=stages.design_sha256
        )
        files.update(rendered)
        impls.append((fs, impl))
        df = fs.discrete
        cf = fs.continuous
        entries.append(
            {
                "name": fs.prefix,
                "role": fs.role,
                "header": f"{fs.prefix}.h",
                "source": f"{fs.prefix}.c",
                "crc32": impl.crc32,
                "sample_time_s": impl.sample_time,
                "input_full_scale_pu": impl.input_full_scale,
                "output_full_scale_pu": impl.output_full_scale,
                "output_clamp_pu": impl.output_clamp,
                "structure": impl.structure,
                "sections": len(impl.sections),
                "norm": impl.norm,
                "prewarp_rad_s": df.prewarp,
                "continuous": _zpk_json(cf.zeros, cf.poles, cf.gain),
                "discrete": _zpk_json(df.zeros, df.poles, df.gain),
                "implementation": impl.to_dict(),
                "discretisation": _discretisation_json(
                    cf, df, 2.0 * stages.drive.mechanics.resonance
                ),
                "quantisation": _quantisation_json(impl, df),
            }
        )
    runtime = runtime_files()
    files.update(runtime)
    if test_vectors:
        files.update(_test_vectors(stages, variant, impls))
    manifest = {
        "recgen_version": __version__,
        "design_sha256": stages.design_sha256,
        "drive": stages.drive.name,
        "variant": variant,
        "filters": entries,
        "runtime": sorted(runtime),
        "runtime_sources": [],
        "files": {
            name: hashlib.sha256(text.encode("utf-8")).hexdigest()
            for name, text in sorted(files.items())
        },
    }
    files["manifest.json"] = json.dumps(manifest, indent=2, sort_keys=True) + "\n"
    return files


def _test_vectors(stages: Stages, variant: str, impls) -> dict[str, str]:
    """``test_vectors.c``: golden vectors of every filter (recgen.codegen.test_vectors)."""
    from recgen.codegen.test_vectors import (
        PROGRAM_NAME,
        golden_for_implementation,
        render_test_program,
    )

    goldens = [golden_for_implementation(impl, fs.prefix) for fs, impl in impls]
    text = render_test_program(variant, goldens, design_sha256=stages.design_sha256)
    return {PROGRAM_NAME: text}


def default_output_dir(drive: Drive) -> Path:
    """``out/<drive>/`` relative to the current directory."""
    return Path("out") / drive.name


def generate_files(
    drive: Drive, variants: tuple[str, ...], *, test_vectors: bool = False
) -> dict[str, str]:
    """Every file of a generate run: flat for one variant, ``<variant>/...`` for several."""
    stages = run_stages(drive)
    if len(variants) == 1:
        return emit_variant(stages, variants[0], test_vectors=test_vectors)
    out = {}
    for v in variants:
        for name, text in emit_variant(stages, v, test_vectors=test_vectors).items():
            out[f"{v}/{name}"] = text
    return out
