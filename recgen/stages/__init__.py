"""The stages after emit, each taking the :class:`~recgen.core.record.Build` and adding its report.

::

    make_build(drive) -> Build                      (recgen.pipeline)
      -> verify_stage(build, emitted C)   -> Build + VerifyReport
      -> simulate_stage(build)            -> Build + SimulationReport
      -> sheet_stage(build, ...)          -> Build + SheetReport

:func:`run_build` runs them all for ``recgen build`` and a fleet's workers;
:func:`verify_folder` is ``recgen verify DIR``'s stage. The reports are
frozen dataclasses (:mod:`recgen.stages.reports`); each writes its JSON file.

Beside them, what reads a whole build to judge or repeat it:
:mod:`~recgen.stages.advise` (each failure's fixes tried on the drive file),
:mod:`~recgen.stages.compare` (the REC designed the other way, continuous
against discrete) and :mod:`~recgen.stages.drift` (``recgen check``: a
committed firmware folder against what the drive file generates now).
"""

from recgen.stages.build import BuiltDrive, run_build
from recgen.stages.reports import (
    FilterVerification,
    LimitCycleResult,
    SheetReport,
    SimulationReport,
    VariantVerified,
    VerifyReport,
)
from recgen.stages.sheet import config_identity, sheet_stage
from recgen.stages.simulate import simulate_stage
from recgen.stages.verify import verify_emitted, verify_folder, verify_stage

__all__ = [
    "BuiltDrive",
    "run_build",
    "verify_stage",
    "verify_folder",
    "verify_emitted",
    "simulate_stage",
    "sheet_stage",
    "config_identity",
    "VerifyReport",
    "FilterVerification",
    "LimitCycleResult",
    "VariantVerified",
    "SimulationReport",
    "SheetReport",
]
