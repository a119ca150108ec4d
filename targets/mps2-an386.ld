/* ARM MPS2 AN386 (Cortex-M4F) as qemu-system-arm -M mps2-an386 models it:
 * the same memory map as AN385. */
MEMORY
{
    FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
    RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}
__stack_size__ = 0x10000;
INCLUDE sections.ld
