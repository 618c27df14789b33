/*
 * Driver for codegen/m4cycles.py --rows: the generated step on the first rows of its golden vectors
 * (pil_table.c, written by pil.py from vectors.csv), from init, one step a row, nothing printed in
 * between (so the exec trace is the steps, not printf). Prints `rows N flags F` at the end: N the
 * rows run, F the OR of every flags word. m4cycles.py traces the run on QEMU, cuts the trace at each
 * entry of <prefix>_step and prices every call: the traced counts its static bound must cover.
 */
#include <stdio.h>

#include "pil_prefix.h" /* API(), MACRO() and the generated header, from --prefix */

#define NX MACRO(_NX)
#ifndef PIL_NU
#define PIL_NU 1
#endif
typedef API(_real) real_t;

extern const long pil_rows;
extern const real_t pil_table[][PIL_NU + NX]; /* r[0..PIL_NU-1], x[0..NX-1] */

static volatile real_t sink;

int main(void)
{
    static API(_state) st;
    real_t x[NX], u[PIL_NU];
    unsigned long any = 0;
    long k;
    int i;

    API(_init)(&st);
    for (k = 0; k < pil_rows; ++k) {
        for (i = 0; i < NX; ++i) {
            x[i] = pil_table[k][PIL_NU + i];
        }
#if PIL_NU > 1
        any |= (unsigned long)API(_step)(&st, x, pil_table[k], u);
#else
        any |= (unsigned long)API(_step)(&st, x, pil_table[k][0], &u[0]);
#endif
        sink = u[0];
    }
    printf("rows %ld flags %lu\n", pil_rows, any);
    return 0;
}
