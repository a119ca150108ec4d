"""Cross-compile C for a Cortex-M core into one flat image the emulator can run.

No start-up code, no vector table, no C library start: the emulator calls
the functions directly by the AAPCS, so the image is only the code, the
constant tables and the (zeroed) data, linked from address 0 by a linker
script written here. Functions named in ``entry`` are the garbage-collection
roots (``-Wl,--undefined``), so the image holds them and what they call
(libgcc's ``__aeabi_lmul`` on the Cortex-M0+, newlib's ``memset`` if the
compiler asks for one) and nothing else.
"""

from __future__ import annotations

import re
import subprocess
from dataclasses import dataclass
from pathlib import Path

from recgen.cortexm.cores import Core

__all__ = ["Firmware", "Instruction", "build_firmware", "object_size"]

#: Image base address and size; the emulator maps exactly this region for it.
IMAGE_BASE = 0x0000_0000
IMAGE_SIZE = 0x0010_0000

_LINKER_SCRIPT = """\
MEMORY { IMAGE (rwx) : ORIGIN = 0x00000000, LENGTH = 1M }
SECTIONS
{
  .text : { *(.text*) *(.rodata*) } > IMAGE
  .data : { *(.data*) } > IMAGE
  .bss : { *(.bss*) *(COMMON) } > IMAGE
  /DISCARD/ : { *(.ARM.exidx*) *(.ARM.extab*) }
}
"""


@dataclass(frozen=True)
class Instruction:
    """One disassembled instruction of the image."""

    size: int
    mnemonic: str
    operands: str


@dataclass(frozen=True)
class Firmware:
    """A linked image: bytes from :data:`IMAGE_BASE`, symbols and disassembly."""

    core: Core
    image: bytes
    symbols: dict[str, tuple[int, int]]  # name -> (address, size in bytes)
    instructions: dict[int, Instruction]
    flags: tuple[str, ...]

    def address(self, name: str) -> int:
        """Address of function ``name`` (without the Thumb bit)."""
        return self.symbols[name][0] & ~1


def _run(cmd: list[str | Path]) -> str:
    done = subprocess.run([str(c) for c in cmd], capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))} failed:\n{done.stdout}{done.stderr}")
    return done.stdout


_INSN = re.compile(r"^\s*([0-9a-f]+):\s+((?:[0-9a-f]{4}\s)+)\s*([a-z][\w.]*)\s*(.*)$")


def _disassemble(elf: Path) -> dict[int, Instruction]:
    out = {}
    for line in _run(["arm-none-eabi-objdump", "-d", elf]).splitlines():
        m = _INSN.match(line)
        if m:
            size = 2 * len(m.group(2).split())
            out[int(m.group(1), 16)] = Instruction(size, m.group(3), m.group(4).strip())
    return out


def _symbols(elf: Path) -> dict[str, tuple[int, int]]:
    out = {}
    for line in _run(["arm-none-eabi-nm", "-S", elf]).splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[2] in "tT":
            out[parts[3]] = (int(parts[0], 16), int(parts[1], 16))
    return out


def build_firmware(
    sources: list[Path],
    core: Core,
    workdir: Path,
    *,
    entry: list[str],
    flags: tuple[str, ...],
    include_dirs: tuple[Path, ...] = (),
) -> Firmware:
    """Compile and link ``sources`` for ``core`` with ``flags`` (optimisation, warnings).

    Parameters
    ----------
    sources : list of Path
        C files.
    core : Core
        Target core; its ``gcc_flags`` come first.
    workdir : Path
        Empty directory for objects and the ELF.
    entry : list of str
        Functions to keep (garbage-collection roots).
    flags : tuple of str
        Further compiler flags (``-O2``, the strict warning set, ``-D`` switches).
    include_dirs : tuple of Path
        ``-I`` directories.
    """
    workdir.mkdir(parents=True, exist_ok=True)
    script = workdir / "image.ld"
    script.write_text(_LINKER_SCRIPT)
    elf = workdir / "image.elf"
    cmd: list[str | Path] = ["arm-none-eabi-gcc", *core.gcc_flags, *flags, "-ffunction-sections"]
    cmd += [f"-I{d}" for d in include_dirs]
    cmd += [*sources, "-nostartfiles", "--specs=nano.specs", f"-Wl,-T,{script}"]
    cmd += ["-Wl,--gc-sections", f"-Wl,-e,{entry[0]}"]
    cmd += [f"-Wl,--undefined={e}" for e in entry]
    cmd += ["-o", elf, "-lc", "-lgcc"]
    _run(cmd)
    binary = workdir / "image.bin"
    _run(["arm-none-eabi-objcopy", "-O", "binary", elf, binary])
    return Firmware(
        core, binary.read_bytes(), _symbols(elf), _disassemble(elf), (*core.gcc_flags, *flags)
    )


def object_size(source: Path, core: Core, workdir: Path, *, flags: tuple[str, ...],
                include_dirs: tuple[Path, ...] = ()) -> int:  # fmt: skip
    """Code plus constant bytes (``text`` of ``arm-none-eabi-size``) of one source's object."""
    workdir.mkdir(parents=True, exist_ok=True)
    obj = workdir / (source.stem + ".o")
    cmd: list[str | Path] = ["arm-none-eabi-gcc", *core.gcc_flags, *flags, "-c", source, "-o", obj]
    _run(cmd + [f"-I{d}" for d in include_dirs])
    return int(_run(["arm-none-eabi-size", obj]).splitlines()[1].split()[0])
