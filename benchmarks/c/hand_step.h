/* Hand-written controller step: the reference for the generated code's cost (benchmarks only).
 *
 * The same step as lqrdob_casadi.symbolic.controller_step (for a design without computational
 * delay), written the way a firmware engineer would for a two-state axis: gains as compile-time
 * constants from design.h (written by benchmarks/design_header.py), plain loops the compiler
 * unrolls. REAL is double or float. With s = (e_r, sigma, r_prev):
 *
 *   xr      = e_r + M_r r_prev
 *   d_hat   = sigma + L x
 *   u       = sat(K1 xr + K2 r + K (x - xr) - d_hat)      (saturation only with D_UMAX)
 *   sigma'  = sigma - (L (Phi - I) x + L Gamma (u + d_hat))
 *   e_r'    = e_r + ((Phi_r - I) e_r + Phi_r M_r (r_prev - r))
 *   r_prev' = r
 */
#ifndef HAND_STEP_H
#define HAND_STEP_H

#ifndef REAL
#define REAL double
#endif

#define HAND_NX 2

typedef struct {
    REAL e_r[HAND_NX]; /* reference model minus its equilibrium M_r r_prev */
    REAL sigma;        /* observer */
    REAL r_prev;       /* the reference of the last sample */
} hand_state;

void hand_init(hand_state *s);
/* Numbers in a hand_state (for the test that compares this step with the CasADi one). */
int hand_state_size(void);
REAL hand_step(hand_state *s, const REAL x[HAND_NX], REAL r);

#endif
