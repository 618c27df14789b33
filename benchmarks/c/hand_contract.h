/* Hand-written controller step with the generated step's contract: the reference for what the
 * contract itself costs (benchmarks and codegen/m4cycles.py only).
 *
 * The arithmetic of hand_step.c (see hand_step.h for the equations) inside the contract of the
 * generated lqrdob.h, written the way a firmware engineer would:
 *   1. x or r NaN/Inf (tested on their sum, (v - v) == 0): the sample is rejected, *u is the last
 *      safe output, the state is not advanced, HC_FLAG_REJECTED_INPUT is returned;
 *   2. the step is computed into locals;
 *   3. a result not finite (overflow from huge finite inputs): rejected as in 1 with
 *      HC_FLAG_REJECTED_RESULT;
 *   4. otherwise the state is committed, *u = u, and 0 or HC_FLAG_SATURATED (u != u_raw, only for
 *      a design with an actuator limit, D_UMAX) is returned.
 * s->flags holds the last return value, s->n_rejected counts rejected samples.
 *
 * The names follow the generated API (<prefix>_init, <prefix>_step, <prefix>_state, <prefix>_real,
 * <PREFIX>_NX) with the prefix hand_contract, so that one harness drives either step.
 */
#ifndef HAND_CONTRACT_H
#define HAND_CONTRACT_H

#ifndef REAL
#define REAL double
#endif

typedef REAL hand_contract_real;

#define HAND_CONTRACT_NX 2
#define HC_FLAG_SATURATED 1
#define HC_FLAG_REJECTED_INPUT 2
#define HC_FLAG_REJECTED_RESULT 4

typedef struct {
    REAL e_r[HAND_CONTRACT_NX]; /* reference model minus its equilibrium M_r r_prev */
    REAL sigma;                 /* observer */
    REAL r_prev;                /* the reference of the last accepted sample */
    REAL u;                     /* last safe output (0 after init) */
    REAL d_hat;                 /* disturbance estimate of the last accepted sample */
    REAL u_raw;                 /* control before the actuator limit, last accepted sample */
    unsigned long n_rejected;   /* samples rejected since init (wraps around) */
    int flags;                  /* return value of the last step */
} hand_contract_state;

void hand_contract_init(hand_contract_state *s);
int hand_contract_step(hand_contract_state *s, const REAL x[HAND_CONTRACT_NX], REAL r, REAL *u);
REAL hand_contract_d_hat(const hand_contract_state *s);

#endif
