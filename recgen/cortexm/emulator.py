"""Call functions of a :class:`~recgen.cortexm.firmware.Firmware` in unicorn, counting instructions.

Calling convention: the AAPCS as ``arm-none-eabi-gcc`` uses it. Integer and
pointer arguments go in ``r0``-``r3`` and then on the stack; with the hard
float ABI a ``float`` argument goes in ``s0`` and a ``float`` result comes
back in ``s0``, otherwise results come back in ``r0``. The return address
``lr`` points at an address inside the image that holds no code; the
emulation stops when the program counter reaches it.

The code hook appends the address of every instruction the core executes
(an instruction in an IT block whose condition fails included: the core
spends its slot on it too) to :attr:`Machine.trace`, so counts and cycle
estimates are made afterwards from the whole trace, vectorised.
"""

from __future__ import annotations

import struct
from typing import Any

import numpy as np
from numpy.typing import DTypeLike, NDArray

from recgen.cortexm.firmware import IMAGE_BASE, IMAGE_SIZE, Firmware

__all__ = ["Machine"]

RAM_BASE = 0x2000_0000
RAM_SIZE = 0x0010_0000
_STACK_TOP = RAM_BASE + RAM_SIZE
_RETURN = IMAGE_BASE + IMAGE_SIZE - 0x10  # never code: the stop address


class Machine:
    """One emulated core with a firmware image loaded and a bump allocator for its RAM."""

    def __init__(self, firmware: Firmware) -> None:
        import unicorn
        from unicorn import arm_const
        from unicorn.unicorn import Uc

        self.firmware = firmware
        self._arm = arm_const
        self.uc = Uc(unicorn.UC_ARCH_ARM, unicorn.UC_MODE_THUMB | unicorn.UC_MODE_MCLASS)
        self.uc.ctl_set_cpu_model(getattr(arm_const, firmware.core.unicorn_cpu))
        self.uc.mem_map(IMAGE_BASE, IMAGE_SIZE)
        self.uc.mem_map(RAM_BASE, RAM_SIZE)
        self.uc.mem_write(IMAGE_BASE, firmware.image)
        self._next = RAM_BASE
        self.trace: list[int] = []
        self.counting = False
        self.uc.hook_add(unicorn.UC_HOOK_CODE, self._hook, begin=IMAGE_BASE, end=_RETURN - 1)

    def _hook(self, uc: object, address: int, size: int, user_data: object) -> None:
        if self.counting:
            self.trace.append(address)

    # ------------------------------------------------------------------ memory

    def alloc(self, nbytes: int, align: int = 8) -> int:
        """Zeroed RAM of ``nbytes``; returns its address."""
        addr = (self._next + align - 1) // align * align
        self._next = addr + nbytes
        if self._next > _STACK_TOP - 0x10000:
            raise MemoryError("emulator RAM exhausted")
        self.uc.mem_write(addr, bytes(nbytes))
        return addr

    def put(self, array: NDArray[Any]) -> int:
        """Copy ``array`` (little-endian, C order) into fresh RAM; returns its address."""
        data = np.ascontiguousarray(array).tobytes()
        addr = self.alloc(max(len(data), 4))
        self.uc.mem_write(addr, data)
        return addr

    def get(self, addr: int, dtype: DTypeLike, count: int) -> NDArray[Any]:
        """``count`` values of ``dtype`` read from ``addr``."""
        dt = np.dtype(dtype)
        return np.frombuffer(bytes(self.uc.mem_read(addr, dt.itemsize * count)), dtype=dt).copy()

    # ------------------------------------------------------------------ calls

    def call(
        self, name: str, *args: int, float_arg: float | None = None, float_result: bool = False
    ) -> int | float:
        """Call function ``name`` with integer/pointer ``args``; returns r0 (or s0) as an int/float.

        ``float_arg`` is the one ``float`` argument of a hard-float function
        (passed in ``s0``; with the soft-float ABI pass its bit pattern in
        ``args`` instead). Counting instructions is on while :attr:`counting`.
        """
        a = self._arm
        regs = (a.UC_ARM_REG_R0, a.UC_ARM_REG_R1, a.UC_ARM_REG_R2, a.UC_ARM_REG_R3)
        sp = _STACK_TOP - 64
        for i, v in enumerate(args):
            word = int(v) & 0xFFFF_FFFF
            if i < 4:
                self.uc.reg_write(regs[i], word)
            else:
                self.uc.mem_write(sp + 4 * (i - 4), struct.pack("<I", word))
        if float_arg is not None:
            bits = struct.unpack("<I", struct.pack("<f", float_arg))[0]
            self.uc.reg_write(a.UC_ARM_REG_S0, bits)
        self.uc.reg_write(a.UC_ARM_REG_SP, sp)
        self.uc.reg_write(a.UC_ARM_REG_LR, _RETURN | 1)
        self.uc.emu_start(self.firmware.address(name) | 1, _RETURN)
        if float_result:
            bits = self.uc.reg_read(a.UC_ARM_REG_S0)
            return float(struct.unpack("<f", struct.pack("<I", bits))[0])
        return int(self.uc.reg_read(a.UC_ARM_REG_R0))

    def counted(
        self, name: str, *args: int, float_arg: float | None = None, float_result: bool = False
    ) -> tuple[int | float, NDArray[np.int64]]:
        """As :meth:`call`, returning also the trace of this call alone."""
        self.trace = []
        self.counting = True
        try:
            result = self.call(name, *args, float_arg=float_arg, float_result=float_result)
        finally:
            self.counting = False
        return result, np.asarray(self.trace, dtype=np.int64)
