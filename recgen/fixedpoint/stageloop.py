"""The stage loop of a cost-first section, instruction by instruction (Thumb-2, DSP extension).

What :mod:`recgen.codegen.fastasm` emits as assembly for each section of a
cost-first filter (:mod:`recgen.fixedpoint.costfirst`), decided here, where
the dial can also count it (:func:`loop_instructions`) without the code
generator. Each sample computes exactly what ``recgen_df1_i32_step`` (or
``_nosat``) computes for its section, and the last section also the folded
output stage (gain ``2**k``) and the clamp::

    smull/smlal      acc = b2 x2 + b0 x + b1 x1 + (-a1) y1 + (-a2) y2   (zero words skipped)
    adds/adc         acc + 2**(q-1)
    lsr/orr          y = low word of (acc + 2**(q-1)) >> q
    ssat/cmp/mvn/eor sat32, where the overflow proof does not remove it:
                     the value fits iff the high word fits in q bits
    then (last section) the q15 word (sat16 of the 64-bit value shifted by
    q + 16 - k) and the clamp (two compares).

Registers: r0:r1 the accumulator, r2 the input pointer, r3 the output pointer
(or the clamp word when the section runs in place), r4-r8 b0 b1 b2 -a1 -a2,
r9-r12 x1 x2 y1 y2, lr the pass counter. Two samples per pass: the second
swaps the roles of the delay-line registers, so nothing is moved.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from recgen.fixedpoint.inrange import saturation_proof

if TYPE_CHECKING:
    from recgen.fixedpoint.formats import Implementation

__all__ = ["SectionLoop", "load_word", "loop_instructions", "pass_body", "section_loops"]

ACC_LO, ACC_HI = "r0", "r1"
PX, PY = "r2", "r3"
COEF = ("r4", "r5", "r6", "r7", "r8")  # b0 b1 b2 -a1 -a2
CNT = "lr"


@dataclass(frozen=True)
class SectionLoop:
    """One section's stage loop: what it reads, writes and decides."""

    name: str  # the function's symbol
    index: int  # section index (its state member s<index>, table offset 6 index)
    words: tuple[int, ...]  # b0 b1 b2 a1 a2 (only which are zero matters here)
    q: int  # fraction bits of the coefficients
    in16: bool  # reads int16 A/D words (x32 = x16 * 65536)
    out16: bool  # writes int16 output words (last section of a q15 filter)
    in_place: bool  # reads and writes the same int32 buffer (the pointer in r2)
    saturate: bool  # keeps the sat32 test (no overflow proof)
    last: bool
    out_shift: int  # k: the folded output stage multiplies by 2**k (q15 last section)
    clamp: int | None  # clamp word of the last section's output, None: no clamp

    @property
    def c_in(self) -> str:
        return "int16_t" if self.in16 else "int32_t"

    @property
    def c_out(self) -> str:
        return "int16_t" if self.out16 else "int32_t"


def section_loops(impl: Implementation, prefix: str, proved: tuple[bool, ...]) -> list[SectionLoop]:
    """The stage loop of each section of folded ``impl`` (``proved``: no sat32 test needed)."""
    n = len(impl.sections)
    q15 = impl.word_bits == 16
    out = []
    for i, sec in enumerate(impl.sections):
        last = i == n - 1
        out.append(
            SectionLoop(
                name=f"{prefix}_s{i}_block",
                index=i,
                words=tuple(int(v) for v in (*sec.b, *sec.a)),
                q=sec.q,
                in16=q15 and i == 0,
                out16=q15 and last,
                in_place=i > 0 and not (q15 and last),
                saturate=not proved[i],
                last=last,
                out_shift=impl.output_shift - 1 if last else 0,
                clamp=int(impl.clamp_word) if last and impl.clamp_word is not None else None,
            )
        )
    return out


def _mac(loop: SectionLoop, xnew: str, x1: str, y1: str, y2: str) -> list[tuple[bool, str, str]]:
    """(used, coefficient register, data register) of the products after x2's."""
    pairs = ((0, xnew), (1, x1), (3, y1), (4, y2))
    return [(loop.words[j] != 0, COEF[j], r) for j, r in pairs]


def _sample(loop: SectionLoop, xa: str, xb: str, ya: str, yb: str) -> list[str]:
    """One sample: x1 in ``xa``, x2 in ``xb`` (the new x goes there), y1 ``ya``, y2 ``yb``."""
    lo, hi, q = ACC_LO, ACC_HI, loop.q
    terms = []
    if loop.words[2]:
        terms.append((COEF[2], xb))
    load = []
    if loop.in16:
        load += [f"ldrsh {xb}, [{PX}], #2", f"lsl {xb}, {xb}, #16"]
    elif loop.in_place:
        load.append(f"ldr {xb}, [{PX}]")
    else:
        load.append(f"ldr {xb}, [{PX}], #4")
    body = []
    if terms:
        body.append(f"smull {lo}, {hi}, {terms[0][0]}, {terms[0][1]}")
        body += load
        first = False
    else:
        body += load
        first = True
    for used, c, r in _mac(loop, xb, xa, ya, yb):
        if not used:
            continue
        body.append(f"{'smull' if first else 'smlal'} {lo}, {hi}, {c}, {r}")
        first = False
    if first:  # every word zero: the accumulator is 0
        body += [f"movs {lo}, #0", f"movs {hi}, #0"]
    body += [
        f"adds {lo}, {lo}, #{1 << (q - 1)}",
        f"adc {hi}, {hi}, #0",
        f"lsr {lo}, {lo}, #{q}",
        f"orr {yb}, {lo}, {hi}, lsl #{32 - q}" if q < 32 else f"mov {yb}, {hi}",
    ]
    if loop.saturate:
        body += [
            f"ssat {lo}, #{q}, {hi}",
            f"cmp {lo}, {hi}",
            "itt ne",
            f"mvnne {yb}, {hi}, asr #31",
            f"eorne {yb}, {yb}, #0x80000000",
        ]
    body += _output(loop, yb)
    return body


def _output(loop: SectionLoop, y: str) -> list[str]:
    """Store the section's output: y itself, or (last section) the q15 word and the clamp."""
    lo, hi = ACC_LO, ACC_HI
    if not loop.last:
        return [f"str {y}, [{PX}], #4" if loop.in_place else f"str {y}, [{PY}], #4"]
    body = []
    if loop.out16:
        k, q = loop.out_shift, loop.q
        top = q + 15 - k  # the rounding bit of the 16-bit word in the accumulator
        if not loop.saturate and top >= 32:  # |hi| < 2**(q-1): no overflow of the add
            body += [f"add {lo}, {hi}, #{1 << (top - 32)}"]
            sh = top + 1 - 32
            body.append(f"ssat {lo}, #16, {lo}" + (f", asr #{sh}" if sh else ""))
        else:  # sat16(floor((y + 2**(15-k)) / 2**(16-k))), halved first so the add cannot wrap
            body += [f"asr {lo}, {y}, #1", f"add {lo}, {lo}, #{1 << (14 - k)}"]
            body.append(f"ssat {lo}, #16, {lo}, asr #{15 - k}")
        val = lo
    elif loop.clamp is not None:
        body.append(f"mov {lo}, {y}")
        val = lo
    else:
        val = y
    if loop.clamp is not None:
        c = PY if loop.in_place else hi
        if not loop.in_place:
            body += load_word(hi, loop.clamp)
        body += [
            f"cmp {val}, {c}", "it gt", f"movgt {val}, {c}",
            f"cmn {val}, {c}", "it lt", f"rsblt {val}, {c}, #0",
        ]  # fmt: skip
    if loop.out16:
        body.append(f"strh {val}, [{PY}], #2")
    else:
        body.append(f"str {val}, [{PX}], #4" if loop.in_place else f"str {val}, [{PY}], #4")
    return body


def load_word(reg: str, value: int) -> list[str]:
    """``reg = value`` (a non-negative word) in one or two instructions."""
    if value < 0x10000:
        return [f"movw {reg}, #{value}"]
    return [f"movw {reg}, #{value & 0xFFFF}", f"movt {reg}, #{value >> 16}"]


def pass_body(loop: SectionLoop) -> list[str]:
    """The instructions of one pass (two samples), without the loop's ``subs``/``bne``."""
    xa, xb, ya, yb = "r9", "r10", "r11", "r12"
    return _sample(loop, xa, xb, ya, yb) + _sample(loop, xb, xa, yb, ya)


#: The instructions inside an IT block, executed only when a sample saturates or is clamped.
_CONDITIONAL = frozenset({"mvnne", "eorne", "movgt", "rsblt"})


def loop_instructions(impl: Implementation) -> float:
    """Cortex-M4F instructions per sample of folded ``impl``'s stage loops, counted from them.

    Every instruction of a pass (two samples) but those an IT block skips when
    no sample saturates or is clamped (two per saturating section and
    clamped sample when one does), the loop's ``subs``/``bne`` included.
    What a call adds (register saves, loads of the coefficients and state;
    in a q15 cascade the 32-sample chunks) is not counted: it is about one
    instruction per sample at the lengths of benchmarks/results_costfirst.md.
    """
    loops = section_loops(impl, "f", saturation_proof(impl).sections)
    total = 0
    for lp in loops:
        lines = pass_body(lp)
        total += sum(line.split()[0] not in _CONDITIONAL for line in lines) + 2
    return total / 2.0
