"""The CRC-32 the generated C computes, restated for tests from its documented layout.

docs/arithmetic.md: zlib's CRC-32 over a little-endian header word (bits 0-7 the
format code f64 1, f32 2, q31 3, q15 4; bits 8-15 the section count; bits 16-31 the
runtime ABI of c_runtime/recgen_runtime.h), then the table's little-endian words.
"""

from __future__ import annotations

import re
import struct
import zlib
from pathlib import Path

import numpy as np

FORMAT = {"f64": 1, "f32": 2, "q31": 3, "q15": 4}
DTYPE = {"f64": "<f8", "f32": "<f4", "q31": "<i4", "q15": "<i4"}
_RUNTIME = Path(__file__).resolve().parents[2] / "c_runtime" / "recgen_runtime.h"


def runtime_abi() -> int:
    return int(re.search(r"#define RECGEN_RUNTIME_ABI (\d+)", _RUNTIME.read_text()).group(1))


def table_crc(variant: str, words: list) -> int:
    """CRC of the header word and ``words`` (6 per section, then 1 or 2 output words)."""
    out = 2 if variant in ("q31", "q15") else 1
    sections, rest = divmod(len(words) - out, 6)
    assert rest == 0
    head = struct.pack("<BBH", FORMAT[variant], sections, runtime_abi())
    return zlib.crc32(head + np.asarray(words, dtype=DTYPE[variant]).tobytes()) & 0xFFFFFFFF
