"""Compile generated filter C into a shared object and load it through cffi.

Why ABI mode (``ffi.dlopen``) rather than cffi's API mode: the C under test
is compiled by exactly the compiler we name (gcc or clang, via
``subprocess``), with exactly the strict flags of the contract
(:data:`STRICT_FLAGS`), and cffi's own generated wrapper, which is not
``-Wconversion`` clean, never gets near them. The state structs stay opaque
to Python: a small probe C file (compiled with the same flags) includes
*every* filter header of the build in one translation unit (proving that
they coexist), and exports ``sizeof``/alignment of each state type and the
header's ``#define``\\ s, so no struct layout is restated in Python.

``-ffp-contract=off`` keeps the compiler from fusing ``a*b + c`` into an FMA,
so f32/f64 results are the same on every target that honours IEEE-754.
"""

from __future__ import annotations

import hashlib
import itertools
import os
import shutil
import subprocess
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from cffi import FFI

from recgen.core.errors import InputError
from recgen.core.formats import format_of

__all__ = [
    "STRICT_FLAGS",
    "FilterApi",
    "CompiledFilter",
    "Build",
    "BuildError",
    "find_compiler",
    "usable_compilers",
    "compile_filters",
    "compiler_version",
]

#: The warning set every generated file must pass, plus reproducible floating point.
STRICT_FLAGS = (
    "-std=c99",
    "-Wall",
    "-Wextra",
    "-Wpedantic",
    "-Wconversion",
    "-Wdouble-promotion",
    "-Werror",
    "-ffp-contract=off",
)

#: Optimisation and linking flags for the shared object loaded in-process.
_SO_FLAGS = ("-O2", "-fPIC", "-shared")

_counter = itertools.count()


class BuildError(RuntimeError):
    """The C did not compile or link; ``log`` holds the compiler output."""

    def __init__(self, message: str, log: str = "") -> None:
        super().__init__(message if not log else f"{message}\n{log}")
        self.log = log


@dataclass(frozen=True)
class FilterApi:
    """One generated filter: ``<prefix>.h``/``.c`` with the recgen filter API."""

    prefix: str
    variant: str  # f64, f32, q31, q15
    header: str  # file name of the header, relative to the build directory
    source: str  # file name of the C source

    @property
    def ctype(self) -> str:
        """The concrete sample type T of the API."""
        return format_of(self.variant).c_type

    @property
    def dtype(self) -> type[np.generic]:
        """numpy dtype matching T."""
        return np.dtype(format_of(self.variant).dtype).type


def find_compiler(name: str) -> str | None:
    """Absolute path of compiler ``name`` (gcc, clang, or a path), or None if absent."""
    return shutil.which(name)


def usable_compilers(names: tuple[str, ...], *, every: bool = False) -> tuple[str, ...]:
    """The compilers of ``names`` on PATH; InputError when none is (with ``every``: any is not).

    ``every`` is for compilers the user named with ``--cc``.

    Without a C compiler nothing can be verified, which is a problem of the
    machine, not of the design: exit 2 with what to install, before any work.
    """
    found = tuple(n for n in names if find_compiler(n) is not None)
    missing = [n for n in names if n not in found]
    if every and missing:
        raise InputError(
            f"--cc {missing[0]}: {missing[0]} is not on PATH: install it "
            f"(Debian: apt-get install {missing[0]}) or choose another --cc"
        )
    if not found:
        raise InputError(
            f"no C compiler found ({' or '.join(names)} on PATH): recgen compiles the generated "
            f"C to verify it; install one (Debian: apt-get install {' '.join(names)})"
        )
    return found


def _probe_source(filters: list[FilterApi]) -> str:
    """C text of the probe: all headers in one file, sizes and defines exported."""
    lines = [
        "/* recgen verify probe: every filter header in one translation unit. */",
        "#include <stddef.h>",
        "#include <stdint.h>",
    ]
    lines += [f'#include "{f.header}"' for f in filters]
    for f in filters:
        p, up = f.prefix, f.prefix.upper()
        lines += [
            f"struct recgen_probe_align_{p} {{ char c; {p}_state_t s; }};",
            f"size_t recgen_probe_size_{p}(void);",
            f"size_t recgen_probe_size_{p}(void) {{ return sizeof({p}_state_t); }}",
            f"size_t recgen_probe_align_{p}(void);",
            f"size_t recgen_probe_align_{p}(void) "
            f"{{ return offsetof(struct recgen_probe_align_{p}, s); }}",
            f"double recgen_probe_ts_{p}(void);",
            f"double recgen_probe_ts_{p}(void) {{ return (double)({up}_SAMPLE_TIME_S); }}",
            f"double recgen_probe_infs_{p}(void);",
            f"double recgen_probe_infs_{p}(void) {{ return (double)({up}_INPUT_FULL_SCALE_PU); }}",
            f"double recgen_probe_outfs_{p}(void);",
            f"double recgen_probe_outfs_{p}(void) "
            f"{{ return (double)({up}_OUTPUT_FULL_SCALE_PU); }}",
            f"uint32_t recgen_probe_crc_{p}(void);",
            f"uint32_t recgen_probe_crc_{p}(void) {{ return (uint32_t)({up}_COEFF_CRC32); }}",
        ]
    return "\n".join(lines) + "\n"


def _cdef(filters: list[FilterApi]) -> str:
    """cffi declarations; the state is passed as ``void *`` (opaque, same ABI)."""
    out = []
    for f in filters:
        p, t = f.prefix, f.ctype
        out += [
            f"void {p}_init(void *s);",
            f"void {p}_init_steady(void *s, {t} x);",
            f"{t} {p}_step(void *s, {t} x);",
            f"void {p}_process(void *s, const {t} *x, {t} *y, size_t n);",
            f"size_t recgen_probe_size_{p}(void);",
            f"size_t recgen_probe_align_{p}(void);",
            f"double recgen_probe_ts_{p}(void);",
            f"double recgen_probe_infs_{p}(void);",
            f"double recgen_probe_outfs_{p}(void);",
            f"uint32_t recgen_probe_crc_{p}(void);",
            f"uint32_t {p}_coeff_crc32(void);",
        ]
    return "\n".join(out)


@dataclass
class CompiledFilter:
    """A loaded filter: fresh states, ``step`` and vectorised ``process``."""

    api: FilterApi
    ffi: FFI
    lib: object
    state_size: int
    state_align: int
    sample_time_s: float
    input_full_scale_pu: float
    output_full_scale_pu: float
    coeff_crc32: int
    #: What ``<prefix>_coeff_crc32()`` computes from the compiled table (None: no such function).
    table_crc32: int | None = None

    def _fn(self, name: str) -> Callable[..., Any]:
        """The compiled ``<prefix>_<name>`` (a cffi function)."""
        fn: Callable[..., Any] = getattr(self.lib, f"{self.api.prefix}_{name}")
        return fn

    def new_state(self, steady: float | int | None = None) -> _State:
        """A state initialised by ``_init`` (or ``_init_steady(steady)``), suitably aligned."""
        raw = self.ffi.new("char[]", self.state_size + self.state_align)
        addr = int(self.ffi.cast("uintptr_t", raw))
        offset = (-addr) % self.state_align
        ptr = self.ffi.cast("void *", self.ffi.cast("uintptr_t", addr + offset))
        state = _State(raw, ptr)
        if steady is None:
            self._fn("init")(ptr)
        else:
            self._fn("init_steady")(ptr, steady)
        return state

    def step(self, state: _State, x: float | int) -> float | int:
        """One sample through ``<prefix>_step``."""
        y: float | int = self._fn("step")(state.ptr, x)
        return y

    def process(self, state: _State, x: np.ndarray) -> np.ndarray:
        """``<prefix>_process`` over a buffer (copied to the C type)."""
        xin = np.ascontiguousarray(x, dtype=self.api.dtype)
        if xin.ndim != 1:
            raise ValueError("process takes a 1-D buffer")
        y = np.empty_like(xin)
        ctype = self.api.ctype
        px = self.ffi.cast(f"const {ctype} *", self.ffi.from_buffer(xin))
        py = self.ffi.cast(f"{ctype} *", self.ffi.from_buffer(y))
        self._fn("process")(state.ptr, px, py, xin.size)
        return y

    def run(self, x: np.ndarray, steady: float | int | None = None) -> np.ndarray:
        """Fresh state (zero, or steady for ``steady``), then ``process`` the buffer."""
        return self.process(self.new_state(steady), x)


@dataclass
class _State:
    """Keeps the cffi buffer alive together with the aligned pointer into it."""

    raw: object
    ptr: object


@dataclass
class Build:
    """The result of :func:`compile_filters`: loaded filters and what was run."""

    compiler: str
    compiler_version: str
    flags: tuple[str, ...]
    library: Path
    filters: dict[str, CompiledFilter] = field(default_factory=dict)
    log: str = ""


def compiler_version(cc: str) -> str:
    """First line of ``cc --version``."""
    out = subprocess.run([cc, "--version"], capture_output=True, text=True, check=False)
    return (out.stdout or out.stderr).splitlines()[0].strip() if (out.stdout or out.stderr) else cc


def _table_crc32(lib: object, prefix: str) -> int | None:
    """``<prefix>_coeff_crc32()`` of the loaded library, None when the C defines none."""
    try:
        fn = getattr(lib, f"{prefix}_coeff_crc32")
    except AttributeError:  # hand-written or older C
        return None
    return int(fn())


def compile_filters(
    src_dir: str | os.PathLike[str],
    filters: list[FilterApi],
    build_dir: str | os.PathLike[str],
    *,
    compiler: str = "gcc",
    extra_sources: tuple[str, ...] = (),
    include_dirs: tuple[str | os.PathLike[str], ...] = (),
    extra_flags: tuple[str, ...] = (),
) -> Build:
    """Compile ``filters`` (and ``extra_sources``) from ``src_dir`` into one .so and load it.

    Each source is compiled separately with :data:`STRICT_FLAGS` (so every
    warning names its file), together with a probe that includes every header
    in one translation unit. The shared object gets a unique name per call,
    so several builds can be loaded in one process.

    Raises
    ------
    BuildError
        Compiler missing, or any file fails to compile/link (log attached).
    """
    cc = find_compiler(compiler)
    if cc is None:
        raise BuildError(f"compiler {compiler!r} not found: install it or choose another")
    src_dir = Path(src_dir).absolute()
    build_dir = Path(build_dir).absolute()
    build_dir.mkdir(parents=True, exist_ok=True)
    key = hashlib.sha256(
        f"{os.getpid()}:{next(_counter)}:{src_dir}:{compiler}".encode()
    ).hexdigest()[:12]
    probe = build_dir / f"recgen_probe_{key}.c"
    probe.write_text(_probe_source(filters))
    sources = [src_dir / f.source for f in filters] + [src_dir / s for s in extra_sources]
    sources.append(probe)
    flags = (*STRICT_FLAGS, *extra_flags)
    incs = [f"-I{src_dir}"] + [f"-I{Path(d).absolute()}" for d in include_dirs]
    objects = [str(build_dir / f"{key}_{i}_{src.stem}.o") for i, src in enumerate(sources)]
    cmds = [
        [cc, *flags, "-O2", "-fPIC", *incs, "-c", str(src), "-o", obj]
        for src, obj in zip(sources, objects, strict=True)
    ]
    # the compiler's own temporary files go into build_dir, removed with it
    env = {**os.environ, "TMPDIR": str(build_dir)}
    log_parts = _compile_all(cmds, sources, compiler, env)
    lib_path = build_dir / f"librecgen_verify_{key}.so"
    cmd = [cc, *_SO_FLAGS, *objects, "-o", str(lib_path)]
    res = subprocess.run(cmd, capture_output=True, text=True, check=False, env=env)
    if res.returncode != 0:
        raise BuildError(f"{compiler} failed to link", f"{res.stdout}{res.stderr}")
    ffi = FFI()
    ffi.cdef(_cdef(filters))
    lib = ffi.dlopen(str(lib_path))
    build = Build(
        compiler=compiler,
        compiler_version=compiler_version(cc),
        flags=flags,
        library=lib_path,
        log="\n".join(log_parts),
    )
    for f in filters:
        build.filters[f.prefix] = _compiled_filter(f, ffi, lib)
    return build


def _compile_all(
    cmds: list[list[str]], sources: list[Path], compiler: str, env: dict[str, str]
) -> list[str]:
    """Run the compile commands; the log of what they printed, in file order. The first
    file that fails raises with the log so far."""

    def compile_one(cmd: list[str]) -> subprocess.CompletedProcess[str]:
        return subprocess.run(cmd, capture_output=True, text=True, check=False, env=env)

    # the translation units are independent: compile them side by side (the log keeps file order)
    with ThreadPoolExecutor(max_workers=min(len(cmds), os.cpu_count() or 1)) as pool:
        results = list(pool.map(compile_one, cmds))
    log_parts = []
    for src, cmd, res in zip(sources, cmds, results, strict=True):
        if res.stdout or res.stderr:
            log_parts.append(f"$ {' '.join(cmd)}\n{res.stdout}{res.stderr}")
        if res.returncode != 0:
            raise BuildError(f"{compiler} failed on {src.name}", "\n".join(log_parts))
    return log_parts


def _compiled_filter(f: FilterApi, ffi: FFI, lib: object) -> CompiledFilter:
    """A loaded filter with what its probe functions report of the compiled C."""
    p = f.prefix
    return CompiledFilter(
        api=f,
        ffi=ffi,
        lib=lib,
        state_size=int(getattr(lib, f"recgen_probe_size_{p}")()),
        state_align=int(getattr(lib, f"recgen_probe_align_{p}")()),
        sample_time_s=float(getattr(lib, f"recgen_probe_ts_{p}")()),
        input_full_scale_pu=float(getattr(lib, f"recgen_probe_infs_{p}")()),
        output_full_scale_pu=float(getattr(lib, f"recgen_probe_outfs_{p}")()),
        coeff_crc32=int(getattr(lib, f"recgen_probe_crc_{p}")()),
        table_crc32=_table_crc32(lib, p),
    )
