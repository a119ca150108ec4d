"""c_runtime's rounding helpers, with and without the saturation test, against exact integers.

``recgen_round_sat_i32`` / ``_res_i32`` / ``_i16`` replace
``sat(recgen_round_shift(v, q))`` in the section and output steps (cheaper on
a 32-bit core: one high-word test instead of a 64-bit bias subtraction and
two 64-bit compares). They must give exactly floor((v + 2^(q-1)) / 2^q)
saturated, and the residue v - y 2^q, for every q the tables allow and for v
at and around each saturation edge, the rounding ties and the ends of the
proved range. ``recgen_round_i32`` / ``_res_i32`` (the ``_nosat`` steps and
the residue terms) must give the same floor wherever it fits int32 and its
low 32 bits outside, with the same residue. Under clang's sanitizers (which
also flag well-defined unsigned wrap-around) none of them may do anything
undefined or wrapping. One driver prints every helper's result per case.
"""

from __future__ import annotations

import subprocess

import numpy as np
import pytest
from cinfra import require

from recgen.codegen import runtime_files
from recgen.verify.build import STRICT_FLAGS

STRICT = list(STRICT_FLAGS)  # the flags verify compiles every generated file with


def _cases(width: int, qmax: int) -> list[tuple[int, int]]:
    """(v, q): the saturation edges 2^(width-1+q) -/+ 2^(q-1) +- 3, ties, zero, range ends, random.

    The random values are drawn both inside the range whose rounded result fits
    ``width`` bits (where the helpers without the test must be exact) and across
    the whole int64 range (mostly outside it).
    """
    rng = np.random.default_rng(7)
    out = []
    for q in range(1, qmax + 1):
        half = 1 << (q - 1)
        top = (1 << 63) - half - 1  # largest v with v + 2^(q-1) < 2^63
        edge = 1 << (width - 1 + q)
        vs = {0, 1, -1, half, -half, half - 1, -half - 1, top, -(1 << 63)}
        for e in (edge, -edge):
            for d in range(-3, 4):
                vs.update({e - half + d, e + d})
        lo, hi = -edge - half, min(edge - half - 1, top)  # the rounded result fits
        vs.update(int(x) for x in rng.integers(lo, hi, 12, endpoint=True))
        vs.update(int(x) for x in rng.integers(-(1 << 62), 1 << 62, 8))
        vs.update(int(x) >> max(0, 61 - width - q) for x in rng.integers(-(1 << 62), 1 << 62, 8))
        out += [(v, q) for v in sorted(vs) if -(1 << 63) <= v <= top]
    return out


def _exact(v: int, q: int) -> tuple[int, int]:
    """Python's floor((v + 2^(q-1)) / 2^q) and the residue v - y 2^q."""
    y = (v + (1 << (q - 1))) >> q
    return y, v - y * (1 << q)


def _driver(cases32, cases16) -> str:
    def lit(v: int) -> str:
        return "INT64_MIN" if v == -(1 << 63) else f"INT64_C({v})"

    rows32 = ",\n".join(f"    {{{lit(v)}, {q}u}}" for v, q in cases32)
    rows16 = ",\n".join(f"    {{{lit(v)}, {q}u}}" for v, q in cases16)
    return f"""#include <stdio.h>
#include <inttypes.h>
#include "recgen_runtime.h"
typedef struct {{ int64_t v; unsigned q; }} case_t;
static const case_t c32[] = {{
{rows32}
}};
static const case_t c16[] = {{
{rows16}
}};
int main(void)
{{
    size_t i;
    for (i = 0u; i < sizeof c32 / sizeof c32[0]; ++i) {{
        int32_t e = 0;
        int32_t f = 0;
        int64_t v = c32[i].v;
        unsigned q = c32[i].q;
        int32_t y = recgen_round_sat_res_i32(v, q, &e);
        int32_t z = recgen_round_res_i32(v, q, &f);
        printf("%" PRId32 " %" PRId32 " %" PRId32 " %" PRId32 " %" PRId32 " %" PRId32 "\\n",
               y, e, recgen_round_sat_i32(v, q), z, f, recgen_round_i32(v, q));
    }}
    for (i = 0u; i < sizeof c16 / sizeof c16[0]; ++i) {{
        printf("%d\\n", (int)recgen_round_sat_i16(c16[i].v, c16[i].q));
    }}
    return 0;
}}
"""


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    d = tmp_path_factory.mktemp("roundsat")
    for name, text in runtime_files().items():
        (d / name).write_text(text)
    c32, c16 = _cases(32, 31), _cases(16, 47)
    (d / "drv.c").write_text(_driver(c32, c16))
    return d, c32, c16


def _check(out: str, c32, c16):
    lines = out.split("\n")
    assert len(lines) == len(c32) + len(c16) + 1
    inside = 0
    for (v, q), line in zip(c32, lines, strict=False):
        y, e, y2, z, f, z2 = (int(t) for t in line.split())
        want, res = _exact(v, q)  # -2^(q-1) <= res < 2^(q-1): defined for every v
        sat = min(max(want, -(1 << 31)), (1 << 31) - 1)
        wrapped = (want + (1 << 31)) % (1 << 32) - (1 << 31)  # documented outside the range
        assert (y, y2, e) == (sat, sat, res), ("sat", v, q, line)
        assert (z, z2, f) == (wrapped, wrapped, res), ("nosat", v, q, line)
        inside += want == sat
    assert inside > len(c32) // 2  # most cases where the helpers without the test are exact
    for (v, q), line in zip(c16, lines[len(c32) :], strict=False):
        assert int(line) == min(max(_exact(v, q)[0], -(1 << 15)), (1 << 15) - 1), (v, q, line)


@pytest.mark.parametrize("cc", ["gcc", "clang"])
def test_round_helpers_match_exact_integers(source, cc):
    d, c32, c16 = source
    require(cc)
    exe = d / f"drv_{cc}"
    san = ["-fsanitize=undefined,integer,implicit-conversion", "-fno-sanitize-recover=all"]
    flags = [*STRICT, "-O1", *(san if cc == "clang" else [])]
    r = subprocess.run([cc, *flags, "-I", str(d), "-o", str(exe), str(d / "drv.c")],
                       capture_output=True, text=True)  # fmt: skip
    if r.returncode != 0 and cc == "clang" and "sanitizer" in r.stderr.lower():
        pytest.skip(f"clang cannot link UBSan here: {r.stderr.strip()[:200]}")
    assert r.returncode == 0, r.stderr
    run = subprocess.run([str(exe)], capture_output=True, text=True, timeout=30)
    assert run.returncode == 0 and "runtime error" not in run.stderr, run.stderr
    _check(run.stdout, c32, c16)
