/* Hand-written controller step: the reference for the generated code's cost (benchmarks only).
 *
 * The same step as lqrdob_casadi.symbolic.controller_step, written the way a firmware engineer
 * would for a two-state axis: gains as compile-time constants from design.h (written by
 * benchmarks/design_header.py), plain loops the compiler unrolls. REAL is double or float.
 */
#ifndef HAND_STEP_H
#define HAND_STEP_H

#ifndef REAL
#define REAL double
#endif

#define HAND_NX 2

typedef struct {
    REAL xr[HAND_NX];
    REAL sigma;
} hand_state;

void hand_init(hand_state *s);
/* Numbers in a hand_state (for the test that compares this step with the CasADi one). */
int hand_state_size(void);
REAL hand_step(hand_state *s, const REAL x[HAND_NX], REAL r);

#endif
