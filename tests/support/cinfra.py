"""Shared helpers for the C-outside-Python tests (tests/firmware/: test_cmake.py, test_cross.py).

Filter directories hold recgen's generated lab REC and notch, one per
variant: from ``recgen generate --variant all --test-vectors`` once that
command exists, until then from the same library pipeline it runs (design ->
discretise -> implement -> render_filter, golden vectors from the exact
model). :func:`reference_filter_dirs` writes hand-written biquads with the
generated API and an independent Python model (numpy float recursion,
Python-int fixed point), which checks the build infrastructure on its own.
"""

from __future__ import annotations

import ctypes
import json
import math
import shutil
import subprocess
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from recgen import stimuli
from recgen.codegen.test_vectors import (
    DEFAULT_SAMPLES,
    PROGRAM_NAME,
    golden_filter,
    render_test_program,
)
from recgen.core.formats import format_of
from recgen.io.resources import example_config

__all__ = [
    "REPO",
    "VARIANTS",
    "require",
    "filter_dirs",
    "shared_filter_dirs",
    "reference_filter_dirs",
    "cmake_build",
    "ctest",
]

REPO = Path(__file__).resolve().parents[2]
VARIANTS = ("f64", "f32", "q31", "q15")
TS = 1e-3
_KINDS = ("random", "steps", "impulses", "chirp")

#: Debian package that provides each optional tool (for the skip reason).
_PACKAGES = {
    "cmake": "cmake",
    "gcc": "gcc",
    "clang": "clang",
    "valgrind": "valgrind",
    "arm-none-eabi-gcc": "gcc-arm-none-eabi libnewlib-arm-none-eabi",
    "arm-none-eabi-size": "binutils-arm-none-eabi",
    "qemu-system-arm": "qemu-system-arm",
    "cppcheck": "cppcheck",
    "chromium": "chromium",
    "pdftotext": "poppler-utils",
    "git": "git",
}


#: the C type of each variant's samples (ctypes, numpy)
C_TYPES = {
    "f64": ctypes.c_double,
    "f32": ctypes.c_float,
    "q31": ctypes.c_int32,
    "q15": ctypes.c_int16,
}
NP_TYPES = {"f64": np.float64, "f32": np.float32, "q31": np.int32, "q15": np.int16}


def run_process(lib, prefix: str, variant: str, x, steady=None) -> np.ndarray:
    """``<prefix>_process`` of a compiled filter library over ``x``, from ``_init``.

    With ``steady`` the state starts at ``<prefix>_init_steady(steady)`` instead.
    """
    ct = C_TYPES[variant]
    state = ctypes.create_string_buffer(4096)
    if steady is None:
        getattr(lib, f"{prefix}_init")(state)
    else:
        fn = getattr(lib, f"{prefix}_init_steady")
        fn.argtypes = [ctypes.c_void_p, ct]
        fn(state, ct(np.asarray(steady).item()))
    x = np.ascontiguousarray(x, dtype=NP_TYPES[variant])
    y = np.empty_like(x)
    proc = getattr(lib, f"{prefix}_process")
    proc.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t]
    proc(state, x.ctypes.data, y.ctypes.data, x.size)
    return y


def require(*tools: str) -> None:
    """Skip the calling test, with the reason printed, unless every tool is on PATH."""
    for tool in tools:
        if shutil.which(tool) is None:
            pytest.skip(f"{tool} not found: install {_PACKAGES.get(tool, tool)}")


def shared_filter_dirs(tmp_path_factory) -> tuple[Path, str]:
    """:func:`filter_dirs` made once per test run, shared by every xdist worker.

    The same artefact, under the same key, as conftest's ``lab_generate_vectors``
    (one ``recgen generate --variant all --test-vectors`` per run).
    """
    from _shared import once

    def make(root: Path) -> dict:
        return {"path": str(filter_dirs(root / "lab_15hp")[0])}

    made = once(tmp_path_factory, "lab-generate-vectors", make)
    return Path(made["path"]), GENERATED_BY


#: How :func:`filter_dirs` makes the variant folders (named in test messages).
GENERATED_BY = "recgen generate --test-vectors"


def filter_dirs(root: Path) -> tuple[Path, str]:
    """Variant directories of the lab REC and notch under ``root``, and how they were made."""
    from recgen.cli import main

    argv = ["generate", str(example_config("lab_15hp")), "--variant", "all", "--test-vectors"]
    status = main([*argv, "-o", str(root)])
    assert status == 0, f"recgen generate exited {status}"
    return root, GENERATED_BY


def _biquads() -> dict[str, np.ndarray]:
    """Two second-order filters: the lab hard notch and a 100 Hz lowpass (one SOS row each)."""
    w, zn, z0 = 285.0, 0.0, 0.2
    fs_warp = w / (2.0 * math.tan(w * TS / 2.0))
    zd, pd, kd = signal.bilinear_zpk(
        np.roots([1.0, 2 * zn * w, w * w]), np.roots([1.0, 2 * z0 * w, w * w]), 1.0, fs_warp
    )
    notch = signal.zpk2sos(zd, pd, kd)[0]
    lowpass = signal.butter(2, 100.0, fs=1.0 / TS, output="sos")[0]
    return {"ref_notch": notch, "ref_lowpass": lowpass}


_FRAC = {"q31": 30, "q15": 14}  # coefficient fraction bits (Q2.30 / Q2.14)
_MAX = {"q31": 2**31 - 1, "q15": 2**15 - 1}


def _coefficients(sos: np.ndarray, variant: str) -> list:
    b0, b1, b2, _, a1, a2 = (float(v) for v in sos)
    values = [b0, b1, b2, a1, a2]
    if variant == "f32":
        return [float(np.float32(v)) for v in values]
    if variant == "f64":
        return values
    return [int(round(v * 2 ** _FRAC[variant])) for v in values]


def _sources(prefix: str, variant: str, k: list) -> tuple[str, str]:
    t = format_of(variant).c_type
    up = prefix.upper()
    state = "int32_t" if variant in _FRAC else t
    header = f"""#ifndef {up}_H
#define {up}_H
#include <stddef.h>
#include <stdint.h>
#define {up}_SAMPLE_TIME_S 0.001
typedef struct {{ {state} x1, x2, y1, y2; }} {prefix}_state_t;
void {prefix}_init({prefix}_state_t *s);
void {prefix}_init_steady({prefix}_state_t *s, {t} x);
{t} {prefix}_step({prefix}_state_t *s, {t} x);
void {prefix}_process({prefix}_state_t *s, const {t} *x, {t} *y, size_t n);
#endif
"""
    if variant in _FRAC:
        fb, mx = _FRAC[variant], _MAX[variant]
        body = f"""    int64_t acc = (int64_t){k[0]} * x + (int64_t){k[1]} * s->x1
                + (int64_t){k[2]} * s->x2 - (int64_t){k[3]} * s->y1 - (int64_t){k[4]} * s->y2
                + ((int64_t)1 << {fb - 1});
    int64_t q = acc / ((int64_t)1 << {fb}); /* truncates toward zero: make it floor */
    if (acc < 0 && q * ((int64_t)1 << {fb}) != acc) {{
        q -= 1;
    }}
    if (q > {mx}) {{
        q = {mx};
    }} else if (q < -{mx} - 1) {{
        q = -{mx} - 1;
    }}
    s->x2 = s->x1;
    s->x1 = x;
    s->y2 = s->y1;
    s->y1 = (int32_t)q;
    return ({t})q;"""
    else:
        sfx = "f" if variant == "f32" else ""
        c = [float(v).hex() + sfx for v in k]
        body = f"""    {t} y = {c[0]} * x + {c[1]} * s->x1 + {c[2]} * s->x2
        - {c[3]} * s->y1 - {c[4]} * s->y2;
    s->x2 = s->x1;
    s->x1 = x;
    s->y2 = s->y1;
    s->y1 = y;
    return y;"""
    source = f"""#include "{prefix}.h"
void {prefix}_init({prefix}_state_t *s)
{{
    s->x1 = 0;
    s->x2 = 0;
    s->y1 = 0;
    s->y2 = 0;
}}
void {prefix}_init_steady({prefix}_state_t *s, {t} x)
{{
    (void)x;
    {prefix}_init(s);
}}
{t} {prefix}_step({prefix}_state_t *s, {t} x)
{{
{body}
}}
void {prefix}_process({prefix}_state_t *s, const {t} *x, {t} *y, size_t n)
{{
    size_t i;
    for (i = 0; i < n; ++i) {{
        y[i] = {prefix}_step(s, x[i]);
    }}
}}
"""
    return header, source


def _model(variant: str, k: list):
    """Independent Python model of :func:`_sources`' arithmetic."""
    if variant in _FRAC:
        fb, mx = _FRAC[variant], _MAX[variant]

        def fixed(x: np.ndarray) -> np.ndarray:
            x1 = x2 = y1 = y2 = 0
            out = []
            for xi in x.tolist():
                acc = k[0] * xi + k[1] * x1 + k[2] * x2 - k[3] * y1 - k[4] * y2
                q = max(-mx - 1, min(mx, (acc + (1 << (fb - 1))) >> fb))
                x2, x1, y2, y1 = x1, xi, y1, q
                out.append(q)
            return np.array(out, dtype=np.int32 if variant == "q31" else np.int16)

        return fixed
    dt = np.float64 if variant == "f64" else np.float32
    c = [dt(v) for v in k]

    def floating(x: np.ndarray) -> np.ndarray:
        x1 = x2 = y1 = y2 = dt(0.0)
        out = np.empty(x.size, dtype=dt)
        for i, xi in enumerate(x.astype(dt)):
            y = c[0] * xi + c[1] * x1 + c[2] * x2 - c[3] * y1 - c[4] * y2
            x2, x1, y2, y1 = x1, xi, y1, y
            out[i] = y
        return out

    return floating


def reference_filter_dirs(
    root: Path, variants: Sequence[str] = VARIANTS, n: int = DEFAULT_SAMPLES
) -> Path:
    """Write one directory per variant with two hand-written filters and their golden program."""
    for variant in variants:
        d = root / variant
        d.mkdir(parents=True, exist_ok=True)
        entries, goldens = [], []
        for prefix, sos in _biquads().items():
            k = _coefficients(sos, variant)
            header, source = _sources(prefix, variant, k)
            (d / f"{prefix}.h").write_text(header)
            (d / f"{prefix}.c").write_text(source)
            entries.append({"name": prefix, "header": f"{prefix}.h", "source": f"{prefix}.c"})
            inputs = {
                kind: stimuli.to_codes(0.9 * stimuli.stimulus(kind, n, TS), variant)
                for kind in _KINDS
            }
            goldens.append(
                golden_filter(prefix, f"{prefix}.h", variant, inputs, _model(variant, k))
            )
        manifest = {"variant": variant, "filters": entries}
        (d / "manifest.json").write_text(json.dumps(manifest, indent=2, sort_keys=True))
        (d / PROGRAM_NAME).write_text(render_test_program(variant, goldens))
    return root


def _run(cmd: Sequence[str], timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(c) for c in cmd], capture_output=True, text=True, timeout=timeout, check=False
    )


def cmake_build(build: Path, *args: str, env_cc: str | None = None) -> Path:
    """Configure and build the repository's CMakeLists.txt into ``build``; fail with the log."""
    cmd = ["cmake", "-S", str(REPO), "-B", str(build), *args]
    if env_cc is not None:
        cmd.append(f"-DCMAKE_C_COMPILER={env_cc}")
    done = _run(cmd)
    assert done.returncode == 0, f"cmake configure failed:\n{done.stdout}\n{done.stderr}"
    done = _run(["cmake", "--build", str(build), "-j", "2"])
    assert done.returncode == 0, f"cmake build failed:\n{done.stdout}\n{done.stderr}"
    return build


def ctest(build: Path, *args: str) -> subprocess.CompletedProcess:
    """Run CTest in ``build`` (output on failure) and return the finished process."""
    return _run(["ctest", "--test-dir", str(build), "--output-on-failure", *args])
