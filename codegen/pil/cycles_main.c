/*
 * Driver for codegen/m4cycles.py: one call of <prefix>_step per case, in this order, then the flags
 * each returned, printed over semihosting (`case NAME flags F`). The tool traces the run on QEMU and
 * cuts the trace at the entries of <prefix>_step and the returns into main.
 *
 *   common          small finite inputs from rest: accepted, not saturated
 *   saturated       a large position error: |u_raw| beyond u_max (for a design with a limit)
 *   rejected_input  x[0] = NaN: input check fails, output held
 *   rejected_result plausible inputs from a state near the largest real: the step overflows, the
 *                   result check fails
 *   sum_overflow    the observer state at 0.75 of 3e38 (float): every result is finite but their
 *                   sum is not, so each result is tested on its own and the sample is accepted
 *                   (limited: u_raw is huge); issue 21's path the four cases above missed
 *
 * PIL_PREFIX / PIL_PREFIX_UC name the API (lqrdob / LQRDOB by default; hand_contract / HAND_CONTRACT
 * for benchmarks/c/hand_contract.c). PIL_NU = 2 (m4cycles.py sets it from <PREFIX>_NU of the header)
 * drives the two-axis step, r[2] and u[2]: the cases act on axis 1 (x[0], r[0]), the other axis at rest.
 */
#include <stdint.h>
#include <stdio.h>

#include "pil_prefix.h" /* API(), MACRO() and the generated header, from --prefix */

#define NX MACRO(_NX)
#define NCASES 5
#ifndef PIL_NU
#define PIL_NU 1
#endif
#if PIL_NU > 1
/* The two-axis step: r and u are arrays; the cases below read and write their first entry. */
#define STEP(st, x, r, u) API(_step)((st), (x), (r), (u))
#else
#define STEP(st, x, r, u) API(_step)((st), (x), (r)[0], &(u)[0])
#endif
typedef API(_real) real_t;

static const char *const names[NCASES] = {"common", "saturated", "rejected_input", "rejected_result", "sum_overflow"};
/* volatile: the inputs are read at run time, nothing about them is known to the compiler. */
static volatile real_t zero = 0, big = sizeof(real_t) == 4 ? (real_t)3e38f : (real_t)1.7e308;
static volatile real_t sink;

/* The step as a 5 kHz timer interrupt calls it, as codegen/README.md's ISR recipe writes it: the
   inputs read, the bumpless re-arm when the fault is latched and the sensor is back, the step, u
   written and kept as the applied output, the flags counted. codegen/m4cycles.py prices this
   handler's costliest static path (every branch both ways: the re-arm path included) for its
   interrupt figure. Never run here: it is not in the vector table. PIL_REARM (m4cycles.py sets it
   when the header declares <prefix>_rearm and _faulted) selects the recipe; without it (the
   hand-written same-contract step, which has neither) the handler reads, steps and writes only. */
void TIMx_IRQHandler(void);
static API(_state) isr_state;
static volatile real_t isr_x[NX], isr_r[PIL_NU], isr_u[PIL_NU];
static volatile int isr_sensor_ok;
static volatile uint32_t isr_sensor_faults, isr_fault_reports;
static real_t isr_u_applied[PIL_NU];
void TIMx_IRQHandler(void)
{
    real_t x[NX], r[PIL_NU], u[PIL_NU];
    uint32_t flags;
    int i;
    for (i = 0; i < NX; ++i) {
        x[i] = isr_x[i];
    }
    for (i = 0; i < PIL_NU; ++i) {
        r[i] = isr_r[i];
    }
#ifdef PIL_REARM
    if ((API(_faulted)(&isr_state) != 0) && (isr_sensor_ok != 0)) {
#if PIL_NU > 1
        (void)API(_rearm)(&isr_state, x, isr_u_applied);
#else
        (void)API(_rearm)(&isr_state, x, isr_u_applied[0]);
#endif
    }
#endif
    flags = (uint32_t)STEP(&isr_state, x, r, u);
    for (i = 0; i < PIL_NU; ++i) {
        isr_u[i] = u[i];
        isr_u_applied[i] = u[i];
    }
#ifdef PIL_REARM
    if ((flags & (MACRO(_FLAG_REJECTED_INPUT) | MACRO(_FLAG_REJECTED_RESULT))) != 0u) {
        isr_sensor_faults++;
    }
    if ((flags & MACRO(_FLAG_FAULT)) != 0u) {
        isr_fault_reports++;
    }
#else
    (void)isr_sensor_ok;
    (void)isr_sensor_faults;
    (void)isr_fault_reports;
    isr_fault_reports = flags;
#endif
}

int main(void)
{
    static API(_state) st;
    real_t x[NX], r[PIL_NU], u[PIL_NU];
    int c, i, flags[NCASES];

    API(_init)(&st);
    for (c = 0; c < NCASES; ++c) {
        for (i = 0; i < NX; ++i) {
            x[i] = zero;
        }
        for (i = 0; i < PIL_NU; ++i) {
            r[i] = zero;
        }
        if (c == 0) {
            x[0] = (real_t)1e-3 + zero;
            r[0] = (real_t)1e-3 + zero;
        } else if (c == 1) {
            x[0] = (real_t)-1 + zero;
        } else if (c == 2) {
            x[0] = zero / zero;
        } else if (c == 3) {
            /* Plausible inputs from a state near the largest real: the step overflows (the inputs
               themselves would be rejected by the plausibility bound before any arithmetic). */
            x[0] = (real_t)1e-3 + zero;
            st.s[0] = big;
        } else {
            /* From rest (the overflow restarted it), the observer state (s[NX] of the DOB-LQR layout) at
               0.75 of big: sigma', d_hat and u_raw are finite, sigma' + d_hat is not. */
            x[0] = (real_t)1e-3 + zero;
            st.s[NX] = big * (real_t)0.75;
        }
        flags[c] = (int)STEP(&st, x, r, u);
        sink = u[0];
    }
    for (c = 0; c < NCASES; ++c) {
        printf("case %s flags %d\n", names[c], flags[c]);
    }
    return 0;
}
