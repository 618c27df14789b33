/*
 * Retuning under any interleaving on one core (issue 32, item 5): the parameter bank with a POSIX
 * interval timer (SIGALRM, which runs to completion over main, as an interrupt does) in the four modes
 * of tests/c/retune_modes.h (step-irq, publish-irq, two-publishers, direct: there, with what each
 * checks and prints).
 *
 *   retune_interleave MODE SECONDS PERIOD_US
 *
 * Host test tool (tests/test_codegen_interleave.py), not firmware; tests/c/retune_irq.c runs the same
 * modes in the SysTick interrupt of a Cortex-M4F under QEMU.
 */
#include <signal.h>
#include <stdlib.h>
#include <sys/time.h>
#include <time.h>

#define RETUNE_ATOMIC sig_atomic_t
#include "retune_modes.h"

static void on_alarm(int sig)
{
    (void)sig;
    retune_tick();
}

static double since(const struct timespec *t0)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)(t.tv_sec - t0->tv_sec) + 1e-9 * (double)(t.tv_nsec - t0->tv_nsec);
}

int main(int argc, char **argv)
{
    struct sigaction sa;
    struct itimerval it;
    struct timespec t0;
    double seconds;
    long period_us;
    int i, m = -1;

    for (i = 0; i < RETUNE_MODES && argc == 4; ++i) {
        if (strcmp(argv[1], retune_names[i]) == 0) {
            m = i;
        }
    }
    if (m < 0) {
        fprintf(stderr, "usage: %s step-irq|publish-irq|two-publishers|direct SECONDS PERIOD_US\n", argv[0]);
        return 2;
    }
    seconds = atof(argv[2]);
    period_us = atol(argv[3]);
    if (retune_setup(m) != 0) {
        fprintf(stderr, "the two sets must be valid\n");
        return 2;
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
        retune_main_once();
    } while (since(&t0) < seconds);
    memset(&it, 0, sizeof it);
    setitimer(ITIMER_REAL, &it, NULL);
    return retune_print();
}
