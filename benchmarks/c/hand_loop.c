/* Hand-written closed loop of the paper scenario: the limit for the simulator's speed.
 *
 * The plant x' = (A1 + D2 F E1) x + B1 (u + d) + Dw w with F = d = sin t, w = exp(-5 t), r = 1,
 * integrated by RK4 (SUBSTEPS steps a sample, signals at the stage times), the control held over
 * each sample and computed by hand_step: the same arithmetic as lqrdob_casadi.simulate, written
 * straight in C. Prints the wall time of the loop and, with a file argument, writes the plant
 * state at every sample as raw doubles.
 *
 *   hand_loop N_SAMPLES [trajectory.bin]
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "design.h"
#include "hand_step.h"

#ifndef SUBSTEPS
#define SUBSTEPS 2
#endif

static const double A1[4] = D_A1, B1[2] = D_B1, DE[4] = D_DE, DW[2] = D_DW;

static void f(const double x[2], double u, double t, double xd[2])
{
    double F = sin(t), d = sin(t), w = exp(-5.0 * t);
    int i;
    for (i = 0; i < 2; ++i)
        xd[i] = (A1[2 * i] + F * DE[2 * i]) * x[0] + (A1[2 * i + 1] + F * DE[2 * i + 1]) * x[1] + B1[i] * (u + d) + DW[i] * w;
}

int main(int argc, char **argv)
{
    long n = argc > 1 ? atol(argv[1]) : 200000, k;
    FILE *out = argc > 2 ? fopen(argv[2], "wb") : NULL;
    double x[2] = {0, 0}, h = D_TS / SUBSTEPS, *traj = out ? malloc(sizeof(double) * 2 * (size_t)n) : NULL;
    hand_state s;
    struct timespec t0, t1;
    REAL xm[2];
    hand_init(&s);
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (k = 0; k < n; ++k) {
        double t = k * D_TS, u;
        int j, i;
        if (traj) { traj[2 * k] = x[0]; traj[2 * k + 1] = x[1]; }
        xm[0] = (REAL)x[0];
        xm[1] = (REAL)x[1];
        u = (double)hand_step(&s, xm, (REAL)1.0);
        for (j = 0; j < SUBSTEPS; ++j) {
            double ts = t + j * h, k1[2], k2[2], k3[2], k4[2], y[2];
            f(x, u, ts, k1);
            for (i = 0; i < 2; ++i) y[i] = x[i] + h / 2 * k1[i];
            f(y, u, ts + h / 2, k2);
            for (i = 0; i < 2; ++i) y[i] = x[i] + h / 2 * k2[i];
            f(y, u, ts + h / 2, k3);
            for (i = 0; i < 2; ++i) y[i] = x[i] + h * k3[i];
            f(y, u, ts + h, k4);
            for (i = 0; i < 2; ++i) x[i] += h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
        }
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    printf("%.9f %.17g %.17g\n", (t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec), x[0], x[1]);
    if (out) { fwrite(traj, sizeof(double), 2 * (size_t)n, out); fclose(out); free(traj); }
    return 0;
}
