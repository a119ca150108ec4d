"""Instructions and estimated cycles per sample of CMSIS-DSP's biquad kernels on a core.

The same harness as :mod:`recgen.cortexm.measure`: one image holds every
kernel of :data:`~recgen.cortexm.cmsis.KERNELS` (built once per core and
flag set), the init function is called with recgen's sections in the
kernel's format, then the kernel over two block lengths (the per-sample
figure is the difference, as for recgen's ``_process``) and with
``blockSize = 1`` once per sample (the per-interrupt cost, as recgen's
``_step``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from recgen.cortexm.cmsis import KERNELS, Kernel, cmsis_coefficients, cmsis_sections
from recgen.cortexm.cores import Core
from recgen.cortexm.cycles import estimate_cycles
from recgen.cortexm.emulator import Machine
from recgen.cortexm.firmware import Firmware, build_firmware
from recgen.cortexm.measure import BLOCKS, Cost

if TYPE_CHECKING:
    from recgen.fixedpoint.formats import Implementation

__all__ = ["KernelCost", "build_kernels", "kernel_output", "measure_kernel"]


@dataclass(frozen=True)
class KernelCost:
    """One CMSIS kernel on one filter's sections, one core, one flag set."""

    kernel: str
    post_shift: int
    step: Cost  # blockSize = 1, whole call
    process: Cost  # per sample inside a block
    kernel_bytes: int  # the kernel and its init function, shared by every filter
    output: np.ndarray  # the longer block's output words
    step_matches_block: bool  # blockSize 1 gives the block's words (not so under -ffast-math)


def build_kernels(root: Path, core: Core, work: Path, flags: tuple[str, ...]) -> Firmware:
    """One image of every kernel and its init, built from the sources under ``root``."""
    src = root / "Source" / "FilteringFunctions"
    sources = [src / k.source for k in KERNELS.values()] + [
        src / k.init_source for k in KERNELS.values()
    ]
    entry = [k.name for k in KERNELS.values()] + [k.init for k in KERNELS.values()]
    return build_firmware(
        sources, core, work, entry=entry, flags=flags,
        include_dirs=(root / "Include", root / "PrivateInclude"),
    )  # fmt: skip


def _setup(m: Machine, k: Kernel, coeffs: np.ndarray, shift: int, stages: int) -> int:
    inst = m.alloc(64)
    pc = m.put(coeffs)
    ps = m.alloc(np.dtype(k.state_dtype).itemsize * k.state_words * stages)
    args = (inst, stages, pc, ps) + ((shift,) if k.has_shift else ())
    m.call(k.init, *args)
    return inst


def _block(
    m: Machine, k: Kernel, setup: tuple[np.ndarray, int, int], x: np.ndarray
) -> tuple[np.ndarray, int, int]:
    inst = _setup(m, k, *setup)
    px, py = m.put(x), m.alloc(x.nbytes)
    _, trace = m.counted(k.name, inst, px, py, len(x))
    return m.get(py, x.dtype, len(x)), len(trace), estimate_cycles(m.firmware, trace)


def measure_kernel(fw: Firmware, name: str, impl: Implementation, x: np.ndarray) -> KernelCost:
    """Cost of kernel ``name`` of image ``fw`` running ``impl``'s sections on input ``x``.

    ``x`` holds at least ``BLOCKS[1]`` samples in the kernel's word type.
    """
    k = KERNELS[name]
    coeffs, shift = cmsis_coefficients(k, cmsis_sections(impl))
    setup = (coeffs, shift, len(impl.sections))
    m = Machine(fw)
    short, long_ = BLOCKS
    _, i_short, c_short = _block(m, k, setup, x[:short])
    y_long, i_long, c_long = _block(m, k, setup, x[:long_])
    inst = _setup(m, k, *setup)
    px, py = m.put(x[:short]), m.alloc(x[:short].nbytes)
    i_step = c_step = 0
    item = x.dtype.itemsize
    for i in range(short):
        _, trace = m.counted(k.name, inst, px + i * item, py + i * item, 1)
        i_step += len(trace)
        c_step += estimate_cycles(fw, trace)
    y_step = m.get(py, x.dtype, short)
    d = long_ - short
    return KernelCost(
        kernel=name,
        post_shift=shift,
        step=Cost(i_step / short, c_step / short),
        process=Cost((i_long - i_short) / d, (c_long - c_short) / d),
        kernel_bytes=fw.symbols[k.name][1] + fw.symbols[k.init][1],
        output=y_long,
        step_matches_block=bool(
            np.array_equal(y_step.view(np.uint8), y_long[:short].view(np.uint8))
        ),
    )


def kernel_output(fw: Firmware, name: str, impl: Implementation, x: np.ndarray) -> np.ndarray:
    """Output words of kernel ``name`` of image ``fw`` on ``impl``'s sections over all of ``x``.

    One block, not counted: what this build of the kernel computes on the
    core, so its own error can be measured (a float build's words depend on
    its flags).
    """
    k = KERNELS[name]
    coeffs, shift = cmsis_coefficients(k, cmsis_sections(impl))
    m = Machine(fw)
    inst = _setup(m, k, coeffs, shift, len(impl.sections))
    px, py = m.put(x), m.alloc(x.nbytes)
    m.call(k.name, inst, px, py, len(x))
    return m.get(py, x.dtype, len(x))
