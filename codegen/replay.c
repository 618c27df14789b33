/*
 * replay: feed the golden vectors (vectors.csv from `lqrdob codegen`) to the generated controller,
 * sample by sample from init, and report the worst |u - u_ref|.
 *
 *   replay VECTORS.csv [MAX_REL_ERR [MAX_ROWS]]
 *
 * The error is relative to max |u_ref| over the rows replayed. Exit status: 0 within MAX_REL_ERR (or
 * none given), 1 above it, 2 for a usage or input error. Host tool: uses stdio, never in firmware.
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
#define NCOL (NX + 2)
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
    real_t x[NX], u;
    FILE *f;
    uint32_t flags;
    int i, bad;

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
    if (!fgets(line, (int)sizeof line, f) || strncmp(line, "r,", 2) != 0 || count_columns(line) != NCOL) {
        fprintf(stderr, "replay: %s: expected the header r,x1,...,x%d,u\n", argv[1], NX);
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
        for (i = 0; i < NX; ++i) {
            x[i] = (real_t)v[1 + i];
        }
        flags = API(_step)(&st, x, (real_t)v[0], &u);
        saturated += (flags & MACRO(_FLAG_SATURATED)) != 0u;
        rejected += (flags & (MACRO(_FLAG_REJECTED_INPUT) | MACRO(_FLAG_REJECTED_RESULT) | MACRO(_FLAG_FAULT))) != 0u;
        e = (double)u - v[NCOL - 1];
        e = e < 0 ? -e : e;
        if (e > worst || worst_row < 0) {
            worst = e;
            worst_row = rows;
        }
        a = v[NCOL - 1] < 0 ? -v[NCOL - 1] : v[NCOL - 1];
        if (a > u_abs_max) {
            u_abs_max = a;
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
    printf("  worst |u - u_ref|    %.3e at row %ld\n", worst, worst_row + 1);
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
