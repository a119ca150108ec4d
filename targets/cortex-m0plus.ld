/* A generic Cortex-M0+ part, for a link check and sizes only (no qemu
 * machine here runs ARMv6-M with semihosting): 1 MiB flash at 0x00000000
 * (room for the golden-vector tables), 128 KiB RAM at 0x20000000. */
MEMORY
{
    FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 1M
    RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 128K
}
__stack_size__ = 0x2000;
INCLUDE sections.ld
