#include "hand_contract.h"
#include "design.h"

#if defined(__FAST_MATH__) || (defined(__FINITE_MATH_ONLY__) && __FINITE_MATH_ONLY__)
#error "hand_contract.c: -ffast-math removes the NaN/Inf checks"
#endif

/* NaN - NaN and Inf - Inf are NaN, and NaN == 0 is false. */
#define FINITE(v) (((v) - (v)) == (REAL)0)

void hand_contract_init(hand_contract_state *s)
{
    s->e_r[0] = s->e_r[1] = 0;
    s->sigma = s->r_prev = 0;
    s->u = s->d_hat = s->u_raw = 0;
    s->n_rejected = 0;
    s->flags = 0;
}

static int reject(hand_contract_state *s, REAL *u, int flag)
{
    s->n_rejected++;
    s->flags = flag;
    *u = s->u;
    return flag;
}

int hand_contract_step(hand_contract_state *s, const REAL x[HAND_CONTRACT_NX], REAL r, REAL *u)
{
    static const REAL K1[2] = D_K1, K[2] = D_K, L[2] = D_L, LPmI[2] = D_LPMI;
    static const REAL PrmI[4] = D_PRMI, Mr[2] = D_MR, PrMr[2] = D_PRMR;
    const REAL x0 = x[0], x1 = x[1], e0 = s->e_r[0], e1 = s->e_r[1], rp = s->r_prev;
    REAL xr0, xr1, d_hat, u_raw, un, sigma, n0, n1, dr;
    int flags = 0;

    if (!FINITE(r + x0 + x1)) {
        return reject(s, u, HC_FLAG_REJECTED_INPUT);
    }
    xr0 = e0 + Mr[0] * rp;
    xr1 = e1 + Mr[1] * rp;
    d_hat = s->sigma + L[0] * x0 + L[1] * x1;
    u_raw = D_K2 * r + K1[0] * xr0 + K1[1] * xr1 + K[0] * (x0 - xr0) + K[1] * (x1 - xr1) - d_hat;
    un = u_raw;
#ifdef D_UMAX
    if (un > D_UMAX) un = D_UMAX;
    if (un < -D_UMAX) un = -D_UMAX;
#endif
    sigma = s->sigma - (LPmI[0] * x0 + LPmI[1] * x1 + D_LG * (un + d_hat));
    dr = rp - r;
    n0 = e0 + PrmI[0] * e0 + PrmI[1] * e1 + PrMr[0] * dr;
    n1 = e1 + PrmI[2] * e0 + PrmI[3] * e1 + PrMr[1] * dr;
    /* r is finite (checked above): the new r_prev needs no test. */
    if (!FINITE(u_raw + d_hat + sigma + n0 + n1)) {
        return reject(s, u, HC_FLAG_REJECTED_RESULT);
    }
#ifdef D_UMAX
    if (un != u_raw) flags = HC_FLAG_SATURATED;
#endif
    s->e_r[0] = n0;
    s->e_r[1] = n1;
    s->sigma = sigma;
    s->r_prev = r;
    s->u = un;
    s->d_hat = d_hat;
    s->u_raw = u_raw;
    s->flags = flags;
    *u = un;
    return flags;
}

REAL hand_contract_d_hat(const hand_contract_state *s)
{
    return s->d_hat;
}
