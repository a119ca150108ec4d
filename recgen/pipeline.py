"""The shared stages from a drive file to emitted C: :func:`make_build` makes one Build.

::

    load_drive(config) -> Drive
      -> make_build(drive, variants)  -> recgen.core.record.Build, made once per run:
           design (vetted with recgen.design + recgen.vetting, or the filters only)
           -> discretise(cf)          -> DiscreteFilter, SosCascade  (bilinear, L1 sections)
           -> implement(cascade, v)   -> Implementation + overflow proof (number format v)
      -> emit_variant(build, v)       -> {file name: text}           (C, runtime, manifest.json)

``recgen generate`` writes :func:`emit_files` through
:func:`recgen.io.atomic.write_tree`; ``recgen build``, the time simulation, the
sheet and the Cortex-M tables read the same Build, so nothing is designed,
quantised or word-optimised twice in one run. Everything is computed before
anything is written, so a design or quantisation failure
(:class:`~recgen.core.errors.DesignError`, exit 1) leaves no output. The manifest
(:mod:`recgen.manifest`) carries what ``recgen verify`` needs to rebuild both
references without the config: the Implementation dict (integer model) and
the discrete zpk (float64 design).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

from recgen import __version__
from recgen.cmsis import emit_cmsis_variant
from recgen.codegen import render_filter, runtime_files
from recgen.codegen.test_vectors import PROGRAM_NAME, golden_for_implementation, render_test_program
from recgen.core.drive import Drive, drive_sha256
from recgen.core.errors import DesignError, InputError
from recgen.core.filters import ContinuousFilter
from recgen.core.names import CMSIS_VARIANTS, MANIFEST, ROLES, VARIANTS
from recgen.core.record import Build, FilterRecord
from recgen.design import design_drive
from recgen.design.notch import design_notch
from recgen.design.rec_discrete import design_rec_as_configured
from recgen.discrete import ct_dt_difference, discretize, to_sos
from recgen.fixedpoint import analyse_bounds, implement, quantisation_report
from recgen.fixedpoint.dial import apply_budget
from recgen.fixedpoint.formats import is_folded
from recgen.manifest import FilterFacts, manifest_text
from recgen.vetting import vet_what_runs

if TYPE_CHECKING:
    from recgen.design import Design
    from recgen.design.notch import NotchDesign
    from recgen.design.rec import RecDesign
    from recgen.discrete import DiscreteFilter, SosCascade
    from recgen.fixedpoint.bounds import BoundsReport
    from recgen.fixedpoint.dial import Choice
    from recgen.fixedpoint.formats import Implementation

__all__ = [
    "parse_variants",
    "require_own_variant",
    "design_sha256",
    "discretise",
    "filter_record",
    "make_build",
    "emit_variant",
    "emit_files",
    "generate_files",
    "default_output_dir",
]

#: Section scaling norm (L1: proves that no section can overflow).
NORM = "l1"


def parse_variants(values: list[str] | None, *, cmsis: bool = False) -> tuple[str, ...]:
    """``--variant`` values (repeatable, ``all``, comma lists) -> variants in canonical order.

    Parameters
    ----------
    values : list of str or None
        The ``--variant`` arguments as given.
    cmsis : bool, optional
        Also accept the CMSIS-DSP variants (``cmsis_q31``, ``cmsis_q15``,
        ``cmsis_f32``, or ``cmsis`` for the three; ``recgen generate`` and
        ``recgen build``); ``all`` never includes them.

    Returns
    -------
    tuple of str
        The chosen variants in the order of :data:`recgen.core.names.VARIANTS`.

    Raises
    ------
    InputError
        No value, or a value that is not a variant nor ``all``.
    """
    if not values:
        raise InputError("--variant is required: give f64, f32, q31, q15 or all (repeatable)")
    known = VARIANTS + CMSIS_VARIANTS if cmsis else VARIANTS
    chosen: set[str] = set()
    for value in values:
        for v in value.split(","):
            v = v.strip().lower()
            if v == "all":
                chosen.update(VARIANTS)
            elif cmsis and v == "cmsis":
                chosen.update(CMSIS_VARIANTS)
            elif v in known:
                chosen.add(v)
            else:
                extra = ", cmsis_q31, cmsis_q15, cmsis_f32, cmsis" if cmsis else ""
                raise InputError(
                    f"--variant {v!r} is unknown: use one of {', '.join(VARIANTS)}{extra} or all"
                )
    return tuple(v for v in known if v in chosen)


def require_own_variant(variants: tuple[str, ...]) -> tuple[str, ...]:
    """``variants`` when one of recgen's own is among them (``recgen build``, a fleet).

    The CMSIS-DSP variants ride along: a build verifies recgen's kernels and
    shows the CMSIS errors beside them.

    Parameters
    ----------
    variants : tuple of str
        From :func:`parse_variants`.

    Returns
    -------
    tuple of str
        The same variants.

    Raises
    ------
    InputError
        Only CMSIS variants were given.
    """
    if not any(v in VARIANTS for v in variants):
        raise InputError(
            f"--variant {','.join(variants)}: recgen build verifies recgen's own kernels and "
            "shows the CMSIS-DSP variants beside them: add q31, q15, f32, f64 or all "
            "(recgen generate --variant cmsis_q31 writes a CMSIS folder alone)"
        )
    return variants


def design_sha256(drive: Drive) -> str:
    """The drive's identity, :func:`recgen.core.drive.drive_sha256` (values only, never a path).

    Parameters
    ----------
    drive : Drive
        The validated drive.

    Returns
    -------
    str
        Hex sha256 of the drive's values, the same wherever the file lies.
    """
    return drive_sha256(drive)


def discretise(cf: ContinuousFilter) -> tuple[DiscreteFilter, SosCascade]:
    """Bilinear transform (or a discrete design's own roots) and L1-scaled sections of one filter.

    A filter designed in discrete time (``[rec] design = "discrete"``,
    ``cf.designed_discrete``) is not transformed: :func:`recgen.discrete.discretize`
    returns its z-plane roots, and the sections, C, manifest and verification
    follow unchanged.

    Parameters
    ----------
    cf : ContinuousFilter
        A designed filter with its sample time.

    Returns
    -------
    DiscreteFilter
        The bilinear transform (:func:`recgen.discrete.discretize`).
    SosCascade
        Its sections, scaled in the L1 norm (:func:`recgen.discrete.to_sos`).
    """
    df = discretize(cf)
    return df, to_sos(df, NORM)


def filter_record(
    drive: Drive, role: str, cf: ContinuousFilter, implement_variants: Iterable[str]
) -> FilterRecord:
    """Discretise, implement every variant and prove the fixed-point bounds of one filter."""
    prefix = f"{drive.name}_{role}"
    df, cascade = discretise(cf)
    impls: dict[str, Implementation] = {}
    errors: dict[str, str] = {}
    bounds: dict[str, BoundsReport] = {}
    warnings: list[str] = []
    for v in implement_variants:
        try:
            impl = implement(cascade, v)
        except DesignError as exc:
            errors[v] = str(exc)
            continue
        impl, choice = apply_budget(impl, drive.precision_budget(role))  # [precision]
        if choice is not None and not choice.met:
            warnings.append(_unmet_budget(prefix, role, v, choice))
        impls[v] = impl
        if impl.is_fixed:
            bounds[v] = analyse_bounds(impl)
            if choice is not None and _overload_in_recursion(impl, bounds[v]):
                warnings.append(_fold_overload(prefix, v))
    return FilterRecord(prefix, role, cf, df, cascade, impls, errors, bounds, tuple(warnings))


def _overload_in_recursion(impl: Implementation, bounds: BoundsReport) -> bool:
    """A budget chose the cost-first plan in q31, whose last section saturates in its state."""
    return is_folded(impl) and impl.variant == "q31" and bounds.output_saturation_possible


def _fold_overload(prefix: str, variant: str) -> str:
    """The sentence for a budget that put the saturation inside the recursion."""
    return (
        f"{prefix} [{variant}]: the [precision] budget chose the cost-first plan fold: on an "
        "input that overloads the output, its last section saturates inside its recursion, so "
        "the output is not the clamped design's until it recovers (docs/arithmetic.md, 'The "
        "cost-first plan'); a tighter error budget or a larger cost budget keeps a plan that "
        "clamps outside the filter"
    )


def _unmet_budget(prefix: str, role: str, variant: str, choice: Choice) -> str:
    """The sentence for a ``[precision]`` budget no plan of ``variant`` meets."""
    b = choice.budget
    if b.error_lsb is not None:
        asked = f"{role}_error_lsb = {b.error_lsb:g}"
    else:
        asked = f"{role}_cost = {b.cost:g}"
    return (
        f"{prefix} [{variant}]: no precision plan meets [precision] {asked}; the nearest, "
        f"{' + '.join(choice.plan)}, is used (predicted {choice.predicted_rms_lsb:.3g} LSB RMS, "
        f"about {choice.estimated_instructions:.0f} Cortex-M4F instructions per sample): "
        "relax the budget or choose another variant"
    )


def _designed(
    drive: Drive, vet: bool, design: Design | None, roles: tuple[str, ...]
) -> tuple[Design | None, RecDesign | None, NotchDesign | None]:
    """``(design, rec, notch)``: the whole design stage, or (not vetting) the filters only."""
    rec: RecDesign | None = None
    notch: NotchDesign | None = None
    if vet or design is not None:
        if design is None:
            # the chart's draws are checked below, sampled with the stored sections
            design = design_drive(drive, chart_stability="sampled" if vet else "continuous")
        rec, notch = design.rec, design.notch
    else:
        rec = design_rec_as_configured(drive) if "rec" in roles else None
        notch = design_notch(drive) if "notch" in roles else None
    return design, rec, notch


def _vetted(
    design: Design, filters: tuple[FilterRecord, ...], implement_variants: tuple[str, ...]
) -> Design:
    """The design with what runs vetted: every loop sampled with each variant as stored."""
    implemented = {
        (f.role, v): f.implementations.get(v, f.errors.get(v))
        for f in filters
        for v in implement_variants
    }
    return vet_what_runs(design, implemented)


def make_build(
    drive: Drive,
    variants: tuple[str, ...] = VARIANTS,
    *,
    vet: bool = True,
    design: Design | None = None,
    roles: tuple[str, ...] = ROLES,
) -> Build:
    """The drive through every stage, once: the :class:`recgen.core.record.Build` of this run.

    Parameters
    ----------
    drive : Drive
        The validated drive.
    variants : tuple of str, optional
        The variants the run emits (canonical order).
    vet : bool, optional
        True (``recgen build``): the whole design stage
        (:func:`recgen.design.design_drive`, or ``design`` when given) and the
        vetting of what runs (:func:`recgen.vetting.vet_what_runs`), which
        samples every loop with each variant's stored coefficients, so all
        four variants are implemented. False (``recgen generate``,
        ``recgen simulate``): the filters only (:func:`design_rec_as_configured`,
        :func:`design_notch`, which refuse a filter they cannot design), and
        only ``variants`` implemented.
    design : Design, optional
        An already made :class:`recgen.design.Design` (e.g. with
        ``recgen design``'s control-chart options); made here when None.
    roles : tuple of str, optional
        The filters to design (a notch-only simulation skips the REC).

    Returns
    -------
    Build
        The frozen record every later stage takes.

    Raises
    ------
    DesignError
        A filter that cannot be designed. A variant that cannot be realised
        or proved free of overflow is not an error here: it is recorded
        (``FilterRecord.errors``, ``bounds``) and refused when emitted.
    """
    design, rec, notch = _designed(drive, vet, design, roles)
    designed: dict[str, RecDesign | NotchDesign | None] = {"rec": rec, "notch": notch}
    implement_variants = VARIANTS if vet else tuple(v for v in variants if v in VARIANTS)
    filters = tuple(
        filter_record(drive, role, made.filter, implement_variants)
        for role in ROLES
        if role in roles and (made := designed[role]) is not None
    )
    if vet and design is not None:  # vetting always has a design (_designed makes one)
        design = _vetted(design, filters, implement_variants)
    return Build(
        drive=drive,
        drive_sha256=drive_sha256(drive),
        variants=tuple(variants),
        filters=filters,
        design=design,
        rec=rec,
        notch=notch,
    )


def emit_variant(build: Build, variant: str, *, test_vectors: bool = False) -> dict[str, str]:
    """{file name: text} of one variant folder: C files, runtime, manifest.json.

    Parameters
    ----------
    build : Build
        The record from :func:`make_build`.
    variant : str
        One of ``build.variants``.
    test_vectors : bool, optional
        Also write ``test_vectors.c`` (golden vectors for CTest).

    Returns
    -------
    dict of str to str
        File name -> text.

    Raises
    ------
    DesignError
        A filter's ``variant`` could not be realised (a quantised pole outside
        the unit circle with margin) or a fixed-point one has no overflow proof
        (:meth:`recgen.core.record.FilterRecord.emission_problem`).
    """
    files: dict[str, str] = {}
    impls = []
    for fr in build.filters:
        problem = fr.emission_problem(variant)
        if problem is not None:
            raise DesignError(problem)
        impl = fr.implementations[variant]
        files.update(
            render_filter(
                impl, fr.prefix, recgen_version=__version__, design_sha256=build.drive_sha256
            )
        )
        impls.append((fr, impl))
    runtime = runtime_files()
    files.update(runtime)
    if test_vectors:
        files.update(_test_vectors(build, variant, impls))
    w_max = 2.0 * build.drive.mechanics.resonance  # the CT-vs-DT gap, up to twice w0
    files[MANIFEST] = manifest_text(
        drive=build.drive.name,
        design_sha256=build.drive_sha256,
        variant=variant,
        filters=[_manifest_facts(fr, impl, w_max) for fr, impl in impls],
        files=files,
        runtime=runtime,
    )
    return files


def _manifest_facts(fr: FilterRecord, impl: Implementation, w_max: float) -> FilterFacts:
    """What the manifest records of ``fr`` in ``impl``'s variant: the two gaps, computed here."""
    return FilterFacts(
        prefix=fr.prefix,
        continuous=fr.continuous,
        discrete=fr.discrete,
        implementation=impl,
        discretisation=ct_dt_difference(fr.continuous, fr.discrete, w_max),
        quantisation=quantisation_report(impl, fr.discrete),
    )


def _test_vectors(
    build: Build, variant: str, impls: Iterable[tuple[FilterRecord, Implementation]]
) -> dict[str, str]:
    """``test_vectors.c``: golden vectors of every filter (recgen.codegen.test_vectors)."""
    goldens = [golden_for_implementation(impl, fs.prefix) for fs, impl in impls]
    text = render_test_program(variant, goldens, design_sha256=build.drive_sha256)
    return {PROGRAM_NAME: text}


def default_output_dir(drive: Drive) -> Path:
    """``out/<drive>/`` relative to the current directory.

    Parameters
    ----------
    drive : Drive
        The validated drive.

    Returns
    -------
    Path
        The default output folder of ``recgen generate`` and ``recgen build``.
    """
    return Path("out") / drive.name


def emit_files(build: Build, *, test_vectors: bool = False) -> dict[str, str]:
    """Every file of ``build``'s variants: flat for one variant, ``<variant>/...`` for several.

    Parameters
    ----------
    build : Build
        The record from :func:`make_build`.
    test_vectors : bool, optional
        Also write each folder's ``test_vectors.c``.

    Returns
    -------
    dict of str to str
        Relative file path -> text.

    Raises
    ------
    DesignError
        A variant that cannot be emitted (see :func:`emit_variant`).
    """

    def one(v: str) -> dict[str, str]:
        if v in CMSIS_VARIANTS:  # CMSIS-DSP's kernels: no golden vectors (docs/cmsis.md)
            return emit_cmsis_variant(build, v, __version__)
        return emit_variant(build, v, test_vectors=test_vectors)

    if len(build.variants) == 1:
        return one(build.variants[0])
    out = {}
    for v in build.variants:
        for name, text in one(v).items():
            out[f"{v}/{name}"] = text
    return out


def generate_files(
    drive: Drive, variants: tuple[str, ...], *, test_vectors: bool = False
) -> dict[str, str]:
    """What ``recgen generate`` writes for ``drive``: :func:`emit_files` of an unvetted build.

    Parameters
    ----------
    drive : Drive
        The validated drive.
    variants : tuple of str
        The variants to write (see :func:`parse_variants`).
    test_vectors : bool, optional
        Also write each folder's ``test_vectors.c``.

    Returns
    -------
    dict of str to str
        Relative file path -> text.

    Raises
    ------
    DesignError
        When a filter cannot be designed, discretised or implemented.
    """
    return emit_files(make_build(drive, variants, vet=False), test_vectors=test_vectors)
