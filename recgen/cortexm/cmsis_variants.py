"""The ``cmsis_*`` variants' wrapper C with CMSIS-DSP's own sources, run on an emulated core.

The check that :mod:`recgen.cmsis.arith` says what CMSIS-DSP's C computes on
a Cortex-M: the kernels and inits of the three df1 kernels are built from the
cmsisdsp sdist (:func:`recgen.cortexm.cmsis.extract_sources`) with recgen's
strict flags at ``-O2`` (``-ffp-contract=off``: no FMA contraction, so the
float32 kernel gives the words of its source order) and
``-DARM_MATH_LOOPUNROLL`` (the wheel's setting), linked with the generated
``<prefix>_cmsis_*.c`` files, and each wrapper's ``_init`` and ``_process`` is
called on the core.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping
from pathlib import Path
from typing import TypeVar

import numpy as np

from recgen.cmsis import KERNELS, CmsisFilter, cmsis_name
from recgen.cortexm.cmsis import extract_sources
from recgen.cortexm.cores import CORES
from recgen.cortexm.emulator import Machine
from recgen.cortexm.firmware import build_firmware

__all__ = ["KERNEL_SOURCES", "FLAGS", "extract_kernels", "run_on_core"]

#: CMSIS-DSP files the three df1 kernels need.
KERNEL_SOURCES = tuple(f"{name}.c" for k in KERNELS.values() for name in (k.function, k.init))
#: How the kernels and the wrappers are built for the core.
FLAGS = ("-O2", "-std=c99", "-ffp-contract=off", "-DARM_MATH_LOOPUNROLL")


def extract_kernels(sdist: Path, dest: Path) -> Path:
    """Headers and the df1 kernel sources of ``sdist`` under ``dest``; returns the root."""
    return extract_sources(sdist, dest, extra=KERNEL_SOURCES)


_Key = TypeVar("_Key", bound=Hashable)


def run_on_core(
    root: Path,
    wrappers: list[Path],
    filters: Mapping[_Key, CmsisFilter],
    inputs: Mapping[_Key, np.ndarray],
    work: Path,
    core: str = "cortex-m4f",
) -> dict[_Key, np.ndarray]:
    """{key: output words} of each CmsisFilter in ``filters`` on its input in ``inputs``.

    ``wrappers``: the generated ``.c`` files of every filter (one image holds all).
    """  # fmt: skip
    src = root / "Source" / "FilteringFunctions"
    sources = [src / name for name in KERNEL_SOURCES] + list(wrappers)
    folders = sorted({w.parent for w in wrappers})
    entry = [
        f"{cmsis_name(cf.prefix, cf.variant)}_{fn}"
        for cf in filters.values()
        for fn in ("init", "process")
    ]
    fw = build_firmware(
        sources, CORES[core], work, entry=sorted(set(entry)), flags=FLAGS,
        include_dirs=(root / "Include", root / "PrivateInclude", *folders),
    )  # fmt: skip
    out = {}
    for key, cf in filters.items():
        x = np.asarray(inputs[key])
        m = Machine(fw)
        name = cmsis_name(cf.prefix, cf.variant)
        m.call(f"{name}_init")
        px, py = m.put(x), m.alloc(x.nbytes)
        m.call(f"{name}_process", px, py, len(x))
        out[key] = m.get(py, x.dtype, len(x))
    return out
