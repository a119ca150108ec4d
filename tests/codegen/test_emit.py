"""Emitted C: strict builds with gcc and clang, bit-exact against the reference, golden files."""

from __future__ import annotations

import ctypes
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from _arith_cases import ALL
from cinfra import require, run_process

from recgen.codegen import manifest, render_filter, runtime_files
from recgen.core.errors import InputError
from recgen.core.names import VARIANTS
from recgen.discrete import discretize, to_sos
from recgen.fixedpoint import analyse_bounds, implement, simulate

STRICT = "-std=c99 -Wall -Wextra -Wpedantic -Wconversion -Wdouble-promotion -Werror".split()
SHA = "ab" * 32
GOLDEN = Path(__file__).parent / "golden"


def _impls():
    out = {}
    for name, make in sorted(ALL.items()):
        cascade = to_sos(discretize(make()))
        for v in VARIANTS:
            out[f"{name}_{v}"] = implement(cascade, v)
    return out


def _render(impls) -> dict[str, str]:
    files = dict(runtime_files())
    for prefix, impl in impls.items():
        files.update(render_filter(impl, prefix, recgen_version="0.1.0", design_sha256=SHA))
    return files


def _compiler(name: str) -> str:
    require(name)
    return shutil.which(name)


@pytest.fixture(scope="session")
def generated(tmp_path_factory):
    impls = _impls()
    d = tmp_path_factory.mktemp("emit")
    for fname, text in _render(impls).items():
        (d / fname).write_text(text)
    both = d / "both.c"
    both.write_text(
        "".join(f'#include "{p}.h"\n' for p in impls) + "int both_dummy(void);\n"
        "int both_dummy(void) { return 0; }\n"
    )
    return d, impls


@pytest.fixture(scope="session")
def library(generated):
    d, impls = generated
    gcc = _compiler("gcc")
    lib = d / "libfilters.so"
    srcs = [str(d / f"{p}.c") for p in impls]
    cmd = [gcc, *STRICT, "-O2", "-ffp-contract=off", "-fPIC", "-shared", "-o", str(lib), *srcs]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return ctypes.CDLL(str(lib)), impls


@pytest.mark.parametrize("cc", ["gcc", "clang"])
def test_strict_build_every_variant_and_both_headers(generated, cc):
    """Every generated .c and one TU including all headers compile warning-free (-Werror)."""
    d, impls = generated
    exe = _compiler(cc)
    srcs = [d / f"{p}.c" for p in impls] + [d / "both.c"]
    for src in srcs:
        cmd = [exe, *STRICT, "-O2", "-c", str(src), "-o", os.devnull]
        r = subprocess.run(cmd, capture_output=True, text=True)
        assert r.returncode == 0, r.stderr


def test_strict_build_m32(generated):
    """32-bit target (gcc -m32): skipped with the reason when multilib is missing."""
    d, impls = generated
    gcc = _compiler("gcc")
    probe = subprocess.run(
        [gcc, "-m32", "-c", "-x", "c", "-", "-o", os.devnull],
        input="#include <stdint.h>\n",
        capture_output=True,
        text=True,
    )
    if probe.returncode != 0:
        pytest.skip("gcc -m32 cannot build: install gcc-multilib")
    for p in impls:
        cmd = [gcc, *STRICT, "-m32", "-c", str(d / f"{p}.c"), "-o", os.devnull]
        r = subprocess.run(cmd, capture_output=True, text=True)
        assert r.returncode == 0, r.stderr


def _stimuli(impl, n=5000):
    rng = np.random.default_rng(7)
    pu = impl.input_full_scale
    t = np.arange(n) * impl.sample_time
    chirp = 0.9 * pu * np.sin(2 * np.pi * (0.5 * t + 0.5 * (450 - 0.5) * t**2 / t[-1]))
    step = np.where(np.arange(n) % 4000 < 2000, pu, -pu)
    words = [impl.to_word(rng.uniform(-pu, pu, n)), impl.to_word(chirp), impl.to_word(step)]
    if impl.is_fixed:
        rep = analyse_bounds(impl)
        words.append(rep.worst_case_words(rep.critical_node, n))
    else:  # signed zeros (the first-order form keeps them as the reference does), and an
        # odd length: _process's unrolled loop then its one-sample tail
        x = impl.to_word(rng.uniform(-pu, pu, 1003))
        x[:60:2] = -0.0
        x[1:60:2] = 0.0
        words.append(x)
    return words


def _bits(y):
    """The words as unsigned integers: float -0.0 and 0.0 (and NaN payloads) differ."""
    return y.view(f"u{y.itemsize}")


@pytest.mark.parametrize("prefix", sorted(f"{n}_{v}" for n in ALL for v in VARIANTS))
def test_c_is_bit_exact_with_the_reference(library, prefix):
    """Random, chirp, full-scale step and worst-case inputs: C output == simulate() exactly.

    Float variants too: on x86-64 (SSE) with -ffp-contract=off the C rounds every
    operation like numpy.
    """
    lib, impls = library
    impl = impls[prefix]
    for x in _stimuli(impl):
        y_c = run_process(lib, prefix, impl.variant, x)
        np.testing.assert_array_equal(_bits(y_c), _bits(simulate(impl, x)))
    x0 = impl.to_word(np.array([0.4 * impl.input_full_scale]))[:1]
    xs = np.full(301, x0[0])
    y_c = run_process(lib, prefix, impl.variant, xs, steady=x0[0])
    np.testing.assert_array_equal(_bits(y_c), _bits(simulate(impl, xs, steady=x0[0])))
    if impl.is_fixed:
        assert np.ptp(y_c) == 0  # bumpless: constant from the first sample


def test_generation_is_byte_identical_twice():
    assert _render(_impls()) == _render(_impls())


@pytest.mark.parametrize("name", sorted(ALL))
def test_golden_integer_tables(name):
    """Fixed-point words, shifts, CRC, residue feedback and carry choices pinned (conscious)."""
    impls = _impls()
    got = {
        v: {
            "words": impls[f"{name}_{v}"].coefficient_words(),
            "crc32": impls[f"{name}_{v}"].crc32,
            "clamp_word": impls[f"{name}_{v}"].clamp_word,
            "structure": impls[f"{name}_{v}"].structure,
            "feedback": [sec.feedback for sec in impls[f"{name}_{v}"].sections],
            "input_residue": [sec.input_residue for sec in impls[f"{name}_{v}"].sections],
            "output_residue": impls[f"{name}_{v}"].output_residue,
        }
        for v in ("q31", "q15")
    }
    want = json.loads((GOLDEN / f"{name}_tables.json").read_text())
    assert got == want


def test_golden_q15_lab_notch_sources():
    """The whole q15 lab notch .h/.c (integers only) pinned as text."""
    impl = _impls()["lab_notch_q15"]
    files = render_filter(impl, "lab_notch_q15", recgen_version="0.1.0", design_sha256=SHA)
    for fname, text in files.items():
        assert text == (GOLDEN / fname).read_text(), fname
    assert [out for _, out in manifest("x")] == ["x.h", "x.c"]


@pytest.mark.parametrize("bad", ["3lab", "lab-15hp", "int", "_Lab", "recgen_x", "a__b"])
def test_prefix_must_be_a_c_identifier(bad):
    impl = _impls()["lab_notch_q15"]
    with pytest.raises(InputError, match="prefix"):
        render_filter(impl, bad, recgen_version="0.1.0", design_sha256=SHA)


def test_float_literals_are_exact_hexadecimal(generated):
    """f32/f64 coefficient words are C99 hex literals that read back to the stored words exactly.

    C99 6.4.4.2 lets a compiler round a decimal constant to either neighbour
    of the nearest value; a hexadecimal constant is exact. Python's
    ``float.fromhex`` is the independent reader.
    """
    d, impls = generated
    for prefix, impl in impls.items():
        if impl.is_fixed:
            continue
        text = (d / f"{prefix}.c").read_text()
        body = text[text.index("_coeff[") : text.index("};")]
        lits = re.findall(r"^\s+(-?0x[0-9a-f.]+p[+-]\d+f?),", body, flags=re.M)
        want = [float(v) for v, _ in impl.coefficient_table()]
        assert len(lits) == len(want), prefix
        for lit, w in zip(lits, want, strict=True):
            assert lit.endswith("f") == (impl.variant == "f32"), lit
            assert float.fromhex(lit.rstrip("f")) == w, (prefix, lit, w)


def test_cppcheck_is_clean(generated):
    """cppcheck --enable=all: nothing beyond library-level unusedFunction and system headers."""
    d, impls = generated
    require("cppcheck")
    exe = shutil.which("cppcheck")
    srcs = [str(d / f"{p}.c") for p in impls]
    cmd = [exe, "--enable=all", "--std=c99", "--inline-suppr", "--error-exitcode=1", "--quiet"]
    cmd += ["--suppress=unusedFunction", "--suppress=missingIncludeSystem", "-I", str(d), *srcs]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0 and not r.stderr.strip(), r.stderr


_UBSAN_DRIVER = """
#include <stdint.h>
#include <stdio.h>
{includes}
/* Extremes, init_steady at each, and full-scale bang-bang: every helper under UBSan. */
int main(void)
{{
    uint32_t lcg = 1u;
    long acc = 0;
    unsigned i, j, k;
{bodies}
    printf("%ld\\n", acc);
    return 0;
}}
"""

_UBSAN_BODY = """    {{
        {p}_state_t s;
        static const {t} xs[7] = {{{lo}, {hi}, 0, -1, 1, {lo} + 1, {hi} - 1}};
        for (i = 0u; i < 7u; ++i) {{
            {p}_init_steady(&s, xs[i]);
            for (j = 0u; j < 7u; ++j) {{
                for (k = 0u; k < 64u; ++k) {{
                    acc += (long){p}_step(&s, (k & 8u) != 0u ? xs[j] : xs[i]);
                }}
            }}
        }}
        {p}_init(&s);
        for (k = 0u; k < 20000u; ++k) {{
            lcg = (uint32_t)((lcg * 1664525ull + 1013904223ull) & 0xFFFFFFFFull);
            acc += (long){p}_step(&s, (lcg & 0x80000000u) != 0u ? {hi} : {lo});
        }}
    }}
"""


def test_fixed_point_is_clean_under_clang_ubsan(generated, tmp_path):
    """q31/q15 at int extremes, init_steady and full-scale bang-bang: no UB, no wrap, no narrowing.

    -fsanitize=undefined,integer,implicit-conversion also flags well-defined
    unsigned wrap-around and value-changing implicit conversions.
    """
    d, impls = generated
    clang = _compiler("clang")
    fixed = [p for p, impl in impls.items() if impl.is_fixed]
    lims = {"int32_t": ("INT32_MIN", "INT32_MAX"), "int16_t": ("INT16_MIN", "INT16_MAX")}
    bodies = []
    for p in fixed:
        lo, hi = lims[impls[p].ctype]
        bodies.append(_UBSAN_BODY.format(p=p, t=impls[p].ctype, lo=lo, hi=hi))
    driver = tmp_path / "ubsan_driver.c"
    includes = "".join(f'#include "{p}.h"\n' for p in fixed)
    driver.write_text(_UBSAN_DRIVER.format(includes=includes, bodies="".join(bodies)))
    exe = tmp_path / "ubsan_driver"
    san = "-fsanitize=undefined,integer,implicit-conversion"
    cmd = [clang, "-std=c99", "-O1", san, "-fno-sanitize-recover=all", "-I", str(d)]
    cmd += ["-o", str(exe), str(driver), *[str(d / f"{p}.c") for p in fixed]]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0 and "sanitizer" in r.stderr.lower():
        pytest.skip(f"clang cannot link UBSan here: {r.stderr.strip()[:200]}")
    assert r.returncode == 0, r.stderr
    run = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0 and "runtime error" not in run.stderr, run.stderr


def test_clang_does_not_fuse_float_multiply_adds(generated):
    """clang contracts a*b + c into FMAs by default; the runtime's FP_CONTRACT pragma stops it.

    Compile-only (x86-64 Haswell code, any host): the model rounds every
    product and sum, so the assembly must hold no vfmadd/vfmsub/vfnmadd/vfnmsub.
    """
    d, impls = generated
    clang = _compiler("clang")
    for p, impl in impls.items():
        if impl.is_fixed:
            continue
        cmd = [clang, "-std=c99", "-O2", "-march=haswell", "-S", "-o", "-", str(d / f"{p}.c")]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0 and "haswell" in r.stderr:
            pytest.skip(f"clang cannot target x86-64 haswell: {r.stderr.strip()[:200]}")
        assert r.returncode == 0, r.stderr
        assert not re.search(r"\bvfn?m(add|sub)", r.stdout), p
