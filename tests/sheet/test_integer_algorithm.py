"""The sheet's fixed-point section is the C's algorithm: code it from sheet.md, match the C.

Everything about the filter comes from ``sheet.md`` alone: the integer
table of each variant (``same as`` resolved) and the key lines of its
"Integer algorithm" block (each section's kernel, ``q``, carried residue and
``p``; the output stage's ``qo``, ``W``, output residue; the clamp). The
filter is implemented here in numpy int64 (no recgen code), run on 10^5
samples (50 rows of 2000 from the initial state: full-scale random words and
full-scale steps, which saturate) and compared bit for bit with the compiled
C of the same build, for q31 and q15, lab and mill.
"""

from __future__ import annotations

import re
import tempfile
from pathlib import Path

import numpy as np
import pytest
from _shared import build_group
from _shared_builds import shared_example_build

from recgen.verify.build import FilterApi, compile_filters, find_compiler

_TITLE = re.compile(r"^## \d+ .*\(`(?P<prefix>\w+)`\)$")
_TABLE = re.compile(r"^#### Coefficients, variant `(?P<v>\w+)`")
_SAME = re.compile(r"^The same coefficient table as `(?P<v>\w+)` above")
_ROW = re.compile(r"^\| (?P<sec>s\d+|out) \| (?P<name>\w+) \| [^|]* \| (?P<int>-?\d+) \|")
_ALGO = re.compile(r"^Integer algorithm, variant `(?P<v>\w+)`")
_SEC = re.compile(
    r"^s(?P<i>\d+): q = (?P<q>\d+); kernel = (?P<k>plain|residue feedback)"
    r"(?:; carried residue from s\d+, p = (?P<p>\d+))?$"
)
_OUT = re.compile(r"^out: qo = (?P<qo>\d+); W = (?P<w>\d+)(?P<res>; output residue from s\d+)?$")
_CLAMP = re.compile(r"^clamp: (?:C = (?P<c>\d+)|none)")


def parse_sheet(text: str) -> dict:
    """{(prefix, variant): {"words": {(sec, name): int}, "sections": [...], "out": {...}}}."""
    filters: dict = {}
    prefix = variant = None
    tables: dict = {}
    in_algo = False
    for line in text.splitlines():
        if m := _TITLE.match(line):
            prefix, in_algo = m["prefix"], False
        elif m := _TABLE.match(line):
            variant, in_algo = m["v"], False
            tables[(prefix, variant)] = {}
        elif (m := _SAME.match(line)) and variant:
            tables[(prefix, variant)] = tables[(prefix, m["v"])]
        elif (m := _ROW.match(line)) and variant and not in_algo:
            tables[(prefix, variant)][(m["sec"], m["name"])] = int(m["int"])
        elif m := _ALGO.match(line):
            in_algo = True
            filters[(prefix, m["v"])] = {"words": tables[(prefix, m["v"])], "sections": []}
        elif in_algo and (m := _SEC.match(line)):
            filters[(prefix, variant)]["sections"].append(
                {
                    "q": int(m["q"]),
                    "feedback": m["k"] == "residue feedback",
                    "p": int(m["p"]) if m["p"] else None,
                }
            )
        elif in_algo and (m := _OUT.match(line)):
            filters[(prefix, variant)]["out"] = {
                "qo": int(m["qo"]),
                "w": int(m["w"]),
                "residue": bool(m["res"]),
            }
        elif in_algo and (m := _CLAMP.match(line)):
            filters[(prefix, variant)]["clamp"] = int(m["c"]) if m["c"] else None
    return filters


def _rs(v: np.ndarray, k: int) -> np.ndarray:
    """floor((v + 2^(k-1)) / 2^k) in int64 (>> on numpy int64 is the arithmetic floor)."""
    return (v + np.int64(1 << (k - 1))) >> k


def run_from_sheet(f: dict, x: np.ndarray) -> np.ndarray:
    """The sheet's algorithm over rows ``x`` (batch, n) of input words, each from zero state."""
    words = f["words"]
    w = f["out"]["w"]
    v = x.astype(np.int64) * (65536 if w == 16 else 1)
    batch, n = v.shape
    lo, hi = -(2**31), 2**31 - 1
    r_prev = None
    for i, sec in enumerate(f["sections"]):
        b0, b1, b2, a1, a2 = (np.int64(words[(f"s{i}", c)]) for c in ("b0", "b1", "b2", "a1", "a2"))
        q = sec["q"]
        x1 = x2 = y1 = y2 = e1 = e2 = r1 = r2 = np.zeros(batch, np.int64)
        y_out = np.empty_like(v)
        e_out = np.empty_like(v)
        for t in range(n):
            xt = v[:, t]
            acc = b0 * xt + b1 * x1 + b2 * x2 - a1 * y1 - a2 * y2
            if sec["p"] is not None:
                r = r_prev[:, t]
                acc = acc + _rs(b0 * r + b1 * r1 + b2 * r2, sec["p"])
                r2, r1 = r1, r
            if sec["feedback"]:
                acc = acc - _rs(a1 * e1 + a2 * e2, q)
            big = _rs(acc, q)
            y = np.clip(big, lo, hi)
            e = acc - (big << q)
            x2, x1, y2, y1, e2, e1 = x1, xt, y1, y, e1, e
            y_out[:, t] = y
            e_out[:, t] = e
        v, r_prev = y_out, e_out
    g = np.int64(words[("out", "gain")])
    prod = v * g
    if f["out"]["residue"]:
        prod = prod + _rs(r_prev * g, f["sections"][-1]["q"])
    out = np.clip(_rs(prod, f["out"]["qo"]), -(2 ** (w - 1)), 2 ** (w - 1) - 1)
    if f.get("clamp") is not None:
        out = np.clip(out, -f["clamp"], f["clamp"])
    return out


def _stimulus(w: int) -> np.ndarray:
    rng = np.random.default_rng(20010615)
    top = 2 ** (w - 1)
    rows = [rng.integers(-top, top, 2000) for _ in range(40)]
    levels = np.array([top - 1, -top, 0, top - 1, top // 2, -top, -(top // 2), 0])
    rows += [np.roll(np.repeat(levels, 250), 37 * k) for k in range(10)]
    return np.stack(rows).astype(np.int16 if w == 16 else np.int32)


@pytest.fixture(
    scope="module",
    params=[pytest.param(n, marks=build_group(n)) for n in ("lab_15hp", "mill_stand")],
)
def build(request, tmp_path_factory) -> Path:
    if request.param == "lab_15hp":
        return Path(request.getfixturevalue("lab_build")["first"])
    return shared_example_build(tmp_path_factory, request.param)[1]


@pytest.mark.parametrize("variant", ["q31", "q15"])
def test_sheet_algorithm_matches_the_c_bit_for_bit(build, variant):
    if find_compiler("gcc") is None:
        pytest.skip("gcc not found: install gcc")
    sheet = parse_sheet((build / "sheet.md").read_text())
    mine = {k: f for k, f in sheet.items() if k[1] == variant}
    assert len(mine) == 2  # REC and notch
    folder = build / variant
    apis = [FilterApi(p, variant, f"{p}.h", f"{p}.c") for p, _ in mine]
    with tempfile.TemporaryDirectory() as tmp:
        compiled = compile_filters(folder, apis, Path(tmp), compiler="gcc")
        for (prefix, _), f in mine.items():
            x = _stimulus(f["out"]["w"])
            assert x.size == 100_000
            c = compiled.filters[prefix]
            y_c = np.stack([c.run(row) for row in x]).astype(np.int64)
            y_sheet = run_from_sheet(f, x)
            assert np.array_equal(y_sheet, y_c), (prefix, variant, np.argwhere(y_sheet != y_c)[:3])
            assert np.any(y_c != 0)
