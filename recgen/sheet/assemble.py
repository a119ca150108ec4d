"""Assemble the sheet's files from one build: sheet.html, sheet.md, coefficients.csv/.json.

:class:`SheetInputs` gathers what the stages produced; :func:`sheet_files`
turns it into ``{file name: text}`` for :func:`recgen.io.atomic.write_tree`.
Nothing here decides a design question: pass/fail comes in as ``failures``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import PurePath
from typing import TYPE_CHECKING, Any

import numpy as np

from recgen import __version__
from recgen.core.advice import Failure
from recgen.core.drive import Drive
from recgen.core.filters import ContinuousFilter
from recgen.sheet import context as ctx
from recgen.sheet import figures
from recgen.sheet.coefficients import CoefficientTable, coefficients_csv, coefficients_json
from recgen.sheet.render import fmt, render_sheet
from recgen.sheet.signoff import technician_context
from recgen.sheet.simulation import simulation_context
from recgen.sheet.vendor import vendor_context, vendor_files
from recgen.sheet.whatruns import whatruns_context

if TYPE_CHECKING:
    from recgen.core.record import Build
    from recgen.design import Design
    from recgen.design.curves import RootLoci, TorqueResponses
    from recgen.design.loop_vetting import LoopResult
    from recgen.design.robustness import Robustness
    from recgen.discrete import DiscreteFilter
    from recgen.fixedpoint.formats import Implementation
    from recgen.models.stats import DriveStatistics
    from recgen.simulate.verdict import BuildSimulation
    from recgen.stages.reports import VerifyReport

__all__ = ["FilterBuild", "SheetInputs", "filter_builds", "sheet_files", "sheet_context"]

_TITLES = {"rec": "Resonance compensator (REC)", "notch": "Notch filter"}


@dataclass(frozen=True)
class FilterBuild:
    """One filter of the build: continuous design, implementations, measured response."""

    prefix: str  # C prefix, e.g. lab_15hp_rec
    continuous: ContinuousFilter
    implementations: tuple[Implementation, ...]  # per variant, in build order
    summary: tuple[tuple[str, str], ...] = ()
    #: variant -> (frequencies Hz, complex response) measured from the compiled C
    measured: Mapping[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    #: the build's bilinear transform of ``continuous`` (recgen.discrete.DiscreteFilter)
    discrete: DiscreteFilter | None = None

    @property
    def role(self) -> str:
        return self.continuous.role


@dataclass(frozen=True)
class SheetInputs:
    """Everything the sheet shows, from one build."""

    drive: Drive
    design_sha256: str
    variants: tuple[str, ...]
    statistics: DriveStatistics
    filters: tuple[FilterBuild, ...]
    loops: tuple[LoopResult, ...] = ()
    robustness: Robustness | None = None
    verification: VerifyReport | None = None  # the recgen verify report (why not, if not run)
    failures: tuple[str, ...] = ()
    #: findings that do not fail the build (design warnings), shown under the status
    warnings: tuple[str, ...] = ()
    #: the config's file name (never its folder) and the sha256 of its text
    config_name: str = ""
    config_sha256: str = ""
    #: the design stage's curves (recgen.design.curves): root loci per compensation
    #: and the closed-loop torque responses; the sheet draws them, it computes none
    loci: tuple[RootLoci, ...] = ()
    torque: TorqueResponses | None = None
    #: the recgen.design.Design, for the "what runs" sections (sheet_whatruns.*.j2)
    design: Design | None = None
    #: recgen.simulate.verdict.BuildSimulation: the "Time simulation" section (None: none)
    simulation: BuildSimulation | None = None
    #: recgen.sheet.cmsis rows: the CMSIS-DSP variants' error beside recgen's (empty: none)
    cmsis: tuple[dict[str, str], ...] = ()

    @classmethod
    def of(cls, build: Build, **fields: Any) -> SheetInputs:
        """The sheet of ``build`` (:class:`recgen.core.record.Build`, vetted and verified).

        What the record holds (drive, identity, variants, the design's loops,
        robustness, loci and torque responses, the verification report) is
        taken from it; ``fields`` give the rest (statistics, filters, status).
        """
        design = build.design
        taken: dict[str, Any] = {
            "drive": build.drive,
            "design_sha256": build.drive_sha256,
            "variants": tuple(build.variants),
            "verification": build.verification,
        }
        if design is not None:
            taken.update(
                loops=tuple(design.loops) + tuple(design.vetting),
                robustness=design.robustness,
                loci=design.loci,
                torque=design.torque,
                design=design,
            )
        return cls(**{**taken, **fields})


def fix_texts(failure: str) -> list[str]:
    """A failure's tried fixes (recgen.stages.advise) as sheet lines; [] for a plain sentence."""
    if not isinstance(failure, Failure):
        return []
    figure = failure.figure
    out = []
    for fix in failure.fixes:
        if figure is None or fix.figure_after is None:
            continue
        verdict = "passes" if fix.meets_limit else "improves, not yet enough"
        if fix.side_effects:
            verdict += f", but then {fix.side_effects[0]}"
        out.append(
            f"{fix.sentence()}: {figure.name} {figure.value:.3g} -> {fix.figure_after:.3g} "
            f"({verdict}; tried by recgen on this drive file)"
        )
    tried = failure.tried
    if tried and not out:
        out.append(tried)
    return out


def filter_builds(
    build: Build,
    variants: tuple[str, ...],
    summaries: Mapping[str, tuple[tuple[str, str], ...]] | None = None,
    measured: Mapping[str, Mapping[str, tuple[np.ndarray, np.ndarray]]] | None = None,
) -> tuple[FilterBuild, ...]:
    """One :class:`FilterBuild` per filter of ``build`` (a :class:`recgen.core.record.Build`).

    ``variants``: those emitted (their Implementations are the build's own);
    ``summaries``: role -> design summary rows; ``measured``: prefix ->
    variant -> measured response.
    """
    return tuple(
        FilterBuild(
            fr.prefix,
            fr.continuous,
            tuple(fr.implementations[v] for v in variants if v in fr.implementations),
            (summaries or {}).get(fr.role, ()),
            measured=(measured or {}).get(fr.prefix, {}),
            discrete=fr.discrete,
        )
        for fr in build.filters
    )


def _filter_plots(fb: FilterBuild, drive: Drive) -> list[dict[str, str]]:
    impls = list(fb.implementations)
    w0 = drive.mechanics.resonance
    marks = [("w0", w0)]
    if fb.role == "notch" and fb.continuous.prewarp:
        marks = [("notch", fb.continuous.prewarp)]
    measured = ""
    if fb.measured and impls:
        devs = []
        for v in [i.variant for i in impls if i.variant in fb.measured]:
            db, deg, n = figures.measured_deviation(impls[0], *fb.measured[v])
            devs.append(f"{v} {fmt(db, 2)} dB / {fmt(deg, 2)} deg")
        n_pts = len(next(iter(fb.measured.values()))[0])
        measured = (
            f", and markers: the response measured from the compiled C ({n_pts} sine fits per "
            "variant, as recgen verify runs them). Largest deviation of the measured points "
            "from the discrete design: " + "; ".join(devs) + " (points where the design "
            "gain is at least 1e-3 of its peak)"
        )
    out = [
        {
            "title": f"Bode plot of {fb.prefix}",
            "svg": figures.filter_bode(f"{fb.role}-bode", fb.continuous, impls, fb.measured, marks),
            "caption": (
                "Lines: the continuous view (inverse bilinear) of the discrete design, the "
                "discrete design"
                if fb.continuous.designed_discrete is not None
                else "Lines: continuous design, discrete design (bilinear)"
            )
            + f" and the stored fixed-point coefficients{measured}. Dotted line at "
            f"{marks[0][0]} = {marks[0][1] / 6.283185307179586:.4g} Hz.",
        }
    ]
    if impls:
        out.append(
            {
                "title": f"z-plane of {fb.prefix}",
                "svg": figures.filter_zplane(f"{fb.role}-zplane", impls),
                "caption": "Poles (x) and zeros (o) as designed, and as the stored integer "
                "coefficients put them (+, small o); right: zoom on the poles.",
            }
        )
    return out


def _system_plots(inputs: SheetInputs) -> list[dict[str, str]]:
    w0 = inputs.drive.mechanics.resonance
    out = []
    if inputs.torque is not None:
        out.append(
            {
                "title": "Closed loop: torque reference -> shaft torque",
                "svg": figures.torque_response_plot("cl-torque", inputs.torque),
                "caption": "What drive torque ripple sees at the shaft, every loop closed, "
                "exact delay. A notch in the speed loop leaves this peak in place; the REC "
                "damps it.",
            }
        )
    for loci in inputs.loci:
        comp = loci.compensation
        out.append(
            {
                "title": f"Successive root loci, {comp if comp != 'none' else 'no compensation'}",
                "svg": figures.root_loci_plot(f"loci-{comp}", loci, w0),
                "caption": "Closing the loops one after the other, each gain raised from 0 to "
                "its design value (Pade model, as the thesis' loci): x open-loop poles, squares "
                "the closed-loop poles at the design gain, dotted lines damping 0.1 / 0.2 / 0.3. "
                "Panels 2 and 3 zoom on the resonance.",
            }
        )
    if inputs.robustness is not None:
        out.append(
            {
                "title": "Robustness sweeps",
                "svg": figures.robustness_plot("robustness", inputs.robustness),
                "caption": "Least damping of the resonant pairs with the REC fixed and one plant "
                "parameter changed; dashed: the acceptable floor.",
            }
        )
    return out


def sheet_context(inputs: SheetInputs) -> tuple[dict[str, Any], list[CoefficientTable]]:
    """The template context of :mod:`recgen.sheet.render` and the coefficient tables."""
    drive = inputs.drive
    filters_ctx = []
    tables: list[CoefficientTable] = []
    m4f: dict[str, dict[str, Mapping[str, Any]]] = {}  # prefix -> variant -> its --core run
    for e in (inputs.verification.cortex_m if inputs.verification else None) or ():
        if e["core"] == "cortex-m4f":
            m4f.setdefault(e["filter"], {})[e["variant"]] = e
    for fb in inputs.filters:
        c, t = ctx.filter_context(
            fb.continuous,
            fb.implementations,
            fb.prefix,
            _TITLES.get(fb.role, fb.role),
            summary=fb.summary,
            plots=_filter_plots(fb, drive),
            m4f=m4f.get(fb.prefix),
        )
        filters_ctx.append(c)
        tables.extend(t)
    status = "FAIL" if inputs.failures else "PASS"
    context: dict[str, Any] = {
        "title": f"Coefficient sheet: {drive.name}",
        "drive": {
            "name": drive.name,
            "config_name": inputs.config_name
            or (PurePath(drive.config_path).name if drive.config_path else "(no file)"),
            "config_sha256": inputs.config_sha256 or "-",
            "recgen_version": __version__,
            "design_sha256": inputs.design_sha256,
            "status": status,
            "failures": list(inputs.failures),
            "failure_fixes": [fix_texts(f) for f in inputs.failures],
            "warnings": list(inputs.warnings),
            "variants": list(inputs.variants),
        },
        "glance": [
            {
                "filter": t.filter,
                "variant": t.variant,
                "crc32": f"0x{t.crc32:08X}",
                "sample_time": f"{t.sample_time * 1e3:g} ms",
                "dc_gain": fmt(t.dc_gain, 6),
            }
            for t in tables
        ],
        "inputs": ctx.inputs_rows(drive),
        "statistics": ctx.statistics_rows(inputs.statistics),
        "delay_budget": ctx.delay_budget_context(
            None if inputs.design is None else inputs.design.delay_budget
        ),
        "campbell": ctx.campbell_context(
            drive, [lp for lp in inputs.loops if lp.plant == "two-inertia"]
        ),
        "filters": filters_ctx,
        "loops": ctx.loop_rows(inputs.loops),
        "plots": _system_plots(inputs),
        "what_runs": whatruns_context(inputs.design),
        "verification": ctx.verification_context(inputs.verification),
        "simulation": simulation_context(inputs.simulation),
    }
    context["cmsis"] = list(inputs.cmsis)  # CMSIS-DSP variants beside recgen's (sheet_cmsis.*)
    context["vendor"] = vendor_context(inputs.filters)  # drive parameter sets (recgen.vendor)
    context["technician"] = technician_context(context)  # summary page and sign-off block
    return context, tables


def sheet_files(inputs: SheetInputs) -> dict[str, str]:
    """``sheet.html``, ``sheet.md``, ``coefficients.csv`` and ``coefficients.json``."""
    context, tables = sheet_context(inputs)
    files = render_sheet(context)
    files["coefficients.csv"] = coefficients_csv(tables)
    files["coefficients.json"] = coefficients_json(
        tables,
        drive=inputs.drive.name,
        recgen_version=__version__,
        design_sha256=inputs.design_sha256,
    )
    files.update(vendor_files(inputs.filters))  # vendor_<family>.csv
    return files
