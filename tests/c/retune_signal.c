/*
 * Retuning a running loop on the host: a POSIX interval timer (SIGALRM) runs the step, as the 5 kHz
 * interrupt would, while main publishes two parameter sets in turn as fast as it can.
 *
 *   retune_signal bank|direct SECONDS PERIOD_US
 *
 * bank:   main calls lqrdob_params_publish, the handler lqrdob_step_bank.
 * direct: main calls lqrdob_params_set on the struct the handler's lqrdob_step_params reads (the
 *         path issue 21 measured tearing on).
 *
 * Each handler call starts from one fixed state and also runs the step, from the same state, on
 * each whole set (set_a, set_b: never written after start). A step whose u and next state equal
 * neither reference, bit for bit, ran on a torn set. Prints: steps N torn T a A b B.
 * Host test tool (tests/test_codegen_bank.py), not firmware.
 */
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/time.h>
#include <time.h>

#include "lqrdob.h"

static lqrdob_params set_a;
static lqrdob_params set_b;
static lqrdob_params_bank bank;
static lqrdob_params direct;
static lqrdob_state s0;
static volatile sig_atomic_t use_bank = 1;
static volatile unsigned long n_steps, n_torn, n_a, n_b, n_tick;

static int same(const lqrdob_state *p, lqrdob_real up, const lqrdob_state *q, lqrdob_real uq)
{
    return memcmp(&up, &uq, sizeof up) == 0 && memcmp(p->s, q->s, sizeof p->s) == 0 &&
           memcmp(&p->d_hat, &q->d_hat, sizeof p->d_hat) == 0 && memcmp(&p->u_raw, &q->u_raw, sizeof p->u_raw) == 0;
}

static void on_alarm(int sig)
{
    lqrdob_state live = s0, ra = s0, rb = s0;
    lqrdob_real x[LQRDOB_NX], u, ua, ub;
    int i;
    (void)sig;
    n_tick++;
    for (i = 0; i < LQRDOB_NX; ++i) {
        x[i] = (lqrdob_real)(0.01 * (double)((n_tick + (unsigned long)i) % 7u) - 0.02);
    }
    if (use_bank) {
        (void)lqrdob_step_bank(&live, &bank, x, (lqrdob_real)0.2, &u);
    } else {
        (void)lqrdob_step_params(&live, &direct, x, (lqrdob_real)0.2, &u);
    }
    (void)lqrdob_step_params(&ra, &set_a, x, (lqrdob_real)0.2, &ua);
    (void)lqrdob_step_params(&rb, &set_b, x, (lqrdob_real)0.2, &ub);
    if (same(&live, u, &ra, ua)) {
        n_a++;
    } else if (same(&live, u, &rb, ub)) {
        n_b++;
    } else {
        n_torn++;
    }
    n_steps++;
}

/* Every number of the default set times 1.25, u_max times 0.8 (publish refuses a limit above the design's
   LQRDOB_U_MAX_HARD): every number differs, so a tear that mixes the sets changes the result. */
static void scaled(lqrdob_params *p)
{
    lqrdob_real *v = (lqrdob_real *)(void *)p;
    size_t i;
    *p = lqrdob_params_default;
    for (i = 0; i < sizeof *p / sizeof *v; ++i) {
        v[i] = v[i] * (lqrdob_real)1.25;
    }
    p->u_max = lqrdob_params_default.u_max * (lqrdob_real)0.8;
}

int main(int argc, char **argv)
{
    struct sigaction sa;
    struct itimerval it;
    struct timespec t0, t;
    double seconds;
    long period_us;
    unsigned long k = 0;
    lqrdob_real x[LQRDOB_NX], u;
    int i, rc;

    if (argc != 4 || (strcmp(argv[1], "bank") != 0 && strcmp(argv[1], "direct") != 0)) {
        fprintf(stderr, "usage: %s bank|direct SECONDS PERIOD_US\n", argv[0]);
        return 2;
    }
    use_bank = strcmp(argv[1], "bank") == 0;
    seconds = atof(argv[2]);
    period_us = atol(argv[3]);
    set_a = lqrdob_params_default;
    scaled(&set_b);
    if (lqrdob_params_set(&direct, &set_a) != LQRDOB_PARAMS_OK || lqrdob_params_set(&direct, &set_b) != LQRDOB_PARAMS_OK) {
        fprintf(stderr, "the two sets must be valid\n");
        return 2;
    }
    direct = set_a;
    lqrdob_params_bank_init(&bank);
    /* A state away from rest, so every number of the set reaches the result. */
    lqrdob_init(&s0);
    for (i = 0; i < LQRDOB_NX; ++i) {
        x[i] = (lqrdob_real)0.05;
    }
    for (i = 0; i < 50; ++i) {
        (void)lqrdob_step(&s0, x, (lqrdob_real)1, &u);
    }

    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_alarm;
    sigemptyset(&sa.sa_mask);
    sa.sa_flags = SA_RESTART;
    sigaction(SIGALRM, &sa, NULL);
    it.it_interval.tv_sec = 0;
    it.it_interval.tv_usec = period_us;
    it.it_value = it.it_interval;
    setitimer(ITIMER_REAL, &it, NULL);
    clock_gettime(CLOCK_MONOTONIC, &t0);
    do {
        const lqrdob_params *next = (k & 1u) ? &set_a : &set_b;
        rc = use_bank ? lqrdob_params_publish(&bank, next) : lqrdob_params_set(&direct, next);
        if (rc != LQRDOB_PARAMS_OK) {
            fprintf(stderr, "publish refused a valid set: %d\n", rc);
            return 1;
        }
        k++;
        clock_gettime(CLOCK_MONOTONIC, &t);
    } while ((double)(t.tv_sec - t0.tv_sec) + 1e-9 * (double)(t.tv_nsec - t0.tv_nsec) < seconds);
    memset(&it, 0, sizeof it);
    setitimer(ITIMER_REAL, &it, NULL);
    printf("steps %lu torn %lu a %lu b %lu publishes %lu\n", n_steps, n_torn, n_a, n_b, k);
    return 0;
}
