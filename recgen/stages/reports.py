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
from dataclasses import dataclass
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


def _flag(value: object) -> bool | None:
    """A JSON true/false as a bool; absent or null as None."""
    return None if value is None else bool(value)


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
    """One filter of one variant as verification measured it: its ``verify.json`` object.

    ``record`` is the one copy (checks, check records, per-node reach, stimuli
    ...); the attributes read it, so what the sheet shows and what verify.json
    holds cannot part. ``samples`` is None for a filter that did not compile or
    run (no numbers, only its failures).
    """

    record: JsonRecord

    @classmethod
    def from_record(cls, f: JsonRecord) -> FilterVerification:
        """From one entry of a verify report's ``filters`` list."""
        return cls(f)

    @property
    def name(self) -> str:
        return str(self.record["name"])

    @property
    def variant(self) -> str:
        return str(self.record["variant"])

    @property
    def passed(self) -> bool:
        return bool(self.record.get("passed"))

    @property
    def failures(self) -> tuple[str, ...]:
        return tuple(self.record.get("failures", ()))

    @property
    def samples(self) -> int | None:
        return int(self.record["samples"]) if "samples" in self.record else None

    @property
    def bit_exact(self) -> bool | None:
        return _flag(self.record.get("bit_exact"))

    @property
    def overflow_free(self) -> bool | None:
        return _flag(self.record.get("overflow_free"))

    @property
    def max_abs_error(self) -> float | None:
        return _number(self.record.get("max_abs_error"))

    @property
    def max_error_lsb(self) -> float | None:
        return _number(self.record.get("max_error_lsb"))

    @property
    def unit_roundoff(self) -> float | None:
        return _number(self.record.get("unit_roundoff"))

    @property
    def rms_error(self) -> float | None:
        return _number(self.record.get("rms_error"))

    @property
    def rms_error_lsb(self) -> float | None:
        return _number(self.record.get("rms_error_lsb"))

    @property
    def fr_max_db_error(self) -> float | None:
        return _number(self.record.get("fr_max_db_error"))

    @property
    def fr_max_deg_error(self) -> float | None:
        return _number(self.record.get("fr_max_deg_error"))

    @property
    def headroom_bits(self) -> float | None:
        return _number(self.record.get("headroom_bits"))

    @property
    def limit_cycle(self) -> LimitCycleResult | None:
        lc = self.record.get("limit_cycle")
        return LimitCycleResult.from_record(lc) if lc else None

    @property
    def fr_measured(self) -> JsonRecord | None:
        return self.record.get("fr_measured") or None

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
