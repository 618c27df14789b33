/* The generated step under random rejections: how many samples until the fault latches (issue 32, item 8).

     latch_rate P TRIALS SEED

   Each trial starts from lqrdob_init and steps the controller at rest (x = 0, r = 0); each sample is
   rejected with probability P on its own (x[0] = NaN), from a 64-bit generator (splitmix64) seeded
   with SEED. It counts the samples up to and including the first that returns LQRDOB_FLAG_FAULT and
   prints that count, one line per trial (a trial that reaches 2^40 samples prints -1). The fault
   bucket is the step's own: nothing here models it. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#include "lqrdob.h"

static uint64_t rng_state;

static uint64_t splitmix64(void)
{
    uint64_t z = (rng_state += UINT64_C(0x9E3779B97F4A7C15));
    z = (z ^ (z >> 30)) * UINT64_C(0xBF58476D1CE4E5B9);
    z = (z ^ (z >> 27)) * UINT64_C(0x94D049BB133111EB);
    return z ^ (z >> 31);
}

int main(int argc, char **argv)
{
    double p;
    long trials;
    long t;
    uint64_t threshold;
    if (argc != 4) {
        fprintf(stderr, "usage: latch_rate P TRIALS SEED\n");
        return 2;
    }
    p = strtod(argv[1], NULL);
    trials = strtol(argv[2], NULL, 10);
    rng_state = (uint64_t)strtoull(argv[3], NULL, 10);
    if (!(p >= 0.0 && p <= 1.0) || trials < 1) {
        fprintf(stderr, "latch_rate: P must be in [0, 1] and TRIALS >= 1\n");
        return 2;
    }
    /* A sample is rejected when the top 53 bits, as a fraction of 2^53, are below p. */
    threshold = (uint64_t)(p * 9007199254740992.0);
    for (t = 0; t < trials; ++t) {
        lqrdob_state s;
        long long n = 0;
        uint32_t flags = 0u;
        lqrdob_init(&s);
        while ((flags & LQRDOB_FLAG_FAULT) == 0u && n < (1LL << 40)) {
            lqrdob_real x[LQRDOB_NX] = {0};
            lqrdob_real u;
            if ((splitmix64() >> 11) < threshold) {
                x[0] = (lqrdob_real)NAN;
            }
            flags = lqrdob_step(&s, x, (lqrdob_real)0, &u);
            ++n;
        }
        printf("%lld\n", (flags & LQRDOB_FLAG_FAULT) != 0u ? n : -1LL);
    }
    return 0;
}
