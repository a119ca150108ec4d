"""The filter under test and what the time-domain stimuli measured on it.

A :class:`Subject` is one filter of one variant: its manifest entry, its
bit-exact :class:`~recgen.verify.reference.Reference`, the compiled copies
(one per compiler) and the pu <-> C-sample conversion (:class:`Io`).
:func:`run_stimuli` runs every stimulus kind once through each copy and the
reference; the checks of :mod:`recgen.verify.filter_checks` read the
:class:`StimulusRun` it returns.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray
from scipy import signal

from recgen import stimuli
from recgen.core.formats import format_of
from recgen.fixedpoint.bounds import analyse_bounds
from recgen.fixedpoint.formats import is_folded
from recgen.manifest import ManifestFilter
from recgen.verify import checks
from recgen.verify.float_bounds import FloatErrorModel
from recgen.verify.reference import Reference
from recgen.verify.results import Check, make_check

if TYPE_CHECKING:
    from recgen.fixedpoint.formats import Implementation
    from recgen.verify.build import CompiledFilter

__all__ = ["ROWS", "Io", "Subject", "StimulusRun", "run_stimuli"]

#: Rows (independent runs from a fresh state) each stimulus kind is split into.
ROWS = 20


def _lsb(variant: str, out_fs: float) -> float:
    """One output LSB in pu (floats: one ulp of the output full scale)."""
    return out_fs * 2.0 ** -format_of(variant).lsb_bits


@dataclass(frozen=True)
class Io:
    """pu <-> C-type conversion of one filter's input and output."""

    variant: str
    in_fs: float
    out_fs: float

    @property
    def fixed(self) -> bool:
        return format_of(self.variant).is_fixed

    def codes(self, x_pu: np.ndarray) -> np.ndarray:
        """pu -> C samples (fixed point: scaled by the input full scale, rounded, saturated)."""
        if self.fixed:
            return stimuli.to_codes(np.asarray(x_pu) / self.in_fs, self.variant)
        return stimuli.to_codes(x_pu, self.variant)

    def input_pu(self, codes: np.ndarray) -> NDArray[np.float64]:
        """C input samples -> pu (what the filter actually saw)."""
        if self.fixed:
            return np.asarray(stimuli.from_codes(codes, self.variant) * self.in_fs, dtype=float)
        return np.asarray(codes, dtype=float)

    def output_pu(self, codes: np.ndarray) -> NDArray[np.float64]:
        """C output samples -> pu."""
        if self.fixed:
            return np.asarray(stimuli.from_codes(codes, self.variant) * self.out_fs, dtype=float)
        return np.asarray(codes, dtype=float)


@dataclass(frozen=True)
class Subject:
    """One filter of one variant under test: its manifest entry, reference and compiled copies.

    Parameters
    ----------
    entry : ManifestFilter
        The filter's record in ``manifest.json``.
    variant : str
        ``"f64"``, ``"f32"``, ``"q31"`` or ``"q15"``.
    ref : Reference
        The bit-exact model and the float64 design of the filter.
    compiled : tuple of CompiledFilter
        One :class:`~recgen.verify.build.CompiledFilter` per compiler.
    samples : int
        Samples per stimulus kind.
    """

    entry: ManifestFilter
    variant: str
    ref: Reference
    compiled: tuple[CompiledFilter, ...]
    samples: int

    @property
    def name(self) -> str:
        return self.entry.name

    @cached_property
    def io(self) -> Io:
        return Io(self.variant, self.ref.input_full_scale, self.ref.output_full_scale)

    @property
    def fixed(self) -> bool:
        return self.io.fixed

    @cached_property
    def lsb(self) -> float:
        """One output LSB in pu (floats: one ulp of the output full scale)."""
        return _lsb(self.variant, self.ref.output_full_scale)

    @cached_property
    def proved(self) -> tuple[bool, dict[str, float], dict[str, int | float], float] | None:
        """The static overflow proof (fixed point): verdict, headroom per node, bounds, headroom."""
        return self.ref.bounds()

    @property
    def model(self) -> Implementation:
        """The manifest's Implementation, which every numeric check judges the C by."""
        impl = self.ref.implementation
        if impl is None:
            raise ValueError(f"{self.name}: the manifest carries no implementation to check")
        return impl

    @cached_property
    def float_errors(self) -> FloatErrorModel:
        """The derived rounding model of a float variant (a fixed-point one has none)."""
        if self.fixed:
            raise ValueError(f"{self.name}: {self.variant} is fixed point, no float error model")
        return FloatErrorModel(self.model)

    @property
    def unit(self) -> float | None:
        """The LSB shown next to pu values in sentences (fixed point only)."""
        return self.lsb if self.fixed else None

    def check(self, name: str, verdict: bool, what: str, **fields: Any) -> Check:
        """A :class:`Check` of this filter (see :func:`~recgen.verify.results.make_check`)."""
        return make_check(self.name, self.variant, name, verdict, what, **fields)


@dataclass(frozen=True)
class StimulusRun:
    """What the time-domain stimuli measured (one record per kind, as in ``verify.json``)."""

    per_kind: dict[str, dict[str, Any]]
    #: Stimulus kinds on which the compilers' output bits differ.
    disagree: tuple[str, ...]
    #: Fixed point: C == integer model on every sample (None for floats).
    bit_exact: bool | None
    #: Fixed point: samples where C and the integer model differ.
    mismatches: int
    #: Fixed point: no node went beyond its proved bound.
    bounds_hold: bool
    #: Peak / proved bound of each node on the worst-case stimulus.
    reach: dict[str, float]
    #: Floats: largest |C - float model| over all kinds (pu).
    float_diff: float

    @property
    def worst_kind(self) -> str:
        """The stimulus kind with the largest error against the float64 design."""
        return max(self.per_kind, key=lambda k: self.per_kind[k]["max_abs_error"])

    @property
    def max_abs(self) -> float:
        return float(self.per_kind[self.worst_kind]["max_abs_error"])

    @property
    def rms(self) -> float:
        return float(max(r["rms_error"] for r in self.per_kind.values()))

    @property
    def worst_reach(self) -> float | None:
        return max(self.reach.values()) if self.reach else None


def run_stimuli(s: Subject) -> StimulusRun:
    """Run every stimulus kind through each compiled copy and the reference.

    Each kind is :data:`ROWS` independent rows from a fresh state, so that the
    model runs them as one batch; the errors are against the float64 design fed
    the very codes the C saw.
    """
    ref, io = s.ref, s.io
    worst = ref.worst_case()
    length = -(-s.samples // ROWS)
    bound_of = s.proved[2] if s.proved is not None else {}
    per_kind: dict[str, dict[str, Any]] = {}
    disagree: list[str] = []
    reach: dict[str, float] = {}
    mismatches, bounds_ok, float_diff = 0, True, 0.0
    for kind in stimuli.KINDS:
        if kind == "worst_case" and worst is None:
            continue
        xs = stimuli.stimulus_batch(kind, ROWS, length, ref.sample_time, worst)
        x = io.codes(xs * ref.input_full_scale)
        outs = [np.stack([c.run(row) for row in x]) for c in s.compiled]
        if not all(np.array_equal(o, outs[0]) for o in outs[1:]):
            disagree.append(kind)
        y = outs[0]
        rec = _error_record(s, x, y)
        if ref.implementation is not None and io.fixed:
            differ, peaks = _compare_fixed(ref, x, y, rec, bound_of)
            scale = _linear_range_scale(s, xs)
            if scale < 1.0:  # cost-first q31: errors and bounds on the stimulus in range
                x_in = io.codes(xs * (scale * ref.input_full_scale))
                outs_in = [np.stack([c.run(row) for row in x_in]) for c in s.compiled]
                if not all(np.array_equal(o, outs_in[0]) for o in outs_in[1:]):
                    disagree.append(f"{kind} (in range)")
                y_in = outs_in[0]
                full = rec
                rec = _error_record(s, x_in, y_in)
                # the peaks (the worst-case reach) stay those of the full-scale stimulus:
                # it still drives the earlier sections to their bounds, and the last
                # section into its saturation
                more, _ = _compare_fixed(ref, x_in, y_in, rec, bound_of)
                differ += more
                # at full scale every node but the saturating last section's keeps its proof
                last = f"s{len(ref.implementation.sections) - 1}."
                rec["nodes_over_bound"] = sorted(
                    set(rec["nodes_over_bound"])
                    | {k for k in full["nodes_over_bound"] if not k.startswith((last, "out"))}
                )
                rec["bit_exact"] = rec["bit_exact"] and full["bit_exact"]
                rec["linear_range_scale"] = scale
                rec["full_scale_max_abs_error"] = full["max_abs_error"]
            mismatches += differ
            bounds_ok &= not rec["nodes_over_bound"]
            if kind == "worst_case":
                reach = {k: v / bound_of[k] for k, v in peaks.items() if bound_of.get(k)}
        elif ref.implementation is not None:
            d = np.abs(np.asarray(ref.simulate(x), dtype=float) - np.asarray(y, dtype=float))
            rec["float_model_max_diff_pu"] = float(np.max(d))
            float_diff = max(float_diff, rec["float_model_max_diff_pu"])
        per_kind[kind] = rec
    return StimulusRun(
        per_kind=per_kind,
        disagree=tuple(disagree),
        bit_exact=(mismatches == 0) if io.fixed else None,
        mismatches=mismatches,
        bounds_hold=bounds_ok,
        reach=reach,
        float_diff=float_diff,
    )


#: Where a cost-first filter's last section may saturate, the float64 design output's peak
#: on the scaled stimulus, as a fraction of the output full scale.
LINEAR_RANGE = 0.9


def _linear_range_scale(s: Subject, xs: np.ndarray) -> float:
    """1, or the factor that keeps a cost-first filter's design output inside full scale.

    The cost-first plan (:mod:`recgen.fixedpoint.costfirst`) folds the output gain into
    its last section, so beyond full scale that section's recursion saturates and the
    output is no longer the clamped design: its error and bound checks read the stimulus
    scaled into the linear range (the full-scale one is still checked bit for bit).
    """
    impl = s.ref.implementation
    if impl is None or not is_folded(impl):
        return 1.0
    if not analyse_bounds(impl).output_saturation_possible:
        return 1.0
    peak = float(np.max(np.abs(signal.sosfilt(s.ref.sos, xs * s.ref.input_full_scale))))
    limit = LINEAR_RANGE * impl.output_full_scale
    return 1.0 if peak <= limit else limit / peak


def _error_record(s: Subject, x: np.ndarray, y: np.ndarray) -> dict[str, Any]:
    """One stimulus kind's errors against the float64 design (pu, and LSB for fixed point)."""
    io, fixed = s.io, s.fixed
    stats = checks.error_stats(
        io.output_pu(y).ravel(), s.ref.design_output(io.input_pu(x), fixed).ravel(), s.lsb
    )
    return {
        "samples": int(x.size),
        "rows": ROWS,
        "max_abs_error": stats.max_abs,
        "rms_error": stats.rms,
        "max_error_lsb": stats.max_lsb if fixed else None,
        "rms_error_lsb": stats.rms_lsb if fixed else None,
        "mean_error_lsb": stats.mean_lsb if fixed else None,
    }


def _compare_fixed(
    ref: Reference,
    x: np.ndarray,
    y: np.ndarray,
    rec: dict[str, Any],
    bound_of: Mapping[str, int | float],
) -> tuple[int, dict[str, int]]:
    """C against the traced integer model: bit-exactness and nodes over bound into ``rec``.

    Returns the number of mismatching samples and each node's peak.
    """
    model, peaks = ref.simulate_traced(x)
    mism = np.argwhere(np.asarray(model, dtype=np.int64) != y.astype(np.int64))
    rec["bit_exact"] = bool(mism.size == 0)
    if mism.size:
        r0, i0 = (int(v) for v in mism[0])
        rec["first_mismatch"] = {
            "row": r0,
            "index": i0,
            "c": int(y[r0, i0]),
            "model": int(model[r0, i0]),
        }
    over = {k: v for k, v in peaks.items() if k in bound_of and v > bound_of[k]}
    rec["nodes_over_bound"] = sorted(over)
    return int(mism.shape[0]), peaks
