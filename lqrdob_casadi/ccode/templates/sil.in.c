${banner}
/*
 * Software-in-the-loop shim: ${p}_step (the shipped wrapper, with its NaN/Inf and saturation logic)
 * behind CasADi's external-function calling convention, so that casadi.external() loads it as
 *   ${sil}(x[${nx}], r, s[${ns}]) -> (u, s_next[${ns}], d_hat, u_raw)
 * with the signature of lqrdob_casadi.symbolic.controller_step. Each call packs s = (e_r, sigma, r_prev) into a
 * fresh ${p}_state: a rejected sample therefore returns s_next = s and u = d_hat = u_raw = 0 (the
 * values after ${p}_init). The stateful entry points below (${sil}_*) keep a caller-owned state
 * across calls, as the firmware does. For the host only: never part of a firmware build.
 */
#include <stddef.h>
#include "${p}.h"

typedef long long int ${sil}_int; /* casadi_int of the CasADi that loads this library */

static const ${sil}_int ${sil}_sp_x[3] = {${nx}, 1, 1};
static const ${sil}_int ${sil}_sp_1[3] = {1, 1, 1};
static const ${sil}_int ${sil}_sp_s[3] = {${ns}, 1, 1};

static void ${sil}_load_s(${p}_state *st, const double *s)
{
    int i;
    for (i = 0; i < ${P}_NS; ++i) {
        st->s[i] = (${p}_real)s[i];
    }
}

int ${sil}(const double **arg, double **res, ${sil}_int *iw, double *w, int mem)
{
    ${p}_state st;
    ${p}_real x[${P}_NX], r, u;
    int i;
    (void)iw;
    (void)w;
    (void)mem;
    ${p}_init(&st);
    for (i = 0; i < ${P}_NX; ++i) {
        x[i] = arg[0] ? (${p}_real)arg[0][i] : (${p}_real)0;
    }
    r = arg[1] ? (${p}_real)arg[1][0] : (${p}_real)0;
    if (arg[2]) {
        ${sil}_load_s(&st, arg[2]);
    }
    (void)${p}_step(&st, x, r, &u);
    if (res[0]) {
        res[0][0] = (double)u;
    }
    if (res[1]) {
        for (i = 0; i < ${P}_NS; ++i) {
            res[1][i] = (double)st.s[i];
        }
    }
    if (res[2]) {
        res[2][0] = (double)${p}_d_hat(&st);
    }
    if (res[3]) {
        res[3][0] = (double)st.u_raw;
    }
    return 0;
}

${sil}_int ${sil}_n_in(void) { return 3; }
${sil}_int ${sil}_n_out(void) { return 4; }

const char *${sil}_name_in(${sil}_int i)
{
    switch (i) {
    case 0: return "x";
    case 1: return "r";
    case 2: return "s";
    default: return 0;
    }
}

const char *${sil}_name_out(${sil}_int i)
{
    switch (i) {
    case 0: return "u";
    case 1: return "s_next";
    case 2: return "d_hat";
    case 3: return "u_raw";
    default: return 0;
    }
}

const ${sil}_int *${sil}_sparsity_in(${sil}_int i)
{
    switch (i) {
    case 0: return ${sil}_sp_x;
    case 1: return ${sil}_sp_1;
    case 2: return ${sil}_sp_s;
    default: return 0;
    }
}

const ${sil}_int *${sil}_sparsity_out(${sil}_int i)
{
    switch (i) {
    case 0: return ${sil}_sp_1;
    case 1: return ${sil}_sp_s;
    case 2: return ${sil}_sp_1;
    case 3: return ${sil}_sp_1;
    default: return 0;
    }
}

int ${sil}_work(${sil}_int *sz_arg, ${sil}_int *sz_res, ${sil}_int *sz_iw, ${sil}_int *sz_w)
{
    if (sz_arg) *sz_arg = 3;
    if (sz_res) *sz_res = 4;
    if (sz_iw) *sz_iw = 0;
    if (sz_w) *sz_w = 0;
    return 0;
}

/* Stateful access for tests and simulators (ctypes): the state stays in caller-owned memory. */
size_t ${sil}_sizeof_state(void) { return sizeof(${p}_state); }
int ${sil}_nx(void) { return ${P}_NX; }
int ${sil}_ns(void) { return ${P}_NS; }
int ${sil}_real_is_float(void) { return sizeof(${p}_real) == sizeof(float); }

int ${sil}_step_d(${p}_state *st, const double *x, double r, double *u)
{
    ${p}_real xv[${P}_NX], uv;
    int i, flags;
    for (i = 0; i < ${P}_NX; ++i) {
        xv[i] = (${p}_real)x[i];
    }
    flags = ${p}_step(st, xv, (${p}_real)r, &uv);
    *u = (double)uv;
    return flags;
}

/* out = (s[0..NS-1], u, d_hat, u_raw, flags, n_rejected) */
void ${sil}_get(const ${p}_state *st, double *out)
{
    int i;
    for (i = 0; i < ${P}_NS; ++i) {
        out[i] = (double)st->s[i];
    }
    out[${P}_NS] = (double)st->u;
    out[${P}_NS + 1] = (double)${p}_d_hat(st);
    out[${P}_NS + 2] = (double)st->u_raw;
    out[${P}_NS + 3] = (double)st->flags;
    out[${P}_NS + 4] = (double)st->n_rejected;
}

void ${sil}_set_s(${p}_state *st, const double *s)
{
    ${sil}_load_s(st, s);
}
${params_shim}
