/*
 * Minimal Cortex-M startup for the recgen golden-vector programs under qemu.
 *
 * Vector table and reset handler: copy .data from flash, zero .bss, enable
 * the FPU through CPACR when the build uses one (Cortex-M4F, hard float),
 * open newlib's semihosting handles, then exit(main()).  Through
 * semihosting the program's exit status becomes qemu's, so CTest sees a
 * failing golden-vector comparison as a failing test.  Any fault ends the
 * program with status 3 instead of hanging until the CTest timeout.
 */
#include <stdint.h>
#include <stdlib.h>

extern int main(void);
extern void initialise_monitor_handles(void);

/* Linker-script symbols (targets/sections.ld). */
extern uint32_t __data_load__[];
extern uint32_t __data_start__[];
extern uint32_t __data_end__[];
extern uint32_t __bss_start__[];
extern uint32_t __bss_end__[];
extern uint32_t __stack_top__[];

void recgen_reset_handler(void);
void recgen_fault_handler(void);

typedef void (*recgen_handler_t)(void);

/* One vector-table slot: the initial stack pointer or a handler. */
typedef union {
    recgen_handler_t handler;
    uint32_t *stack;
    uintptr_t reserved;
} recgen_vector_t;

__attribute__((section(".isr_vector"), used))
const recgen_vector_t recgen_vector_table[16] = {
    {.stack = __stack_top__},
    {.handler = recgen_reset_handler},
    {.handler = recgen_fault_handler}, /* NMI */
    {.handler = recgen_fault_handler}, /* HardFault */
    {.handler = recgen_fault_handler}, /* MemManage */
    {.handler = recgen_fault_handler}, /* BusFault */
    {.handler = recgen_fault_handler}, /* UsageFault */
    {.reserved = 0u},
    {.reserved = 0u},
    {.reserved = 0u},
    {.reserved = 0u},
    {.handler = recgen_fault_handler}, /* SVCall */
    {.handler = recgen_fault_handler}, /* DebugMonitor */
    {.reserved = 0u},
    {.handler = recgen_fault_handler}, /* PendSV */
    {.handler = recgen_fault_handler}, /* SysTick */
};

void recgen_reset_handler(void)
{
    const uint32_t *src = __data_load__;
    uint32_t *dst = __data_start__;
    while (dst < __data_end__) {
        *dst++ = *src++;
    }
    for (dst = __bss_start__; dst < __bss_end__; ++dst) {
        *dst = 0u;
    }
#if defined(__ARM_FP) && !defined(__SOFTFP__)
    /* CPACR (0xE000ED88): full access to coprocessors CP10 and CP11. */
    *(volatile uint32_t *)0xE000ED88u |= (0xFu << 20);
    __asm__ volatile("dsb\n\tisb" ::: "memory");
#endif
    initialise_monitor_handles();
    exit(main());
}

void recgen_fault_handler(void)
{
    _Exit(3);
}

/* newlib's exit() runs __libc_fini_array, which calls _fini; crti.o would
 * supply _init/_fini, but -nostartfiles leaves it out and C needs neither. */
void _init(void);
void _fini(void);

void _init(void)
{
}

void _fini(void)
{
}
