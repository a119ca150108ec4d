"""CMSIS-DSP's biquad kernels built from their C sources for a Cortex-M core.

The sources come from the PyPI ``cmsisdsp`` source distribution (it ships
CMSIS-DSP's ``Include/``, ``PrivateInclude/`` and ``Source/``), found at
``$RECGEN_CMSIS_SDIST`` or as the newest ``cmsisdsp-*.tar.gz`` in
:func:`sdist_dir` (``.ci/run`` puts it there with ``pip download``). The
sdist does not ship CMSIS-Core, whose ``cmsis_compiler.h`` CMSIS-DSP
includes on a Cortex-M build for the function attributes and the
instructions it uses (SSAT, and with the DSP extension SMLALD, SMUAD,
SMUADX, PKHBT); :data:`CMSIS_COMPILER_H` is a stand-in that maps them to
GCC's ACLE built-ins (``arm_acle.h``) or, for PKHBT, to the instruction, as
CMSIS-Core's ``cmsis_gcc.h`` does. On a core with ``__ARM_FEATURE_DSP``
CMSIS-DSP then defines ``ARM_MATH_DSP`` and takes its DSP-extension paths.

The coefficients are recgen's own sections (unquantised, L1-scaled as
recgen scales them, the output gain folded into the last numerator),
rounded to the kernel's format with one common ``postShift``
(:func:`cmsis_coefficients`).
"""

from __future__ import annotations

import os
import tarfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from recgen.fixedpoint.formats import Implementation

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "KERNELS",
    "Kernel",
    "CMSIS_COMPILER_H",
    "COMPILER_HEADERS",
    "SHIPPED_FLAGS",
    "cmsis_coefficients",
    "cmsis_sections",
    "extract_sources",
    "find_sdist",
    "sdist_dir",
]

#: The flags the PyPI wheel's kernels are built with (its setup.py: CMake Release flags).
SHIPPED_FLAGS = ("-std=c11", "-O3", "-ffast-math", "-DNDEBUG", "-DARM_MATH_LOOPUNROLL")


@dataclass(frozen=True)
class Kernel:
    """One CMSIS-DSP biquad kernel: C function names, word type, state words per section."""

    name: str
    init: str
    source: str
    init_source: str
    dtype: type[np.generic]
    state_words: int
    state_dtype: type[np.generic]
    has_shift: bool  # the init takes postShift (fixed point)


KERNELS = {
    k.name: k
    for k in (
        Kernel("arm_biquad_cascade_df1_q31", "arm_biquad_cascade_df1_init_q31",
               "arm_biquad_cascade_df1_q31.c", "arm_biquad_cascade_df1_init_q31.c",
               np.int32, 4, np.int32, True),
        Kernel("arm_biquad_cas_df1_32x64_q31", "arm_biquad_cas_df1_32x64_init_q31",
               "arm_biquad_cascade_df1_32x64_q31.c", "arm_biquad_cascade_df1_32x64_init_q31.c",
               np.int32, 4, np.int64, True),
        Kernel("arm_biquad_cascade_df1_q15", "arm_biquad_cascade_df1_init_q15",
               "arm_biquad_cascade_df1_q15.c", "arm_biquad_cascade_df1_init_q15.c",
               np.int16, 4, np.int16, True),
        Kernel("arm_biquad_cascade_df2T_f32", "arm_biquad_cascade_df2T_init_f32",
               "arm_biquad_cascade_df2T_f32.c", "arm_biquad_cascade_df2T_init_f32.c",
               np.float32, 2, np.float32, False),
    )
}  # fmt: skip

#: What every cmsis_compiler.h here starts with: the attribute macros, CLZ and ROR.
_COMPILER_H_HEAD = r"""#include <stdint.h>
#define __ASM __asm
#define __INLINE inline
#define __STATIC_INLINE static inline
#define __STATIC_FORCEINLINE __attribute__((always_inline)) static inline
#define __ALIGNED(x) __attribute__((aligned(x)))
#define __WEAK __attribute__((weak))
#define __PACKED __attribute__((packed, aligned(1)))
__STATIC_FORCEINLINE uint8_t __CLZ(uint32_t v) { return v == 0u ? 32u : (uint8_t)__builtin_clz(v); }
__STATIC_FORCEINLINE uint32_t __ROR(uint32_t v, uint32_t n)
{
    n %= 32u;
    return n == 0u ? v : (v >> n) | (v << (32u - n));
}
"""

CMSIS_COMPILER_H = (
    "/* Stand-in for CMSIS-Core's cmsis_compiler.h (not in the sdist). */\n"
    "#ifndef RECGEN_CMSIS_COMPILER_H\n#define RECGEN_CMSIS_COMPILER_H\n"
    + _COMPILER_H_HEAD
    + r"""#if defined(__ARM_FEATURE_SAT) && __ARM_FEATURE_SAT
#define __SSAT(v, n) __builtin_arm_ssat((v), (n))
#define __USAT(v, n) __builtin_arm_usat((v), (n))
#else
__STATIC_FORCEINLINE int32_t __SSAT(int32_t v, uint32_t n)
{
    if (n >= 1u && n <= 32u) {
        const int32_t max = (int32_t)((1u << (n - 1u)) - 1u);
        const int32_t min = -1 - max;
        if (v > max) { return max; }
        if (v < min) { return min; }
    }
    return v;
}
__STATIC_FORCEINLINE uint32_t __USAT(int32_t v, uint32_t n)
{
    if (n <= 31u) {
        const uint32_t max = (1u << n) - 1u;
        if (v > (int32_t)max) { return max; }
        if (v < 0) { return 0u; }
    }
    return (uint32_t)v;
}
#endif
#if defined(__ARM_FEATURE_DSP) && __ARM_FEATURE_DSP
#include <arm_acle.h>
#define __SMLALD(x, y, acc) __smlald((int16x2_t)(x), (int16x2_t)(y), (acc))
#define __SMUAD(x, y) __smuad((int16x2_t)(x), (int16x2_t)(y))
#define __SMUADX(x, y) __smuadx((int16x2_t)(x), (int16x2_t)(y))
#define __QADD(x, y) __qadd((x), (y))
#define __QSUB(x, y) __qsub((x), (y))
#define __PKHBT(a, b, sh) __extension__({ uint32_t r_, a_ = (uint32_t)(a), b_ = (uint32_t)(b); \
    __ASM("pkhbt %0, %1, %2, lsl %3" : "=r"(r_) : "r"(a_), "r"(b_), "I"(sh)); r_; })
#endif
#endif
"""
)


_COMPILER_H_COMMON = (
    _COMPILER_H_HEAD
    + r"""__STATIC_FORCEINLINE int32_t recgen_ssat_c(int32_t v, uint32_t n)
{
    if (n >= 1u && n <= 32u) {
        const int32_t max = (int32_t)((1u << (n - 1u)) - 1u);
        const int32_t min = -1 - max;
        if (v > max) { return max; }
        if (v < min) { return min; }
    }
    return v;
}
"""
)

#: CMSIS-Core 5's ``cmsis_gcc.h`` mechanism, written afresh for the intrinsics the biquad
#: kernels use: SSAT as a volatile inline-asm statement, SMLALD / SMUAD / SMUADX / QADD /
#: QSUB as volatile inline-asm functions (SMLALD through a two-word union), PKHBT inline asm.
_CMSIS5_STYLE_H = (
    "/* CMSIS-Core 5 style intrinsics (recgen's re-statement, not ARM's file). */\n"
    "#ifndef RECGEN_CMSIS_COMPILER_H\n#define RECGEN_CMSIS_COMPILER_H\n"
    + _COMPILER_H_COMMON
    + r"""#if defined(__ARM_FEATURE_SAT) && __ARM_FEATURE_SAT
#define __SSAT(v, n) __extension__({ int32_t r_, v_ = (v); \
    __ASM volatile("ssat %0, %1, %2" : "=r"(r_) : "I"(n), "r"(v_) : "cc"); r_; })
#else
#define __SSAT(v, n) recgen_ssat_c((v), (n))
#endif
#if defined(__ARM_FEATURE_DSP) && __ARM_FEATURE_DSP
__STATIC_FORCEINLINE uint64_t __SMLALD(uint32_t x, uint32_t y, uint64_t acc)
{
    union { uint32_t w32[2]; uint64_t w64; } r;
    r.w64 = acc;
    __ASM volatile("smlald %0, %1, %2, %3" : "=r"(r.w32[0]), "=r"(r.w32[1])
                   : "r"(x), "r"(y), "0"(r.w32[0]), "1"(r.w32[1]));
    return r.w64;
}
__STATIC_FORCEINLINE uint32_t __SMUAD(uint32_t x, uint32_t y)
{
    uint32_t r;
    __ASM volatile("smuad %0, %1, %2" : "=r"(r) : "r"(x), "r"(y));
    return r;
}
__STATIC_FORCEINLINE uint32_t __SMUADX(uint32_t x, uint32_t y)
{
    uint32_t r;
    __ASM volatile("smuadx %0, %1, %2" : "=r"(r) : "r"(x), "r"(y));
    return r;
}
__STATIC_FORCEINLINE int32_t __QADD(int32_t x, int32_t y)
{
    int32_t r;
    __ASM volatile("qadd %0, %1, %2" : "=r"(r) : "r"(x), "r"(y));
    return r;
}
__STATIC_FORCEINLINE int32_t __QSUB(int32_t x, int32_t y)
{
    int32_t r;
    __ASM volatile("qsub %0, %1, %2" : "=r"(r) : "r"(x), "r"(y));
    return r;
}
#define __PKHBT(a, b, sh) __extension__({ uint32_t r_, a_ = (uint32_t)(a), b_ = (uint32_t)(b); \
    __ASM("pkhbt %0, %1, %2, lsl %3" : "=r"(r_) : "r"(a_), "r"(b_), "I"(sh)); r_; })
#endif
#endif
"""
)

#: CMSIS 6's ``cmsis_gcc.h`` mechanism, re-stated: ``arm_acle.h`` names without casts
#: (``__SSAT`` is ``__ssat``, ``__SMLALD`` is ``__smlald``...), PKHBT inline asm.
_CMSIS6_STYLE_H = (
    "/* CMSIS 6 style intrinsics (recgen's re-statement, not ARM's file). */\n"
    "#ifndef RECGEN_CMSIS_COMPILER_H\n#define RECGEN_CMSIS_COMPILER_H\n"
    + _COMPILER_H_COMMON
    + r"""#include <arm_acle.h>
#if defined(__ARM_FEATURE_SAT) && __ARM_FEATURE_SAT
#define __SSAT(v, n) __ssat((v), (n))
#else
#define __SSAT(v, n) recgen_ssat_c((v), (n))
#endif
#if defined(__ARM_FEATURE_DSP) && __ARM_FEATURE_DSP
#define __SMLALD __smlald
#define __SMUAD __smuad
#define __SMUADX __smuadx
#define __QADD __qadd
#define __QSUB __qsub
#define __PKHBT(a, b, sh) __extension__({ uint32_t r_, a_ = (uint32_t)(a), b_ = (uint32_t)(b); \
    __ASM("pkhbt %0, %1, %2, lsl %3" : "=r"(r_) : "r"(a_), "r"(b_), "I"(sh)); r_; })
#endif
#endif
"""
)

#: Which ``cmsis_compiler.h`` a CMSIS build includes: name -> text. ``stand-in`` is the
#: headline (every CMSIS row unless its build label names another).
COMPILER_HEADERS = {
    "stand-in": CMSIS_COMPILER_H,
    "CMSIS-Core 5 style": _CMSIS5_STYLE_H,
    "CMSIS 6 style": _CMSIS6_STYLE_H,
}


def sdist_dir() -> Path:
    """Default folder of the cmsisdsp sdist: ``$XDG_CACHE_HOME/recgen/cmsis`` (``~/.cache``)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "recgen" / "cmsis"


def find_sdist() -> Path | None:
    """Path of the cmsisdsp sdist to build from, or None when there is none."""
    env = os.environ.get("RECGEN_CMSIS_SDIST")
    if env:
        return Path(env) if Path(env).is_file() else None
    found = sorted(sdist_dir().glob("cmsisdsp-*.tar.gz"))
    return found[-1] if found else None


def extract_sources(
    sdist: Path, dest: Path, header: str = "stand-in", extra: tuple[str, ...] = ()
) -> Path:
    """Unpack the headers and the biquad sources of ``sdist`` into ``dest``; returns the root.

    ``cmsis_compiler.h`` (:data:`COMPILER_HEADERS` ``[header]``) is written into ``Include/``;
    ``extra``: further file names of ``Source/FilteringFunctions`` to unpack.
    """
    wanted = {k.source for k in KERNELS.values()} | {k.init_source for k in KERNELS.values()}
    wanted |= set(extra)
    with tarfile.open(sdist) as tar:
        members = []
        for m in tar.getmembers():
            parts = Path(m.name).parts
            if len(parts) < 3 or not m.isfile():
                continue
            top = parts[1]
            if top in ("Include", "PrivateInclude") or (
                parts[1:3] == ("Source", "FilteringFunctions") and parts[-1] in wanted
            ):
                members.append(m)
        tar.extractall(dest, members=members, filter="data")
    root = dest / Path(members[0].name).parts[0]
    (root / "Include" / "cmsis_compiler.h").write_text(COMPILER_HEADERS[header])
    return root


def cmsis_sections(impl: Implementation) -> np.ndarray:
    """recgen's sections as CMSIS sees them: rows b0 b1 b2 1 a1 a2, output gain in the last."""
    rows = np.array([[*s.design_b, 1.0, *s.design_a] for s in impl.sections], dtype=float)
    rows[-1, :3] *= impl.design_output_gain
    return rows


def _q(values: NDArray[np.float64], bits: int) -> NDArray[np.int64]:
    top = 1 << (bits - 1)
    words: NDArray[np.float64] = np.clip(np.round(values * top), -top, top - 1)
    return words.astype(np.int64)


def cmsis_coefficients(kernel: Kernel, sos: np.ndarray) -> tuple[np.ndarray, int]:
    """(coefficient array, postShift) in ``kernel``'s layout and format for sections ``sos``."""
    b, a = sos[:, :3], sos[:, 4:]
    coeffs = np.hstack([b, -a])
    if not kernel.has_shift:
        return coeffs.astype(kernel.dtype).ravel(), 0
    shift = max(0, int(np.ceil(np.log2(np.max(np.abs(coeffs)) * (1 + 2**-14)))))
    scaled = coeffs / 2.0**shift
    if kernel.dtype is np.int16:
        c = _q(scaled, 16)
        layout = np.column_stack([c[:, 0], np.zeros(len(c), np.int64), c[:, 1:]])
        return layout.astype(np.int16).ravel(), shift
    return _q(scaled, 32).astype(np.int32).ravel(), shift


def wheel_output(name: str, impl: Implementation, x: np.ndarray) -> np.ndarray:
    """Output of the PyPI ``cmsisdsp`` wheel's kernel ``name`` (x86-64 build) for ``impl`` on ``x``.

    The independent reference for the emulated kernels: integer kernels must
    give the same words on the core as on the host.
    """
    import cmsisdsp as dsp

    k = KERNELS[name]
    coeffs, shift = cmsis_coefficients(k, cmsis_sections(impl))
    n = len(impl.sections)
    state = np.zeros(k.state_words * n, k.state_dtype)
    if name == "arm_biquad_cascade_df1_q15":
        st = dsp.arm_biquad_casd_df1_inst_q15()
        dsp.arm_biquad_cascade_df1_init_q15(st, n, coeffs, state, shift)
        y = dsp.arm_biquad_cascade_df1_q15(st, x)
    elif name == "arm_biquad_cascade_df1_q31":
        st = dsp.arm_biquad_casd_df1_inst_q31()
        dsp.arm_biquad_cascade_df1_init_q31(st, n, coeffs, state, shift)
        y = dsp.arm_biquad_cascade_df1_q31(st, x)
    elif name == "arm_biquad_cas_df1_32x64_q31":
        st = dsp.arm_biquad_cas_df1_32x64_ins_q31()
        dsp.arm_biquad_cas_df1_32x64_init_q31(st, n, coeffs, state, shift)
        y = dsp.arm_biquad_cas_df1_32x64_q31(st, x)
    else:
        st = dsp.arm_biquad_cascade_df2T_instance_f32()
        dsp.arm_biquad_cascade_df2T_init_f32(st, n, coeffs, state)
        y = dsp.arm_biquad_cascade_df2T_f32(st, x)
    return np.asarray(y).astype(k.dtype)


#: How the builds of :data:`recgen.cortexm.table.BUILDS` are described in the results.
BUILDS_DOC = (
    "built three ways: 'shipped -O3' with the flags the PyPI wheel's kernels are built with "
    "(its setup.py: `" + " ".join(SHIPPED_FLAGS) + "`), 'strict -O2' and 'strict -O3' with "
    "recgen's strict flag set (`-std=c99 -ffp-contract=off` and the warnings, without "
    "`-Werror`) and CMSIS's `-DARM_MATH_LOOPUNROLL`; on the M4F and M7 `__ARM_FEATURE_DSP` "
    "is defined, so CMSIS takes its DSP-extension paths (`ARM_MATH_DSP`)"
)
