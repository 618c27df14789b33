#include "hand_step.h"
#include "design.h"

void hand_init(hand_state *s)
{
    int i;
    for (i = 0; i < HAND_NX; ++i) s->e_r[i] = 0;
    s->sigma = 0;
    s->r_prev = 0;
}

int hand_state_size(void)
{
    return (int)(sizeof(hand_state) / sizeof(REAL));
}

REAL hand_step(hand_state *s, const REAL x[HAND_NX], REAL r)
{
    static const REAL K1[HAND_NX] = D_K1, K[HAND_NX] = D_K, L[HAND_NX] = D_L, LPmI[HAND_NX] = D_LPMI;
    static const REAL PrmI[HAND_NX * HAND_NX] = D_PRMI, Mr[HAND_NX] = D_MR, PrMr[HAND_NX] = D_PRMR;
    REAL d_hat = s->sigma, u = D_K2 * r, xr, der[HAND_NX], ds, dr = s->r_prev - r;
    int i, j;
    for (i = 0; i < HAND_NX; ++i) {
        xr = s->e_r[i] + Mr[i] * s->r_prev;
        d_hat += L[i] * x[i];
        u += K1[i] * xr + K[i] * (x[i] - xr);
    }
    u -= d_hat;
#ifdef D_UMAX /* as the generated step: no comparisons for a design without an actuator limit */
    if (u > D_UMAX) u = D_UMAX;
    if (u < -D_UMAX) u = -D_UMAX;
#endif
    ds = D_LG * (u + d_hat);
    for (i = 0; i < HAND_NX; ++i) {
        ds += LPmI[i] * x[i];
        der[i] = PrMr[i] * dr;
        for (j = 0; j < HAND_NX; ++j) der[i] += PrmI[i * HAND_NX + j] * s->e_r[j];
    }
    for (i = 0; i < HAND_NX; ++i) s->e_r[i] += der[i];
    s->sigma -= ds;
    s->r_prev = r;
    return u;
}
