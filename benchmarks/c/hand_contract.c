#include <float.h>

#include "hand_contract.h"
#include "design.h"

#if defined(__FAST_MATH__) || (defined(__FINITE_MATH_ONLY__) && __FINITE_MATH_ONLY__)
#error "hand_contract.c: -ffast-math removes the NaN/Inf checks"
#endif

#define REAL_MAX ((REAL)(sizeof(REAL) == sizeof(float) ? FLT_MAX : DBL_MAX))
/* False for NaN (every comparison is), for +-Inf when lim is finite. */
#define IN_RANGE(v, lim) (((v) <= (lim)) && ((v) >= -(lim)))

static void rest(hand_contract_state *s)
{
    s->s[0] = s->s[1] = s->s[2] = s->s[3] = 0;
    s->u = s->d_hat = s->u_raw = 0;
}

void hand_contract_init(hand_contract_state *s)
{
    rest(s);
    s->n_rejected = 0;
    s->fault_level = 0;
    s->flags = 0;
    s->armed = D_ARMED;
}

static uint32_t reject(hand_contract_state *s, REAL *u, uint32_t flag)
{
    s->n_rejected++;
    if (s->fault_level < D_FAULT_LIMIT) s->fault_level += D_FAULT_UP;
    if (s->fault_level >= D_FAULT_LIMIT) {
        flag |= HC_FLAG_FAULT;
        s->armed = 0;
        s->u = 0;
    }
    s->flags = flag;
    *u = s->u;
    return flag;
}

uint32_t hand_contract_step(hand_contract_state *s, const REAL x[HAND_CONTRACT_NX], REAL r, REAL *u)
{
    static const REAL K1[2] = D_K1, K[2] = D_K, L[2] = D_L, LPmI[2] = D_LPMI;
    static const REAL PrmI[4] = D_PRMI, Mr[2] = D_MR, PrMr[2] = D_PRMR;
    REAL x0, x1, e0, e1, rp, xr0, xr1, d_hat, u_raw, un, sigma, n0, n1, dr, sum;
    uint32_t flags = 0;

    if (s->armed != D_ARMED) {
        s->flags = HC_FLAG_FAULT;
        s->u = 0;
        *u = 0;
        return HC_FLAG_FAULT;
    }
    x0 = x[0];
    x1 = x[1];
    if (!(IN_RANGE(r, D_INPUT_MAX) && IN_RANGE(x0, D_X_MAX0) && IN_RANGE(x1, D_X_MAX1))) {
        return reject(s, u, HC_FLAG_REJECTED_INPUT);
    }
    e0 = s->s[0];
    e1 = s->s[1];
    rp = s->s[3];
    xr0 = e0 + Mr[0] * rp;
    xr1 = e1 + Mr[1] * rp;
    d_hat = s->s[2] + L[0] * x0 + L[1] * x1;
    u_raw = D_K2 * r + K1[0] * xr0 + K1[1] * xr1 + K[0] * (x0 - xr0) + K[1] * (x1 - xr1) - d_hat;
    un = u_raw;
#ifdef D_UMAX
    if (un > D_UMAX) un = D_UMAX;
    if (un < -D_UMAX) un = -D_UMAX;
#endif
    sigma = s->s[2] - (LPmI[0] * x0 + LPmI[1] * x1 + D_LG * (un + d_hat));
    dr = rp - r;
    n0 = e0 + PrmI[0] * e0 + PrmI[1] * e1 + PrMr[0] * dr;
    n1 = e1 + PrmI[2] * e0 + PrmI[3] * e1 + PrMr[1] * dr;
    /* r is within D_INPUT_MAX (checked above): the new r_prev needs no test, and un is u_raw or
       the finite limit. A finite sum means every term is finite; only when it is not (a term is
       not, or finite terms overflowed the sum) is each tested on its own. */
    sum = n0 + n1 + sigma + d_hat + u_raw;
    /* In the order of the step's results (s', d_hat, u_raw), as the generated step tests them. */
    if (!IN_RANGE(sum, REAL_MAX)
        && !(IN_RANGE(n0, REAL_MAX) && IN_RANGE(n1, REAL_MAX) && IN_RANGE(sigma, REAL_MAX)
             && IN_RANGE(d_hat, REAL_MAX) && IN_RANGE(u_raw, REAL_MAX))) {
        rest(s);
        return reject(s, u, HC_FLAG_REJECTED_RESULT);
    }
#ifdef D_UMAX
    if (un != u_raw) flags = HC_FLAG_SATURATED;
#endif
    s->s[0] = n0;
    s->s[1] = n1;
    s->s[2] = sigma;
    s->s[3] = r;
    s->u = un;
    s->d_hat = d_hat;
    s->u_raw = u_raw;
    s->fault_level = (s->fault_level > D_FAULT_DOWN) ? s->fault_level - D_FAULT_DOWN : 0;
    s->flags = flags;
    *u = un;
    return flags;
}

REAL hand_contract_d_hat(const hand_contract_state *s)
{
    return s->d_hat;
}
