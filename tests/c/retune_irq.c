/*
 * Retuning a running loop on QEMU's mps2-an386 (Cortex-M4F): the SysTick interrupt runs the step,
 * as the 5 kHz timer interrupt would, while main publishes two parameter sets in turn.
 *
 * Built with -DRETUNE_BANK=1 (main: lqrdob_params_publish, interrupt: lqrdob_step_bank) or
 * -DRETUNE_BANK=0 (main: lqrdob_params_set on the struct lqrdob_step_params reads). Each interrupt
 * starts from one fixed state and also runs the step on each whole set; a step that equals neither,
 * bit for bit, ran on a torn set. After RETUNE_STEPS interrupts main prints
 * "steps N torn T a A b B publishes P" over semihosting and exits.
 * Linked with codegen/pil/startup.c and pil.ld (tests/test_codegen_bank.py). Not firmware.
 */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "lqrdob.h"

#ifndef RETUNE_STEPS
#define RETUNE_STEPS 5000u
#endif

#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)

void SysTick_Handler(void);

static lqrdob_params set_a;
static lqrdob_params set_b;
static lqrdob_params_bank bank;
static lqrdob_params direct;
static lqrdob_state s0;
static volatile uint32_t n_steps, n_torn, n_a, n_b;

static int same(const lqrdob_state *p, lqrdob_real up, const lqrdob_state *q, lqrdob_real uq)
{
    return memcmp(&up, &uq, sizeof up) == 0 && memcmp(p->s, q->s, sizeof p->s) == 0 &&
           memcmp(&p->d_hat, &q->d_hat, sizeof p->d_hat) == 0 && memcmp(&p->u_raw, &q->u_raw, sizeof p->u_raw) == 0;
}

void SysTick_Handler(void)
{
    lqrdob_state live = s0, ra = s0, rb = s0;
    lqrdob_real x[LQRDOB_NX], u, ua, ub;
    uint32_t k = n_steps;
    int i;
    for (i = 0; i < LQRDOB_NX; ++i) {
        x[i] = (lqrdob_real)0.01 * (lqrdob_real)((k + (uint32_t)i) % 7u) - (lqrdob_real)0.02;
    }
#if RETUNE_BANK
    (void)lqrdob_step_bank(&live, &bank, x, (lqrdob_real)0.2, &u);
#else
    (void)lqrdob_step_params(&live, &direct, x, (lqrdob_real)0.2, &u);
#endif
    (void)lqrdob_step_params(&ra, &set_a, x, (lqrdob_real)0.2, &ua);
    (void)lqrdob_step_params(&rb, &set_b, x, (lqrdob_real)0.2, &ub);
    if (same(&live, u, &ra, ua)) {
        n_a++;
    } else if (same(&live, u, &rb, ub)) {
        n_b++;
    } else {
        n_torn++;
    }
    n_steps = k + 1u;
}

int main(void)
{
    lqrdob_real x[LQRDOB_NX], u;
    lqrdob_real *v = (lqrdob_real *)(void *)&set_b;
    unsigned long publishes = 0;
    size_t i;
    set_a = lqrdob_params_default;
    set_b = lqrdob_params_default;
    for (i = 0; i < sizeof set_b / sizeof *v; ++i) {
        v[i] = v[i] * (lqrdob_real)1.25; /* every number differs: a mixed set changes the result */
    }
    set_b.u_max = set_a.u_max * (lqrdob_real)0.8; /* publish refuses a limit above LQRDOB_U_MAX_HARD */
    direct = set_a;
    lqrdob_params_bank_init(&bank);
    lqrdob_init(&s0);
    for (i = 0; i < LQRDOB_NX; ++i) {
        x[i] = (lqrdob_real)0.05;
    }
    for (i = 0; i < 50u; ++i) {
        (void)lqrdob_step(&s0, x, (lqrdob_real)1, &u);
    }
    SYST_RVR = 2499u; /* 25 MHz / 2500: a 10 kHz tick of the emulated clock */
    SYST_CVR = 0u;
    SYST_CSR = 7u; /* enable, interrupt, processor clock */
    while (n_steps < RETUNE_STEPS) {
        const lqrdob_params *next = (publishes & 1u) ? &set_a : &set_b;
#if RETUNE_BANK
        if (lqrdob_params_publish(&bank, next) != LQRDOB_PARAMS_OK) {
            return 1;
        }
#else
        if (lqrdob_params_set(&direct, next) != LQRDOB_PARAMS_OK) {
            return 1;
        }
#endif
        publishes++;
    }
    SYST_CSR = 0u;
    printf("steps %lu torn %lu a %lu b %lu publishes %lu\n", (unsigned long)n_steps, (unsigned long)n_torn,
           (unsigned long)n_a, (unsigned long)n_b, publishes);
    fflush(stdout);
    return 0;
}
