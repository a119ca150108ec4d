"""The verify stage: compile the emitted C, run every check, add the :class:`VerifyReport`.

``recgen verify DIR`` (:func:`verify_folder`) and ``recgen build``
(:func:`verify_stage`, in a scratch folder) run the same checks and give
the same report.
"""

from __future__ import annotations

import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

from recgen.cortexm.oncore import failures, run_on_cores
from recgen.io import swap
from recgen.stages.reports import VerifyReport
from recgen.verify.run import DEFAULT_SAMPLES, verify_directory

if TYPE_CHECKING:
    from recgen.core.record import Build
    from recgen.io.progress import Progress

__all__ = ["verify_folder", "verify_emitted", "verify_stage"]


def verify_folder(
    path: str | Path,
    *,
    compilers: tuple[str, ...] = ("gcc", "clang"),
    samples: int | None = None,
    every_compiler: bool = False,
    cores: tuple[str, ...] = (),
    progress: Progress | None = None,
) -> VerifyReport:
    """Verify the variant folders under ``path``, and run them on emulated Cortex-M cores.

    Parameters
    ----------
    path : str or Path
        A variant folder written by ``recgen generate``, or a parent of several.
    compilers : tuple of str, optional
        Compilers to build with (each installed one is used).
    samples : int, optional
        Samples per stimulus kind (None: :data:`recgen.verify.run.DEFAULT_SAMPLES`).
    every_compiler : bool, optional
        Require every one of ``compilers`` to be installed.
    cores : tuple of str, optional
        Cortex-M cores to run every filter on as well (``--core``); a filter
        that is not bit-exact there fails the report.
    progress : Progress, optional
        Times each stage.

    Returns
    -------
    VerifyReport
        Per filter and variant, per compiler and per core.
    """
    report = VerifyReport.from_dict(
        verify_directory(
            path,
            compilers=compilers,
            samples=DEFAULT_SAMPLES if samples is None else samples,
            every_compiler=every_compiler,
            progress=progress,
        )
    )
    if not cores:
        return report

    if progress is None:
        entries = run_on_cores(path, cores)
    else:
        with progress.stage(f"run on the emulated {', '.join(cores)}"):
            entries = run_on_cores(path, cores)
    return report.with_cores(entries, failures(entries))


def verify_emitted(
    variant_files: Mapping[str, Mapping[str, str]], cores: tuple[str, ...] = ()
) -> VerifyReport:
    """Write the variants to a scratch folder, compile and verify them there.

    Parameters
    ----------
    variant_files : mapping of str to mapping of str to str
        ``{variant: {file name: text}}`` as :func:`recgen.pipeline.emit_variant` gives.
    cores : tuple of str, optional
        Cortex-M cores to run the filters on as well (``--core``).

    Returns
    -------
    VerifyReport
        The report, with the folder ``"."`` and each variant folder named by
        its variant (the scratch path would make ``verify.json`` differ per run).

    Raises
    ------
    InputError
        The scratch folder cannot be written (a full or read-only TMPDIR).
    """
    scratch = Path(tempfile.gettempdir())
    swap.sweep_scratch(scratch, "build")  # what killed builds left
    with (
        swap.scratch_errors(scratch, "the verification build"),
        tempfile.TemporaryDirectory(prefix=swap.scratch_prefix("build")) as tmp,
    ):
        for v, files in variant_files.items():
            for name, text in files.items():
                path = Path(tmp) / v / name
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text(text)
        report = verify_folder(tmp, cores=cores)
    return report.relocated(".")


def verify_stage(
    build: Build,
    variant_files: Mapping[str, Mapping[str, str]],
    *,
    cores: tuple[str, ...] = (),
) -> Build:
    """The build with the :class:`VerifyReport` of its emitted C added.

    Parameters
    ----------
    build : Build
        The run's record (:func:`recgen.pipeline.make_build`).
    variant_files : mapping of str to mapping of str to str
        The variants emitted from ``build``; none: verification does not run
        and the report says why.
    cores : tuple of str, optional
        Cortex-M cores to run the filters on as well (``--core``).

    Returns
    -------
    Build
        ``build`` with :attr:`~recgen.core.record.Build.verification` set.
    """
    if not variant_files:
        return build.with_verification(VerifyReport.not_run("no variant could be generated"))
    return build.with_verification(verify_emitted(variant_files, cores))
