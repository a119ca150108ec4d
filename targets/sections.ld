/*
 * Sections shared by the recgen bare-metal targets.  The including script
 * defines the MEMORY regions FLASH (code at 0x00000000) and RAM
 * (0x20000000) and the symbol __stack_size__.  The symbols are the ones startup.c and newlib's rdimon
 * (end, __stack for sbrk's limit) expect.
 */
ENTRY(recgen_reset_handler)

SECTIONS
{
    .text :
    {
        KEEP(*(.isr_vector))
        *(.text .text.*)
        *(.rodata .rodata.*)
        KEEP(*(.init))
        KEEP(*(.fini))
        . = ALIGN(4);
    } > FLASH

    .ARM.extab : { *(.ARM.extab* .gnu.linkonce.armextab.*) } > FLASH
    .ARM.exidx :
    {
        __exidx_start = .;
        *(.ARM.exidx* .gnu.linkonce.armexidx.*)
        __exidx_end = .;
    } > FLASH

    .init_array :
    {
        . = ALIGN(4);
        PROVIDE_HIDDEN(__preinit_array_start = .);
        KEEP(*(.preinit_array))
        PROVIDE_HIDDEN(__preinit_array_end = .);
        PROVIDE_HIDDEN(__init_array_start = .);
        KEEP(*(SORT(.init_array.*)))
        KEEP(*(.init_array))
        PROVIDE_HIDDEN(__init_array_end = .);
        PROVIDE_HIDDEN(__fini_array_start = .);
        KEEP(*(SORT(.fini_array.*)))
        KEEP(*(.fini_array))
        PROVIDE_HIDDEN(__fini_array_end = .);
        . = ALIGN(4);
    } > FLASH

    __data_load__ = LOADADDR(.data);
    .data :
    {
        . = ALIGN(4);
        __data_start__ = .;
        *(.data .data.*)
        . = ALIGN(4);
        __data_end__ = .;
    } > RAM AT > FLASH

    .bss (NOLOAD) :
    {
        . = ALIGN(4);
        __bss_start__ = .;
        *(.bss .bss.*)
        *(COMMON)
        . = ALIGN(4);
        __bss_end__ = .;
    } > RAM

    /* The heap (newlib sbrk) grows from end towards the stack. */
    . = ALIGN(8);
    end = .;
    PROVIDE(_end = .);

    __stack_top__ = ORIGIN(RAM) + LENGTH(RAM);
    PROVIDE(__stack = __stack_top__);
    ASSERT(end + __stack_size__ <= __stack_top__, "RAM overflow: no room left for the stack (__stack_size__)")
}
