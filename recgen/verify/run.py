"""Verify a generated directory: rebuild, compile, run every check, collect the results.

:func:`verify_directory` takes a folder written by ``recgen generate`` (one
variant with its ``manifest.json``, or a parent of several variant folders),
checks the files against the manifest's sha256s, compiles them with every
requested compiler under the strict flags, and measures each filter:

=====================  ======================================================
check                  pass rule
=====================  ======================================================
files                  sha256 of every file equals the manifest's
crc32                  ``<PREFIX>_COEFF_CRC32`` equals the manifest's crc32
bit_exact              fixed point: C == integer model on every sample of
                       every stimulus kind (random, steps, impulses, chirp,
                       worst case), each ``samples`` long
compilers_agree        every compiler produces the same output bits
fr                     sine-fit response vs the discrete design's response
                       to the very input codes the C saw (so a tone's own
                       quantisation is no error), :data:`FR_POINTS`
                       log-spaced points from 0.5 Hz to 0.45 fs: f64/f32/q31
                       within :data:`FR_TOLERANCE`; q15 within
                       :data:`FR_TOLERANCE_Q15` (acceptance tolerances)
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
is what the C must match exactly. Every failed check adds one sentence to
``failures`` (:mod:`recgen.verify.results`).
"""

from __future__ import annotations

import hashlib
import math
import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from recgen import stimuli, swap
from recgen.atomic import path_errors
from recgen.errors import InputError
from recgen.manifest import MANIFEST, Manifest, read_manifest
from recgen.verify import checks, float_bounds
from recgen.verify.build import (
    BuildError,
    FilterApi,
    compile_filters,
    find_compiler,
    usable_compilers,
)
from recgen.verify.float_bounds import FloatErrorModel
from recgen.verify.reference import Reference
from recgen.verify.results import pu_text, sentence

__all__ = [
    "FR_POINTS",
    "FR_TOLERANCE",
    "FR_TOLERANCE_Q15",
    "LIMIT_CYCLE_BOUND_LSB",
    "DEFAULT_SAMPLES",
    "VariantDir",
    "find_variant_dirs",
    "verify_directory",
    "verify_variant",
]

FR_POINTS = 60
#: (dB, deg) for f64, f32 and q31.
FR_TOLERANCE = (0.01, 0.1)
#: (dB, deg) for q15: 16-bit data puts the noise floor near -90 dB of full scale.
FR_TOLERANCE_Q15 = (0.5, 3.0)
#: Zero-input residual allowed after a full-scale impulse, in output LSB.
LIMIT_CYCLE_BOUND_LSB = 1.0
#: Samples per stimulus kind.
DEFAULT_SAMPLES = 100_000
#: Rows (independent runs from a fresh state) each stimulus kind is split into.
ROWS = 20
#: The worst-case input must drive some node to at least this share of its proved bound.
WORST_CASE_REACH = 0.9

_FLOAT_BITS = {"f64": 52, "f32": 23}
_WORD_BITS = {"q31": 31, "q15": 15}


@dataclass(frozen=True)
class VariantDir:
    """A variant folder and its manifest: the parsed JSON and the typed record."""

    path: Path
    manifest: dict
    record: Manifest | None = None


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
            dirs = sorted(d for d in root.iterdir() if (d / MANIFEST).exists())
        except OSError as exc:
            raise InputError(f"{root}: cannot list it ({exc.strerror})") from None
    if not dirs:
        raise InputError(
            f"{root} holds no {MANIFEST} (nor do its sub-folders): "
            "pass a folder written by recgen generate"
        )
    return [VariantDir(d, *read_manifest(d)) for d in dirs]


def _lsb(variant: str, out_fs: float) -> float:
    """One output LSB in pu (floats: one ulp of the output full scale)."""
    bits = _WORD_BITS.get(variant, _FLOAT_BITS.get(variant))
    return out_fs * 2.0**-bits


@dataclass
class _Io:
    """pu <-> C-type conversion of one filter's input and output."""

    variant: str
    in_fs: float
    out_fs: float

    @property
    def fixed(self) -> bool:
        return self.variant in _WORD_BITS

    def codes(self, x_pu: np.ndarray) -> np.ndarray:
        """pu -> C samples (fixed point: scaled by the input full scale, rounded, saturated)."""
        if self.fixed:
            return stimuli.to_codes(np.asarray(x_pu) / self.in_fs, self.variant)
        return stimuli.to_codes(x_pu, self.variant)

    def input_pu(self, codes: np.ndarray) -> np.ndarray:
        """C input samples -> pu (what the filter actually saw)."""
        if self.fixed:
            return stimuli.from_codes(codes, self.variant) * self.in_fs
        return np.asarray(codes, dtype=float)

    def output_pu(self, codes: np.ndarray) -> np.ndarray:
        """C output samples -> pu."""
        if self.fixed:
            return stimuli.from_codes(codes, self.variant) * self.out_fs
        return np.asarray(codes, dtype=float)


@dataclass
class FilterResult:
    """Everything measured on one filter of one variant (JSON-ready via :meth:`as_dict`)."""

    name: str
    variant: str
    header: str
    compilers: list[str]
    checks: dict[str, bool] = field(default_factory=dict)
    data: dict = field(default_factory=dict)
    failures: list[str] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return all(self.checks.values()) and not self.failures

    def as_dict(self) -> dict:
        """The JSON record: the contract's fields first, then details."""
        return {
            "name": self.name,
            "variant": self.variant,
            "header": self.header,
            "compilers": self.compilers,
            "passed": self.passed,
            **self.data,
            "checks": dict(self.checks),
            "failures": list(self.failures),
        }


def _fail(
    res: FilterResult, check: str, ok: bool, what: str, meaning: str = "", change: str = ""
) -> None:
    """Record ``check``'s verdict; a failure adds one sentence (see :mod:`.results`)."""
    res.checks[check] = bool(ok) and res.checks.get(check, True)
    if not ok:
        res.failures.append(
            sentence(
                res.name,
                res.variant,
                check,
                what,
                meaning or _MEANING[check],
                change or _CHANGE[check],
            )
        )


#: What a failed check means, and what to change (for the checks whose call gives none).
_MEANING = {
    "files": "the folder is not what recgen generated",
    "compile": "the generated C does not build under the strict flags",
    "crc32": "the coefficient table in the header is not the one the manifest describes",
    "defines": "the header's sample time or full scales disagree with the manifest",
    "compilers_agree": "the C's result depends on the compiler (undefined or "
    "implementation-defined behaviour, or floating-point contraction)",
    "bit_exact": "the compiled C does not compute what the integer model of docs/arithmetic.md "
    "computes",
    "error_bound": "the output is far from the float64 design, more than rounding explains",
    "fr": "the compiled filter's frequency response departs from the discrete design",
    "overflow_free": "some input within full scale could overflow an accumulator or a section",
    "bounds_hold": "a node went beyond the bound the overflow proof computed for it",
    "worst_case_reach": "the worst-case input did not reach its node's bound, so the proof "
    "was not exercised",
}
_CHANGE = {
    "files": "regenerate the folder with recgen generate (do not edit generated files)",
    "compile": "see the compiler log above; report it as a recgen bug with the drive file",
    "crc32": "regenerate the folder with recgen generate",
    "defines": "regenerate the folder with recgen generate",
    "compilers_agree": "report it as a recgen bug with the drive file and both compiler versions",
    "bit_exact": "report it as a recgen bug with the drive file",
    "error_bound": "use a wider word (q31) or lower the input full scale "
    "(rec.input_full_scale) so that the signal uses more of the word",
    "fr": "use a wider word (q31 instead of q15), or move the filter's poles away from the "
    "unit circle (less sharp notch, shorter sample time)",
    "overflow_free": "raise rec.output_full_scale or lower rec.input_full_scale",
    "bounds_hold": "report it as a recgen bug with the drive file",
    "worst_case_reach": "report it as a recgen bug with the drive file",
}


def _file_checks(vd: VariantDir) -> list[str]:
    """Manifest sha256 mismatches and missing files (empty when all match)."""
    problems = []
    for name, digest in sorted(vd.manifest.get("files", {}).items()):
        path = vd.path / name
        if not path.is_file():
            problems.append(f"{name} is missing")
        elif hashlib.sha256(path.read_bytes()).hexdigest() != digest:
            problems.append(f"{name} differs from the manifest's sha256")
    return problems


def verify_variant(
    vd: VariantDir,
    compilers: tuple[str, ...] = ("gcc", "clang"),
    samples: int = DEFAULT_SAMPLES,
    work_dir: Path | None = None,
) -> tuple[list[FilterResult], list[dict]]:
    """Compile and check one variant folder; returns per-filter results and compiler notes."""
    m = vd.manifest
    variant = m["variant"]
    entries = m["filters"]
    apis = [FilterApi(e["name"], variant, e["header"], e["source"]) for e in entries]
    extra = tuple(m.get("runtime_sources", ()))
    notes: list[dict] = []
    builds = []
    swap.sweep_scratch(Path(work_dir or tempfile.gettempdir()), "verify")  # killed runs' scratch
    with tempfile.TemporaryDirectory(prefix=swap.scratch_prefix("verify"), dir=work_dir) as tmp:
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
                name=entry["name"],
                variant=variant,
                header=entry["header"],
                compilers=[b.compiler_version for b in builds],
            )
            _fail(res, "files", not file_problems, "; ".join(file_problems) + " (sha256 check)")
            failed = [n["compiler"] for n in notes if n["status"] == "failed"]
            _fail(
                res,
                "compile",
                not failed and bool(builds),
                f"the C did not compile with {', '.join(failed)}"
                if failed
                else "no compiler found",
            )
            if builds:
                _check_filter(
                    res, entry, variant, [b.filters[entry["name"]] for b in builds], samples
                )
            results.append(res)
    return results, notes


def _check_filter(res: FilterResult, entry: dict, variant: str, compiled: list, n: int) -> None:
    """Run every numeric check of one filter on each compiled copy."""
    ref = Reference.from_manifest(entry, variant)
    io = _Io(variant, ref.input_full_scale, ref.output_full_scale)
    c0 = compiled[0]
    # Header #defines against the manifest.
    _fail(
        res,
        "crc32",
        all(c.coeff_crc32 == int(entry["crc32"]) for c in compiled),
        f"the header's CRC {c0.coeff_crc32:#010x} is not the manifest's "
        f"{int(entry['crc32']):#010x}",
    )
    _fail(
        res,
        "defines",
        all(
            math.isclose(c.sample_time_s, ref.sample_time, rel_tol=1e-12)
            and math.isclose(c.input_full_scale_pu, ref.input_full_scale, rel_tol=1e-12)
            and math.isclose(c.output_full_scale_pu, ref.output_full_scale, rel_tol=1e-12)
            for c in compiled
        ),
        "sample time or full scales differ from the manifest",
    )
    lsb = _lsb(variant, ref.output_full_scale)

    # Time-domain stimuli: bit-exactness and error against the float64 design. Each kind
    # is ROWS independent rows from a fresh state, so the model runs them as one batch.
    worst = ref.worst_case()
    rows = ROWS
    length = -(-n // rows)
    per_kind = {}
    bit_exact = True if io.fixed else None
    agree = True
    bounds_hold = True
    reach: dict[str, float] = {}
    proved = ref.bounds()
    bound_of = proved[2] if proved is not None else {}
    float_diff = 0.0
    for kind in stimuli.KINDS:
        if kind == "worst_case" and worst is None:
            continue
        xs = stimuli.stimulus_batch(kind, rows, length, ref.sample_time, worst)
        x = io.codes(xs * ref.input_full_scale)
        outs = [np.stack([c.run(row) for row in x]) for c in compiled]
        agree &= all(np.array_equal(o, outs[0]) for o in outs[1:])
        y = outs[0]
        stats = checks.error_stats(
            io.output_pu(y).ravel(), ref.design_output(io.input_pu(x), io.fixed).ravel(), lsb
        )
        rec = {
            "samples": int(x.size),
            "rows": rows,
            "max_abs_error": stats.max_abs,
            "rms_error": stats.rms,
            "max_error_lsb": stats.max_lsb if io.fixed else None,
            "rms_error_lsb": stats.rms_lsb if io.fixed else None,
            "mean_error_lsb": stats.mean_lsb if io.fixed else None,
        }
        if ref.implementation is not None:
            if io.fixed:
                model, peaks = ref.simulate_traced(x)
            else:
                model, peaks = ref.simulate(x), {}
            if io.fixed:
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
                    bit_exact = False
                over = {k: v for k, v in peaks.items() if k in bound_of and v > bound_of[k]}
                rec["nodes_over_bound"] = sorted(over)
                bounds_hold &= not over
                if kind == "worst_case":
                    reach = {k: v / bound_of[k] for k, v in peaks.items() if bound_of.get(k)}
            else:
                d = np.abs(np.asarray(model, dtype=float) - np.asarray(y, dtype=float))
                rec["float_model_max_diff_pu"] = float(np.max(d))
                float_diff = max(float_diff, rec["float_model_max_diff_pu"])
        per_kind[kind] = rec
    _fail(
        res,
        "compilers_agree",
        agree,
        "the compilers produced different output bits on the same input",
    )
    if io.fixed:
        _fail(
            res,
            "bit_exact",
            bool(bit_exact),
            "the C's output differs from the integer model's on the "
            + ", ".join(k for k, r in per_kind.items() if not r.get("bit_exact", True))
            + " stimulus (first mismatch in verify.json)",
        )
    worst_kind = max(per_kind, key=lambda k: per_kind[k]["max_abs_error"])
    max_abs = per_kind[worst_kind]["max_abs_error"]
    rms = max(r["rms_error"] for r in per_kind.values())
    error_bound_pu = None
    if io.fixed:
        # Derived: the stored words' impulse response against the design's, times the
        # largest input, plus every rounding (B LSB), plus 1 LSB where the output saturates
        # (the largest word is full scale - 1 LSB, the reference clips at full scale);
        # the clamp is a contraction.
        error_bound_pu = (
            checks.coefficient_error_l1(ref.sos, ref.implementation.quantised_sos())
            * ref.input_full_scale
            + (ref.rounding_bound_lsb() + 1.0) * lsb
        )
        _fail(
            res,
            "error_bound",
            max_abs <= error_bound_pu,
            f"the largest error against the float64 design is {pu_text(max_abs, lsb)} on the "
            f"{worst_kind} stimulus, above the bound {pu_text(error_bound_pu, lsb)} "
            "(||h_design - h_stored||_1 x input full scale + B LSB of rounding + 1 LSB of "
            "saturation)",
        )

    # Frequency response by sine fits against the discrete design.
    freqs = checks.fr_frequencies(ref.sample_time, FR_POINTS)
    href = ref.discrete_response(freqs)
    limit = ref.output_limit
    amps = np.minimum(0.9 * ref.input_full_scale, 0.5 * limit / np.maximum(np.abs(href), 1e-12))
    settle = checks.settle_samples(ref.max_pole_radius, 1e-13 if variant == "f64" else 1e-9)
    fr = None
    fr_meas = None

    def design_pu(x_pu):
        # The design's response to the input the C actually saw (its codes): the tone's
        # own quantisation (a few codes at a high-gain frequency) is no error of the filter.
        return ref.design_output(io.input_pu(io.codes(x_pu)), io.fixed)

    h_seen = checks.sine_fit_response(design_pu, freqs, ref.sample_time, amps, settle)
    for c in compiled:

        def run_pu(x_pu, c=c):
            return io.output_pu(c.run(io.codes(x_pu)))

        meas = checks.sine_fit_response(run_pu, freqs, ref.sample_time, amps, settle)
        e = checks.fr_errors(meas, h_seen, freqs)
        if fr is None or (e.max_db, e.max_deg) > (fr.max_db, fr.max_deg):
            fr, fr_meas = e, meas
    tol_db, tol_deg = FR_TOLERANCE_Q15 if variant == "q15" else FR_TOLERANCE
    _fail(
        res,
        "fr",
        fr.max_db <= tol_db and fr.max_deg <= tol_deg,
        f"the measured response is off the design by {fr.max_db:.3g} dB at "
        f"{fr.worst_db_hz:.4g} Hz and {fr.max_deg:.3g} deg at {fr.worst_deg_hz:.4g} Hz, "
        f"above the tolerance {tol_db} dB / {tol_deg} deg",
    )

    # Static overflow proof, and what the stimuli actually reached.
    if proved is None:
        overflow_free, headroom, per_node = None, None, {}
    else:
        overflow_free, per_node, _, headroom = proved
    worst_reach = max(reach.values()) if reach else None
    if io.fixed:
        _fail(
            res,
            "overflow_free",
            bool(overflow_free),
            "the bound analysis found a possible overflow"
            + (f" (headroom {headroom:.3g} bits, need >= 0)" if headroom is not None else ""),
        )
        _fail(
            res,
            "bounds_hold",
            bounds_hold,
            "the stimuli drove beyond its proved bound the node(s) "
            + ", ".join(
                sorted({k for r in per_kind.values() for k in r.get("nodes_over_bound", [])})
            ),
        )
        _fail(
            res,
            "worst_case_reach",
            worst_reach is not None and worst_reach >= WORST_CASE_REACH,
            f"the worst-case input reached only {worst_reach} of the proved bound "
            f"(need at least {WORST_CASE_REACH})",
        )

    # Zero-input limit cycle after a full-scale impulse.
    lc_settle = _decay_samples(ref, lsb, io.fixed)
    imp = np.zeros(lc_settle + 20_000)
    imp[0] = ref.input_full_scale
    xi = io.codes(imp)
    rounding = ref.rounding_bound_lsb()
    fem = None if io.fixed else FloatErrorModel(ref.implementation)
    if io.fixed:
        bound = max(LIMIT_CYCLE_BOUND_LSB, math.floor(rounding)) if rounding else 1.0
        formula = "max(1, floor(B)) LSB, B = sum of max|rounding| ||h||_1 (exact worst case)"
    else:
        x0 = float(io.input_pu(xi[:1])[0])
        bound = fem.limit_cycle_bound(x0, lc_settle, imp.size) / lsb
        formula = float_bounds.TAIL_FORMULA
    lcs = [checks.limit_cycle(io.output_pu(c.run(xi)), lsb, lc_settle, bound) for c in compiled]
    lc = max(lcs, key=lambda r: r.max_lsb)
    lc_unit = lsb if io.fixed else None
    _fail(
        res,
        "limit_cycle",
        lc.passed,
        f"the output {lc.settle} samples after a full-scale impulse with zero input is "
        f"{pu_text(lc.max_lsb * lsb, lc_unit)}, above the bound "
        f"{pu_text(lc.bound_lsb * lsb, lc_unit)} ({formula})",
        "the filter holds a self-sustained oscillation (limit cycle) or decays slower than "
        "its poles allow",
        "move the poles in from the unit circle (more damping, a shorter sample time) or use "
        "a wider word (q31 instead of q15)",
    )

    # init_steady: constant input -> constant output equal to DC gain x input.
    steady = []
    dc = ref.dc_gain
    for frac in (0.5, -0.3, 0.05):
        x_pu = frac * min(ref.input_full_scale, 0.8 * limit / max(abs(dc), 1e-12))
        xs = io.codes(np.full(5000, x_pu))
        xin = xs[0].item()
        x_seen = float(io.input_pu(xs[:1])[0])
        if io.fixed:
            dc_stored, bound_lsb = checks.steady_bound_lsb(ref.implementation)
            expect, dc_bound_pu = dc_stored * x_seen, bound_lsb * lsb
        else:
            expect, dc_bound_pu = fem.steady(x_seen)
        for c in compiled:
            ys = io.output_pu(c.run(xs, steady=xin))
            y0, dev = checks.steady_output(ys)
            err = float(np.max(np.abs(ys - expect)))
            steady.append(
                {
                    "input_pu": x_seen,
                    "output_pu": y0,
                    "expected_pu": expect,
                    "max_deviation_pu": dev,
                    "dc_error_pu": err,
                    "dc_error_bound_pu": dc_bound_pu,
                    "max_deviation_bound_pu": None if dc_bound_pu is None else 2.0 * dc_bound_pu,
                    "max_deviation_lsb": dev / lsb if io.fixed else None,
                    "dc_error_lsb": err / lsb if io.fixed else None,
                }
            )
    dev_bound = dc_bound = None
    st_ok = all(
        s["max_deviation_pu"] <= s["max_deviation_bound_pu"]
        and s["dc_error_pu"] <= s["dc_error_bound_pu"]
        for s in steady
    )
    if io.fixed:
        dc_bound = steady[0]["dc_error_bound_pu"] / lsb
        dev_bound = 2.0 * dc_bound
        st_formula = (
            "B + T LSB about x times the exact DC gain of the stored words: B the rounding "
            "bound, T = sum_i (||H_>i g||_1 + (|a1+a2| + |a2|) ||H_>i g / A_i||_1) the "
            "transient of a one-LSB steady-state offset; movement <= 2 (B + T)"
        )
    else:
        st_formula = float_bounds.DC_FORMULA + "; movement <= 2 B_dc"
    unit = lsb if io.fixed else None
    worst = max(steady, key=lambda s: s["dc_error_pu"] / max(s["dc_error_bound_pu"], 1e-300))
    what = (
        f"for {worst['input_pu']:.3g} pu in, the output is {pu_text(worst['dc_error_pu'], unit)} "
        "off the exact DC gain of the stored coefficients times the input (bound "
        f"{pu_text(worst['dc_error_bound_pu'], unit)}: {st_formula}) and moved by "
        f"{pu_text(worst['max_deviation_pu'], unit)} "
        f"(bound {pu_text(worst['max_deviation_bound_pu'], unit)})"
    )
    _fail(
        res,
        "init_steady",
        st_ok,
        what,
        "enabling the filter with init_steady would not be bumpless",
        "report this as a recgen bug with the drive file (the steady state is computed from "
        "the stored words and should hold to rounding)",
    )

    res.data.update(
        {
            "bit_exact": bit_exact,
            "samples": int(sum(r["samples"] for r in per_kind.values())),
            "samples_per_kind": n,
            "max_abs_error": max_abs,
            "rms_error": rms,
            "rms_error_lsb": rms / lsb if io.fixed else None,
            "max_error_lsb": max_abs / lsb if io.fixed else None,
            "error_bound_pu": error_bound_pu,
            "lsb_pu": lsb if io.fixed else None,
            "unit_roundoff": None if io.fixed else float_bounds.UNIT_ROUNDOFF[variant],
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
            # From generation (recgen.pipeline): what discretisation and quantisation did.
            "discretisation": entry.get("discretisation"),
            "quantisation": entry.get("quantisation"),
            "overflow_free": overflow_free,
            "bounds_hold": bounds_hold if io.fixed else None,
            "worst_case_reach": worst_reach,
            "worst_case_reach_per_node": reach,
            "float_model_max_diff_pu": None if io.fixed else float_diff,
            "headroom_bits": headroom,
            "headroom_bits_per_node": per_node,
            "limit_cycle": {
                "rounding_error_bound_lsb": rounding,
                "max_pu": lc.max_lsb * lsb,
                "bound_pu": lc.bound_lsb * lsb,
                "formula": formula,
                "settle_samples": lc.settle,
                "window": lc.window,
                "bound_lsb": lc.bound_lsb if io.fixed else None,
                "max_lsb": lc.max_lsb if io.fixed else None,
                "last_nonzero_sample": lc.last_nonzero,
                "passed": lc.passed,
            },
            "init_steady": {
                "cases": steady,
                "max_deviation_bound_lsb": dev_bound,
                "dc_error_bound_lsb": dc_bound,
                "formula": st_formula,
                "passed": st_ok,
            },
            "stimuli": per_kind,
        }
    )


def _decay_samples(ref: Reference, lsb: float, fixed: bool) -> int:
    """Samples for a full-scale impulse response to decay below 1/2 LSB (floats: 1e-12 FS)."""
    peak = max(ref.impulse_peak, 1e-300)
    target = 0.5 * lsb if fixed else 1e-12 * ref.output_full_scale
    return checks.settle_samples(ref.max_pole_radius, min(1.0, target / peak) * 0.5)


def verify_directory(
    path: str | Path,
    compilers: tuple[str, ...] = ("gcc", "clang"),
    samples: int = DEFAULT_SAMPLES,
    *,
    every_compiler: bool = False,
    progress=None,
) -> dict:
    """Verify every variant under ``path``; returns the JSON-ready report.

    InputError (before any compile) for a folder or manifest that cannot be
    verified and when none of ``compilers`` (with ``every_compiler``: one of
    them) is installed. ``progress`` (a :class:`recgen.progress.Progress`) times the
    compile-and-check stage.
    """
    report: dict = {"directory": str(Path(path)), "filters": [], "compilers": [], "variants": []}
    dirs = find_variant_dirs(path)
    usable_compilers(tuple(compilers), every=every_compiler)
    # two variants at a time: one compiles (gcc, clang: no GIL) while the other is checked
    with ThreadPoolExecutor(max_workers=2) as pool:
        if progress is None:
            done = list(pool.map(lambda vd: verify_variant(vd, compilers, samples), dirs))
        else:
            with progress.stage(f"compile and check {len(dirs)} variant folder(s)"):
                done = list(pool.map(lambda vd: verify_variant(vd, compilers, samples), dirs))
    for vd, (results, notes) in zip(dirs, done, strict=True):
        report["variants"].append(
            {
                "path": str(vd.path),
                "variant": vd.manifest["variant"],
                "design_sha256": vd.manifest.get("design_sha256"),
            }
        )
        report["compilers"].extend({**n, "variant": vd.manifest["variant"]} for n in notes)
        report["filters"].extend(r.as_dict() for r in results)
    report["passed"] = bool(report["filters"]) and all(f["passed"] for f in report["filters"])
    return report
