/* Hand-written controller step with the generated step's contract: the reference for what the
 * contract itself costs (benchmarks and codegen/m4cycles.py only).
 *
 * The arithmetic of hand_step.c (see hand_step.h for the equations) inside the contract of the
 * generated lqrdob.h (codegen/README.md, "What a sample does, and the flags"), written the way a
 * firmware engineer would:
 *   0. while the fault is latched (s->armed is not D_ARMED): *u = 0, HC_FLAG_FAULT is returned, nothing else;
 *   1. any of x[i], r NaN, +-Inf or beyond its bound, D_X_MAX<i> or D_INPUT_MAX (each tested on its own):
 *      the sample is rejected, *u is the last safe output, the state is not advanced,
 *      HC_FLAG_REJECTED_INPUT is returned;
 *   2. the step is computed into locals;
 *   3. a result (u, d_hat, u_raw, any s') not finite: the state restarts at rest, *u = 0,
 *      HC_FLAG_REJECTED_RESULT is returned. Each result counts on its own; the common case tests
 *      their sum first (finite sum: every result finite), the generated step's fast path too;
 *   4. otherwise the state is committed, *u = u, and 0 or HC_FLAG_SATURATED (u != u_raw, only for
 *      a design with an actuator limit, D_UMAX) is returned.
 * A rejection counts in n_rejected and adds D_FAULT_UP to the leaky bucket fault_level, an accepted
 * sample drains D_FAULT_DOWN; at D_FAULT_LIMIT the step latches HC_FLAG_FAULT (armed = 0) and outputs 0
 * until hand_contract_init. s->flags holds the last return value.
 *
 * The names and the state's layout follow the generated API (<prefix>_init, <prefix>_step,
 * <prefix>_state, <prefix>_real, <PREFIX>_NX) with the prefix hand_contract, so that one harness
 * drives either step.
 */
#ifndef HAND_CONTRACT_H
#define HAND_CONTRACT_H

#include <stdint.h>

#ifndef REAL
#define REAL double
#endif

typedef REAL hand_contract_real;

#define HAND_CONTRACT_NX 2
#define HAND_CONTRACT_NS 4 /* e_r[0], e_r[1], sigma, r_prev: the generated step's s[] */
#define HC_FLAG_SATURATED 1u
#define HC_FLAG_REJECTED_INPUT 2u
#define HC_FLAG_REJECTED_RESULT 4u
#define HC_FLAG_FAULT 16u

typedef struct {
    REAL s[HAND_CONTRACT_NS]; /* e_r (reference model minus its equilibrium M_r r_prev), sigma, r_prev */
    REAL u;                   /* last safe output (0 after init) */
    REAL d_hat;               /* disturbance estimate of the last accepted sample */
    REAL u_raw;               /* control before the actuator limit, last accepted sample */
    uint32_t n_rejected;      /* samples rejected since init (wraps around) */
    uint32_t fault_level;     /* leaky bucket: +D_FAULT_UP a rejection, -D_FAULT_DOWN an accepted sample */
    uint32_t flags;           /* return value of the last step */
    uint32_t armed;           /* D_ARMED while running: the fault latch */
} hand_contract_state;

void hand_contract_init(hand_contract_state *s);
uint32_t hand_contract_step(hand_contract_state *s, const REAL x[HAND_CONTRACT_NX], REAL r, REAL *u);
REAL hand_contract_d_hat(const hand_contract_state *s);

#endif
