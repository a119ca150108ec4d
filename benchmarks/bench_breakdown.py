"""Where a fixed-point sample's Cortex-M4F instructions go; writes docs/cortexm.md's breakdown.

For the lab REC and notch (q31 default plan, q31 all-plain, q15 default),
``_process`` runs over the two block lengths of :data:`recgen.cortexm.measure.BLOCKS`
on the measurement's headline input (``linear``); every executed address is
counted, and the per-sample figure of each address is its count in the
longer block minus the shorter, over their difference (as results.md's
``process`` column, whose totals the table must reproduce). Each address is
then classed twice:

* by instruction (the mnemonic and its operands: multiplies, loads from the
  literal pool, stack spills, other loads and stores, compares and IT
  blocks, branches, moves, SSAT, the remaining data processing);
* by the runtime helper gcc inlined it from: the innermost function that
  ``arm-none-eabi-addr2line -i`` names for the address of a ``-g`` build of
  the same code (``-g`` does not change the code gcc emits; the counts are
  checked against the build without it). The debug line tables blur a few
  addresses, so the helper rows are good to about one instruction.

Run: ``python benchmarks/bench_breakdown.py [--doc docs/cortexm.md]``: the
tables between the ``breakdown`` markers of the doc are replaced.
tests/docs/test_docs_figures.py checks the totals against results.md and
results_plans.md.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

from recgen.cortexm import CORES
from recgen.cortexm.emulator import Machine
from recgen.cortexm.firmware import build_firmware
from recgen.cortexm.measure import BLOCKS, STATE_BYTES, stimulus, write_filter
from recgen.cortexm.table import lab_implementations
from recgen.fixedpoint.plans import with_plan
from recgen.verify.build import STRICT_FLAGS

REPO = Path(__file__).resolve().parent.parent
START, END = "<!-- breakdown:start -->", "<!-- breakdown:end -->"

#: Instruction classes in table order: (label, test on (mnemonic, operands)).
KINDS = (
    ("multiplies (SMULL, SMLAL, UMULL, MLA, MUL, SMLALD...)",
     lambda m, o: re.match(r"(s|u)(mull|mlal)|mla|mls|mul|smla|smua|smus|smmul", m)),
    ("SSAT / USAT", lambda m, o: m.startswith(("ssat", "usat"))),
    ("literal-pool loads (coefficients, constants)",
     lambda m, o: m.startswith("ldr") and "[pc" in o),
    ("stack spills and reloads",
     lambda m, o: re.match(r"(ldr|str)", m) and "[sp" in o),
    ("other loads and stores (x, y, state, coefficients)",
     lambda m, o: re.match(r"(ldr|str|ldm|stm|push|pop)", m)),
    ("compares and IT blocks", lambda m, o: re.match(r"(cmp|cmn|tst|teq|it)", m)),
    ("branches", lambda m, o: re.match(r"(b|cb)", m)),
    ("register moves and built constants", lambda m, o: re.match(r"(mov|mvn)", m)),
    ("adds, subtracts, shifts, logic (rounding, 64-bit sums)", lambda m, o: True),
)  # fmt: skip


def columns() -> list[tuple[str, str, object]]:
    """(column label, prefix, Implementation) of the table's six columns."""
    _, impls = lab_implementations(("q31", "q15"))
    out = []
    for prefix, label in (("lab_15hp_rec", "REC"), ("lab_15hp_notch", "notch")):
        q31 = impls[prefix]["q31"]
        plain = with_plan(q31, ("plain",) * len(q31.sections))
        out += [
            (f"{label} q31 default", prefix, q31),
            (f"{label} q31 plain", prefix, plain),
            (f"{label} q15", prefix, impls[prefix]["q15"]),
        ]
    return out


def _per_address(m: Machine, prefix: str, x) -> Counter:
    """Executed count of every address in the longer block minus the shorter, per sample."""
    counts = []
    for n in BLOCKS:
        state = m.alloc(STATE_BYTES)
        m.call(f"{prefix}_init", state)
        px, py = m.put(x[:n]), m.alloc(x[:n].nbytes)
        _, trace = m.counted(f"{prefix}_process", state, px, py, n)
        counts.append(Counter(trace.tolist()))
    d = BLOCKS[1] - BLOCKS[0]
    return Counter({a: (counts[1][a] - counts[0][a]) / d for a in counts[1] | counts[0]})


def _helpers(elf: Path, addresses: list[int]) -> dict[int, str]:
    """Innermost inlined function of each address (addr2line -a -i -f: the first name)."""
    text = subprocess.run(
        ["arm-none-eabi-addr2line", "-a", "-i", "-f", "-e", str(elf), *map(hex, addresses)],
        capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    out, current = {}, None
    for line in text.splitlines():
        if line.startswith("0x"):  # -a: each address's group starts with the address
            current = int(line, 16)
        elif current is not None and current not in out:
            out[current] = line.strip()  # the innermost function's name comes first
    return out


def breakdown(prefix: str, impl, sha: str, work: Path) -> tuple[Counter, Counter, float]:
    """(per-sample instructions by kind, by helper, total) of one filter's ``_process``."""
    core = CORES["cortex-m4f"]
    src = write_filter(impl, prefix, sha, work / "src")
    x = stimulus(impl, BLOCKS[1], "linear")
    entry = [f"{prefix}_init", f"{prefix}_process"]
    totals = []
    for tag, extra in (("plain", ()), ("g", ("-g",))):
        fw = build_firmware(
            [src], core, work / tag, entry=entry, flags=("-O2", *STRICT_FLAGS, *extra),
            include_dirs=(src.parent,),
        )  # fmt: skip
        per = _per_address(Machine(fw), prefix, x)
        totals.append(sum(per.values()))
    if abs(totals[0] - totals[1]) > 1e-9:
        raise RuntimeError(f"{prefix}: -g changed the count ({totals[0]} vs {totals[1]})")
    live = [a for a, c in per.items() if c]
    names = _helpers(work / "g" / "image.elf", live)
    kinds, helpers = Counter(), Counter()
    for a in live:
        insn = fw.instructions[a]
        label = next(k for k, test in KINDS if test(insn.mnemonic, insn.operands))
        kinds[label] += per[a]
        helpers[names[a]] += per[a]
    return kinds, helpers, totals[0]


def _cell(v: float) -> str:
    return f"{v:.1f}" if v else "0"


def tables() -> list[str]:
    """The two Markdown tables (by instruction kind, by helper) of the six columns."""
    sha, _ = lab_implementations(("q31", "q15"))
    cols = columns()
    results = []
    with tempfile.TemporaryDirectory(prefix="recgen-breakdown-") as tmp:
        for i, (label, prefix, impl) in enumerate(cols):
            results.append(breakdown(prefix, impl, sha, Path(tmp) / str(i)))
            print(f"breakdown: {label} {results[-1][2]:.1f}", file=sys.stderr)
    head = "| per sample | " + " | ".join(c[0] for c in cols) + " |"
    rule = "|---|" + "---:|" * len(cols)
    lines = [head, rule]
    for kind, _ in KINDS:
        lines.append(f"| {kind} | " + " | ".join(_cell(r[0][kind]) for r in results) + " |")
    lines.append("| **total** | " + " | ".join(f"**{r[2]:.1f}**" for r in results) + " |")
    names = sorted({h for r in results for h in r[1]}, key=lambda h: -sum(r[1][h] for r in results))
    big = [h for h in names if max(r[1][h] for r in results) >= 1.0]
    lines += ["", head.replace("per sample", "per sample, by inlined helper"), rule]
    for h in big:
        lines.append(f"| `{h}` | " + " | ".join(_cell(r[1][h]) for r in results) + " |")
    rest = [sum(v for h, v in r[1].items() if h not in big) for r in results]
    lines.append(
        "| other helpers (each under 1 per sample) | " + " | ".join(map(_cell, rest)) + " |"
    )
    lines.append("| **total** | " + " | ".join(f"**{r[2]:.1f}**" for r in results) + " |")
    return lines


def main(argv: list[str] | None = None) -> int:
    """Measure and replace the doc's breakdown tables."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--doc", type=Path, default=REPO / "docs" / "cortexm.md")
    args = ap.parse_args(argv)
    text = args.doc.read_text()
    if START not in text or END not in text:
        print(f"bench_breakdown: {args.doc} has no {START} ... {END} markers", file=sys.stderr)
        return 2
    before, rest = text.split(START, 1)
    after = rest.split(END, 1)[1]
    body = "\n".join(["", *tables(), ""])
    args.doc.write_text(before + START + "\n" + body + "\n" + END + after)
    print(f"wrote {args.doc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
