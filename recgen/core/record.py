"""The build record: one drive through every stage, made once, read by every later stage.

:func:`recgen.pipeline.make_build` makes a :class:`Build`; emit, verify, the
sheet, the time simulation and the Cortex-M tables read it. Each filter is
designed, discretised, quantised (word-optimised) and bound-proved exactly
once per run, here, so what the sheet shows, what the vetting sampled and
what the C computes are the same objects, not recomputations that happen to
agree. The manifest (:mod:`recgen.manifest`) is this record's serialisation
per variant folder.

Frozen on purpose: a stage that wants to add something (verify its results)
makes a new record with :meth:`Build.with_verification` (``with_simulation``,
``with_sheet``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from recgen.core.drive import Drive
from recgen.core.errors import DesignError
from recgen.core.filters import ContinuousFilter

if TYPE_CHECKING:
    from recgen.design import Design
    from recgen.design.notch import NotchDesign
    from recgen.design.rec import RecDesign
    from recgen.discrete import DiscreteFilter, SosCascade
    from recgen.fixedpoint.bounds import BoundsReport
    from recgen.fixedpoint.formats import Implementation
    from recgen.stages.reports import SheetReport, SimulationReport, VerifyReport

__all__ = ["FilterRecord", "Build"]


@dataclass(frozen=True, eq=False)
class FilterRecord:
    """One filter (role, C prefix) in every form the pipeline gives it.

    Attributes
    ----------
    prefix, role
        C prefix ``<drive>_<role>`` and ``"rec"`` or ``"notch"``.
    continuous, discrete, cascade
        The continuous design, its bilinear transform
        (:class:`recgen.discrete.DiscreteFilter`) and its L1-scaled sections
        (:class:`recgen.discrete.SosCascade`).
    implementations
        ``{variant: Implementation}`` of every variant that could be
        realised (:func:`recgen.fixedpoint.implement`).
    errors
        ``{variant: sentence}`` of every variant that could not be realised
        (a quantised pole outside the unit circle with margin).
    bounds
        ``{variant: BoundsReport}`` of the fixed-point implementations (the
        static overflow proof, :func:`recgen.fixedpoint.analyse_bounds`).
    warnings
        Sentences for the user, e.g. a ``[precision]`` budget no plan meets
        (the nearest plan is used; :func:`recgen.fixedpoint.dial.choose_plan`).
    """

    prefix: str
    role: str
    continuous: ContinuousFilter
    discrete: DiscreteFilter
    cascade: SosCascade
    implementations: Mapping[str, Implementation] = field(default_factory=dict)
    errors: Mapping[str, str] = field(default_factory=dict)
    bounds: Mapping[str, BoundsReport] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()

    def implementation(self, variant: str) -> Implementation:
        """The Implementation of ``variant``; DesignError with the stored reason if it failed."""
        if variant in self.implementations:
            return self.implementations[variant]
        if variant in self.errors:
            raise DesignError(self.errors[variant])
        raise KeyError(f"{self.prefix}: variant {variant} was not implemented in this build")

    def emission_problem(self, variant: str) -> str | None:
        """Why ``variant`` of this filter cannot be emitted (not realised, no overflow proof)."""
        if variant in self.errors:
            return self.errors[variant]
        rep = self.bounds.get(variant)
        if rep is not None and not rep.overflow_free:
            return (
                f"{self.prefix} [{variant}]: the bound analysis cannot prove freedom from "
                f"overflow at {rep.critical_node} (headroom {rep.min_headroom_bits:.3g} bits): "
                "add damping, move the filter away from DC, or use a float variant (f32, f64)"
            )
        return None


@dataclass(frozen=True, eq=False)
class Build:
    """A drive through every stage of one run.

    Attributes
    ----------
    drive
        The validated drive (:class:`recgen.core.drive.Drive`).
    drive_sha256
        The drive's one identity, :func:`recgen.core.drive.drive_sha256` (its
        per-unit values, never a path): design.json's ``input_sha256``, the
        manifests' and build.json's ``design_sha256`` and the C banner.
    variants
        The variants this run emits, in canonical order.
    filters
        One :class:`FilterRecord` per role, in file order.
    design
        The vetted :class:`recgen.design.Design`
        (:func:`recgen.vetting.vet_what_runs` applied); None for a run that
        designs the filters only (``recgen generate``, ``recgen simulate``).
    rec, notch
        The filter designs (:class:`recgen.design.RecDesign`,
        :class:`recgen.design.NotchDesign`); None for a role not designed.
    verification, simulation, sheet
        The reports the stages after emit add (:mod:`recgen.stages`): the
        verification of the emitted C, the time simulation, the sheet's files.
    """

    drive: Drive
    drive_sha256: str
    variants: tuple[str, ...]
    filters: tuple[FilterRecord, ...]
    design: Design | None = None
    rec: RecDesign | None = None
    notch: NotchDesign | None = None
    verification: VerifyReport | None = None
    simulation: SimulationReport | None = None
    sheet: SheetReport | None = None

    @property
    def warnings(self) -> tuple[str, ...]:
        """Every filter's warnings (see :attr:`FilterRecord.warnings`), in file order."""
        return tuple(w for f in self.filters for w in f.warnings)

    @property
    def design_sha256(self) -> str:
        """Alias of :attr:`drive_sha256` (the manifests' and the C banner's key name)."""
        return self.drive_sha256

    @property
    def rec_derate(self) -> float:
        """The REC design's inner speed-gain derate (1.0 without a REC)."""
        return 1.0 if self.rec is None else float(self.rec.derate_inner)

    def filter(self, role: str) -> FilterRecord:
        """The record of ``role`` (KeyError when that role was not designed)."""
        for f in self.filters:
            if f.role == role:
                return f
        raise KeyError(role)

    def implementation(self, role: str, variant: str) -> Implementation:
        """The Implementation of ``role`` in ``variant`` (:meth:`FilterRecord.implementation`)."""
        return self.filter(role).implementation(variant)

    def with_verification(self, report: VerifyReport) -> Build:
        """This record with the verification report added."""
        return dataclasses.replace(self, verification=report)

    def with_simulation(self, report: SimulationReport) -> Build:
        """This record with the time simulation's report added."""
        return dataclasses.replace(self, simulation=report)

    def with_sheet(self, report: SheetReport) -> Build:
        """This record with the coefficient sheet's files added."""
        return dataclasses.replace(self, sheet=report)
