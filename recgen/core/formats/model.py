"""What a number format is: :class:`NumberFormat` and the parts it is made of.

Plain data, no numpy (the registry sits below :mod:`recgen.core.names`, whose
contract keeps it free of libraries): dtypes are numpy's dtype strings
(``"float32"``, ``"<i4"``), which every numpy call accepts as they are.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

__all__ = ["Arithmetic", "CmsisKernel", "NumberFormat", "RuntimeHelpers"]

#: How a format computes, which decides how it is realised, referenced and bounded:
#: ``"df2t"`` recgen's floating-point DF2T, ``"df1"`` recgen's integer DF1 kernel,
#: ``"cmsis"`` CMSIS-DSP's own df1 biquad (recgen.cmsis).
Arithmetic = Literal["df2t", "df1", "cmsis"]
#: ``"recgen"``: recgen's own kernels (``--variant all``); ``"cmsis"``: CMSIS-DSP's (opt-in).


@dataclass(frozen=True)
class RuntimeHelpers:
    """The ``recgen_runtime.h`` helpers the generated C of one format calls.

    ``state``/``section``/``steady``/``reset`` are a plain section's type and
    functions; ``input``/``output``/``clamp`` the interface conversions;
    ``work`` the C type sections exchange; ``output_residue`` the output stage
    that adds the last section's residue (fixed point only, else "").
    """

    state: str
    work: str
    section: str
    steady: str
    reset: str
    input: str
    output: str
    clamp: str
    output_residue: str = ""


@dataclass(frozen=True)
class CmsisKernel:
    """One CMSIS-DSP df1 biquad kernel: its C names, word type and bits (0: float)."""

    function: str
    init: str
    instance: str
    ctype: str
    bits: int  # interface word bits; 0 for float32
    stage_words: int  # coefficients per stage in CMSIS's layout


@dataclass(frozen=True)
class NumberFormat:
    """One number format (variant): what it is and what every stage needs to know of it.

    Attributes
    ----------
    name : str
        The variant's name (``q15``): folder, ``--variant`` and manifest key.
    arithmetic : str
        ``"df2t"``, ``"df1"`` (recgen's own kernels, part of ``all``) or ``"cmsis"``
        (coefficients for CMSIS-DSP's kernels, opt-in) (:data:`Arithmetic`).
    c_type, dtype : str
        C type and numpy dtype of the API's samples.
    coeff_c_type, table_dtype : str
        C type and little-endian numpy dtype of the stored coefficient words.
    word_bits : int or None
        Bits of the interface word (fixed point), None for floats.
    mantissa_bits : int or None
        Fraction bits of a float format (52, 23), None for fixed point.
    format_code : int
        Low byte of the coefficient table's CRC header word; never reused.
    literal_suffix : str
        Suffix of a C floating literal of the type (``f`` for float).
    vectors_per_line : int
        Samples per line in the golden-vector C tables.
    vector_tolerance : float
        Relative tolerance of the golden vectors (0: bit for bit).
    settle_tolerance : float
        Relative level an impulse response must fall below to count as settled.
    response_tolerance : tuple of float or None
        (dB, degrees) of the frequency-response check; None: the default one.
    marker : str
        matplotlib marker of the format in the sheet's figures.
    float_hardware : str or None
        FPU the format needs on a core (``"double"``, ``"single"``), None for integers.
    runtime : RuntimeHelpers or None
        The runtime helpers (recgen's formats), None for CMSIS-DSP's.
    runtime_guard : str
        ``#ifndef`` switch that leaves a float format's runtime block out ("" else).
    cmsis_baselines : tuple of str
        CMSIS-DSP kernels that do the same job, for the Cortex-M comparison.
    counterpart : str
        For a CMSIS-DSP format, recgen's own format of the same word width ("" else).
    cmsis : CmsisKernel or None
        The CMSIS-DSP kernel a CMSIS format's coefficients are for.
    """

    name: str
    arithmetic: Arithmetic
    c_type: str
    dtype: str
    coeff_c_type: str
    table_dtype: str
    word_bits: int | None
    mantissa_bits: int | None
    format_code: int
    literal_suffix: str = ""
    vectors_per_line: int = 8
    vector_tolerance: float = 0.0
    settle_tolerance: float = 1e-9
    response_tolerance: tuple[float, float] | None = None
    marker: str = "o"
    float_hardware: str | None = None
    runtime: RuntimeHelpers | None = None
    runtime_guard: str = ""
    cmsis_baselines: tuple[str, ...] = ()
    counterpart: str = ""
    cmsis: CmsisKernel | None = None

    @property
    def is_fixed(self) -> bool:
        """Integer words at the interface (q31, q15 and their CMSIS-DSP kin)."""
        return self.word_bits is not None

    @property
    def is_cmsis(self) -> bool:
        """Coefficients for CMSIS-DSP's kernels: a folder without recgen's Implementation."""
        return self.arithmetic == "cmsis"

    @property
    def output_words(self) -> int:
        """Words of the output stage after the sections: gain and shift, or the gain."""
        return 2 if self.is_fixed else 1

    @property
    def lsb_bits(self) -> int:
        """``b`` with one output LSB = ``2**-b`` of full scale (floats: one ulp at 1)."""
        if self.word_bits is not None:
            return self.word_bits - 1
        assert self.mantissa_bits is not None
        return self.mantissa_bits

    @property
    def unit_roundoff(self) -> float:
        """Unit roundoff ``2**-(p)`` of a float format (half its ulp at 1)."""
        if self.mantissa_bits is None:
            raise ValueError(f"{self.name} is fixed point: it has no unit roundoff")
        return 2.0 ** -(self.mantissa_bits + 1)

    @property
    def code_scale(self) -> float:
        """Codes per unit of full scale: ``2**(W-1)`` for fixed point, 1 for floats."""
        return 2.0 ** (self.word_bits - 1) if self.word_bits is not None else 1.0

    @property
    def word_range(self) -> tuple[int, int]:
        """Smallest and largest interface word (fixed point only)."""
        if self.word_bits is None:
            raise ValueError(f"{self.name} is floating point: it has no word range")
        return -(2 ** (self.word_bits - 1)), 2 ** (self.word_bits - 1) - 1
