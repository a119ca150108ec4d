"""Verify a generated directory: rebuild, compile, run every check, collect the results.

:func:`verify_directory` takes a folder written by ``recgen generate`` (one
variant with its ``manifest.json``, or a parent of several variant folders),
checks the files against the manifest's sha256s, compiles them with every
requested compiler under the strict flags, and measures each filter:

=====================  ======================================================
check                  pass rule
=====================  ======================================================
files                  sha256 of every file equals the manifest's
crc32                  ``<prefix>_coeff_crc32()`` (the compiled table) and
                       ``<PREFIX>_COEFF_CRC32`` equal the manifest's crc32
bit_exact              fixed point: C == integer model on every sample of
                       every stimulus kind (random, steps, impulses, chirp,
                       worst case), each ``samples`` long
compilers_agree        every compiler produces the same output bits
fr                     sine-fit response vs the discrete design's response
                       to the very input codes the C saw (so a tone's own
                       quantisation is no error), :data:`FR_POINTS`
                       log-spaced points from 0.5 Hz to 0.45 fs: f64/f32/q31
                       within :data:`FR_TOLERANCE`; q15 within its
                       format's ``response_tolerance`` (acceptance tolerances)
error_bound            fixed point: max |C - float64 design| <=
                       ||h_design - h_stored||_1 x input full scale + B + 1 LSB
overflow_free          the static bound analysis proves no node overflows
limit_cycle            zero input after a full-scale impulse, once the
                       slowest mode has decayed below 1/2 LSB: |output| <=
                       max(1, floor(B)) LSB, B the L1 bound of all rounding
                       errors at the output (q15: B ~ 0.5, so 1 LSB);
                       floats: the linear tail plus the derived rounding
                       bound (recgen.verify.float_bounds), in pu
init_steady            constant input after ``init_steady``: every output
                       within a derived bound of the stored words' exact DC
                       gain x input, movement within twice it (fixed point:
                       :func:`~recgen.verify.checks.steady_bound_lsb`; floats:
                       :class:`~recgen.verify.float_bounds.FloatErrorModel`)
=====================  ======================================================

Each filter's record carries the sine-fit points themselves as ``fr_measured``
(``f_hz``, ``w_rad_s``, ``mag_db``, ``phase_deg``; from the compiler whose fit
was worst), so the coefficient sheet can draw the response measured from the C.

Errors against the float64 design (max, RMS, in pu and, for fixed point,
output LSB) are measured on the same stimuli and reported; for fixed point
they gate against the derived ``error_bound``, since the reference arithmetic
is what the C must match exactly. Each check is one function of
:mod:`recgen.verify.filter_checks` returning a :class:`~recgen.verify.results.Check`
(name, measured, bound, formula, verdict, sentence), kept per filter in
``check_records``; every failed check adds its sentence to ``failures``.
"""

from __future__ import annotations

import hashlib
import tempfile
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from recgen.core.errors import InputError
from recgen.core.names import MANIFEST
from recgen.io import swap
from recgen.io.atomic import path_errors
from recgen.manifest import Manifest, ManifestFilter, is_cmsis_folder, read_manifest
from recgen.verify import filter_checks as fc
from recgen.verify.build import (
    BuildError,
    CompiledFilter,
    FilterApi,
    compile_filters,
    find_compiler,
    usable_compilers,
)
from recgen.verify.reference import Reference
from recgen.verify.results import Check
from recgen.verify.subject import Subject, run_stimuli

if TYPE_CHECKING:
    from recgen.io.progress import Progress

__all__ = [
    "DEFAULT_SAMPLES",
    "VariantDir",
    "find_variant_dirs",
    "verify_directory",
    "verify_variant",
]

#: Samples per stimulus kind.
DEFAULT_SAMPLES = 100_000


@dataclass(frozen=True)
class VariantDir:
    """A variant folder and its manifest: the parsed JSON and the typed record."""

    path: Path
    manifest: dict[str, Any]
    record: Manifest


def find_variant_dirs(path: str | Path) -> list[VariantDir]:
    """The variant folders under ``path``: itself if it has a manifest, else its sub-folders.

    Every manifest is checked (:func:`recgen.manifest.read_manifest`)
    before anything is compiled, so a bad one is InputError naming it.
    """
    with path_errors(path, "pass a folder written by recgen generate"):
        return _find_variant_dirs(Path(path))


def _find_variant_dirs(root: Path) -> list[VariantDir]:
    """:func:`find_variant_dirs` (OSErrors left to the caller)."""
    if not root.exists():
        raise InputError(
            f"{root} is not a directory (it does not exist): "
            "pass a folder written by recgen generate (or recgen build)"
        )
    if not root.is_dir():
        raise InputError(f"{root} is not a directory: pass a folder written by recgen generate")
    if (root / MANIFEST).exists():
        dirs = [root]
    else:
        try:
            # a build's CMSIS-DSP folders (recgen.cmsis) need CMSIS-DSP: not compiled here
            dirs = sorted(
                d for d in root.iterdir() if (d / MANIFEST).exists() and not is_cmsis_folder(d)
            )
        except OSError as exc:
            raise InputError(f"{root}: cannot list it ({exc.strerror})") from None
    if not dirs:
        raise InputError(
            f"{root} holds no {MANIFEST} (nor do its sub-folders): "
            "pass a folder written by recgen generate"
        )
    return [VariantDir(d, *read_manifest(d)) for d in dirs]


@dataclass
class FilterResult:
    """Everything measured on one filter of one variant (JSON-ready via :meth:`as_dict`)."""

    name: str
    variant: str
    header: str
    compilers: list[str]
    checks: dict[str, bool] = field(default_factory=dict)
    data: dict[str, Any] = field(default_factory=dict)
    failures: list[str] = field(default_factory=list)
    records: list[Check] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return all(self.checks.values()) and not self.failures

    def as_dict(self) -> dict[str, Any]:
        """The JSON record: the contract's fields first, then details."""
        return {
            "name": self.name,
            "variant": self.variant,
            "header": self.header,
            "compilers": self.compilers,
            "passed": self.passed,
            **self.data,
            "checks": dict(self.checks),
            "check_records": [c.as_dict() for c in self.records],
            "failures": list(self.failures),
        }

    def record(self, check: Check) -> None:
        """Add one check's verdict (a repeated check passes only if every run did)."""
        self.checks[check.name] = check.verdict and self.checks.get(check.name, True)
        self.records.append(check)
        if not check.verdict:
            self.failures.append(check.sentence)


def _file_checks(vd: VariantDir) -> dict[str, str]:
    """{file: problem} of sha256 mismatches and missing files (empty when all match)."""
    problems = {}
    for name, digest in sorted(vd.record.files.items()):
        path = vd.path / name
        if not path.is_file():
            problems[name] = f"{name} is missing"
        elif hashlib.sha256(path.read_bytes()).hexdigest() != digest:
            problems[name] = f"{name} differs from its manifest"
    return problems


def _own_problems(
    entry: ManifestFilter, entries: Sequence[ManifestFilter], problems: dict[str, str]
) -> list[str]:
    """The file problems that concern ``entry``: its own header and source, and shared files.

    Another filter's edited C is that filter's failure, not this one's.
    """
    others = {f for e in entries if e is not entry for f in (e.header, e.source)}
    own = {entry.header, entry.source}
    return [p for name, p in problems.items() if name in own or name not in others]


def verify_variant(
    vd: VariantDir,
    compilers: tuple[str, ...] = ("gcc", "clang"),
    samples: int = DEFAULT_SAMPLES,
    work_dir: Path | None = None,
) -> tuple[list[FilterResult], list[dict[str, Any]]]:
    """Compile and check one variant folder; returns per-filter results and compiler notes.

    Parameters
    ----------
    vd : VariantDir
        The folder and its parsed manifest.
    compilers : tuple of str, optional
        Compilers to build with; one not found is noted as skipped.
    samples : int, optional
        Samples per stimulus kind.
    work_dir : Path, optional
        Where the scratch build folder goes (default: the system's temporary folder).

    Returns
    -------
    list of FilterResult
        One per filter of the manifest, with every check's :class:`~recgen.verify.results.Check`.
    list of dict
        Per compiler: ``compiler``, ``status`` (``ok``, ``skipped``, ``failed``)
        and its version and flags, or the reason or log.
    """
    m = vd.record  # the typed manifest (recgen.manifest): no string keys past the reader
    variant = m.variant
    entries = m.filters
    apis = [FilterApi(e.name, variant, e.header, e.source) for e in entries]
    extra = tuple(m.runtime_sources)
    notes: list[dict[str, Any]] = []
    builds = []
    scratch = Path(work_dir or tempfile.gettempdir())
    swap.sweep_scratch(scratch, "verify")  # killed runs' scratch
    with (
        swap.scratch_errors(scratch, "the compiled filters"),
        tempfile.TemporaryDirectory(prefix=swap.scratch_prefix("verify"), dir=work_dir) as tmp,
    ):
        for cc in compilers:
            if find_compiler(cc) is None:
                notes.append({"compiler": cc, "status": "skipped", "reason": f"{cc} not found"})
                continue
            try:
                b = compile_filters(vd.path, apis, Path(tmp) / cc, compiler=cc, extra_sources=extra)
            except BuildError as exc:
                notes.append({"compiler": cc, "status": "failed", "log": exc.log or str(exc)})
                continue
            notes.append(
                {"compiler": cc, "status": "ok", "version": b.compiler_version, "flags": b.flags}
            )
            builds.append(b)
        file_problems = _file_checks(vd)
        results = []
        for entry in entries:
            res = FilterResult(
                name=entry.name,
                variant=variant,
                header=entry.header,
                compilers=[b.compiler_version for b in builds],
            )
            res.record(fc.files(res.name, variant, _own_problems(entry, entries, file_problems)))
            failed = [n["compiler"] for n in notes if n["status"] == "failed"]
            res.record(fc.compiles(res.name, variant, failed, bool(builds)))
            edited = [f for f in (entry.source, entry.header) if f in file_problems]
            if builds:
                compiled = [b.filters[entry.name] for b in builds]
                _check_filter(res, entry, variant, compiled, samples, edited)
            results.append(res)
    return results, notes


def _check_filter(
    res: FilterResult,
    entry: ManifestFilter,
    variant: str,
    compiled: list[CompiledFilter],
    n: int,
    edited: list[str] | None = None,
) -> None:
    """Run every numeric check of one filter on each compiled copy, in the report's order.

    ``edited``: this filter's files that differ from the manifest. Then (and when its
    compiled table's CRC is not the manifest's) a failed numeric check is the edit's
    consequence, and its sentence names the file instead of asking for a bug report.
    """
    ref = Reference.from_manifest(entry, variant)
    s = Subject(entry, variant, ref, tuple(compiled), n)
    run = run_stimuli(s)
    found = [fc.crc32(s), fc.defines(s), fc.compilers_agree(s, run)]
    if s.fixed:
        found += [fc.bit_exact(s, run), fc.error_bound(s, run)]
    found.append(fc.frequency_response(s))
    if s.fixed:
        found += [fc.overflow_free(s), fc.bounds_hold(s, run), fc.worst_case_reach(s, run)]
    found += [fc.limit_cycle(s), fc.init_steady(s)]
    cause = list(edited or [])
    if not found[0].verdict and entry.source not in cause:
        cause.append(entry.source)  # the compiled table is not the manifest's
    for check in found:
        if cause and not check.verdict and check.name != "crc32":
            check = fc.caused_by_edit(check, entry.name, variant, cause)
        res.record(check)
    res.data.update(fc.filter_data(s, run, {c.name: c for c in found}))


def verify_directory(
    path: str | Path,
    compilers: tuple[str, ...] = ("gcc", "clang"),
    samples: int = DEFAULT_SAMPLES,
    *,
    every_compiler: bool = False,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """Verify every variant under ``path``; returns the JSON-ready report.

    Parameters
    ----------
    path : str or Path
        A folder written by ``recgen generate``: one variant with its
        ``manifest.json``, or a parent of several variant folders.
    compilers : tuple of str, optional
        Compilers to build with (each found one is used).
    samples : int, optional
        Samples per stimulus kind.
    every_compiler : bool, optional
        Require every one of ``compilers`` to be installed.
    progress : recgen.io.progress.Progress, optional
        Times the compile-and-check stage.

    Returns
    -------
    dict
        The report ``verify.json`` holds: ``passed``, ``directory``,
        ``variants``, ``compilers`` and per filter its checks
        (docs/commands.md).

    Raises
    ------
    InputError
        Before any compile, for a folder or manifest that cannot be verified,
        and when no compiler (with ``every_compiler``: not every one) is installed.
    """
    report: dict[str, Any] = {
        "directory": str(Path(path)),
        "filters": [],
        "compilers": [],
        "variants": [],
    }
    dirs = find_variant_dirs(path)
    usable_compilers(tuple(compilers), every=every_compiler)
    # two variants at a time: one compiles (gcc, clang: no GIL) while the other is checked
    with ThreadPoolExecutor(max_workers=2) as pool:
        stage = f"compile and check {len(dirs)} variant folder(s)"
        with nullcontext() if progress is None else progress.stage(stage):
            done = list(pool.map(lambda vd: verify_variant(vd, compilers, samples), dirs))
    for vd, (results, notes) in zip(dirs, done, strict=True):
        report["variants"].append(
            {
                "path": str(vd.path),
                "variant": vd.record.variant,
                "design_sha256": vd.record.design_sha256,
            }
        )
        report["compilers"].extend({**n, "variant": vd.record.variant} for n in notes)
        report["filters"].extend(r.as_dict() for r in results)
    report["passed"] = bool(report["filters"]) and all(f["passed"] for f in report["filters"])
    return report
