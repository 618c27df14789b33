/* Hand-written closed loop of the paper scenario: the limit for the simulator's speed.
 *
 * The plant x' = A1 x + D2 F (E1 x) + B1 (u + d) + Dw w with F = d = sin t, w = exp(-5 t), r = 1,
 * x(0) = 0, integrated by RK4 (SUBSTEPS steps a sample), the control computed by hand_step at each
 * sample t_k = k Ts and held over [t_k, t_k+1) (zero-order hold, no delay): the same arithmetic as
 * lqrdob_casadi.simulate, written straight in C. As there, the signals are taken at the RK4 stage
 * times t_k + i Ts / (2 SUBSTEPS), i = 0 .. 2 SUBSTEPS, computed before the loop into a table (the
 * toolkit precomputes them with numpy and excludes that from its wall time too), and the plant
 * state of every sample is stored in memory.
 *
 *   hand_loop N_SAMPLES [trajectory.bin]
 *
 * prints "<loop seconds> <signal-table seconds> <x1(end)> <x2(end)>" and, with a file argument,
 * writes the plant state at every sample (before the step) as N_SAMPLES x 2 raw doubles.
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
#define NS (2 * SUBSTEPS + 1) /* stage times a sample */

static const double A1[4] = D_A1, B1[2] = D_B1, D2[2] = D_D2, E1[2] = D_E1, DW[2] = D_DW;

/* The signal values at one stage time: d, w, F. */
typedef struct {
    double d, w, F;
} stage;

/* inline: gcc -O2 keeps a function called 8 times a sample out of line, about a third of the loop. */
static inline void f(const double x[2], double u, const stage *g, double xd[2])
{
    double Fe = g->F * (E1[0] * x[0] + E1[1] * x[1]);
    int i;
    for (i = 0; i < 2; ++i) {
        xd[i] = (A1[2 * i] * x[0] + A1[2 * i + 1] * x[1]) + D2[i] * Fe + B1[i] * (u + g->d) + DW[i] * g->w;
    }
}

static double seconds(const struct timespec *a, const struct timespec *b)
{
    return (double)(b->tv_sec - a->tv_sec) + 1e-9 * (double)(b->tv_nsec - a->tv_nsec);
}

int main(int argc, char **argv)
{
    long n = argc > 1 ? atol(argv[1]) : 200001, k;
    FILE *out = NULL;
    double x[2] = {0, 0}, h = D_TS / SUBSTEPS, dt_stage = D_TS / SUBSTEPS / 2, *traj;
    stage *sig;
    hand_state s;
    struct timespec t0, t1, t2;
    REAL xm[2];
    int i;
    if (n < 1) {
        fprintf(stderr, "hand_loop: N_SAMPLES must be >= 1\n");
        return 2;
    }
    traj = malloc(sizeof(double) * 2 * (size_t)n);
    sig = malloc(sizeof(stage) * NS * (size_t)n);
    if (!traj || !sig) {
        fprintf(stderr, "hand_loop: out of memory\n");
        return 1;
    }
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (k = 0; k < n; ++k) {
        double t = (double)k * D_TS;
        for (i = 0; i < NS; ++i) {
            double ts = t + dt_stage * i;
            sig[k * NS + i].d = sin(ts);
            sig[k * NS + i].w = exp(-5.0 * ts);
            sig[k * NS + i].F = sin(ts);
        }
    }
    hand_init(&s);
    clock_gettime(CLOCK_MONOTONIC, &t1);
    for (k = 0; k < n; ++k) {
        const stage *g = sig + k * NS;
        double u;
        int j;
        traj[2 * k] = x[0];
        traj[2 * k + 1] = x[1];
        xm[0] = (REAL)x[0];
        xm[1] = (REAL)x[1];
        u = (double)hand_step(&s, xm, (REAL)1.0);
        for (j = 0; j < SUBSTEPS; ++j) {
            const stage *a = g + 2 * j, *m = a + 1, *b = a + 2; /* start, middle and end of the sub-step */
            double k1[2], k2[2], k3[2], k4[2], y[2];
            f(x, u, a, k1);
            for (i = 0; i < 2; ++i) y[i] = x[i] + h / 2 * k1[i];
            f(y, u, m, k2);
            for (i = 0; i < 2; ++i) y[i] = x[i] + h / 2 * k2[i];
            f(y, u, m, k3);
            for (i = 0; i < 2; ++i) y[i] = x[i] + h * k3[i];
            f(y, u, b, k4);
            for (i = 0; i < 2; ++i) x[i] = x[i] + h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
        }
    }
    clock_gettime(CLOCK_MONOTONIC, &t2);
    printf("%.9f %.9f %.17g %.17g\n", seconds(&t1, &t2), seconds(&t0, &t1), traj[2 * (n - 1)], traj[2 * (n - 1) + 1]);
    if (argc > 2) {
        out = fopen(argv[2], "wb");
        if (!out || fwrite(traj, sizeof(double), 2 * (size_t)n, out) != 2 * (size_t)n) {
            fprintf(stderr, "hand_loop: cannot write %s\n", argv[2]);
            return 1;
        }
        fclose(out);
    }
    free(traj);
    free(sig);
    return 0;
}
