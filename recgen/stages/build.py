"""One drive's whole build: every stage from the drive file to the written output folder.

::

    load_drive -> design and vet -> make_build -> emit (C, CMSIS-DSP)
      -> verify_stage -> simulate_stage -> (Monte Carlo sweep) -> sheet_stage -> write_tree

Each stage takes the :class:`~recgen.core.record.Build` and returns it with its
typed report (:mod:`recgen.stages.reports`); :func:`run_build` collects
their failures into ``build.json`` and writes the folder atomically, after
everything has been computed. ``recgen build`` and a fleet's workers call it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from recgen import __version__
from recgen.cmsis import emit_cmsis_variant
from recgen.core.advice import advice_dicts
from recgen.core.errors import DesignError
from recgen.core.names import CMSIS_VARIANTS, VARIANTS
from recgen.design import design_drive
from recgen.fmu import build_fmus  # fmu/fmi2/, fmu/fmi3/: source FMUs (docs/fmu.md)
from recgen.io.atomic import BUILD_MARKER, check_target, write_tree
from recgen.io.progress import Progress
from recgen.models.stats import drive_statistics
from recgen.pipeline import default_output_dir, emit_variant, make_build
from recgen.sheet.cmsis import cmsis_rows
from recgen.simulate.fmu import DRIVE_VARIANT, drive_fmus
from recgen.stages.advise import advise, advise_error
from recgen.stages.compare import compare_designs
from recgen.stages.sheet import config_identity, sheet_stage
from recgen.stages.simulate import simulate_stage
from recgen.stages.verify import verify_stage
from recgen.sweep.in_build import build_sweep

if TYPE_CHECKING:
    from recgen.core.drive import Drive
    from recgen.core.record import Build
    from recgen.design import Design

__all__ = ["BuiltDrive", "run_build"]

#: ``{variant: {file name: text}}``: the emitted folders of one run.
VariantFiles = dict[str, dict[str, str]]


@dataclass(frozen=True)
class BuiltDrive:
    """What :func:`run_build` wrote: build.json's record, the folder, its files, warnings."""

    record: dict[str, Any]
    path: Path
    files: dict[str, str | bytes]
    warnings: tuple[str, ...]


def run_build(
    drive: Drive,
    output: str | None,
    *,
    variants: tuple[str, ...],
    cores: tuple[str, ...] = (),
    compare: bool = False,
    bundled: bool = False,
    progress: Progress | None = None,
) -> BuiltDrive:
    """One drive's whole build into ``output`` (None: ``out/<drive>/``), written atomically.

    Parameters
    ----------
    drive : Drive
        The validated drive (:func:`recgen.config.load_config`).
    output : str or None
        The output folder; None: ``out/<drive>/``.
    variants : tuple of str
        The variants to emit (recgen's own and CMSIS-DSP ones, canonical order).
    cores : tuple of str, optional
        Cortex-M cores to run the filters on as well (``--core``).
    compare : bool, optional
        Also design the REC the other way and compare both on the sheet.
    bundled : bool, optional
        The drive is the bundled example (the sheet says so beside its name).
    progress : Progress, optional
        The stage lines on stderr (None: none).

    Returns
    -------
    BuiltDrive
        build.json's record, the folder written, its files and the warnings.

    Raises
    ------
    InputError
        A bad output folder, before any work. A failed check is in the
        record, not raised.
    """
    progress = progress if progress is not None else Progress(total=7, quiet=True)
    stats = drive_statistics(drive)
    target = Path(output) if output is not None else default_output_dir(drive)
    check_target(target)  # a bad -o DIR fails now, not after the work
    own = tuple(v for v in variants if v in VARIANTS)  # the CMSIS ones ride along
    build, design = _design_stages(drive, own, compare, progress)
    failures = list(design.failures)
    variant_files, cmsis_files = _emit_stage(build, variants, failures, progress)
    with progress.stage("compile and verify the C"):
        build = verify_stage(build, variant_files, cores=cores)
    assert build.verification is not None  # verify_stage adds it
    failures += build.verification.failures
    build = simulate_stage(build, progress=progress)
    assert build.simulation is not None  # simulate_stage adds it
    failures += build.simulation.failures
    sweep_files = _sweep_stage(build, drive, progress)
    warnings = tuple(design.warnings) + build.warnings
    with progress.stage("coefficient sheet and plots"):
        build = sheet_stage(
            build,
            emitted=tuple(variant_files),
            statistics=stats,
            config=config_identity(drive, bundled),
            failures=tuple(failures),
            warnings=warnings + build.simulation.findings,
            cmsis=cmsis_rows(build, tuple(cmsis_files)),
        )
    with progress.stage("write the output folder"):
        files = _output_files(build, design, variant_files, cmsis_files)
        files.update(sweep_files)
        record = _build_record(build, variants, failures, files)
        files[BUILD_MARKER] = json.dumps(record, indent=2, sort_keys=True) + "\n"
        path = write_tree(target, files)
    return BuiltDrive(record, path, files, warnings)


def _design_stages(
    drive: Drive, own_variants: tuple[str, ...], compare: bool, progress: Progress
) -> tuple[Build, Design]:
    """(build, design): designed, discretised and vetted, a failing design's fixes tried.

    A design that cannot be made at all raises with the advice of what to change.
    """
    with progress.stage("design and vet (REC, notch, loops)"):
        try:
            design = design_drive(drive, chart_stability="sampled")  # make_build samples it
        except DesignError as exc:
            raise advise_error(drive, exc) from None
    with progress.stage("discretise, quantise and vet what runs"):
        build = make_build(drive, own_variants, design=design)  # the one record of this run
        if compare or drive.rec.design == "discrete":
            build = _with_comparison(build)
    assert build.design is not None  # make_build vets: the design is there
    design = build.design
    if design.failures:
        progress.total += 1  # a stage only a failing design has
        with progress.stage("try the fixes of each failure on the drive file"):
            design = dataclasses.replace(design, failures=advise(drive, design.failures))
    return build, design


def _with_comparison(build: Build) -> Build:
    """The build with its design's ``compare`` (:func:`recgen.stages.compare.compare_designs`).

    Asked with ``--compare``, and always for a discrete design: the engineer who
    signs a discrete REC sees it beside the thesis' continuous one.
    """
    assert build.design is not None  # a vetted build has its design
    design = dataclasses.replace(build.design, compare=compare_designs(build))
    return dataclasses.replace(build, design=design)


def _emit_stage(
    build: Build, variants: tuple[str, ...], failures: list[str], progress: Progress
) -> tuple[VariantFiles, VariantFiles]:
    """The emitted folders of recgen's own variants and of the CMSIS-DSP ones asked for."""
    own = tuple(v for v in variants if v in VARIANTS)
    with progress.stage(f"generate C ({', '.join(variants)})"):
        return _generate(build, own, failures), _cmsis(build, variants, failures)


def _generate(build: Build, variants: tuple[str, ...], failures: list[str]) -> VariantFiles:
    """The files of every variant that can be emitted; the others are failures."""
    variant_files: VariantFiles = {}
    for v in variants:
        try:
            variant_files[v] = emit_variant(build, v, test_vectors=True)
        except DesignError as exc:
            failures.append(f"generate {v}: {exc}")
    return variant_files


def _cmsis(build: Build, variants: tuple[str, ...], failures: list[str]) -> VariantFiles:
    """The files of the CMSIS-DSP variants asked for (recgen.cmsis)."""
    out: VariantFiles = {}
    for v in variants:
        if v in CMSIS_VARIANTS:
            try:
                out[v] = emit_cmsis_variant(build, v, __version__)
            except DesignError as exc:
                failures.append(f"generate {v}: {exc}")
    return out


def _sweep_stage(build: Build, drive: Drive, progress: Progress) -> dict[str, str]:
    """The in-build Monte Carlo sweep's files ([sweep] build_draws; none without it)."""
    sweep_files: dict[str, str] = {}
    sweep = drive.sweep
    if sweep is not None and sweep.build_draws > 0:  # [sweep] build_draws
        progress.total += 1
        with progress.stage(f"Monte Carlo sweep ({sweep.build_draws} draws)"):
            sweep_files = build_sweep(build, sweep)
    return sweep_files


def _output_files(
    build: Build, design: Design, variant_files: VariantFiles, cmsis_files: VariantFiles
) -> dict[str, str | bytes]:
    """The folder's files: the sheet's, the C per variant, the FMUs and the JSON reports."""
    assert build.sheet is not None and build.verification is not None
    assert build.simulation is not None
    files: dict[str, str | bytes] = dict(build.sheet.files)
    for v, vf in (variant_files | cmsis_files).items():
        for name, text in vf.items():
            files[f"{v}/{name}"] = text
    files.update(build_fmus(variant_files))
    files.update(drive_fmus(build, variant_files.get(DRIVE_VARIANT, {})))
    files["design.json"] = design.to_json()
    files["verify.json"] = build.verification.to_json()
    files["simulation.json"] = build.simulation.to_json()
    return files


def _build_record(
    build: Build, variants: tuple[str, ...], failures: list[str], files: Mapping[str, str | bytes]
) -> dict[str, Any]:
    """build.json: what was built, whether it passed, and the sha256 of every file."""
    return {
        "recgen_version": __version__,
        "command": "recgen build",
        "drive": build.drive.name,
        "design_sha256": build.drive_sha256,
        "variants": list(variants),
        "passed": not failures,
        "failures": [str(f) for f in failures],
        "advice": advice_dicts(failures),
        "files": {
            n: hashlib.sha256(t if isinstance(t, bytes) else t.encode("utf-8")).hexdigest()
            for n, t in sorted(files.items())
        },
    }
