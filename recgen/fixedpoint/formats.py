"""Number formats (variants) and the frozen :class:`Implementation` the C is rendered from.

Arithmetic, exactly as emitted (docs/arithmetic.md has the long version):

``f64`` / ``f32``
    Direct form II transposed per section, in the variant's type, per unit
    in and out (``1/IFS`` is folded into the first section's numerator, the
    output gain into the last one's: the output stage's gain is 1). Per
    sample and section::

        y  = b0*x + s1
        s1 = (b1*x - a1*y) + s2
        s2 = b2*x - a2*y

    then the output stage ``out = g*y`` and the clamp.

    DF2T needs two states per section and is what scipy's ``sosfilt`` runs;
    in floating point it has no overflow concern and its round-off is small
    for these low orders. The C is compiled with ``-ffp-contract=off`` so
    there are no fused multiply-adds and numpy float32/float64 reproduces it.

``q31`` / ``q15``
    One integer kernel: direct form I, int32 data (section inputs, outputs
    and the four states per section), int32 coefficients in Q(31-s) with a
    per-section shift ``s`` (the smallest ``s`` such that every coefficient
    fits in int32 and ``sum |c| <= 2**32 - 2``, so that the 64-bit accumulator
    cannot wrap even with every operand at int32 full scale)::

        acc = b0*x + b1*x1 + b2*x2 - a1*y1 - a2*y2         (int64, exact)
        y   = sat32(floor((acc + 2**(q-1)) / 2**q)),  q = 31 - s   (round half up)

    A section with ``feedback`` (residue feedback, a "wide state") also keeps
    the residues ``e = acc - y 2**q`` (``-2**(q-1) <= e < 2**(q-1)``, the bits
    the rounding discarded) of its last two outputs and subtracts what the
    poles make of them::

        acc -= floor((a1*e1 + a2*e2 + 2**(q-1)) / 2**q)   (before the rounding)

    so the recursion runs on the 63-bit value ``y 2**q + e``: its round-off is
    no longer amplified by ``1/A(z)`` (the 32x64 accuracy of CMSIS-DSP's
    ``arm_biquad_cas_df1_32x64_q31``, with 32x32 multiplies only: 2 more per
    section, 2 more state words). The residue is then carried on, so that
    the section's output rounding reaches nothing: a section with
    ``input_residue`` takes the previous section's residues ``r`` (``p``
    their fraction bits; both sections have feedback) into its feed-forward
    sum, after ``b2*x2``::

        acc += floor((b0*r + b1*r1 + b2*r2 + 2**(p-1)) / 2**p)

    i.e. it filters the previous section's 63-bit value ``x 2**p + r`` (3
    more multiplies, 2 more state words r1 r2); with ``output_residue`` the
    output stage adds ``floor((e*G + 2**(q-1)) / 2**q)`` of the last
    section's residue to ``y*G``. Every section's rounding is then carried
    to the output stage, whose rounding (about 0.29 LSB RMS) is what is
    left. All of it is decided per section from noise gains (only where it
    saves at least :data:`FEEDBACK_PAYOFF` output LSB^2: in practice q31,
    not q15). A section's numerator may be lowered by a factor
    ``k >= 0.7`` when that frees a coefficient bit (:func:`fit_numerator`).

    Coefficient words are not plainly rounded: :mod:`recgen.fixedpoint.wordopt`
    picks the integer words whose response is closest to the design.

    Internal full scale 2**31 is one normalised unit (the input full scale
    IFS). Every section is L1-scaled so it cannot saturate; the rest of the
    gain is a memoryless output stage with an int32 gain word ``G`` in
    Q(31-sg)::

        out = satW(floor((y*G + 2**(qo-1)) / 2**qo)),  qo = 31 - sg + 32 - W

    (W = 32 for q31, 16 for q15), then the clamp
    ``clamp_word = floor(clamp / OFS * 2**(W-1))``. ``q31`` takes int32
    words; ``q15`` takes int16 from the A/D (``x32 = x16 * 65536``) and its
    only 16-bit rounding is the output stage's (about 0.29 LSB RMS): that is
    what makes q15 far better than CMSIS-DSP's q15 biquad on poles near
    z = 1, for the price of 32x32->64 multiplies instead of 16x16->32.

``init_steady`` (fixed point) sets each section to the integer fixed point
``y* = sat32(round_half_up(B x / D))`` with ``B = b0+b1+b2`` and
``D = 2**q + a1 + a2``; for ``a1 + a2 < 0`` (every section here, poles in the
right half of the z-plane) ``y*`` is an exact fixed point so the output stays
constant. A feedback section also gets the residue ``e*`` that solves
``D y* + e* + floor((a1+a2) e* / 2**q + 1/2) = B x`` (it exists for
``a1 + a2 < 0``), again an exact fixed point; with an input residue ``B x``
becomes the constant feed-forward sum ``B x + floor((B r* + 2**(p-1)) / 2**p)``.
Float variants store each section's DC gain and set the DF2T states from it;
their output is constant to within rounding.
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from recgen.core.errors import DesignError, InputError
from recgen.core.filters import CarriesIO, FilterIO
from recgen.core.formats import NumberFormat, format_of, is_fixed
from recgen.core.names import RUNTIME_ABI

__all__ = [
    "SECTION_WORDS",
    "SectionImpl",
    "TableRow",
    "Implementation",
    "table_header_word",
    "table_crc32",
    "choose_shift",
    "design_parts",
    "fit_numerator",
    "NUMERATOR_FLOOR",
    "FEEDBACK_PAYOFF",
    "FOLD",
    "MAX_HEADROOM",
    "UNIT_GAIN",
    "is_folded",
]

#: Words per section in the coefficient table: b0 b1 b2 a1 a2 and shift (fixed) or DC gain (float).
SECTION_WORDS = 6
#: The FilterIO fields an Implementation dict holds at its top level (all but the prewarp).
_IO_KEYS = ("role", "sample_time", "input_full_scale", "output_full_scale", "output_clamp")
_INT32_MAX = 2**31 - 1
# sum |c| limit: keeps |acc| + |feedback term| (<= 2**31 + 1) + 2**(q-1) below 2**63
_SUM_LIMIT = 2**32 - 2
#: Output noise variance (output LSB^2) a feedback must save to be used (~12 % of 1/12).
FEEDBACK_PAYOFF = 0.01
#: Smallest numerator factor :func:`fit_numerator` accepts to free one coefficient bit.
NUMERATOR_FLOOR = 0.7


def table_header_word(variant: str, num_sections: int) -> int:
    """The 32-bit word the CRC covers before the table: format, section count, runtime ABI.

    Bits 0-7 the variant's registered ``format_code`` (:mod:`recgen.core.formats`),
    8-15 the section count, 16-31 :data:`~recgen.core.names.RUNTIME_ABI`: q31 and q15
    store the same int32 words for one design, and the header keeps their CRCs apart.
    """
    try:
        code = format_of(variant).format_code
    except InputError as exc:
        raise DesignError(f"variant {variant!r} has no format code: register it") from exc
    if not 0 < num_sections <= 0xFF:
        raise DesignError(f"{num_sections} sections do not fit the CRC header's section byte")
    return code | (num_sections << 8) | (RUNTIME_ABI << 16)


def table_crc32(variant: str, num_sections: int, words: Sequence[float]) -> int:
    """CRC-32 (zlib's) of the header word and the table words, both little-endian.

    What ``<prefix>_coeff_crc32()`` computes from the table in memory and what
    ``<PREFIX>_COEFF_CRC32`` states.
    """
    dtype = format_of(variant).table_dtype
    head = table_header_word(variant, num_sections).to_bytes(4, "little")
    body = np.asarray(words, dtype=dtype).tobytes()
    return zlib.crc32(head + body) & 0xFFFFFFFF


@dataclass(frozen=True)
class SectionImpl:
    """One section as stored: words ``b``, ``a``, ``shift`` (fixed) or ``dc_gain`` (float).

    ``design_b``/``design_a`` are the unquantised values in the same
    (normalised for fixed point, per-unit for float) units.
    """

    b: tuple[int | float, ...]  # b0 b1 b2: int words (fixed point) or float values
    a: tuple[int | float, ...]  # a1 a2
    shift: int
    dc_gain: float
    design_b: tuple[float, float, float]
    design_a: tuple[float, float]
    feedback: bool = False  # residue feedback (fixed point): the recursion keeps y 2**q + e
    #: Takes the previous section's residue into its feed-forward terms (needs feedback in both).
    input_residue: bool = False

    @property
    def q(self) -> int:
        """Fraction bits of the coefficients (31 - shift)."""
        return 31 - self.shift

    def real_b(self) -> tuple[float, ...]:
        """Stored numerator as real numbers."""
        return tuple(float(v) / 2.0**self.q if isinstance(v, int) else float(v) for v in self.b)

    def real_a(self) -> tuple[float, ...]:
        """Stored denominator (a1, a2) as real numbers."""
        return tuple(float(v) / 2.0**self.q if isinstance(v, int) else float(v) for v in self.a)


@dataclass(frozen=True)
class TableRow:
    """One stored word of the coefficient table, typed (what the sheet lists).

    ``section`` is ``"s0"``, ``"s1"``, ... or ``"out"``; ``name`` one of b0,
    b1, b2, a1, a2, ``shift`` and ``dc_gain`` (per section) or ``gain`` and
    ``gain_shift`` (output stage). ``word`` is the stored word (int for fixed
    point, float for f32/f64), ``value`` the real number it stands for,
    ``designed`` the unquantised value (= ``value`` for shifts and gains
    without a design counterpart). ``q_format`` (``"Q2.29"``: integer bits .
    fraction bits) and ``shift`` (its integer bits) are set for fixed-point
    coefficients and the output gain, None otherwise.
    """

    section: str
    name: str
    word: int | float
    value: float
    designed: float
    q_format: str | None = None
    shift: int | None = None

    @property
    def frac_bits(self) -> int | None:
        """Fraction bits of ``q_format`` (31 - shift); None without a Q format."""
        return None if self.shift is None else 31 - self.shift


@dataclass(frozen=True)
class Implementation(CarriesIO):
    """Everything the emitted C computes, frozen and JSON-serialisable.

    Units at the C interface: float variants take and return per unit;
    ``q31``/``q15`` take words with ``input_scale`` words per pu and return
    words with ``output_scale`` words per pu. ``clamp_word`` is the output
    clamp in output words (pu for floats), None when there is no clamp.
    ``io`` is the cascade's :class:`~recgen.core.filters.FilterIO` (or one with
    other full scales or clamp, when :func:`~recgen.fixedpoint.implement`
    was given them).
    """

    io: FilterIO
    variant: str
    structure: str  # "df1" or "df2t"
    clamp_word: int | float | None
    norm: str
    sections: tuple[SectionImpl, ...]
    output_gain: int | float  # stored output-stage gain word
    output_shift: int  # sg: the gain is in Q(31-sg) (0 for floats)
    design_output_gain: float  # unquantised output gain
    schema: int = field(default=1)
    output_residue: bool = False  # output stage adds the last section's residue x G

    def __post_init__(self) -> None:
        """Refuse residue flags the kernels cannot run (e.g. from a hand-edited manifest)."""
        fixed = is_fixed(self.variant)
        for i, sec in enumerate(self.sections):
            if (sec.feedback or sec.input_residue) and not fixed:
                raise InputError(
                    f"implementation section {i}: feedback/input_residue need a fixed-point "
                    f"variant, not {self.variant}; set them to false"
                )
            if sec.input_residue and not (i > 0 and sec.feedback and self.sections[i - 1].feedback):
                raise InputError(
                    f"implementation section {i}: input_residue needs feedback in this and "
                    "the previous section (the residue exists only there); set it to false"
                )
        if self.output_residue and not (self.sections and self.sections[-1].feedback):
            raise InputError(
                "implementation output_residue needs feedback in the last section; set it to false"
            )

    @property
    def output_q(self) -> int:
        """Right shift of the fixed-point output stage (31 - sg + 32 - W)."""
        return 31 - self.output_shift + 32 - self.fixed_word_bits

    # ----------------------------------------------------------------- properties
    @property
    def number_format(self) -> NumberFormat:
        """The variant's registry entry (:mod:`recgen.core.formats`)."""
        return format_of(self.variant)

    @property
    def is_fixed(self) -> bool:
        return self.number_format.is_fixed

    def first_order(self, i: int) -> bool:
        """Whether float section ``i`` runs the first-order DF2T form (b2 = a2 = 0 exactly).

        Decided on the stored words in the variant's type, so the C
        (``recgen_df2t_*_step1``) and the reference skip the same terms: the
        full form's ``0*x - 0*y`` is not a no-op under IEEE rules (signed
        zeros, NaN from an infinite input), so neither may drop it alone.
        Fixed-point sections are never first order (their DF1 has no such form).
        """
        if self.is_fixed:
            return False
        t = np.dtype(self.number_format.dtype).type
        sec = self.sections[i]
        return bool(t(sec.b[2]) == 0 and t(sec.a[1]) == 0)

    @property
    def ctype(self) -> str:
        return self.number_format.c_type

    @property
    def coeff_ctype(self) -> str:
        """C type of the coefficient table (int32_t for both fixed variants)."""
        return self.number_format.coeff_c_type

    @property
    def word_bits(self) -> int | None:
        """Bits of the interface word (32, 16) or None for floats."""
        return self.number_format.word_bits

    @property
    def fixed_word_bits(self) -> int:
        """:attr:`word_bits` of a fixed-point variant (asked only where one is)."""
        bits = self.word_bits
        if bits is None:
            raise DesignError(f"{self.variant} is floating point: it has no interface word")
        return bits

    @property
    def input_scale(self) -> float:
        """Interface words per pu at the input (1 for floats)."""
        if not self.is_fixed:
            return 1.0
        return 2.0 ** (self.fixed_word_bits - 1) / self.input_full_scale

    @property
    def output_scale(self) -> float:
        """Interface words per pu at the output (1 for floats)."""
        if not self.is_fixed:
            return 1.0
        return 2.0 ** (self.fixed_word_bits - 1) / self.output_full_scale

    @property
    def lsb_pu(self) -> float:
        """One output LSB in pu (float variants: the spacing of the type at 1 pu)."""
        if self.is_fixed:
            return 1.0 / self.output_scale
        return 2.0**-self.number_format.lsb_bits

    @property
    def state_layout(self) -> tuple[str, ...]:
        """Names of the state words of the widest section, in the C struct's order."""
        if self.structure != "df1":
            return ("s1", "s2")
        return max(
            (self.section_state_layout(i) for i in range(len(self.sections))),
            key=len,
            default=("x1", "x2", "y1", "y2"),
        )

    def section_state_layout(self, i: int) -> tuple[str, ...]:
        """Names of section ``i``'s state words.

        ``e1 e2``: its own residues (feedback); ``r1 r2``: the previous
        section's residues it has taken in (input residue; implies feedback).
        """
        if self.structure != "df1":
            return ("s1", "s2")
        sec = self.sections[i]
        words: tuple[str, ...] = ("x1", "x2", "y1", "y2")
        if sec.feedback:
            words += ("e1", "e2")
        if sec.input_residue:
            words += ("r1", "r2")
        return words

    # ----------------------------------------------------------------- tables
    def coefficient_words(self) -> list[int | float]:
        """Flat coefficient table in stored order (ints for fixed, floats for float)."""
        out: list[int | float] = []
        for sec in self.sections:
            out.extend(sec.b)
            out.extend(sec.a)
            out.append(sec.shift if self.is_fixed else sec.dc_gain)
        out.append(self.output_gain)
        if self.is_fixed:
            out.append(self.output_shift)
        return out

    @property
    def output_word_index(self) -> int:
        """Index of the output stage's first word in the coefficient table."""
        return SECTION_WORDS * len(self.sections)

    def coefficient_table(self) -> list[tuple[int | float, str]]:
        """(value, comment) per stored word: section, name and real value."""
        rows = []
        for i, sec in enumerate(self.sections):
            names = ("b0", "b1", "b2", "a1", "a2")
            vals = list(sec.b) + list(sec.a)
            reals = list(sec.real_b()) + list(sec.real_a())
            for name, v, r in zip(names, vals, reals, strict=True):
                fmt = f" (Q{sec.shift}.{sec.q})" if self.is_fixed else ""
                rows.append((v, f"s{i} {name} = {r:.17g}{fmt}"))
            if self.is_fixed:
                fb = "; residue feedback" if sec.feedback else ""
                if sec.input_residue:
                    fb += f"; takes s{i - 1}'s residue"
                rows.append((sec.shift, f"s{i} shift: coefficients in Q{sec.shift}.{sec.q}{fb}"))
            else:
                rows.append((sec.dc_gain, f"s{i} dc gain (init_steady) = {sec.dc_gain:.17g}"))
        if self.is_fixed:
            sg = self.output_shift
            real = self.output_gain / 2.0 ** (31 - sg)
            rows.append((self.output_gain, f"output gain = {real:.17g} (Q{sg}.{31 - sg})"))
            res = "; adds the last residue x gain" if self.output_residue else ""
            rows.append(
                (sg, f"output gain shift: Q{sg}.{31 - sg}, output shift {self.output_q}{res}")
            )
        else:
            rows.append((self.output_gain, f"output gain = {self.output_gain:.17g}"))
        return rows

    def table_rows(self) -> list[TableRow]:
        """The stored table as :class:`TableRow` s, in :meth:`coefficient_table`'s order."""
        rows = []
        fixed = self.is_fixed
        for i, sec in enumerate(self.sections):
            sid = f"s{i}"
            words = list(sec.b) + list(sec.a)
            reals = list(sec.real_b()) + list(sec.real_a())
            designs = list(sec.design_b) + list(sec.design_a)
            for name, w, r, d in zip(
                ("b0", "b1", "b2", "a1", "a2"), words, reals, designs, strict=True
            ):
                q = f"Q{sec.shift}.{sec.q}" if fixed else None
                shift = 31 - sec.q if fixed else None
                value = float(r) if fixed else float(w)
                rows.append(TableRow(sid, name, w, value, float(d), q, shift))
            if fixed:
                rows.append(TableRow(sid, "shift", sec.shift, float(sec.shift), float(sec.shift)))
            else:
                dc = float(sec.dc_gain)
                rows.append(TableRow(sid, "dc_gain", sec.dc_gain, dc, dc))
        if fixed:
            sg = self.output_shift
            real = self.output_gain / 2.0 ** (31 - sg)
            rows.append(
                TableRow("out", "gain", self.output_gain, real, real, f"Q{sg}.{31 - sg}", sg)
            )
            rows.append(TableRow("out", "gain_shift", sg, float(sg), float(sg)))
        else:
            g = float(self.output_gain)
            rows.append(TableRow("out", "gain", self.output_gain, g, g))
        return rows

    def table_bytes(self) -> bytes:
        """Little-endian bytes of the coefficient table (IEEE-754 for floats)."""
        dtype = self.number_format.table_dtype
        return np.asarray(self.coefficient_words(), dtype=dtype).tobytes()

    @property
    def table_header(self) -> int:
        """The header word the CRC covers first (:func:`table_header_word`)."""
        return table_header_word(self.variant, len(self.sections))

    @property
    def crc32(self) -> int:
        """:func:`table_crc32` of the stored table: ``<PREFIX>_COEFF_CRC32``."""
        return table_crc32(self.variant, len(self.sections), self.coefficient_words())

    # ----------------------------------------------------------------- conversions
    def to_word(self, x_pu: NDArray[Any]) -> NDArray[Any]:
        """Per-unit input samples -> the C input type (rounded and saturated for fixed)."""
        x = np.asarray(x_pu, dtype=np.float64)
        fmt = self.number_format
        dtype = np.dtype(fmt.dtype)
        if not self.is_fixed:
            return x.astype(dtype)
        lo, hi = fmt.word_range
        return np.clip(np.round(x * self.input_scale), lo, hi).astype(dtype)

    def from_word(self, y: NDArray[Any]) -> NDArray[np.float64]:
        """Output words of the C type -> per unit (float64)."""
        return np.asarray(y, dtype=np.float64) / self.output_scale

    def input_from_word(self, x: NDArray[Any]) -> NDArray[np.float64]:
        """Input words of the C type -> per unit (float64)."""
        return np.asarray(x, dtype=np.float64) / self.input_scale

    # ----------------------------------------------------------------- designs
    def _compose(self, rows: list[list[float]], out_gain: float) -> NDArray[np.float64]:
        sos = np.array(rows, dtype=float)
        if self.is_fixed:  # words -> pu on both sides
            sos[0, :3] /= self.input_full_scale
            out_gain = out_gain * self.output_full_scale
        sos[-1, :3] *= out_gain
        return sos

    def design_sos(self) -> np.ndarray:
        """(N, 6) float64 scipy sos of the unquantised design, pu in -> pu out."""
        rows = [[*s.design_b, 1.0, *s.design_a] for s in self.sections]
        return self._compose(rows, self.design_output_gain)

    def quantised_sos(self) -> np.ndarray:
        """(N, 6) float64 sos of the stored coefficients, pu in -> pu out (exact values)."""
        rows = [[*s.real_b(), 1.0, *s.real_a()] for s in self.sections]
        g = self.output_gain
        if self.is_fixed:
            g = g / 2.0 ** (31 - self.output_shift)
        return self._compose(rows, float(g))

    # ----------------------------------------------------------------- JSON
    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict (ints stay ints, floats round-trip by repr).

        The io's fields stand at the top level, as they always have; its
        prewarp is the manifest entry's (``prewarp_rad_s``), not repeated here.
        """
        d = asdict(self)
        io = d.pop("io")
        d.update({k: io[k] for k in _IO_KEYS})
        d["sections"] = [
            {k: list(v) if isinstance(v, tuple) else v for k, v in s.items()} for s in d["sections"]
        ]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any], prewarp: float | None = None) -> Implementation:
        """Inverse of :meth:`to_dict` (e.g. reloaded from manifest.json, with its prewarp)."""
        d = dict(d)
        d["io"] = FilterIO(**{k: d.pop(k) for k in _IO_KEYS}, prewarp=prewarp)
        fixed = is_fixed(d["variant"])
        conv = int if fixed else float
        secs = tuple(
            SectionImpl(
                b=tuple(conv(v) for v in s["b"]),
                a=tuple(conv(v) for v in s["a"]),
                shift=int(s["shift"]),
                dc_gain=float(s["dc_gain"]),
                design_b=_floats3(s["design_b"]),
                design_a=_floats2(s["design_a"]),
                feedback=bool(s.get("feedback", False)),
                input_residue=bool(s.get("input_residue", False)),
            )
            for s in d.pop("sections")
        )
        d["output_gain"] = conv(d["output_gain"])
        cw = d.get("clamp_word")
        if cw is not None:
            d["clamp_word"] = int(cw) if fixed else float(cw)
        return cls(sections=secs, **d)


def design_parts(
    row: NDArray[np.float64],
) -> tuple[tuple[float, float, float], tuple[float, float]]:
    """``(b0, b1, b2), (a1, a2)`` of an sos row ``[b0 b1 b2 1 a1 a2]``: a section's design."""
    return (float(row[0]), float(row[1]), float(row[2])), (float(row[4]), float(row[5]))


def _floats3(values: list[float]) -> tuple[float, float, float]:
    """A section's three design numerator values (a manifest's list) as floats."""
    if len(values) != 3:
        raise InputError(f"implementation design_b has {len(values)} values, expected 3")
    return float(values[0]), float(values[1]), float(values[2])


def _floats2(values: list[float]) -> tuple[float, float]:
    """A section's two design denominator values (a1, a2) as floats."""
    if len(values) != 2:
        raise InputError(f"implementation design_a has {len(values)} values, expected 2")
    return float(values[0]), float(values[1])


def choose_shift(coeffs: np.ndarray) -> int:
    """Smallest shift s with every round(c 2**(31-s)) in int32 and their |sum| <= 2**32 - 2."""
    for s in range(0, 31):
        words = np.round(np.asarray(coeffs, float) * 2.0 ** (31 - s))
        if np.max(np.abs(words)) <= _INT32_MAX and np.sum(np.abs(words)) <= _SUM_LIMIT:
            return s
    raise DesignError(
        f"coefficients up to {np.max(np.abs(coeffs)):.6g} need more than 30 bits of integer "
        "part: the section gain is unrealistic (check the full scales)"
    )


def fit_numerator(row: np.ndarray) -> tuple[float, int]:
    """(k, s): numerator factor and shift; k < 1 when scaling the numerator frees a fraction bit.

    The sum rule of :func:`choose_shift` often costs the denominator a bit
    that its words do not need (``a1 = -1.07`` fits Q1.30, but with the
    numerator the sum does not). Lowering the section's numerator gain by
    ``k >= NUMERATOR_FLOOR`` (the output stage takes ``1/k``) then gives the
    denominator one more bit and the numerator ``log2(2 k) > 0`` more bits;
    the section's L1 norm becomes ``k (1 - 2**-8)``, still proved by the
    bounds. ``k`` leaves 2**-8 of the sum limit for the word optimisation.
    """
    row = np.asarray(row, dtype=float)
    b, a = row[:3], row[4:]
    k, s = 1.0, choose_shift(np.r_[b, a])
    while s > 0:
        scale = 2.0 ** (32 - s)  # the next finer format, Q(s-1).(32-s)
        room = _SUM_LIMIT * (1.0 - 2.0**-8) - np.sum(np.round(np.abs(a) * scale))
        need = np.sum(np.abs(b)) * k * scale
        if need <= 0.0 or room <= 0.0:
            break
        kk = k * min(1.0, room / need)
        if kk < NUMERATOR_FLOOR or choose_shift(np.r_[b * kk, a]) != s - 1:
            break
        k, s = kk, s - 1
    return k, s


#: The treatment name of every section of the cost-first plan (:mod:`recgen.fixedpoint.costfirst`).
FOLD = "fold"
#: The output gain word and its shift of a folded filter: exactly 1 (Q1.30).
UNIT_GAIN = (2**30, 1)
#: Largest headroom k (output gain 2**k) a q15 cost-first filter may take.
MAX_HEADROOM = 12


def is_folded(impl: Implementation) -> bool:
    """Whether ``impl`` has the cost-first shape the stage loops compute exactly.

    Every section plain and the output gain a power of two ``2**k`` (``G = 2**30``
    in Q(1+k).(30-k)): ``k = 0`` for q31 (the last section's word is the output
    word), ``0 <= k <= MAX_HEADROOM`` for q15. Here, beside the formats, so that
    the bound analysis can ask without importing what builds the plan.
    """
    if not impl.is_fixed or impl.output_residue:
        return False
    if any(s.feedback or s.input_residue for s in impl.sections):
        return False
    k = impl.output_shift - UNIT_GAIN[1]
    top = 0 if impl.word_bits == 32 else MAX_HEADROOM
    # the design gain is exactly 2**k too: a default plan's gain word that happened to
    # round to 2**30 is not taken for a folded one
    return impl.output_gain == UNIT_GAIN[0] and 0 <= k <= top and impl.design_output_gain == 2.0**k
