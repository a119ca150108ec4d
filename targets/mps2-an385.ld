/* ARM MPS2 AN385 (Cortex-M3) as qemu-system-arm -M mps2-an385 models it:
 * 4 MiB ZBT SSRAM1 at 0x00000000 for code, 4 MiB SSRAM2/3 at 0x20000000. */
MEMORY
{
    FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
    RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}
__stack_size__ = 0x10000;
INCLUDE sections.ld
