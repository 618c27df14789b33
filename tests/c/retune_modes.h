/*
 * The four interleavings of retuning a running loop on one core (issue 32, item 5), shared by two
 * front ends that only supply the interrupt: tests/c/retune_interleave.c (a POSIX interval timer,
 * SIGALRM, on the host) and tests/c/retune_irq.c (the SysTick interrupt of QEMU's mps2-an386,
 * Cortex-M4F). Each front end calls retune_setup(mode) once, retune_tick() from its interrupt and
 * retune_main_once() in its main loop, then retune_print().
 *
 * step-irq:       the interrupt runs lqrdob_step_bank, main publishes set_a and set_b in turn.
 * publish-irq:    main runs lqrdob_step_bank in a loop, the interrupt publishes twice per tick
 *                 (b then a, a then b, ...: the second publish writes the set a step pre-empted mid-copy
 *                 was reading, with the other set's numbers).
 * two-publishers: main publishes in turn and steps after each publish; the interrupt publishes once (its
 *                 own turn) and then steps.
 * direct:         the unprotected path: main runs lqrdob_step_params on a struct the interrupt writes
 *                 with lqrdob_params_set twice per tick, as in publish-irq. It must tear.
 *
 * Every step starts from one fixed state s0 and is also run, from s0, on set_a and on set_b alone
 * (never written after start). Its whole result, the output and every field of the next state, must
 * equal one of them bit for bit, or the step returned LQRDOB_FLAG_PARAMS_BUSY, output s0.u and left
 * every field of s0 but flags as it was (held). Anything else is torn.
 * retune_print: steps N torn T a A b B held H publishes P busy Y preempted Q
 * (busy: publishes that returned LQRDOB_PARAMS_BUSY; preempted: main's steps the interrupt interrupted,
 * or in two-publishers main's publish-and-step).
 * Test tool, not firmware. RETUNE_ATOMIC is the type of the flags the interrupt writes (sig_atomic_t
 * on the host; int, a single store, on the M4).
 */
#ifndef RETUNE_MODES_H
#define RETUNE_MODES_H

#include <stdio.h>
#include <string.h>

#include "lqrdob.h"

#ifndef RETUNE_ATOMIC
#define RETUNE_ATOMIC int
#endif

enum { STEP_IRQ, PUBLISH_IRQ, TWO_PUBLISHERS, DIRECT, RETUNE_MODES };
static const char *const retune_names[RETUNE_MODES] = {"step-irq", "publish-irq", "two-publishers", "direct"};

static lqrdob_params set_a;
static lqrdob_params set_b;
static lqrdob_params_bank bank;
static lqrdob_params direct;
static lqrdob_state s0;
static volatile RETUNE_ATOMIC mode;
static volatile RETUNE_ATOMIC failed; /* a valid set refused for another reason than busy */
typedef struct {
    unsigned long steps, torn, a, b, held;
} counts;
static volatile counts in_irq; /* the interrupt's counts (main keeps its own: no count is shared) */
static volatile counts in_main;
static volatile unsigned long n_irq, n_pub_irq, n_busy_irq;
static unsigned long k_main, n_pub, n_busy, n_pre;

static int bits(const void *p, const void *q, size_t n)
{
    return memcmp(p, q, n) == 0;
}

/* Every field of the state, and the output. */
static int same(const lqrdob_state *p, lqrdob_real up, const lqrdob_state *q, lqrdob_real uq)
{
    return bits(&up, &uq, sizeof up) && bits(p->s, q->s, sizeof p->s) && bits(&p->u, &q->u, sizeof p->u) &&
           bits(&p->d_hat, &q->d_hat, sizeof p->d_hat) && bits(&p->u_raw, &q->u_raw, sizeof p->u_raw) &&
           p->n_rejected == q->n_rejected && p->fault_level == q->fault_level && p->flags == q->flags &&
           p->armed == q->armed;
}

static int held(const lqrdob_state *p, lqrdob_real up, uint32_t flags)
{
    lqrdob_state want = s0;
    want.flags = LQRDOB_FLAG_PARAMS_BUSY;
    return flags == LQRDOB_FLAG_PARAMS_BUSY && same(p, up, &want, s0.u);
}

/* One step from s0 through the path under test, judged against the step on each whole set. */
static void step_and_judge(unsigned long n, volatile counts *c)
{
    lqrdob_state live = s0, ra = s0, rb = s0;
    lqrdob_real x[LQRDOB_NX], u, ua, ub;
    uint32_t flags;
    int i;
    for (i = 0; i < LQRDOB_NX; ++i) {
        x[i] = (lqrdob_real)(0.01 * (double)((n + (unsigned long)i) % 7u) - 0.02);
    }
    if (mode == DIRECT) {
        flags = lqrdob_step_params(&live, &direct, x, (lqrdob_real)0.2, &u);
    } else {
        flags = lqrdob_step_bank(&live, &bank, x, (lqrdob_real)0.2, &u);
    }
    (void)lqrdob_step_params(&ra, &set_a, x, (lqrdob_real)0.2, &ua);
    (void)lqrdob_step_params(&rb, &set_b, x, (lqrdob_real)0.2, &ub);
    if (same(&live, u, &ra, ua)) {
        c->a++;
    } else if (same(&live, u, &rb, ub)) {
        c->b++;
    } else if (mode != DIRECT && held(&live, u, flags)) {
        c->held++;
    } else {
        c->torn++;
    }
    c->steps++;
}

static int publish(const lqrdob_params *p)
{
    int rc = (mode == DIRECT) ? lqrdob_params_set(&direct, p) : lqrdob_params_publish(&bank, p);
    if (rc != LQRDOB_PARAMS_OK && rc != LQRDOB_PARAMS_BUSY) {
        failed = 1;
    }
    return rc;
}

/* The interrupt's body. */
static void retune_tick(void)
{
    unsigned long k = n_irq;
    if (mode == STEP_IRQ) {
        step_and_judge(k, &in_irq);
    } else if (mode == PUBLISH_IRQ || mode == DIRECT) {
        /* The second set differs from the one in force before the interrupt: b a, a b, b a, ... */
        int r1 = publish((k & 1u) ? &set_a : &set_b);
        int r2 = publish((k & 1u) ? &set_b : &set_a);
        n_pub_irq += (r1 == LQRDOB_PARAMS_OK) ? 1u : 0u;
        n_pub_irq += (r2 == LQRDOB_PARAMS_OK) ? 1u : 0u;
        n_busy_irq += (r1 == LQRDOB_PARAMS_BUSY) ? 1u : 0u;
        n_busy_irq += (r2 == LQRDOB_PARAMS_BUSY) ? 1u : 0u;
    } else {
        if (publish((k & 1u) ? &set_a : &set_b) == LQRDOB_PARAMS_OK) {
            n_pub_irq++;
        } else {
            n_busy_irq++;
        }
        step_and_judge(k, &in_irq);
    }
    n_irq = k + 1u;
}

/* One pass of main's loop. */
static void retune_main_once(void)
{
    unsigned long before = n_irq;
    if (mode == STEP_IRQ || mode == TWO_PUBLISHERS) {
        if (publish((k_main & 1u) ? &set_a : &set_b) == LQRDOB_PARAMS_OK) {
            n_pub++;
        } else {
            n_busy++;
        }
    }
    if (mode != STEP_IRQ) {
        /* In two-publishers main steps too: right after its own publish, on a set a publish that
           the interrupt's preempted could have left torn. */
        step_and_judge(k_main, &in_main);
        n_pre += (n_irq != before) ? 1u : 0u;
    }
    k_main++;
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

/* The two sets, the bank and s0, a state away from rest (so every number of the set reaches the
   result), before the interrupt starts: 0, or -1 when a set is refused. */
static int retune_setup(int m)
{
    lqrdob_real x[LQRDOB_NX], u;
    int i;
    mode = m;
    set_a = lqrdob_params_default;
    scaled(&set_b);
    if (lqrdob_params_set(&direct, &set_b) != LQRDOB_PARAMS_OK) {
        return -1;
    }
    direct = set_a;
    lqrdob_params_bank_init(&bank);
    lqrdob_init(&s0);
    for (i = 0; i < LQRDOB_NX; ++i) {
        x[i] = (lqrdob_real)0.05;
    }
    for (i = 0; i < 50; ++i) {
        (void)lqrdob_step(&s0, x, (lqrdob_real)1, &u);
    }
    return 0;
}

/* After the interrupt stopped: the counts line; 1 if a valid set was refused. */
static int retune_print(void)
{
    if (failed) {
        fprintf(stderr, "a valid set was refused\n");
        return 1;
    }
    printf("steps %lu torn %lu a %lu b %lu held %lu publishes %lu busy %lu preempted %lu\n", in_main.steps + in_irq.steps,
           in_main.torn + in_irq.torn, in_main.a + in_irq.a, in_main.b + in_irq.b, in_main.held + in_irq.held,
           n_pub + n_pub_irq, n_busy + n_busy_irq, n_pre);
    fflush(stdout);
    return 0;
}

#endif
