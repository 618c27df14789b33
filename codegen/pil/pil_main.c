/*
 * Processor-in-the-loop harness: the generated controller on a stretch of the golden vectors,
 * compiled in as a table (pil_table.c, written by pil.py from vectors.csv), from init, one step a
 * row. Prints one line a sample, `u <hex of the bits of u> <flags>`, then `pil: rows N`.
 *
 * The same file builds for the Cortex-M4F under QEMU (startup.c, pil.ld, newlib's rdimon.specs:
 * printf over semihosting) and for the host, so both runs feed the same bits to the same code.
 * Another --prefix: define PIL_PREFIX and PIL_PREFIX_UC (pil.mk does). A two-axis step: PIL_NU = 2
 * (pil.mk reads <PREFIX>_NU from the header), the table's rows r1, r2, x, and a line `u <hex> <hex> <flags>`.
 */
#include <stdio.h>
#include <string.h>

#include "pil_prefix.h" /* API(), MACRO() and the generated header, from --prefix */

#define NX MACRO(_NX)
#ifndef PIL_NU
#define PIL_NU 1
#endif
typedef API(_real) real_t;

extern const long pil_rows;
extern const real_t pil_table[][PIL_NU + NX]; /* r[0..PIL_NU-1], x[0..NX-1] */

static char outbuf[4096];

static void print_bits(const real_t *u, int flags)
{
    unsigned char b[sizeof(real_t)];
    unsigned long w;
    size_t i;
    int k;
    fputs("u", stdout);
    for (k = 0; k < PIL_NU; ++k) {
        memcpy(b, &u[k], sizeof b);
        fputs(" ", stdout);
        /* Most significant byte first, in 32-bit words (little-endian targets and hosts). */
        for (i = sizeof b; i >= 4; i -= 4) {
            w = (unsigned long)b[i - 1] << 24 | (unsigned long)b[i - 2] << 16 | (unsigned long)b[i - 3] << 8 | b[i - 4];
            printf("%08lx", w);
        }
    }
    printf(" %d\n", flags);
}

int main(void)
{
    static API(_state) st; /* static: the stack of the target stays small */
    real_t x[NX], u[PIL_NU];
    long k;
    int i, flags;

    setvbuf(stdout, outbuf, _IOFBF, sizeof outbuf); /* few semihosting calls, not one a line */
    API(_init)(&st);
    for (k = 0; k < pil_rows; ++k) {
        for (i = 0; i < NX; ++i) {
            x[i] = pil_table[k][PIL_NU + i];
        }
#if PIL_NU > 1
        flags = (int)API(_step)(&st, x, pil_table[k], u);
#else
        flags = API(_step)(&st, x, pil_table[k][0], &u[0]);
#endif
        print_bits(u, flags);
    }
    printf("pil: rows %ld real %s\n", pil_rows, sizeof(real_t) == 4 ? "float" : "double");
    fflush(stdout);
    return 0;
}
