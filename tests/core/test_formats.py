"""The number-format registry (recgen.core.formats): each entry agrees with numpy, C and itself."""

from __future__ import annotations

import numpy as np
import pytest

from recgen.core.errors import InputError
from recgen.core.formats import CMSIS_FORMATS, FORMATS, OWN_FORMATS, format_of, is_fixed
from recgen.core.names import CMSIS_VARIANTS, VARIANTS


def test_the_canonical_orders_come_from_the_registry() -> None:
    assert VARIANTS == ("f64", "f32", "q31", "q15")
    assert tuple(f.name for f in CMSIS_FORMATS) == CMSIS_VARIANTS
    assert FORMATS == OWN_FORMATS + CMSIS_FORMATS


def test_names_and_crc_codes_are_never_shared() -> None:
    assert len({f.name for f in FORMATS}) == len(FORMATS)
    codes = [f.format_code for f in FORMATS]
    assert len(set(codes)) == len(codes) and all(0 < c <= 0xFF for c in codes)


@pytest.mark.parametrize("fmt", FORMATS, ids=lambda f: f.name)
def test_types_agree_with_numpy(fmt) -> None:
    dtype, table = np.dtype(fmt.dtype), np.dtype(fmt.table_dtype)
    assert fmt.table_dtype.startswith("<")  # the CRC covers little-endian words
    if fmt.is_fixed:
        assert dtype.kind == "i" and 8 * dtype.itemsize >= fmt.word_bits
        info = np.iinfo(dtype)
        lo, hi = fmt.word_range
        assert info.min <= lo < hi <= info.max and fmt.mantissa_bits is None
    else:
        assert dtype.kind == "f" and np.finfo(dtype).nmant == fmt.mantissa_bits
        assert fmt.unit_roundoff == float(np.finfo(dtype).eps) / 2
        assert table == dtype.newbyteorder("<")


#: Each format's word, written down from what the format is (IEEE 754 mantissas, two's
#: complement words with one sign bit): name -> (word bits, LSB bits, code scale, words of
#: the output stage after the sections: gain and shift for an integer kernel, gain for float).
WORDS = {
    "f64": (None, 52, 1.0, 1),
    "f32": (None, 23, 1.0, 1),
    "q31": (32, 31, 2.0**31, 2),
    "q15": (16, 15, 2.0**15, 2),
    "cmsis_q31": (32, 31, 2.0**31, 2),
    "cmsis_q15": (16, 15, 2.0**15, 2),
    "cmsis_f32": (None, 23, 1.0, 1),
}


@pytest.mark.parametrize("fmt", FORMATS, ids=lambda f: f.name)
def test_each_format_has_the_figures_of_its_word(fmt) -> None:
    bits = WORDS[fmt.name][0]
    assert (fmt.word_bits, fmt.lsb_bits, fmt.code_scale, fmt.output_words) == WORDS[fmt.name]
    if bits is not None:
        assert fmt.word_range == (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1)


@pytest.mark.parametrize("fmt", OWN_FORMATS, ids=lambda f: f.name)
def test_recgen_formats_carry_their_runtime(fmt) -> None:
    rt = fmt.runtime
    assert rt is not None and fmt.cmsis is None and not fmt.counterpart
    assert (fmt.arithmetic == "df1") == fmt.is_fixed
    assert bool(fmt.runtime_guard) != fmt.is_fixed  # only float blocks can be left out
    assert bool(rt.output_residue) == fmt.is_fixed
    assert (fmt.vector_tolerance > 0) != fmt.is_fixed


@pytest.mark.parametrize("fmt", CMSIS_FORMATS, ids=lambda f: f.name)
def test_cmsis_formats_name_their_kernel_and_counterpart(fmt) -> None:
    kernel = fmt.cmsis
    assert kernel is not None and fmt.runtime is None
    assert kernel.ctype == fmt.c_type and kernel.bits == (fmt.word_bits or 0)
    own = format_of(fmt.counterpart)
    assert not own.is_cmsis and own.word_bits == fmt.word_bits and own.dtype == fmt.dtype


def test_lookup_names_the_known_formats() -> None:
    assert format_of("q15").word_bits == 16 and is_fixed("cmsis_q31") and not is_fixed("f32")
    assert not is_fixed("q23")
    with pytest.raises(InputError, match="q23.*f64, f32, q31, q15, cmsis_q31"):
        format_of("q23")
