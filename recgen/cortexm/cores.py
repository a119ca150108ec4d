"""The Cortex-M cores measured: compiler flags, unicorn CPU model, what they have.

One table (:data:`CORES`), so the compiler flags, the emulated CPU and the
cycle table of a core cannot drift apart. The Cortex-M0+ is emulated as
unicorn's Cortex-M0: both are ARMv6-M with the same instruction set; the
timing differences are in the cycle table, not in the instructions.
"""

from __future__ import annotations

from dataclasses import dataclass

from recgen.core.formats import OWN_FORMATS

__all__ = ["Core", "CORES"]


@dataclass(frozen=True)
class Core:
    """One target core.

    Attributes
    ----------
    name : str
        recgen's name for the core (``cortex-m4f``...), as in ``cmake/arm-none-eabi.cmake``.
    gcc_flags : tuple of str
        ``arm-none-eabi-gcc`` target flags.
    unicorn_cpu : str
        Name of the ``unicorn.arm_const.UC_CPU_ARM_*`` model emulated.
    dsp : bool
        The core has the DSP extension (``__ARM_FEATURE_DSP``: SMLAL-family
        dual 16-bit MACs, SSAT, PKHBT); CMSIS-DSP then takes its DSP paths.
    hard_float : bool
        Single-precision FPU with the hard-float ABI (``float`` in ``s0``).
    """

    name: str
    gcc_flags: tuple[str, ...]
    unicorn_cpu: str
    dsp: bool
    hard_float: bool

    @property
    def fpu(self) -> frozenset[str]:
        """The float precisions the core computes in hardware (none here has a double FPU)."""
        return frozenset({"single"}) if self.hard_float else frozenset()

    @property
    def variants(self) -> tuple[str, ...]:
        """recgen variants measured on this core: the integer ones, and a float one where
        the core has its FPU (the format's ``float_hardware``, :mod:`recgen.core.formats`)."""
        return tuple(
            f.name for f in OWN_FORMATS if f.float_hardware is None or f.float_hardware in self.fpu
        )


CORES = {
    c.name: c
    for c in (
        Core(
            "cortex-m4f",
            ("-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"),
            "UC_CPU_ARM_CORTEX_M4",
            dsp=True,
            hard_float=True,
        ),
        Core(
            "cortex-m7",
            ("-mcpu=cortex-m7", "-mthumb", "-mfpu=fpv5-sp-d16", "-mfloat-abi=hard"),
            "UC_CPU_ARM_CORTEX_M7",
            dsp=True,
            hard_float=True,
        ),
        Core(
            "cortex-m0plus",
            ("-mcpu=cortex-m0plus", "-mthumb", "-mfloat-abi=soft"),
            "UC_CPU_ARM_CORTEX_M0",
            dsp=False,
            hard_float=False,
        ),
    )
}
