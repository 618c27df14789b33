/* Timing and instruction-count harness for one controller step (benchmarks only).
 *
 * Built three ways, by macro:
 *   -DBENCH_GEN   the generated lqrdob_step (link liblqrdob.a; the state is the public lqrdob_state)
 *   -DBENCH_HAND  the hand-written hand_step (link hand_step.o; REAL=double or float)
 *   -DBENCH_NULL  an empty step behind the same call, to show what the harness loop itself costs
 *
 *   bench_step time BATCHES CALLS   one line per batch: the mean ns per call of CALLS calls,
 *                                   timed with clock_gettime(CLOCK_MONOTONIC) around the batch
 *   bench_step count N              N calls and no timing: run under
 *                                   valgrind --tool=callgrind --toggle-collect=<step function>
 *
 * The step reads a precomputed, varying sequence of (x, r) (NSEQ entries, computed at run time with
 * libm so that nothing can be folded at compile time) and its output goes to a volatile sink, so
 * neither the call nor its arithmetic can be optimised away. The controller state is re-initialised
 * (outside the timed region, and outside the step function for callgrind) every CALLS calls: the
 * observer integrates its input with the loop open, so a long open-loop run would drift.
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#if defined(BENCH_GEN)
#include "lqrdob.h"
typedef lqrdob_real real_t;
#define NX LQRDOB_NX
static lqrdob_state state;
static void init(void) { lqrdob_init(&state); }
static real_t step(const real_t *x, real_t r)
{
    real_t u;
    (void)lqrdob_step(&state, x, r, &u);
    return u;
}
#elif defined(BENCH_HAND)
#include "hand_step.h"
typedef REAL real_t;
#define NX HAND_NX
static hand_state state;
static void init(void) { hand_init(&state); }
static real_t step(const real_t *x, real_t r) { return hand_step(&state, x, r); }
#elif defined(BENCH_NULL)
#ifndef REAL
#define REAL double
#endif
typedef REAL real_t;
#define NX 2
#if defined(__GNUC__) && !defined(__clang__)
__attribute__((noipa))
#elif defined(__GNUC__)
__attribute__((noinline))
#endif
real_t null_step(const real_t *x, real_t r);
real_t null_step(const real_t *x, real_t r) { return x[0] + r; }
static void init(void) {}
static real_t step(const real_t *x, real_t r) { return null_step(x, r); }
#else
#error "define one of BENCH_GEN, BENCH_HAND, BENCH_NULL"
#endif

#define NSEQ 4096 /* a power of two */

static real_t xs[NSEQ * NX], rs[NSEQ];
static volatile real_t sink;

static void make_sequence(void)
{
    int i, j;
    for (i = 0; i < NSEQ; ++i) {
        /* About the paper run's magnitudes: position near 0.25, velocity of order 1e-3 .. 1e-1. */
        for (j = 0; j < NX; ++j) {
            double scale = j == 0 ? 0.25 : 0.05;
            xs[i * NX + j] = (real_t)(scale * (1.0 + 0.3 * sin(0.0137 * i + j) + 0.01 * cos(0.71 * i * (j + 1))));
        }
        rs[i] = (real_t)(1.0 + 0.1 * sin(0.05 * i));
    }
}

static double seconds(const struct timespec *a, const struct timespec *b)
{
    return (double)(b->tv_sec - a->tv_sec) + 1e-9 * (double)(b->tv_nsec - a->tv_nsec);
}

int main(int argc, char **argv)
{
    long b, i, k = 0;
    if (argc < 3) {
        fprintf(stderr, "usage: %s time BATCHES CALLS | count N\n", argv[0]);
        return 2;
    }
    make_sequence();
    if (strcmp(argv[1], "count") == 0) {
        long n = atol(argv[2]);
        init();
        for (i = 0; i < n; ++i) {
            if (i % 1000 == 0) {
                init();
            }
            sink = step(xs + (i & (NSEQ - 1)) * NX, rs[i & (NSEQ - 1)]);
        }
        printf("%ld\n", n);
        return 0;
    }
    if (strcmp(argv[1], "time") == 0 && argc >= 4) {
        long batches = atol(argv[2]), calls = atol(argv[3]);
        struct timespec t0, t1;
        for (b = -batches / 10 - 1; b < batches; ++b) { /* the first tenth warms up and is not printed */
            init();
            clock_gettime(CLOCK_MONOTONIC, &t0);
            for (i = 0; i < calls; ++i, ++k) {
                long j = k & (NSEQ - 1);
                sink = step(xs + j * NX, rs[j]);
            }
            clock_gettime(CLOCK_MONOTONIC, &t1);
            if (b >= 0) {
                printf("%.4f\n", 1e9 * seconds(&t0, &t1) / (double)calls);
            }
        }
        return 0;
    }
    fprintf(stderr, "%s: unknown mode %s\n", argv[0], argv[1]);
    return 2;
}
