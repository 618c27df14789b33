/*
 * Retuning a running loop on QEMU's mps2-an386 (Cortex-M4F): the four modes of tests/c/retune_modes.h
 * (there, with what each checks and prints) with the SysTick interrupt as the 5 kHz timer interrupt
 * would be, the one front end of the host harness's tests/c/retune_interleave.c for the target.
 *
 * Built with -DRETUNE_MODE=0..3 (STEP_IRQ, PUBLISH_IRQ, TWO_PUBLISHERS, DIRECT). After RETUNE_TICKS
 * interrupts main prints the counts line over semihosting and exits.
 * Linked with codegen/pil/startup.c and pil.ld (tests/test_codegen_bank.py). Not firmware.
 */
#include <stdint.h>

#include "retune_modes.h"

#ifndef RETUNE_MODE
#define RETUNE_MODE STEP_IRQ
#endif
#ifndef RETUNE_TICKS
#define RETUNE_TICKS 5000u
#endif

#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)

void SysTick_Handler(void);

void SysTick_Handler(void)
{
    retune_tick();
}

int main(void)
{
    if (retune_setup(RETUNE_MODE) != 0) {
        return 2;
    }
    SYST_RVR = 2499u; /* 25 MHz / 2500: a 10 kHz tick of the emulated clock */
    SYST_CVR = 0u;
    SYST_CSR = 7u; /* enable, interrupt, processor clock */
    while (n_irq < RETUNE_TICKS) {
        retune_main_once();
    }
    SYST_CSR = 0u;
    return retune_print();
}
