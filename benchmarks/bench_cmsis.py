"""Benchmark recgen's generated filters against CMSIS-DSP; writes benchmarks/results.md.

For the lab REC and notch, per variant:

* instructions per sample on the host (valgrind callgrind, counting only
  inside ``<prefix>_process`` or the CMSIS-DSP function through
  ``--toggle-collect``; the difference between two run lengths, so call and
  set-up costs cancel). recgen's C is compiled here with the strict flags at
  ``-O3``; CMSIS-DSP is the code inside the PyPI ``cmsisdsp`` wheel (its
  own build flags are read from the wheel's DWARF producer string and
  reported). Host x86-64 counts are a proxy for a Cortex-M, not cycles.
* RMS error against the float64 design (scipy ``sosfilt`` of the unquantised
  sections) on the same fixed-seed random input, scaled so the float64
  output peaks at 90 % of the output full scale (linear range for all).
* code/data size and stack use per filter from the Cortex-M cross builds
  (``CMakeLists.txt`` with ``cmake/arm-none-eabi.cmake``, the build's
  ``recgen_sizes_<variant>.json``).
* wall time of ``recgen generate`` + ``recgen verify`` for one variant
  directory (both filters) end to end.

* on Cortex-M4F, M7 and M0+: instructions and estimated cycles per sample
  of recgen's variants and of CMSIS-DSP's kernels built from their sources,
  run in the unicorn emulator (``cortexm_section.py``, :mod:`recgen.cortexm`),
  and the issue-15 goal comparison on the M4F.
* the goal table: per core, filter, variant, CMSIS kernel and CMSIS build,
  recgen's default plan and its cheapest precision plan at no more error than
  the kernel, instructions, estimated cycles, errors and code bytes side by side.

Run: ``python benchmarks/bench_cmsis.py [-o benchmarks/results.md]``. Needs
gcc, valgrind, cmake, arm-none-eabi-gcc, the ``cmsisdsp`` and ``unicorn``
packages and the cmsisdsp sdist (``.ci/run`` shows the ``pip download``).
tests/cortexm/test_cortexm.py recomputes a subset of the Cortex-M table and fails
when a committed line differs.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from cortexm_section import cortexm_lines, goal_lines, goal_table_lines, plan_costs

from recgen.core.names import VARIANTS
from recgen.cortexm.cmsis import SHIPPED_FLAGS, find_sdist, sdist_dir
from recgen.cortexm.table import lab_implementations, size_line
from recgen.fixedpoint.plans import BENCH_HEADROOM, bench_input, rms_error
from recgen.verify.build import STRICT_FLAGS

REPO = Path(__file__).resolve().parent.parent
LENGTHS = (2000, 12000)  # two run lengths: fixed costs cancel in the difference
SEED = 20010615
HEADROOM = BENCH_HEADROOM  # float64 output peak as a fraction of the output limit
F64_ROUNDING_PU = 1e-13  # below this RMS, f64 differences are rounding noise, not accuracy

#: recgen variant -> CMSIS-DSP functions compared with it (first: the reference for the ratio)
CMSIS = {
    "f64": ("arm_biquad_cascade_df2T_f64",),
    "f32": ("arm_biquad_cascade_df2T_f32",),
    "q31": ("arm_biquad_cascade_df1_q31", "arm_biquad_cas_df1_32x64_q31"),
    "q15": ("arm_biquad_cascade_df1_q15",),
}
CORES = {
    "cortex-m4f": ("f32", "q31", "q15"),
    "cortex-m3": ("q31", "q15"),
    "cortex-m0plus": ("q31", "q15"),
}

_HARNESS = r"""
#include <stdio.h>
#include <stdlib.h>
#include "{prefix}.h"

/* bench <in> <out> <n>: run {prefix}_process once over n samples read from <in>. */
int main(int argc, char **argv)
{{
    {prefix}_state_t s;
    size_t n;
    {ctype} *x;
    {ctype} *y;
    FILE *f;
    if (argc != 4) {{
        return 2;
    }}
    n = (size_t)strtoul(argv[3], NULL, 10);
    x = malloc(n * sizeof *x);
    y = malloc(n * sizeof *y);
    if (x == NULL || y == NULL) {{
        return 3;
    }}
    f = fopen(argv[1], "rb");
    if (f == NULL || fread(x, sizeof *x, n, f) != n) {{
        return 4;
    }}
    fclose(f);
    {prefix}_init(&s);
    {prefix}_process(&s, x, y, n);
    f = fopen(argv[2], "wb");
    if (f == NULL || fwrite(y, sizeof *y, n, f) != n) {{
        return 5;
    }}
    fclose(f);
    free(x);
    free(y);
    return 0;
}}
"""


def _run(cmd, **kw) -> subprocess.CompletedProcess:
    done = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))} failed:\n{done.stdout}\n{done.stderr}")
    return done


def _callgrind(cmd: list, functions: list[str], workdir: Path) -> dict[str, int]:
    """Instructions executed inside each of ``functions`` (inclusive) for one run of ``cmd``."""
    out = workdir / f"cg.{len(list(workdir.glob('cg.*')))}"
    toggles = [f"--toggle-collect={f}" for f in functions]
    _run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", *toggles, *cmd])
    text = _run(["callgrind_annotate", "--inclusive=yes", "--threshold=100", str(out)]).stdout
    counts = {}
    for f in functions:
        m = re.search(r"^\s*([\d,]+)\s+(?:\([^)]*\)\s+)?\S*:" + re.escape(f) + r"\b", text, re.M)
        if m is None:
            m = re.search(r"^\s*([\d,]+)\s+.*\b" + re.escape(f) + r"\b", text, re.M)
        if m is None:
            raise RuntimeError(f"callgrind found no cost for {f}:\n{text[-2000:]}")
        counts[f] = int(m.group(1).replace(",", ""))
    return counts


# ----------------------------------------------------------------------------- designs


def _implementations() -> tuple[str, dict[str, dict[str, object]]]:
    """Lab drive: (design sha256, {prefix: {variant: Implementation}}), as the tests build it."""
    return lab_implementations(VARIANTS)


def _cmsis_sos(impl) -> np.ndarray:
    """The same sections as recgen's, in the C interface's units, output gain in the last one."""
    rows = np.array([[*s.design_b, 1.0, *s.design_a] for s in impl.sections], dtype=float)
    rows[-1, :3] *= impl.design_output_gain
    return rows


def _input(impl, n: int) -> np.ndarray:
    """Fixed-seed white noise in the C type; float64 output peaks at 90 % of the output limit."""
    return bench_input(impl, n, SEED)


# ----------------------------------------------------------------------------- recgen


def _recgen_runs(prefix: str, impl, sha: str, work: Path) -> tuple[float, np.ndarray, list]:
    """(instructions per sample, output of the longest run, compile flags) of the generated C."""
    from recgen import __version__
    from recgen.codegen.emit import render_filter, runtime_files

    d = work / f"{prefix}_{impl.variant}"
    d.mkdir()
    for name, text in {
        **runtime_files(),
        **render_filter(impl, prefix, recgen_version=__version__, design_sha256=sha),
    }.items():
        (d / name).write_text(text)
    (d / "bench.c").write_text(_HARNESS.format(prefix=prefix, ctype=impl.ctype))
    flags = ["-O3", *STRICT_FLAGS]
    _run(["gcc", *flags, f"-I{d}", d / f"{prefix}.c", d / "bench.c", "-o", d / "bench"])
    counts, out = [], None
    for n in LENGTHS:
        x = _input(impl, n)
        (d / "in.bin").write_bytes(x.tobytes())
        fn = f"{prefix}_process"
        counts.append(_callgrind([d / "bench", d / "in.bin", d / "out.bin", n], [fn], work)[fn])
        out = np.frombuffer((d / "out.bin").read_bytes(), dtype=x.dtype)
    return (counts[1] - counts[0]) / (LENGTHS[1] - LENGTHS[0]), out, ["gcc", *flags]


# ----------------------------------------------------------------------------- CMSIS-DSP


def _q(values: np.ndarray, bits: int) -> np.ndarray:
    top = 2 ** (bits - 1)
    return np.clip(np.round(values * top), -top, top - 1).astype(np.int64)


def _cmsis_setup(name: str, sos: np.ndarray):
    """(coefficient array, postShift) in CMSIS-DSP's layout for function ``name``."""
    b, a = sos[:, :3], sos[:, 4:]
    if name.endswith("f32") or name.endswith("f64"):
        dt = np.float32 if name.endswith("f32") else np.float64
        return np.hstack([b, -a]).astype(dt).ravel(), 0
    coeffs = np.hstack([b, -a])
    shift = max(0, int(np.ceil(np.log2(np.max(np.abs(coeffs)) * (1 + 2**-14)))))
    scaled = coeffs / 2.0**shift
    if name.endswith("q15"):
        c = _q(scaled, 16)
        layout = np.column_stack([c[:, 0], np.zeros(len(c), np.int64), c[:, 1:]])
        return layout.astype(np.int16).ravel(), shift
    return _q(scaled, 32).astype(np.int32).ravel(), shift


def _cmsis_child(spec_path: str, out_path: str) -> None:
    """Run every CMSIS-DSP function of the spec once (the callgrind child process)."""
    import cmsisdsp as dsp

    spec = np.load(spec_path, allow_pickle=False)
    names = [str(v) for v in spec["names"]]
    results = {}
    for i, name in enumerate(names):
        coeffs, shift, x = spec[f"c{i}"], int(spec[f"s{i}"]), spec[f"x{i}"]
        stages = len(coeffs) // (6 if name.endswith("q15") else 5)
        if name == "arm_biquad_cascade_df1_q15":
            st = dsp.arm_biquad_casd_df1_inst_q15()
            dsp.arm_biquad_cascade_df1_init_q15(
                st, stages, coeffs, np.zeros(4 * stages, np.int16), shift
            )
            y = dsp.arm_biquad_cascade_df1_q15(st, x)
        elif name == "arm_biquad_cascade_df1_q31":
            st = dsp.arm_biquad_casd_df1_inst_q31()
            dsp.arm_biquad_cascade_df1_init_q31(
                st, stages, coeffs, np.zeros(4 * stages, np.int32), shift
            )
            y = dsp.arm_biquad_cascade_df1_q31(st, x)
        elif name == "arm_biquad_cas_df1_32x64_q31":
            st = dsp.arm_biquad_cas_df1_32x64_ins_q31()
            dsp.arm_biquad_cas_df1_32x64_init_q31(
                st, stages, coeffs, np.zeros(4 * stages, np.int64), shift
            )
            y = dsp.arm_biquad_cas_df1_32x64_q31(st, x)
        elif name == "arm_biquad_cascade_df2T_f32":
            st = dsp.arm_biquad_cascade_df2T_instance_f32()
            dsp.arm_biquad_cascade_df2T_init_f32(
                st, stages, coeffs, np.zeros(2 * stages, np.float32)
            )
            y = dsp.arm_biquad_cascade_df2T_f32(st, x)
        elif name == "arm_biquad_cascade_df2T_f64":
            st = dsp.arm_biquad_cascade_df2T_instance_f64()
            dsp.arm_biquad_cascade_df2T_init_f64(
                st, stages, coeffs, np.zeros(2 * stages, np.float64)
            )
            y = dsp.arm_biquad_cascade_df2T_f64(st, x)
        else:
            raise ValueError(name)
        results[f"y{i}"] = np.asarray(y)
    np.savez(out_path, **results)


def _cmsis_runs(prefix: str, impls: dict, work: Path) -> dict[tuple[str, str], tuple]:
    """{(variant, function): (instructions per sample, output of the longest run, postShift)}."""
    jobs = [(v, name) for v in VARIANTS for name in CMSIS[v]]
    counts: dict[tuple[str, str], list[int]] = {job: [] for job in jobs}
    outputs, shifts = {}, {}
    for n in LENGTHS:
        spec = {"names": np.array([name for _, name in jobs])}
        for i, (v, name) in enumerate(jobs):
            coeffs, shift = _cmsis_setup(name, _cmsis_sos(impls[v]))
            spec[f"c{i}"], spec[f"s{i}"], spec[f"x{i}"] = coeffs, shift, _input(impls[v], n)
            shifts[(v, name)] = shift
        spec_path, out_path = work / f"{prefix}_{n}_spec.npz", work / f"{prefix}_{n}_out.npz"
        np.savez(spec_path, **spec)
        cmd = [sys.executable, Path(__file__).resolve(), "--cmsis-child", spec_path, out_path]
        names = sorted({name for _, name in jobs})
        got = _callgrind(cmd, names, work)
        res = np.load(out_path)
        for i, job in enumerate(jobs):
            counts[job].append(got[job[1]])
            outputs[job] = res[f"y{i}"]
    return {
        job: ((c[1] - c[0]) / (LENGTHS[1] - LENGTHS[0]), outputs[job], shifts[job])
        for job, c in counts.items()
    }


def _cmsis_build_flags() -> str:
    import cmsisdsp

    so = next(Path(cmsisdsp.__file__).parent.parent.glob("cmsisdsp_filtering*.so"), None)
    if so is None or shutil.which("readelf") is None:
        return "unknown"
    text = subprocess.run(
        ["readelf", "--debug-dump=info", str(so)], capture_output=True, text=True
    ).stdout
    m = re.search(r"DW_AT_producer\s*:.*?: (GNU C[^\n]*)", text)
    return m.group(1).strip() if m else "unknown (no DWARF producer)"


# ----------------------------------------------------------------------------- errors


def _rms_error(impl, x_words: np.ndarray, y_words: np.ndarray) -> float:
    """RMS error in pu of output words against float64 sosfilt of the design."""
    return rms_error(impl, x_words, y_words)


def _coefficient_error(impl, x_words: np.ndarray) -> float:
    """RMS (pu) of the stored coefficients' float64 response against the designed ones."""
    return rms_error(impl, x_words, None, sos=impl.quantised_sos())


def _nearest_coefficient_error(impl, x_words: np.ndarray) -> float:
    """RMS (pu) of CMSIS's float32 words (nearest rounding of the same sections) vs the design."""
    return rms_error(impl, x_words, None, sos=_cmsis_sos(impl).astype(np.float32).astype(float))


# ----------------------------------------------------------------------------- cross sizes


def _cross_sizes(work: Path) -> dict[str, list[str]]:
    """{core: size-table lines} from CMake cross builds of the generated lab drive."""
    from recgen.io.resources import example_config

    gen = work / "generated"
    _run(
        [
            sys.executable, "-m", "recgen", "generate", example_config("lab_15hp"),
            "--variant", "all", "-o", gen,
        ]
    )  # fmt: skip
    out = {}
    for core, variants in CORES.items():
        build = work / f"build-{core}"
        _run(
            [
                "cmake", "-S", REPO, "-B", build,
                "--toolchain", REPO / "cmake" / "arm-none-eabi.cmake",
                f"-DRECGEN_CPU={core}", f"-DRECGEN_FILTER_DIR={gen}", "-DBUILD_TESTING=OFF",
            ]
        )  # fmt: skip
        _run(["cmake", "--build", build, "-j", "2"])
        rows = []
        for v in variants:
            report = json.loads((build / f"recgen_sizes_{v}.json").read_text())
            rows += [size_line(core, v, obj) for obj in report["objects"]]
        out[core] = rows
    return out


def _end_to_end(work: Path) -> tuple[dict[str, tuple[float, float]], str]:
    """(wall seconds of ``recgen generate`` and ``recgen verify`` per variant, machine line)."""
    from machine import load, machine_line

    from recgen.io.resources import example_config

    start = load()
    times = {}
    for v in VARIANTS:
        d = work / f"e2e-{v}"
        t0 = time.perf_counter()
        _run([sys.executable, "-m", "recgen", "generate", example_config("lab_15hp"),
              "--variant", v, "-o", d])  # fmt: skip
        t1 = time.perf_counter()
        _run([sys.executable, "-m", "recgen", "verify", d])
        t2 = time.perf_counter()
        times[v] = (t1 - t0, t2 - t1)
    return times, machine_line(start, load())


# ----------------------------------------------------------------------------- report


def _fmt_err(v: float, lsb: float | None) -> str:
    if lsb is None:
        return f"{v:.3g} pu"
    return f"{v / lsb:.3g} LSB"


def main(argv: list[str] | None = None) -> int:
    """Run every measurement and write the Markdown table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", default=str(REPO / "benchmarks" / "results.md"))
    parser.add_argument("--cmsis-child", nargs=2, metavar=("SPEC", "OUT"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.cmsis_child:
        _cmsis_child(*args.cmsis_child)
        return 0
    for tool in ("gcc", "valgrind", "callgrind_annotate", "cmake", "arm-none-eabi-gcc"):
        if shutil.which(tool) is None:
            print(f"bench_cmsis: {tool} not found: install it (see .ci/run)", file=sys.stderr)
            return 2

    sdist = find_sdist()
    if sdist is None:
        print(
            "bench_cmsis: no cmsisdsp sdist: run `pip download cmsisdsp==1.10.3 --no-deps "
            f"--no-binary :all: --no-build-isolation -d {sdist_dir()}` (see .ci/run)",
            file=sys.stderr,
        )
        return 2
    sha, designs = _implementations()
    lines = [
        "# recgen vs CMSIS-DSP: instructions, accuracy, size, stack",
        "",
        "Generated by `python benchmarks/bench_cmsis.py` (do not edit by hand). Lab drive "
        "(`examples/lab_15hp.toml`), design sha256 `" + sha + "`.",
        "",
        "## Instructions per sample and RMS error",
        "",
        "Instructions per sample: valgrind callgrind on the **x86-64 host**, counted only "
        "inside the filter function (`--toggle-collect`), as the difference between runs of "
        f"{LENGTHS[0]} and {LENGTHS[1]} samples so set-up and call costs cancel. **A proxy for "
        "a Cortex-M, not cycles** (qemu is not cycle accurate; a Cortex-M4 has a single-cycle "
        "32x32->64 multiply-accumulate and no 64-bit registers, so 64-bit accumulator code "
        "costs relatively more there).",
        "recgen: generated C, `gcc -O3` with the strict flags. CMSIS-DSP: the functions inside "
        "the PyPI `cmsisdsp` wheel, whose kernels its setup.py builds with `"
        + " ".join(SHIPPED_FLAGS)
        + "` (CMake Release; the DWARF producer string of the wrapper module, "
        f"`{_cmsis_build_flags()}`, names only the flags of the Python glue); same sections as "
        "recgen's (unquantised, L1-scaled as recgen scales them, recgen's output gain folded "
        "into the last section's numerator), coefficients rounded to the function's format "
        "with one common postShift (float32: nearest rounding; recgen's own float32 and "
        "integer words are chosen for the smallest impulse-response error, docs/arithmetic.md "
        '"Coefficient words").',
        f"RMS error: against float64 `scipy.signal.sosfilt` of the unquantised design, seed "
        f"{SEED} white noise of {LENGTHS[1]} samples scaled so the float64 output peaks at "
        f"{HEADROOM:.0%} of the output limit (full scale, or the clamp where lower: linear "
        "range for every implementation); fixed point in output LSB, float in pu.",
        "",
        "| filter | variant | recgen instr/sample | recgen RMS error | CMSIS-DSP function "
        "| postShift | CMSIS instr/sample | CMSIS RMS error | instr ratio recgen/CMSIS |",
        "|---|---|---:|---:|---|---:|---:|---:|---:|",
    ]
    summary = []
    with tempfile.TemporaryDirectory(prefix="recgen-bench-") as tmp:
        work = Path(tmp)
        for prefix, impls in designs.items():
            cmsis = _cmsis_runs(prefix, impls, work)
            for v in VARIANTS:
                impl = impls[v]
                x = _input(impl, LENGTHS[1])
                ips, y, _ = _recgen_runs(prefix, impl, sha, work)
                lsb = impl.lsb_pu if impl.is_fixed else None
                err = _rms_error(impl, x, y)
                for name in CMSIS[v]:
                    cips, cy, shift = cmsis[(v, name)]
                    cerr = _rms_error(impl, x, cy)
                    lines.append(
                        f"| {prefix} | {v} | {ips:.1f} | {_fmt_err(err, lsb)} | `{name}` | "
                        f"{shift} | {cips:.1f} | {_fmt_err(cerr, lsb)} | {ips / cips:.2f} |"
                    )
                    coeff = _coefficient_error(impl, x)
                    summary.append((prefix, v, name, ips, err, cips, cerr, lsb, coeff))
                print(f"{prefix} {v}: {ips:.1f} instr/sample, rms {_fmt_err(err, lsb)}")
        sizes = _cross_sizes(work)
        e2e, e2e_machine = _end_to_end(work)
    errors = {(p, v, n): (e, ce, lsb) for p, v, n, _, e, _, ce, lsb, _ in summary}
    cm_lines, cm_rows = cortexm_lines(
        {p: {v: i for v, i in iv.items() if v != "f64"} for p, iv in designs.items()}, sha, sdist
    )
    goal = goal_lines(cm_rows, errors, designs, "process")
    goal += ["", *goal_lines(cm_rows, errors, designs, "step")]
    goal += ["", *goal_table_lines(cm_rows, errors, designs, plan_costs(designs, sha))]

    lines += ["", "### Notes", ""]
    for prefix, v, name, ips, err, cips, cerr, lsb, coeff in summary:
        if err <= cerr:
            verdict = "no worse"
        elif v == "f64" and err < F64_ROUNDING_PU:
            verdict = f"equal at float64 rounding level (both < {F64_ROUNDING_PU:g} pu)"
        elif v == "f32":
            ulp = float(np.spacing(np.float32(1.0)))
            impl = designs[prefix][v]
            near = _nearest_coefficient_error(impl, _input(impl, LENGTHS[1]))
            verdict = (
                f"WORSE by {err / cerr - 1.0:.1%}, both {err / ulp:.2f} / {cerr / ulp:.2f} "
                f"float32 ulp at 1 pu: coefficient quantisation alone {_fmt_err(coeff, lsb)} "
                f"with recgen's chosen float32 words, {_fmt_err(near, lsb)} with CMSIS's "
                "nearest-rounded ones; the same DF2T operations, which the wheel's build "
                "evaluates in another order"
            )
        else:
            verdict = (
                f"WORSE; of it, coefficient quantisation alone (stored vs designed sections "
                f"in float64) is {_fmt_err(coeff, lsb)}"
            )
        note = f"- {prefix} {v} vs `{name}`: recgen error {verdict} ({_fmt_err(err, lsb)} vs "
        note += f"{_fmt_err(cerr, lsb)})"
        if ips > cips:
            note += f"; recgen costs {ips / cips:.2f}x the instructions ({ips - cips:+.1f}"
            note += "/sample): " + _why(v, name, err, cerr, coeff, lsb)
        lines.append(note + ".")
    lines += [
        "",
        "## Cortex-M code size and stack (arm-none-eabi-gcc 12, -O2, per filter object)",
        "",
        "text/data/bss from `arm-none-eabi-size` of each filter's object file as the library "
        "holds it (code plus its `static const` coefficient table and the CRC self-test "
        "`<prefix>_coeff_crc32()`, about 190 bytes of it; the runtime is header-only and "
        "inlined), stack in "
        "bytes from `-fstack-usage` (all static: no VLA, no alloca). `process` inlines `step`.",
        "",
        "| core | variant | filter | text | data | bss | stack step | stack process |",
        "|---|---|---|---:|---:|---:|---:|---:|",
    ]
    for rows in sizes.values():
        lines += rows
    lines += [
        "",
        "## End to end: generate and verify",
        "",
        "Wall time of `recgen generate CONFIG --variant V -o DIR` and then `recgen verify DIR` "
        "(gcc and clang builds, bit-exact and error checks, frequency response, limit cycles) "
        "for one variant directory holding both filters (REC and notch). " + e2e_machine,
        "",
        "| variant | generate (s) | verify (s) | total (s) |",
        "|---|---:|---:|---:|",
    ]
    for v, (g, ver) in e2e.items():
        lines.append(f"| {v} | {g:.1f} | {ver:.1f} | {g + ver:.1f} |")
    lines += ["", *cm_lines, "", *goal]
    Path(args.output).write_text("\n".join(lines) + "\n")
    print(f"wrote {args.output}")
    return 0


def _why(variant: str, name: str, err: float, cerr: float, coeff: float, lsb) -> str:
    """What recgen's extra instructions buy, with the numbers of this row."""
    if variant in ("q31", "q15"):
        gain = f"{20.0 * np.log10(cerr / err):.1f} dB" if err > 0 else "all"
        text = (
            f"it buys {gain} less RMS error ({_fmt_err(err, lsb)} vs {_fmt_err(cerr, lsb)}; "
            f"of recgen's, coefficient quantisation {_fmt_err(coeff, lsb)}, the rest the "
            "output rounding, 1/sqrt(12) = 0.289 LSB) and an exact overflow proof. Where: "
        )
        if variant == "q31":
            text += (
                "residue feedback (the recursion runs on 63-bit values with 32x32 multiplies: "
                "2 more per section) and residues carried into the next section and the "
                "output stage (3 and 1 more), so no section's rounding reaches the output; "
            )
        else:
            text += "int32 words inside (16 guard bits, 32x32->64 multiplies); "
        return text + (
            "round-to-nearest (no truncation bias), saturation of every section and of the "
            "output stage, a separate output gain stage (the L1 scaling) and the output clamp"
        )
    return "the output clamp, which CMSIS-DSP leaves to the caller"


if __name__ == "__main__":
    sys.exit(main())
