#include "hand_step.h"
#include "design.h"

void hand_init(hand_state *s)
{
    int i;
    for (i = 0; i < HAND_NX; ++i) s->xr[i] = 0;
    s->sigma = 0;
}

int hand_state_size(void)
{
    return (int)(sizeof(hand_state) / sizeof(REAL));
}

REAL hand_step(hand_state *s, const REAL x[HAND_NX], REAL r)
{
    static const REAL K1[HAND_NX] = D_K1, K[HAND_NX] = D_K, L[HAND_NX] = D_L;
    static const REAL LPmI[HAND_NX] = D_LPMI, PrmI[HAND_NX * HAND_NX] = D_PRMI, Gr[HAND_NX] = D_GR;
    REAL d_hat = s->sigma, u = D_K2 * r, dxr[HAND_NX], ds;
    int i, j;
    for (i = 0; i < HAND_NX; ++i) {
        d_hat += L[i] * x[i];
        u += K1[i] * s->xr[i] + K[i] * (x[i] - s->xr[i]);
    }
    u -= d_hat;
#ifdef D_UMAX /* as the generated step: no comparisons for a design without an actuator limit */
    if (u > D_UMAX) u = D_UMAX;
    if (u < -D_UMAX) u = -D_UMAX;
#endif
    ds = D_LG * (u + d_hat);
    for (i = 0; i < HAND_NX; ++i) {
        ds += LPmI[i] * x[i];
        dxr[i] = Gr[i] * r;
        for (j = 0; j < HAND_NX; ++j) dxr[i] += PrmI[i * HAND_NX + j] * s->xr[j];
    }
    for (i = 0; i < HAND_NX; ++i) s->xr[i] += dxr[i];
    s->sigma -= ds;
    return u;
}
