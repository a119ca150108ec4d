"""Maximum-length pseudo-random binary sequences (PRBS) for identification tests.

A PRBS is the excitation of thesis ch. 5: a two-level signal whose spectrum
is flat up to about 0.4 of its clock rate, periodic, and uncorrelated with
everything else in the drive, so its period can be averaged and its cross
spectra separate the plant from the noise. The generator is a Fibonacci
linear-feedback shift register over primitive polynomials (Xilinx XAPP052
tap table); with ``n`` bits it repeats every ``2**n - 1`` bits. Each bit is
held for ``divider`` samples (the clock divider), which moves the flat band
down to the frequencies of the drivetrain.
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from recgen.codegen.emit import c_literal, environment
from recgen.core.errors import InputError
from recgen.core.names import MANIFEST

__all__ = ["TAPS", "MIN_BITS", "MAX_BITS", "PrbsSpec", "lfsr_bits", "prbs_sequence", "prbs_files"]

#: Feedback taps of a maximum-length register of n bits (primitive polynomials).
TAPS: dict[int, tuple[int, ...]] = {
    3: (3, 2), 4: (4, 3), 5: (5, 3), 6: (6, 5), 7: (7, 6), 8: (8, 6, 5, 4),
    9: (9, 5), 10: (10, 7), 11: (11, 9), 12: (12, 6, 4, 1), 13: (13, 4, 3, 1),
    14: (14, 5, 3, 1), 15: (15, 14), 16: (16, 15, 13, 4), 17: (17, 14), 18: (18, 11),
    19: (19, 6, 2, 1), 20: (20, 17),
}  # fmt: skip
MIN_BITS = min(TAPS)
#: 2**20 - 1 bits packed is a 128 KiB C table: the most a drive controller's flash should carry.
MAX_BITS = max(TAPS)


@dataclass(frozen=True)
class PrbsSpec:
    """What ``recgen prbs`` was asked for.

    ``amplitude`` is in per unit torque, or in D/A counts when ``counts`` is
    true (then it is an integer and the C table yields ``int32_t``).
    ``periods`` is how many periods the CSV holds and the C injector plays
    before it falls silent (0 in C: repeat for ever).
    """

    bits: int
    divider: int
    amplitude: float
    periods: int
    counts: bool = False

    def __post_init__(self) -> None:
        if self.bits not in TAPS:
            raise InputError(
                f"--bits {self.bits}: the register length must be {MIN_BITS} to {MAX_BITS}"
            )
        if not 1 <= self.divider <= 65535:
            raise InputError(f"--divider {self.divider}: give a clock divider from 1 to 65535")
        if not np.isfinite(self.amplitude) or self.amplitude <= 0.0:
            raise InputError(f"--amplitude {self.amplitude}: give a positive amplitude")
        if self.counts and (self.amplitude != int(self.amplitude) or self.amplitude > 2**30):
            raise InputError(
                f"--amplitude {self.amplitude} counts: counts must be a whole number up to 2^30"
            )
        if not self.counts and self.amplitude > 1.0:
            raise InputError(
                f"--amplitude {self.amplitude}: more than 1 pu torque is no test signal; "
                "give a few percent (0.05) or counts ('200 counts')"
            )
        if not 1 <= self.periods <= 100000:
            raise InputError(f"--periods {self.periods}: give 1 to 100000 periods")

    @property
    def length(self) -> int:
        """Bits in one period, ``2**bits - 1``."""
        return (1 << self.bits) - 1

    @property
    def period_samples(self) -> int:
        """Samples in one period: bits times the divider."""
        return self.length * self.divider


def lfsr_bits(bits: int) -> NDArray[np.uint8]:
    """One period (``2**bits - 1`` values of 0/1) of the maximum-length register.

    State starts all ones; each step outputs the lowest bit, shifts right and
    feeds the XOR of the tapped bits into the top.
    """
    taps = TAPS[bits]
    mask = 0
    for t in taps:
        mask |= 1 << (bits - t)
    state = (1 << bits) - 1
    n = (1 << bits) - 1
    out = np.empty(n, dtype=np.uint8)
    for i in range(n):
        out[i] = state & 1
        feedback = (state & mask).bit_count() & 1
        state = (state >> 1) | (feedback << (bits - 1))
    return out


def prbs_sequence(spec: PrbsSpec) -> NDArray[np.float64]:
    """The excitation, sample by sample: ``+/-amplitude``, each bit held ``divider`` samples."""
    one = np.where(lfsr_bits(spec.bits) == 1, spec.amplitude, -spec.amplitude)
    return np.tile(np.repeat(one, spec.divider), spec.periods)


def _npz_bytes(arrays: Mapping[str, NDArray[np.generic]]) -> bytes:
    """An ``.npz`` archive with a fixed member date, so the same sequence gives the same bytes."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for name in sorted(arrays):
            member = io.BytesIO()
            np.lib.format.write_array(member, np.ascontiguousarray(arrays[name]))
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            zf.writestr(info, member.getvalue())
    return buf.getvalue()


def _value_text(value: float, counts: bool) -> str:
    """A CSV value: integer counts, or the shortest round-trip float."""
    return str(int(value)) if counts else repr(float(value))


def prbs_files(spec: PrbsSpec, recgen_version: str) -> dict[str, str | bytes]:
    """Every file ``recgen prbs`` writes: ``prbs.csv``, ``prbs.npz``, ``prbs.c``, ``prbs.h``.

    Plus ``manifest.json`` (recgen version and each file's sha256), which marks the
    folder as recgen output so a later run may replace it.
    """
    seq = prbs_sequence(spec)
    lines = ["sample,value"]
    lines += [f"{i},{_value_text(v, spec.counts)}" for i, v in enumerate(seq.tolist())]
    bits = lfsr_bits(spec.bits)
    padded = np.zeros(-(-bits.size // 32) * 32, dtype=np.uint64)
    padded[: bits.size] = bits
    weights = np.uint64(1) << np.arange(32, dtype=np.uint64)
    words = (padded.reshape(-1, 32) * weights).sum(axis=1)
    if spec.counts:
        amplitude_literal = c_literal(int(spec.amplitude), "int32_t")
        amplitude_comment = f"{int(spec.amplitude)} counts"
        value_type, zero = "int32_t", "0"
    else:
        amplitude_literal = c_literal(spec.amplitude, "float")
        amplitude_comment = f"{spec.amplitude!r} pu"
        value_type, zero = "float", "0.0f"
    context = dict(
        recgen_version=recgen_version,
        bits=spec.bits,
        length=spec.length,
        divider=spec.divider,
        periods=spec.periods,
        period_samples=spec.period_samples,
        amplitude_literal=amplitude_literal,
        amplitude_comment=amplitude_comment,
        value_type=value_type,
        zero=zero,
        counts=spec.counts,
        taps=", ".join(str(t) for t in TAPS[spec.bits]),
        words=[f"0x{int(w):08X}u" for w in words],
    )
    env = environment()
    files: dict[str, str | bytes] = {
        "prbs.csv": "\n".join(lines) + "\n",
        "prbs.npz": _npz_bytes(
            {"value": seq.astype(np.int32) if spec.counts else seq, "sample": np.arange(seq.size)}
        ),
        "prbs.h": env.get_template("prbs.h.j2").render(**context),
        "prbs.c": env.get_template("prbs.c.j2").render(**context),
    }
    digests = {
        name: hashlib.sha256(data if isinstance(data, bytes) else data.encode()).hexdigest()
        for name, data in sorted(files.items())
    }
    files[MANIFEST] = (
        json.dumps(
            {"recgen_version": recgen_version, "files": digests, "prbs": vars(spec)},
            sort_keys=True,
            indent=2,
        )
        + "\n"
    )
    return files
