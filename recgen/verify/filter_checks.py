"""One small function per verification check of one filter, each returning a :class:`Check`.

:func:`recgen.verify.run.verify_variant` compiles a variant folder and, per
filter, builds a :class:`~recgen.verify.subject.Subject` (the manifest entry,
its bit-exact :class:`~recgen.verify.reference.Reference`, the compiled
copies), runs the time-domain stimuli once
(:func:`~recgen.verify.subject.run_stimuli`) and calls the checks below in
the order the report lists them. Each check compares one measured number with
one derived bound and says so in a :class:`~recgen.verify.results.Check`; the
numbers the JSON report keeps beyond that travel in ``Check.details``.
:func:`filter_data` assembles the per-filter record of ``verify.json``.

The pass rules are tabulated in :mod:`recgen.verify.run`; the numeric
building blocks (sine fits, error statistics, the rounding and steady-state
bounds) are in :mod:`recgen.verify.checks`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from recgen.core.formats import format_of
from recgen.verify import checks, float_bounds
from recgen.verify.reference import Reference
from recgen.verify.results import Check, make_check, pu_text
from recgen.verify.subject import StimulusRun, Subject

if TYPE_CHECKING:
    from recgen.verify.build import CompiledFilter

__all__ = [
    "FR_POINTS",
    "FR_TOLERANCE",
    "LIMIT_CYCLE_BOUND_LSB",
    "WORST_CASE_REACH",
    "files",
    "compiles",
    "crc32",
    "caused_by_edit",
    "defines",
    "compilers_agree",
    "bit_exact",
    "error_bound",
    "frequency_response",
    "overflow_free",
    "bounds_hold",
    "worst_case_reach",
    "limit_cycle",
    "init_steady",
    "filter_data",
]

#: Log-spaced frequency-response points from 0.5 Hz to 0.45 fs.
FR_POINTS = 60
#: (dB, deg) for f64, f32 and q31 (a format's own ``response_tolerance`` replaces it:
#: q15's 16-bit data puts the noise floor near -90 dB of full scale).
FR_TOLERANCE = (0.01, 0.1)
#: Zero-input residual allowed after a full-scale impulse, in output LSB.
LIMIT_CYCLE_BOUND_LSB = 1.0
#: The worst-case input must drive some node to at least this share of its proved bound.
WORST_CASE_REACH = 0.9


# --------------------------------------------------------------------------- the folder


def files(filter_name: str, variant: str, problems: list[str]) -> Check:
    """Every file of the folder is there with the manifest's sha256 (``problems``: which not)."""
    return make_check(
        filter_name,
        variant,
        "files",
        not problems,
        "; ".join(problems) + ": regenerate or restore it (sha256 check)",
        measured=len(problems),
        bound=0,
        formula="files missing or differing from the manifest's sha256",
    )


def compiles(filter_name: str, variant: str, failed: list[str], built: bool) -> Check:
    """The C compiled under the strict flags with every compiler found (at least one)."""
    return make_check(
        filter_name,
        variant,
        "compile",
        not failed and built,
        f"the C did not compile with {', '.join(failed)}" if failed else "no compiler found",
        measured=len(failed),
        bound=0,
        formula="compilers that failed under the strict flags (at least one must run)",
    )


# --------------------------------------------------------------------------- header


def crc32(s: Subject) -> Check:
    """``<prefix>_coeff_crc32()`` and ``<PREFIX>_COEFF_CRC32`` equal the manifest's crc32.

    The function reads the compiled table, so an edited coefficient word shows here
    (the define alone would not change with it).
    """
    expected = int(s.entry.crc32)
    source = getattr(s.entry, "source", f"{s.name}.c")
    c0 = s.compiled[0]
    tables = [c.table_crc32 for c in s.compiled]
    bad_table = next((t for t in tables if t is not None and t != expected), None)
    if any(t is None for t in tables):
        what = (
            f"{source} has no {s.name}_coeff_crc32(): {source} differs from its manifest: "
            "regenerate or restore it"
        )
    elif bad_table is not None:
        what = (
            f"the compiled table's CRC ({s.name}_coeff_crc32()) is {bad_table:#010x}, the "
            f"manifest's {expected:#010x}: {source} differs from its manifest: "
            "regenerate or restore it"
        )
    else:
        what = f"the header's CRC {c0.coeff_crc32:#010x} is not the manifest's {expected:#010x}"
    return s.check(
        "crc32",
        all(t == expected for t in tables) and all(c.coeff_crc32 == expected for c in s.compiled),
        what,
        measured=tables[0],
        bound=expected,
        formula=(
            "CRC-32 of the header word and the compiled coefficient table "
            "(<prefix>_coeff_crc32()) and <PREFIX>_COEFF_CRC32 == the manifest's crc32"
        ),
        details={"define": c0.coeff_crc32},
    )


def caused_by_edit(check: Check, filter_name: str, variant: str, files: list[str]) -> Check:
    """``check`` failed because ``files`` were edited: its sentence says so and names them."""
    names = " and ".join(files)
    verb = "differ" if len(files) > 1 else "differs"
    text = (
        f"{filter_name} [{variant}] {check.name}: fails because {names} {verb} from its "
        "manifest: regenerate or restore it (a result of the edit, not of recgen)."
    )
    return dataclasses.replace(check, sentence=text)


def defines(s: Subject) -> Check:
    """The header's sample time and full scales equal the manifest's (relative 1e-12)."""
    ref = s.ref
    pairs = [
        (c.sample_time_s, ref.sample_time) for c in s.compiled
    ] + [
        (c.input_full_scale_pu, ref.input_full_scale) for c in s.compiled
    ] + [
        (c.output_full_scale_pu, ref.output_full_scale) for c in s.compiled
    ]  # fmt: skip
    worst = max(abs(a - b) / max(abs(a), abs(b), 1e-300) for a, b in pairs)
    return s.check(
        "defines",
        all(math.isclose(a, b, rel_tol=1e-12) for a, b in pairs),
        "sample time or full scales differ from the manifest",
        measured=worst,
        bound=1e-12,
        formula="relative difference of sample time and full scales vs the manifest",
    )


# --------------------------------------------------------------------------- stimuli


def compilers_agree(s: Subject, run: StimulusRun) -> Check:
    """Every compiler produces the same output bits on every stimulus."""
    return s.check(
        "compilers_agree",
        not run.disagree,
        "the compilers produced different output bits on the same input",
        measured=len(run.disagree),
        bound=0,
        formula="stimulus kinds on which any compiler's output bits differ from the first's",
    )


def bit_exact(s: Subject, run: StimulusRun) -> Check:
    """Fixed point: the C equals the integer model on every sample of every stimulus."""
    return s.check(
        "bit_exact",
        bool(run.bit_exact),
        "the C's output differs from the integer model's on the "
        + ", ".join(k for k, r in run.per_kind.items() if not r.get("bit_exact", True))
        + " stimulus (first mismatch in verify.json)",
        measured=run.mismatches,
        bound=0,
        formula="samples where the C's output differs from the integer model's",
    )


def error_bound(s: Subject, run: StimulusRun) -> Check:
    """Fixed point: max |C - float64 design| within the derived bound.

    The bound is the stored words' impulse response against the design's
    (L1) times the largest input, plus every rounding (B LSB), plus 1 LSB
    where the output saturates (the largest word is full scale - 1 LSB, the
    reference clips at full scale); the clamp is a contraction.
    """
    ref, lsb = s.ref, s.lsb
    rounding = checks.rounding_bound_lsb(s.model)
    bound = (
        checks.coefficient_error_l1(ref.sos, s.model.quantised_sos()) * ref.input_full_scale
        + (rounding + 1.0) * lsb
    )
    return s.check(
        "error_bound",
        run.max_abs <= bound,
        f"the largest error against the float64 design is {pu_text(run.max_abs, lsb)} on the "
        f"{run.worst_kind} stimulus, above the bound {pu_text(bound, lsb)} "
        "(||h_design - h_stored||_1 x input full scale + B LSB of rounding + 1 LSB of "
        "saturation)",
        measured=run.max_abs,
        bound=bound,
        formula="||h_design - h_stored||_1 x input full scale + (B + 1) LSB",
    )


# --------------------------------------------------------------------------- frequency


def frequency_response(s: Subject) -> Check:
    """Sine-fit response of every compiled copy within tolerance of the discrete design.

    The design is fed the very input codes the C saw, so that a tone's own
    quantisation (a few codes at a high-gain frequency) is no error of the
    filter. The worst copy is reported, its points in ``details["fr_measured"]``.
    """
    ref, io = s.ref, s.io
    freqs = checks.fr_frequencies(ref.sample_time, FR_POINTS)
    href = ref.discrete_response(freqs)
    amps = np.minimum(
        0.9 * ref.input_full_scale, 0.5 * ref.output_limit / np.maximum(np.abs(href), 1e-12)
    )
    settle = checks.settle_samples(ref.max_pole_radius, format_of(s.variant).settle_tolerance)

    def design_pu(x_pu: NDArray[np.float64]) -> NDArray[np.float64]:
        return ref.design_output(io.input_pu(io.codes(x_pu)), io.fixed)

    h_seen = checks.sine_fit_response(design_pu, freqs, ref.sample_time, amps, settle)
    measured = []
    for c in s.compiled:

        def run_pu(x_pu: NDArray[np.float64], c: CompiledFilter = c) -> NDArray[np.float64]:
            return io.output_pu(c.run(io.codes(x_pu)))

        meas = checks.sine_fit_response(run_pu, freqs, ref.sample_time, amps, settle)
        measured.append((checks.fr_errors(meas, h_seen, freqs), meas))
    # the worst copy; of equally bad ones the first
    fr, fr_meas = max(measured, key=lambda m: (m[0].max_db, m[0].max_deg))
    tol_db, tol_deg = format_of(s.variant).response_tolerance or FR_TOLERANCE
    details = {
        "fr_max_db_error": fr.max_db,
        "fr_max_deg_error": fr.max_deg,
        "fr": {
            "points": fr.points,
            "points_in_db": fr.points_in_db,
            "floor": fr.floor,
            "f_min_hz": float(freqs[0]),
            "f_max_hz": float(freqs[-1]),
            "worst_db_hz": fr.worst_db_hz,
            "worst_deg_hz": fr.worst_deg_hz,
            "max_rel_complex_error": fr.max_rel_complex,
            "tolerance_db": tol_db,
            "tolerance_deg": tol_deg,
            "settle_samples": settle,
        },
        "fr_measured": checks.measured_points(fr_meas, freqs),
    }
    return s.check(
        "fr",
        fr.max_db <= tol_db and fr.max_deg <= tol_deg,
        f"the measured response is off the design by {fr.max_db:.3g} dB at "
        f"{fr.worst_db_hz:.4g} Hz and {fr.max_deg:.3g} deg at {fr.worst_deg_hz:.4g} Hz, "
        f"above the tolerance {tol_db} dB / {tol_deg} deg",
        measured=fr.max_db,
        bound=tol_db,
        formula=f"sine-fit |H_C| - |H_design| <= {tol_db} dB and phase <= {tol_deg} deg",
        details=details,
    )


# --------------------------------------------------------------------------- overflow


def overflow_free(s: Subject) -> Check:
    """Fixed point: the static bound analysis proves no node overflows."""
    ok, headroom = (None, None) if s.proved is None else (s.proved[0], s.proved[3])
    return s.check(
        "overflow_free",
        bool(ok),
        "the bound analysis found a possible overflow"
        + (f" (headroom {headroom:.3g} bits, need >= 0)" if headroom is not None else ""),
        measured=headroom,
        bound=0.0,
        formula="least headroom in bits of any node's proved L1 bound within its word",
    )


def bounds_hold(s: Subject, run: StimulusRun) -> Check:
    """Fixed point: no stimulus drove a node beyond the bound the proof computed for it."""
    over = sorted({k for r in run.per_kind.values() for k in r.get("nodes_over_bound", [])})
    return s.check(
        "bounds_hold",
        run.bounds_hold,
        "the stimuli drove beyond its proved bound the node(s) " + ", ".join(over),
        measured=len(over),
        bound=0,
        formula="nodes whose peak on any stimulus exceeds its proved bound",
    )


def worst_case_reach(s: Subject, run: StimulusRun) -> Check:
    """Fixed point: the worst-case input drives some node close to its proved bound."""
    reach = run.worst_reach
    return s.check(
        "worst_case_reach",
        reach is not None and reach >= WORST_CASE_REACH,
        f"the worst-case input reached only {reach} of the proved bound "
        f"(need at least {WORST_CASE_REACH})",
        measured=reach,
        bound=WORST_CASE_REACH,
        formula="largest node peak / proved bound on the worst-case stimulus (at least)",
    )


# ------------------------------------------------------------- zero and constant input


def _decay_samples(ref: Reference, lsb: float, fixed: bool) -> int:
    """Samples for a full-scale impulse response to decay below 1/2 LSB (floats: 1e-12 FS)."""
    peak = max(ref.impulse_peak, 1e-300)
    target = 0.5 * lsb if fixed else 1e-12 * ref.output_full_scale
    return checks.settle_samples(ref.max_pole_radius, min(1.0, target / peak) * 0.5)


def limit_cycle(s: Subject) -> Check:
    """Zero input after a full-scale impulse, once the slowest mode decayed: output within B.

    Fixed point: ``max(1, floor(B))`` LSB, B the L1 bound of all roundings at
    the output; floats: the linear tail plus the derived rounding bound.
    """
    ref, io, lsb = s.ref, s.io, s.lsb
    settle = _decay_samples(ref, lsb, s.fixed)
    imp = np.zeros(settle + 20_000)
    imp[0] = ref.input_full_scale
    xi = io.codes(imp)
    rounding = ref.rounding_bound_lsb()
    if s.fixed:
        bound = max(LIMIT_CYCLE_BOUND_LSB, math.floor(rounding)) if rounding else 1.0
        formula = "max(1, floor(B)) LSB, B = sum of max|rounding| ||h||_1 (exact worst case)"
    else:
        x0 = float(io.input_pu(xi[:1])[0])
        bound = s.float_errors.limit_cycle_bound(x0, settle, imp.size) / lsb
        formula = float_bounds.TAIL_FORMULA
    runs = [checks.limit_cycle(io.output_pu(c.run(xi)), lsb, settle, bound) for c in s.compiled]
    lc = max(runs, key=lambda r: r.max_lsb)
    details = {
        "limit_cycle": {
            "rounding_error_bound_lsb": rounding,
            "max_pu": lc.max_lsb * lsb,
            "bound_pu": lc.bound_lsb * lsb,
            "formula": formula,
            "settle_samples": lc.settle,
            "window": lc.window,
            "bound_lsb": lc.bound_lsb if s.fixed else None,
            "max_lsb": lc.max_lsb if s.fixed else None,
            "last_nonzero_sample": lc.last_nonzero,
            "passed": lc.passed,
        }
    }
    return s.check(
        "limit_cycle",
        lc.passed,
        f"the output {lc.settle} samples after a full-scale impulse with zero input is "
        f"{pu_text(lc.max_lsb * lsb, s.unit)}, above the bound "
        f"{pu_text(lc.bound_lsb * lsb, s.unit)} ({formula})",
        measured=lc.max_lsb * lsb,
        bound=lc.bound_lsb * lsb,
        formula=formula,
        meaning="the filter holds a self-sustained oscillation (limit cycle) or decays slower "
        "than its poles allow",
        change="move the poles in from the unit circle (more damping, a shorter sample time) or "
        "use a wider word (q31 instead of q15)",
        details=details,
    )


#: The fixed-point steady-state bound (:func:`recgen.verify.checks.steady_bound_lsb`).
STEADY_FORMULA_FIXED = (
    "B + T LSB about x times the exact DC gain of the stored words: B the rounding "
    "bound, T = sum_i (||H_>i g||_1 + (|a1+a2| + |a2|) ||H_>i g / A_i||_1) the "
    "transient of a one-LSB steady-state offset; movement <= 2 (B + T)"
)


def _steady_cases(s: Subject) -> list[dict[str, Any]]:
    """Constant inputs (0.5, -0.3, 0.05 of the usable range) after ``init_steady``, per copy."""
    ref, io, lsb = s.ref, s.io, s.lsb
    dc = ref.dc_gain
    cases = []
    for frac in (0.5, -0.3, 0.05):
        x_pu = frac * min(ref.input_full_scale, 0.8 * ref.output_limit / max(abs(dc), 1e-12))
        xs = io.codes(np.full(5000, x_pu))
        xin = xs[0].item()
        x_seen = float(io.input_pu(xs[:1])[0])
        if s.fixed:
            dc_stored, bound_lsb = checks.steady_bound_lsb(s.model)
            expect, dc_bound_pu = dc_stored * x_seen, bound_lsb * lsb
        else:
            expect, dc_bound_pu = s.float_errors.steady(x_seen)
        for c in s.compiled:
            ys = io.output_pu(c.run(xs, steady=xin))
            y0, dev = checks.steady_output(ys)
            err = float(np.max(np.abs(ys - expect)))
            cases.append(
                {
                    "input_pu": x_seen,
                    "output_pu": y0,
                    "expected_pu": expect,
                    "max_deviation_pu": dev,
                    "dc_error_pu": err,
                    "dc_error_bound_pu": dc_bound_pu,
                    "max_deviation_bound_pu": None if dc_bound_pu is None else 2.0 * dc_bound_pu,
                    "max_deviation_lsb": dev / lsb if s.fixed else None,
                    "dc_error_lsb": err / lsb if s.fixed else None,
                }
            )
    return cases


def init_steady(s: Subject) -> Check:
    """Constant input after ``init_steady``: output at DC gain x input within a derived bound.

    Every output is within the bound of the stored words' exact DC gain times
    the input, and moves by at most twice it (fixed point:
    :func:`~recgen.verify.checks.steady_bound_lsb`; floats:
    :class:`~recgen.verify.float_bounds.FloatErrorModel`).
    """
    cases = _steady_cases(s)
    ok = all(
        c["max_deviation_pu"] <= c["max_deviation_bound_pu"]
        and c["dc_error_pu"] <= c["dc_error_bound_pu"]
        for c in cases
    )
    dev_bound = dc_bound = None
    if s.fixed:
        dc_bound = cases[0]["dc_error_bound_pu"] / s.lsb
        dev_bound = 2.0 * dc_bound
        formula = STEADY_FORMULA_FIXED
    else:
        formula = float_bounds.DC_FORMULA + "; movement <= 2 B_dc"
    unit = s.unit
    worst = max(cases, key=lambda c: c["dc_error_pu"] / max(c["dc_error_bound_pu"], 1e-300))
    what = (
        f"for {worst['input_pu']:.3g} pu in, the output is {pu_text(worst['dc_error_pu'], unit)} "
        "off the exact DC gain of the stored coefficients times the input (bound "
        f"{pu_text(worst['dc_error_bound_pu'], unit)}: {formula}) and moved by "
        f"{pu_text(worst['max_deviation_pu'], unit)} "
        f"(bound {pu_text(worst['max_deviation_bound_pu'], unit)})"
    )
    details = {
        "init_steady": {
            "cases": cases,
            "max_deviation_bound_lsb": dev_bound,
            "dc_error_bound_lsb": dc_bound,
            "formula": formula,
            "passed": ok,
        }
    }
    return s.check(
        "init_steady",
        ok,
        what,
        measured=worst["dc_error_pu"],
        bound=worst["dc_error_bound_pu"],
        formula=formula,
        meaning="enabling the filter with init_steady would not be bumpless",
        change="report this as a recgen bug with the drive file (the steady state is computed "
        "from the stored words and should hold to rounding)",
        details=details,
    )


# --------------------------------------------------------------------------- the record


def filter_data(s: Subject, run: StimulusRun, found: dict[str, Check]) -> dict[str, Any]:
    """The numbers of one filter's ``verify.json`` record beyond its checks and failures."""
    fixed, lsb = s.fixed, s.lsb
    proved = s.proved
    overflow, per_node, headroom = (None, {}, None) if proved is None else (
        proved[0], proved[1], proved[3]
    )  # fmt: skip
    bound = found.get("error_bound")
    data = {
        "bit_exact": run.bit_exact,
        "samples": int(sum(r["samples"] for r in run.per_kind.values())),
        "samples_per_kind": s.samples,
        "max_abs_error": run.max_abs,
        "rms_error": run.rms,
        "rms_error_lsb": run.rms / lsb if fixed else None,
        "max_error_lsb": run.max_abs / lsb if fixed else None,
        "error_bound_pu": bound.bound if bound is not None else None,
        "lsb_pu": lsb if fixed else None,
        "unit_roundoff": None if fixed else float_bounds.UNIT_ROUNDOFF[s.variant],
        **found["fr"].details,
        # From generation (recgen.pipeline): what discretisation and quantisation did.
        "discretisation": s.entry.discretisation,
        "quantisation": s.entry.quantisation,
        "overflow_free": overflow,
        "bounds_hold": run.bounds_hold if fixed else None,
        "worst_case_reach": run.worst_reach,
        "worst_case_reach_per_node": run.reach,
        "float_model_max_diff_pu": None if fixed else run.float_diff,
        "headroom_bits": headroom,
        "headroom_bits_per_node": per_node,
        **found["limit_cycle"].details,
        **found["init_steady"].details,
        "stimuli": run.per_kind,
    }
    return data
