"""The typed reports the verify, simulate and sheet stages add to a Build (recgen.core.record).

Each stage returns the build with one report (:meth:`Build.with_verification`,
:meth:`Build.with_simulation`, :meth:`Build.with_sheet`); later stages and
the sheet read its attributes, not string keys. :class:`VerifyReport` keeps
each filter's JSON record whole, so ``verify.json`` is byte for byte what
``recgen verify --json`` prints.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from recgen.simulate.outputs import simulation_json
from recgen.verify.checks import measured_response
from recgen.verify.report import to_json, to_text

if TYPE_CHECKING:
    import numpy as np
    import numpy.typing as npt

    from recgen.simulate.verdict import BuildSimulation

__all__ = [
    "LimitCycleResult",
    "FilterVerification",
    "VariantVerified",
    "VerifyReport",
    "SimulationReport",
    "SheetReport",
]

#: A JSON object as verify writes it (compiler notes, Cortex-M runs, a filter's record).
JsonRecord = Mapping[str, Any]


def _number(value: object) -> float | None:
    """A JSON number as a float; None for a missing one (null, absent)."""
    if value is None:
        return None
    if isinstance(value, (int, float)):
        return float(value)
    raise TypeError(f"a verify report holds {value!r} where a number belongs")


@dataclass(frozen=True)
class LimitCycleResult:
    """The zero-input tail of one filter against its bound (in LSB, or in pu for floats)."""

    passed: bool
    max_lsb: float | None = None
    bound_lsb: float | None = None
    max_pu: float | None = None
    bound_pu: float | None = None

    @classmethod
    def from_record(cls, lc: JsonRecord) -> LimitCycleResult:
        """From the ``limit_cycle`` object of a filter's record."""
        return cls(
            passed=bool(lc.get("passed")),
            max_lsb=_number(lc.get("max_lsb")),
            bound_lsb=_number(lc.get("bound_lsb")),
            max_pu=_number(lc.get("max_pu")),
            bound_pu=_number(lc.get("bound_pu")),
        )


@dataclass(frozen=True)
class FilterVerification:
    """One filter of one variant as verification measured it.

    ``samples`` is None for a filter that did not compile or run (no numbers,
    only its failures). ``record`` is the filter's whole ``verify.json``
    object (checks, check records, per-node reach, stimuli ...).
    """

    name: str
    variant: str
    passed: bool
    failures: tuple[str, ...] = ()
    samples: int | None = None
    bit_exact: bool | None = None
    max_abs_error: float | None = None
    max_error_lsb: float | None = None
    unit_roundoff: float | None = None
    rms_error: float | None = None
    rms_error_lsb: float | None = None
    fr_max_db_error: float | None = None
    fr_max_deg_error: float | None = None
    overflow_free: bool | None = None
    headroom_bits: float | None = None
    limit_cycle: LimitCycleResult | None = None
    fr_measured: JsonRecord | None = None
    record: JsonRecord = field(default_factory=dict, compare=False, repr=False)

    @classmethod
    def from_record(cls, f: JsonRecord) -> FilterVerification:
        """From one entry of a verify report's ``filters`` list."""
        lc = f.get("limit_cycle")
        be = f.get("bit_exact")
        overflow = f.get("overflow_free")
        return cls(
            name=str(f["name"]),
            variant=str(f["variant"]),
            passed=bool(f.get("passed")),
            failures=tuple(f.get("failures", ())),
            samples=int(f["samples"]) if "samples" in f else None,
            bit_exact=None if be is None else bool(be),
            max_abs_error=_number(f.get("max_abs_error")),
            max_error_lsb=_number(f.get("max_error_lsb")),
            unit_roundoff=_number(f.get("unit_roundoff")),
            rms_error=_number(f.get("rms_error")),
            rms_error_lsb=_number(f.get("rms_error_lsb")),
            fr_max_db_error=_number(f.get("fr_max_db_error")),
            fr_max_deg_error=_number(f.get("fr_max_deg_error")),
            overflow_free=None if overflow is None else bool(overflow),
            headroom_bits=_number(f.get("headroom_bits")),
            limit_cycle=LimitCycleResult.from_record(lc) if lc else None,
            fr_measured=f.get("fr_measured") or None,
            record=f,
        )

    @property
    def failure_sentences(self) -> tuple[str, ...]:
        """Its failure sentences; a generic one for a failed filter that gave none."""
        if self.passed:
            return ()
        return self.failures or (f"{self.name} [{self.variant}]: a verification check failed",)

    def measured_response(self) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.complex128]]:
        """``(f_hz, complex H)`` measured from the compiled C (:attr:`fr_measured`)."""
        return measured_response(dict(self.fr_measured or {}))


@dataclass(frozen=True)
class VariantVerified:
    """One variant folder that was verified: where it was and whose design it holds."""

    path: str
    variant: str
    design_sha256: str

    def as_dict(self) -> dict[str, str]:
        """The ``variants`` entry of ``verify.json``."""
        return {"path": self.path, "variant": self.variant, "design_sha256": self.design_sha256}


@dataclass(frozen=True)
class VerifyReport:
    """What verification found: per filter and variant, per compiler, per emulated core.

    A report of a verification that did not run has ``ran`` False and says
    why in ``reason``. ``cortex_m`` and ``cortex_m_failures`` are None unless
    Cortex-M cores were asked for (``--core``).
    """

    passed: bool
    directory: str = ""
    filters: tuple[FilterVerification, ...] = ()
    compilers: tuple[JsonRecord, ...] = ()
    variants: tuple[VariantVerified, ...] = ()
    cortex_m: tuple[JsonRecord, ...] | None = None
    cortex_m_failures: tuple[str, ...] | None = None
    ran: bool = True
    reason: str = ""

    @classmethod
    def not_run(cls, reason: str) -> VerifyReport:
        """The report of a verification that could not run, and why."""
        return cls(passed=False, ran=False, reason=reason)

    @classmethod
    def from_dict(cls, report: JsonRecord) -> VerifyReport:
        """From :func:`recgen.verify.run.verify_directory`'s JSON-ready report."""
        cores = report.get("cortex_m")
        core_failures = report.get("cortex_m_failures")
        return cls(
            passed=bool(report["passed"]),
            directory=str(report["directory"]),
            filters=tuple(FilterVerification.from_record(f) for f in report["filters"]),
            compilers=tuple(report["compilers"]),
            variants=tuple(
                VariantVerified(str(v["path"]), str(v["variant"]), str(v["design_sha256"]))
                for v in report["variants"]
            ),
            cortex_m=None if cores is None else tuple(cores),
            cortex_m_failures=None if core_failures is None else tuple(core_failures),
        )

    def with_cores(self, entries: Sequence[JsonRecord], failures: Sequence[str]) -> VerifyReport:
        """This report with the Cortex-M runs added; a core that is not bit-exact fails it."""
        return dataclasses.replace(
            self,
            cortex_m=tuple(entries),
            cortex_m_failures=tuple(failures),
            passed=self.passed and not failures,
        )

    def relocated(self, directory: str) -> VerifyReport:
        """This report as if verified in ``directory``, each variant folder named by its variant.

        A build verifies in a scratch folder, whose path would make
        ``verify.json`` differ from run to run.
        """
        return dataclasses.replace(
            self,
            directory=directory,
            variants=tuple(dataclasses.replace(v, path=v.variant) for v in self.variants),
        )

    @property
    def failures(self) -> tuple[str, ...]:
        """Every failure sentence: the filters' (in report order), then the cores'."""
        own = tuple(s for f in self.filters for s in f.failure_sentences)
        return own + (self.cortex_m_failures or ())

    def as_dict(self) -> dict[str, Any]:
        """The JSON-ready report (``{"reason": ...}`` when verification did not run)."""
        if not self.ran:
            return {"reason": self.reason}
        out: dict[str, Any] = {
            "directory": self.directory,
            "filters": [dict(f.record) for f in self.filters],
            "compilers": [dict(c) for c in self.compilers],
            "variants": [v.as_dict() for v in self.variants],
            "passed": self.passed,
        }
        if self.cortex_m is not None:
            out["cortex_m"] = [dict(e) for e in self.cortex_m]
        if self.cortex_m_failures is not None:
            out["cortex_m_failures"] = list(self.cortex_m_failures)
        return out

    def to_json(self) -> str:
        """``verify.json``: sorted keys, indented, NaN and inf as null."""
        return to_json(self.as_dict())

    def to_text(self) -> str:
        """The report ``recgen verify`` prints without ``--json``."""
        return to_text(self.as_dict())


@dataclass(frozen=True)
class SimulationReport:
    """The default scenarios' time simulation of a build, its failures with their fixes tried."""

    simulation: BuildSimulation

    @property
    def failures(self) -> tuple[str, ...]:
        """The failures, each a :class:`recgen.core.advice.Failure` with its fixes tried."""
        return tuple(self.simulation.failures)

    @property
    def findings(self) -> tuple[str, ...]:
        """What the simulation noticed that does not fail the build."""
        return tuple(self.simulation.findings)

    def to_json(self) -> str:
        """``simulation.json``: the rule, the verdict and every default run's metrics."""
        return simulation_json(self.simulation)


@dataclass(frozen=True)
class SheetReport:
    """The coefficient sheet's files (``sheet.html``, ``sheet.md``, ``coefficients.*`` ...)."""

    files: Mapping[str, str]
