"""The sheet stage: the coefficient sheet of a verified, simulated build; a :class:`SheetReport`.

The sheet reads the build's reports (verification, simulation) as typed
values; what it shows of the run's status (failures, warnings) comes in as
sentences, decided by the stages before it.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from recgen.sheet.assemble import SheetInputs, filter_builds, sheet_files
from recgen.sheet.render import fmt
from recgen.stages.reports import SheetReport

if TYPE_CHECKING:
    from recgen.core.drive import Drive
    from recgen.core.record import Build
    from recgen.design.notch import NotchDesign
    from recgen.design.rec import RecDesign
    from recgen.models.stats import DriveStatistics
    from recgen.stages.reports import VerifyReport

__all__ = ["sheet_stage", "config_identity"]

#: A design summary: (label, value) rows of the sheet's filter section.
SummaryRows = tuple[tuple[str, str], ...]
#: prefix -> variant -> (f_hz, complex H) measured from the compiled C.
Measured = dict[str, dict[str, tuple[npt.NDArray[np.float64], npt.NDArray[np.complex128]]]]


def _summary_rec(rec: RecDesign) -> SummaryRows:
    m = rec.discrete_model
    if rec.design == "discrete" and m is not None:
        how = (
            f"discrete: LQR/LQE on the exact ZOH plant at {fmt(m['sample_time_s'] * 1e3, 4)} ms, "
            f"delay {fmt(m['delay_s'] * 1e3, 4)} ms ({m['delay_source']}) = "
            f"{m['whole_samples']} samples + {fmt(m['fraction_s'] * 1e3, 4)} ms; sections from "
            "the discrete zpk (no bilinear transform); " + m["continuous_view"]
        )
    else:
        how = "continuous: Pade model, bilinear transform to sections (thesis ch. 6-7)"
    return (
        ("Design", how),
        ("Dynamics", rec.dynamics),
        ("Output gain k", fmt(rec.output_gain, 6)),
        ("DC block", "none" if rec.dc_block is None else f"{fmt(rec.dc_block, 5)} rad/s"),
        ("LQR weight q_r", fmt(rec.lqr_weight, 6)),
        (
            "State-feedback damping",
            f"{fmt(rec.achieved_damping, 4)} (target {fmt(rec.target_damping, 3)})",
        ),
        ("LTR q", fmt(rec.ltr_q, 6) + (" (automatic)" if rec.ltr_q_auto else "")),
        ("1 - R2(0)", f"{fmt(rec.one_minus_r2_dc, 4)} ({fmt(rec.derating_db, 3)} dB)"),
        ("Inner speed gain derating", fmt(rec.derate_inner, 4)),
        ("Output offset per 1 pu load torque", f"{fmt(rec.load_offset, 4)} pu"),
        ("Noise gain", f"{fmt(rec.noise_gain, 4)} ({rec.noise_gain_definition})"),
    )


def _summary_notch(notch: NotchDesign) -> SummaryRows:
    rows = [("Kind", notch.kind + (f" (preset {notch.preset})" if notch.preset else ""))]
    if notch.depth_db is not None:
        rows.append(("Depth |C(jw)|", f"{fmt(notch.depth_db, 4)} dB"))
    rows.append(
        (
            "Departure angle",
            f"{fmt(notch.departure_angle_deg, 4)} deg (without the filter "
            f"{fmt(notch.departure_angle_unfiltered_deg, 4)} deg)",
        )
    )
    return tuple(rows)


def config_identity(drive: Drive, bundled: bool) -> tuple[str, str]:
    """Config file name (no folder, so the sheet is the same wherever it sits) and text sha256.

    Parameters
    ----------
    drive : Drive
        The validated drive, with the path it was read from.
    bundled : bool
        The drive is the bundled example (no CONFIG given).

    Returns
    -------
    tuple of str
        The file name as the sheet shows it, and the sha256 of its text
        (empty when the file cannot be read).
    """
    path = Path(drive.config_path)
    try:
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        digest = ""
    return path.name + (" (bundled example)" if bundled else ""), digest


def _measured(report: VerifyReport | None) -> Measured:
    """The responses measured from the compiled C of each filter, by prefix and variant."""
    out: Measured = {}
    for f in report.filters if report is not None else ():
        if f.fr_measured:
            out.setdefault(f.name, {})[f.variant] = f.measured_response()
    return out


def sheet_stage(
    build: Build,
    *,
    emitted: tuple[str, ...],
    statistics: DriveStatistics,
    config: tuple[str, str],
    failures: tuple[str, ...],
    warnings: tuple[str, ...],
    cmsis: tuple[Mapping[str, str], ...] = (),
) -> Build:
    """The build with its coefficient sheet's files added.

    Parameters
    ----------
    build : Build
        The vetted record, with its verification and simulation reports
        (either may be missing: the sheet says so).
    emitted : tuple of str
        The variants whose C was emitted (their coefficient tables).
    statistics : DriveStatistics
        The drive's statistics (:func:`recgen.models.stats.drive_statistics`).
    config : tuple of str
        The config's name and sha256 (:func:`config_identity`).
    failures : tuple of str
        Every failure of the run (the sheet's status is FAIL with any).
    warnings : tuple of str
        Findings that do not fail the build.
    cmsis : tuple of mapping, optional
        The CMSIS-DSP rows (:func:`recgen.sheet.cmsis.cmsis_rows`).

    Returns
    -------
    Build
        ``build`` with :attr:`~recgen.core.record.Build.sheet` set.
    """
    design = build.design
    summaries: dict[str, SummaryRows] = {}
    if design is not None:
        summaries = {"rec": _summary_rec(design.rec), "notch": _summary_notch(design.notch)}
    report = build.verification
    inputs = SheetInputs.of(
        build,
        filters=filter_builds(build, emitted, summaries, _measured(report)),
        statistics=statistics,
        config_name=config[0],
        config_sha256=config[1],
        failures=failures,
        warnings=warnings,
        simulation=build.simulation.simulation if build.simulation is not None else None,
        cmsis=tuple(dict(row) for row in cmsis),
    )
    return build.with_sheet(SheetReport(sheet_files(inputs)))
