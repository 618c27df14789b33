/*
 * Start-up for the processor-in-the-loop runs on QEMU's mps2-an386 (Cortex-M4F): the vector table at
 * 0x0, and a reset handler that enables the FPU, copies .data from its load address, clears .bss,
 * opens the semihosting handles of newlib's librdimon and calls main.
 *
 * Linked with -nostartfiles (this file replaces crt0) and pil.ld. Host tool for the emulator: the
 * controller under test does not depend on it.
 */
#include <stdint.h>
#include <stdlib.h>

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;
extern int main(void);
extern void initialise_monitor_handles(void); /* librdimon: semihosting stdin/stdout/stderr */
void Reset_Handler(void);
void Default_Handler(void);
/* The SysTick interrupt of a harness that defines it (tests/c/retune_irq.c); else the default. */
void SysTick_Handler(void) __attribute__((weak, alias("Default_Handler")));
void _init(void);
void _fini(void);

/* crti.o's hooks, left out by -nostartfiles, that newlib's __libc_init_array/__libc_fini_array call. */
void _init(void) {}
void _fini(void) {}

#define CPACR (*(volatile uint32_t *)0xE000ED88u)

/* Any fault or interrupt here is a bug of the run: stop the emulator with a non-zero status. */
void Default_Handler(void)
{
    /* Semihosting SYS_EXIT (0x18) with ADP_Stopped_RunTimeErrorUnknown (0x20023). */
    register uint32_t op __asm__("r0") = 0x18u;
    register uint32_t arg __asm__("r1") = 0x20023u;
    __asm__ volatile("bkpt 0xab" : : "r"(op), "r"(arg) : "memory");
    for (;;) {
    }
}

__attribute__((section(".isr_vector"), used)) static void (*const vectors[16])(void) = {
    (void (*)(void))(uintptr_t)&_estack, /* initial stack pointer */
    Reset_Handler,  Default_Handler, /* NMI */ Default_Handler, /* HardFault */
    Default_Handler, /* MemManage */ Default_Handler, /* BusFault */ Default_Handler, /* UsageFault */
    0, 0, 0, 0,     Default_Handler, /* SVCall */ Default_Handler, /* DebugMon */ 0,
    Default_Handler, /* PendSV */ SysTick_Handler, /* SysTick */
};

void Reset_Handler(void)
{
    uint32_t *src = &_sidata, *dst;
    /* Full access to CP10 and CP11 (the FPU) before any floating-point instruction: with
       -mfloat-abi=hard the compiler may use s-registers anywhere after this point. */
    CPACR |= (0xFu << 20);
    __asm__ volatile("dsb\n\tisb" ::: "memory");
    for (dst = &_sdata; dst < &_edata;) {
        *dst++ = *src++;
    }
    for (dst = &_sbss; dst < &_ebss;) {
        *dst++ = 0;
    }
    initialise_monitor_handles();
    exit(main());
}
