/*
 * Processor-in-the-loop harness: the generated controller on a stretch of the golden vectors,
 * compiled in as a table (pil_table.c, written by pil.py from vectors.csv), from init, one step a
 * row. Prints one line a sample, `u <hex of the bits of u> <flags>`, then `pil: rows N`.
 *
 * The same file builds for the Cortex-M4F under QEMU (startup.c, pil.ld, newlib's rdimon.specs:
 * printf over semihosting) and for the host, so both runs feed the same bits to the same code.
 * Another --prefix: define PIL_PREFIX and PIL_PREFIX_UC (pil.mk does).
 */
#include <stdio.h>
#include <string.h>

#include "pil_prefix.h" /* API(), MACRO() and the generated header, from --prefix */

#define NX MACRO(_NX)
typedef API(_real) real_t;

extern const long pil_rows;
extern const real_t pil_table[][NX + 1]; /* r, x[0..NX-1] */

static char outbuf[4096];

static void print_bits(real_t u, int flags)
{
    unsigned char b[sizeof(real_t)];
    unsigned long w;
    size_t i;
    memcpy(b, &u, sizeof b);
    fputs("u ", stdout);
    /* Most significant byte first, in 32-bit words (little-endian targets and hosts). */
    for (i = sizeof b; i >= 4; i -= 4) {
        w = (unsigned long)b[i - 1] << 24 | (unsigned long)b[i - 2] << 16 | (unsigned long)b[i - 3] << 8 | b[i - 4];
        printf("%08lx", w);
    }
    printf(" %d\n", flags);
}

int main(void)
{
    static API(_state) st; /* static: the stack of the target stays small */
    real_t x[NX], u;
    long k;
    int i, flags;

    setvbuf(stdout, outbuf, _IOFBF, sizeof outbuf); /* few semihosting calls, not one a line */
    API(_init)(&st);
    for (k = 0; k < pil_rows; ++k) {
        for (i = 0; i < NX; ++i) {
            x[i] = pil_table[k][1 + i];
        }
        flags = API(_step)(&st, x, pil_table[k][0], &u);
        print_bits(u, flags);
    }
    printf("pil: rows %ld real %s\n", pil_rows, sizeof(real_t) == 4 ? "float" : "double");
    fflush(stdout);
    return 0;
}
