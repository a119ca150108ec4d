"""Continuous against discrete REC design, side by side (``recgen design --compare``).

:func:`compare_designs` takes a vetted :class:`recgen.core.record.Build` and
designs the REC the other way too (``[rec] design`` flipped), implements it
in every variant and samples its REC loops exactly as
:mod:`recgen.vetting` samples the build's own; the configured design's
entry comes from the build itself, so nothing is designed twice. The result
is design.json's ``compare`` key (JSON-ready, complex as ``[re, im]``):

* ``configured``: the drive's ``[rec] design``; ``damping_floor``;
* ``designs.<continuous|discrete>``: ``error`` (why that design could not be
  made, else None), the filter's ``order``, ``lqr_weight``, ``ltr_q``,
  ``poles_rad_s`` / ``zeros_rad_s`` (the continuous filter, or a discrete
  design's continuous view), ``poles_z`` / ``zeros_z`` / ``gain_z`` (what
  runs), ``gain_at_resonance_db`` / ``phase_at_resonance_deg`` (of what runs,
  ``H(e^{j w0 T})``), ``loops`` (every REC loop: rates, the continuous
  vetting's verdict and, per variant, the sampled loop's ``stable``,
  ``min_resonant_damping``, ``gain_margin_db``, ``phase_margin_deg``),
  ``least_sampled_damping`` (over the configured rates and every variant) and
  ``meets_floor``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from recgen.core.errors import DesignError
from recgen.core.names import VARIANTS
from recgen.design.loop_vetting import vet_drive
from recgen.design.rec_discrete import design_rec_as_configured
from recgen.pipeline import filter_record
from recgen.vetting import vet_sampled

if TYPE_CHECKING:
    from recgen.core.drive import Drive
    from recgen.core.filters import ContinuousFilter
    from recgen.core.record import Build, FilterRecord
    from recgen.design.loop_vetting import LoopResult
    from recgen.design.rec import RecDesign
    from recgen.design.sampled import SampledLoop
    from recgen.vetting import SampledSet

__all__ = ["compare_designs", "DESIGN_KINDS"]

DESIGN_KINDS = ("continuous", "discrete")


def _c(values: Iterable[complex]) -> list[list[float]]:
    return [[float(complex(v).real), float(complex(v).imag)] for v in values]


def _sampled_dict(r: SampledLoop) -> dict[str, Any]:
    return {
        "stable": bool(r.stable),
        "min_resonant_damping": r.min_resonant_damping,
        "gain_margin_db": r.gain_margin_db,
        "phase_margin_deg": r.phase_margin_deg,
    }


def _entry(
    drive: Drive,
    rec: RecDesign,
    fr: FilterRecord,
    loops: Sequence[LoopResult],
    sampled: Sequence[SampledSet],
) -> dict[str, Any]:
    """One design's column: the filter, its gain at the resonance, its sampled REC loops."""
    w0 = drive.mechanics.resonance
    df = fr.discrete
    h = complex(df.frequency_response(np.array([w0]))[0])
    rows: list[dict[str, Any]] = []
    least: float | None = None
    for loop, s in zip(loops, sampled, strict=True):
        if loop.compensation != "rec":
            continue
        per = {v: _sampled_dict(r) for v, r in s.variants.items()}
        if loop.configured:
            for r in s.variants.values():
                z = r.min_resonant_damping if r.stable else -math.inf
                if z is not None:
                    least = z if least is None else min(least, z)
        rows.append(
            {
                "inner_rad_s": loop.inner_rad_s,
                "outer_rad_s": loop.outer_rad_s,
                "configured": loop.configured,
                "continuous": {
                    "stable": bool(loop.stable and loop.stable_exact_delay),
                    "min_resonant_damping": loop.min_resonant_damping,
                },
                "sampled": per,
                "errors": dict(s.errors),
            }
        )
    floor = drive.rec.damping_floor
    return {
        "error": None,
        "order": rec.order,
        "lqr_weight": rec.lqr_weight,
        "ltr_q": rec.ltr_q,
        "achieved_damping": rec.achieved_damping,
        "poles_rad_s": _c(rec.filter.poles),
        "zeros_rad_s": _c(rec.filter.zeros),
        "gain": rec.filter.gain,
        "poles_z": _c(df.poles),
        "zeros_z": _c(df.zeros),
        "gain_z": df.gain,
        "gain_at_resonance_db": 20.0 * math.log10(abs(h)) if abs(h) > 0.0 else None,
        "phase_at_resonance_deg": math.degrees(math.atan2(h.imag, h.real)),
        "loops": rows,
        "least_sampled_damping": None if least is None or not math.isfinite(least) else least,
        "unstable_sampled": least is not None and not math.isfinite(least),
        "meets_floor": least is not None and math.isfinite(least) and least >= floor,
    }


def _other(drive: Drive, kind: str, notch: ContinuousFilter) -> dict[str, Any]:
    """Design, implement and sample the REC of ``drive`` with ``[rec] design = kind``."""
    alt = dataclasses.replace(drive, rec=dataclasses.replace(drive.rec, design=kind))
    try:
        rec = design_rec_as_configured(alt)
        fr = filter_record(alt, "rec", rec.filter, VARIANTS)
    except DesignError as exc:
        return {"error": str(exc)}
    loops = tuple(
        r for r in vet_drive(alt, rec.filter, rec.derate_inner, None) if r.compensation == "rec"
    )
    impls = {("rec", v): fr.implementations.get(v, fr.errors.get(v)) for v in VARIANTS}
    sampled = vet_sampled(alt, loops, rec.filter, notch, implementations=impls)
    return _entry(alt, rec, fr, loops, sampled)


def compare_designs(build: Build) -> dict[str, Any]:
    """design.json's ``compare``: both REC designs of ``build``'s drive, vetted the same way."""
    design = build.design
    if design is None:
        raise ValueError("compare_designs takes a vetted build (make_build with vet=True)")
    drive = build.drive
    configured = getattr(drive.rec, "design", "continuous")
    (fr,) = [f for f in build.filters if f.role == "rec"]
    designs: dict[str, dict[str, Any]] = {}
    for kind in DESIGN_KINDS:
        if kind == configured:
            designs[kind] = _entry(drive, design.rec, fr, design.loops, design.sampled)
        else:
            designs[kind] = _other(drive, kind, design.notch.filter)
    return {
        "configured": configured,
        "damping_floor": drive.rec.damping_floor,
        "criterion": (
            "least resonant damping of the sampled REC loops at the configured speed-loop "
            "rates, over every variant (an unstable loop counts as missing the floor)"
        ),
        "designs": designs,
    }
