/*
 * replay: feed the golden vectors (vectors.csv from `lqrdob codegen`) to the generated controller,
 * sample by sample from init, and report the worst |u - u_ref|.
 *
 *   replay VECTORS.csv [MAX_REL_ERR [MAX_ROWS]]
 *
 * The error is relative to max |u_ref| over the rows replayed (and over the inputs of a two-axis
 * step). Exit status: 0 within MAX_REL_ERR (or none given), 1 above it, 2 for a usage or input error.
 * Host tool: uses stdio, never in firmware.
 *
 * One step for any number of inputs: a header that defines <PREFIX>_NU > 1 (the two-axis step,
 * r[NU] and u[NU]) reads the rows r1,...,rNU,x1,...,xNX,u1,...,uNU; without it (one axis, r and *u
 * scalars) r,x1,...,xNX,u.
 *
 * Build against a controller generated with another --prefix by defining LQRDOB_REPLAY_PREFIX
 * (e.g. foo) and LQRDOB_REPLAY_PREFIX_UC (FOO); the Makefile and CMakeLists.txt do.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef LQRDOB_REPLAY_PREFIX
#define LQRDOB_REPLAY_PREFIX lqrdob
#define LQRDOB_REPLAY_PREFIX_UC LQRDOB
#endif
#define RP_CAT_(a, b) a##b
#define RP_CAT(a, b) RP_CAT_(a, b)
#define RP_STR_(a) #a
#define RP_STR(a) RP_STR_(a)
#define API(name) RP_CAT(LQRDOB_REPLAY_PREFIX, name)
#define MACRO(name) RP_CAT(LQRDOB_REPLAY_PREFIX_UC, name)

#include RP_STR(LQRDOB_REPLAY_PREFIX.h)

#define NX MACRO(_NX)
/* <PREFIX>_NU is defined only by a header of more than one input; undefined, it reads 0 here. */
#if MACRO(_NU) > 1
#define NU MACRO(_NU)
#else
#define NU 1
#endif
#define NCOL (NX + 2 * NU)
#define LINE_MAX_CHARS 4096

typedef API(_real) real_t;

static int parse_row(char *line, double *v, int n)
{
    char *p = line, *end;
    int i;
    for (i = 0; i < n; ++i) {
        v[i] = strtod(p, &end);
        if (end == p) {
            return 0;
        }
        p = end;
        if (i < n - 1) {
            if (*p != ',') {
                return 0;
            }
            ++p;
        }
    }
    while (*p == '\r' || *p == '\n' || *p == ' ') {
        ++p;
    }
    return *p == '\0';
}

static int count_columns(const char *header)
{
    int n = 1;
    for (; *header; ++header) {
        n += (*header == ',');
    }
    return n;
}

int main(int argc, char **argv)
{
    char line[LINE_MAX_CHARS];
    double v[NCOL], tol = -1.0, worst = 0.0, u_abs_max = 0.0, rel;
    long max_rows = -1, rows = 0, worst_row = -1, saturated = 0, rejected = 0;
    API(_state) st;
    real_t x[NX], r[NU], u[NU];
    FILE *f;
    uint32_t flags;
    int i, k, bad, worst_input = 0;

    if (argc < 2 || argc > 4) {
        fprintf(stderr, "usage: %s VECTORS.csv [MAX_REL_ERR [MAX_ROWS]]\n", argv[0]);
        return 2;
    }
    if (argc >= 3) {
        tol = strtod(argv[2], NULL);
    }
    if (argc >= 4) {
        max_rows = strtol(argv[3], NULL, 10);
    }
    f = fopen(argv[1], "r");
    if (!f) {
        fprintf(stderr, "replay: cannot open %s\n", argv[1]);
        return 2;
    }
    if (!fgets(line, (int)sizeof line, f) || strncmp(line, NU == 1 ? "r," : "r1,", NU == 1 ? 2 : 3) != 0 ||
        count_columns(line) != NCOL) {
        if (NU == 1) {
            fprintf(stderr, "replay: %s: expected the header r,x1,...,x%d,u\n", argv[1], NX);
        } else {
            fprintf(stderr, "replay: %s: expected the header r1,...,r%d,x1,...,x%d,u1,...,u%d\n", argv[1], NU, NX, NU);
        }
        fclose(f);
        return 2;
    }

    API(_init)(&st);
    bad = 0;
    while ((max_rows < 0 || rows < max_rows) && fgets(line, (int)sizeof line, f)) {
        double e, a;
        if (!parse_row(line, v, NCOL)) {
            fprintf(stderr, "replay: %s: row %ld is not %d numbers\n", argv[1], rows + 1, NCOL);
            bad = 1;
            break;
        }
        for (k = 0; k < NU; ++k) {
            r[k] = (real_t)v[k];
        }
        for (i = 0; i < NX; ++i) {
            x[i] = (real_t)v[NU + i];
        }
#if NU > 1
        flags = API(_step)(&st, x, r, u);
#else
        flags = API(_step)(&st, x, r[0], &u[0]);
#endif
        saturated += (flags & MACRO(_FLAG_SATURATED)) != 0u;
        rejected += (flags & (MACRO(_FLAG_REJECTED_INPUT) | MACRO(_FLAG_REJECTED_RESULT) | MACRO(_FLAG_FAULT))) != 0u;
        for (k = 0; k < NU; ++k) {
            const double ref = v[NU + NX + k];
            e = (double)u[k] - ref;
            e = e < 0 ? -e : e;
            if (e > worst || worst_row < 0) {
                worst = e;
                worst_row = rows;
                worst_input = k;
            }
            a = ref < 0 ? -ref : ref;
            if (a > u_abs_max) {
                u_abs_max = a;
            }
        }
        ++rows;
    }
    fclose(f);
    if (bad) {
        return 2;
    }
    if (rows == 0) {
        fprintf(stderr, "replay: %s has no rows\n", argv[1]);
        return 2;
    }
    rel = u_abs_max > 0 ? worst / u_abs_max : worst;
    printf("replay: %ld rows of %s through %s (%s)\n", rows, argv[1], RP_STR(API(_step)),
           sizeof(real_t) == sizeof(float) ? "float" : "double");
    printf("  max |u_ref|          %.6g\n", u_abs_max);
    printf("  worst |u - u_ref|    %.3e at row %ld", worst, worst_row + 1);
    if (NU > 1) {
        printf(", u%d", worst_input + 1);
    }
    printf("\n");
    printf("  relative to max|u|   %.3e", rel);
    if (tol >= 0) {
        printf(" (threshold %.3e)", tol);
    }
    printf("\n  saturated samples    %ld\n  rejected samples     %ld\n", saturated, rejected);
    if (tol >= 0 && !(rel <= tol)) {
        printf("replay: FAIL: relative error %.3e > %.3e\n", rel, tol);
        return 1;
    }
    return 0;
}
