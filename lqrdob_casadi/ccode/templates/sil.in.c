{% from "_macros.in" import banner with context %}
{{ banner(fname) }}
/*
 * Software-in-the-loop shim: {{ p }}_step (the shipped wrapper, with its checks, fail-safe and saturation)
 * behind CasADi's external-function calling convention, so that casadi.external() loads it as
 *   {{ sil }}({% for s in sil_inputs %}{{ s.name }}[{{ s.size }}]{{ ", " if not loop.last }}{% endfor %}) -> ({% for s in sil_outputs %}{{ s.name }}[{{ s.size }}]{{ ", " if not loop.last }}{% endfor %})
 * with the signature of lqrdob_casadi.symbolic.controller_step (read from that Function). Each call packs
 * s into a fresh {{ p }}_state: a rejected sample therefore returns s_next = s and u = d_hat = u_raw = 0
 * (the values after {{ p }}_init). The stateful entry points below ({{ sil }}_*) keep a caller-owned state
 * across calls, as the firmware does. For the host only: never part of a firmware build.
 */
#include <stddef.h>
#include "{{ p }}.h"

typedef {{ sil_int }} {{ sil }}_int; /* casadi_int of the CasADi that loads this library */

{% for s in sil_inputs %}
static const {{ sil }}_int {{ sil }}_sp_in{{ s.index }}[3] = { {{ s.size }}, 1, 1 }; /* {{ s.name }}: dense column */
{% endfor %}
{% for s in sil_outputs %}
static const {{ sil }}_int {{ sil }}_sp_out{{ s.index }}[3] = { {{ s.size }}, 1, 1 }; /* {{ s.name }}: dense column */
{% endfor %}

static void {{ sil }}_load_s({{ p }}_state *st, const double *s)
{
    int i;
    for (i = 0; i < {{ P }}_NS; ++i) {
        st->s[i] = ({{ p }}_real)s[i];
    }
}

int {{ sil }}(const double **arg, double **res, {{ sil }}_int *iw, double *w, int mem);
int {{ sil }}(const double **arg, double **res, {{ sil }}_int *iw, double *w, int mem)
{
{% set i_in = {} %}
{% for s in sil_inputs %}{% set _ = i_in.update({s.name: s.index}) %}{% endfor %}
{% set i_out = {} %}
{% for s in sil_outputs %}{% set _ = i_out.update({s.name: s.index}) %}{% endfor %}
    {{ p }}_state st;
{% if nu > 1 %}
    {{ p }}_real x[{{ P }}_NX], r[{{ P }}_NU], u[{{ P }}_NU], dh[{{ P }}_NU];
{% else %}
    {{ p }}_real x[{{ P }}_NX], r, u;
{% endif %}
    int i;
    (void)iw;
    (void)w;
    (void)mem;
    {{ p }}_init(&st);
    for (i = 0; i < {{ P }}_NX; ++i) {
        x[i] = arg[{{ i_in.x }}] ? ({{ p }}_real)arg[{{ i_in.x }}][i] : ({{ p }}_real)0;
    }
{% if nu > 1 %}
    for (i = 0; i < {{ P }}_NU; ++i) {
        r[i] = arg[{{ i_in.r }}] ? ({{ p }}_real)arg[{{ i_in.r }}][i] : ({{ p }}_real)0;
    }
    if (arg[{{ i_in.s }}]) {
        {{ sil }}_load_s(&st, arg[{{ i_in.s }}]);
    }
    (void){{ p }}_step(&st, x, r, u);
    {{ p }}_d_hat(&st, dh);
    for (i = 0; i < {{ P }}_NU; ++i) {
        if (res[{{ i_out.u }}]) {
            res[{{ i_out.u }}][i] = (double)u[i];
        }
        if (res[{{ i_out.d_hat }}]) {
            res[{{ i_out.d_hat }}][i] = (double)dh[i];
        }
        if (res[{{ i_out.u_raw }}]) {
            res[{{ i_out.u_raw }}][i] = (double)st.u_raw[i];
        }
    }
    if (res[{{ i_out.s_next }}]) {
        for (i = 0; i < {{ P }}_NS; ++i) {
            res[{{ i_out.s_next }}][i] = (double)st.s[i];
        }
    }
{% else %}
    r = arg[{{ i_in.r }}] ? ({{ p }}_real)arg[{{ i_in.r }}][0] : ({{ p }}_real)0;
    if (arg[{{ i_in.s }}]) {
        {{ sil }}_load_s(&st, arg[{{ i_in.s }}]);
    }
    (void){{ p }}_step(&st, x, r, &u);
    if (res[{{ i_out.u }}]) {
        res[{{ i_out.u }}][0] = (double)u;
    }
    if (res[{{ i_out.s_next }}]) {
        for (i = 0; i < {{ P }}_NS; ++i) {
            res[{{ i_out.s_next }}][i] = (double)st.s[i];
        }
    }
    if (res[{{ i_out.d_hat }}]) {
        res[{{ i_out.d_hat }}][0] = (double){{ p }}_d_hat(&st);
    }
    if (res[{{ i_out.u_raw }}]) {
        res[{{ i_out.u_raw }}][0] = (double)st.u_raw;
    }
{% endif %}
    return 0;
}

{{ sil }}_int {{ sil }}_n_in(void);
{{ sil }}_int {{ sil }}_n_in(void) { return {{ sil_inputs | length }}; }
{{ sil }}_int {{ sil }}_n_out(void);
{{ sil }}_int {{ sil }}_n_out(void) { return {{ sil_outputs | length }}; }

const char *{{ sil }}_name_in({{ sil }}_int i);
const char *{{ sil }}_name_in({{ sil }}_int i)
{
    switch (i) {
{% for s in sil_inputs %}
    case {{ s.index }}: return "{{ s.name }}";
{% endfor %}
    default: return 0;
    }
}

const char *{{ sil }}_name_out({{ sil }}_int i);
const char *{{ sil }}_name_out({{ sil }}_int i)
{
    switch (i) {
{% for s in sil_outputs %}
    case {{ s.index }}: return "{{ s.name }}";
{% endfor %}
    default: return 0;
    }
}

const {{ sil }}_int *{{ sil }}_sparsity_in({{ sil }}_int i);
const {{ sil }}_int *{{ sil }}_sparsity_in({{ sil }}_int i)
{
    switch (i) {
{% for s in sil_inputs %}
    case {{ s.index }}: return {{ sil }}_sp_in{{ s.index }};
{% endfor %}
    default: return 0;
    }
}

const {{ sil }}_int *{{ sil }}_sparsity_out({{ sil }}_int i);
const {{ sil }}_int *{{ sil }}_sparsity_out({{ sil }}_int i)
{
    switch (i) {
{% for s in sil_outputs %}
    case {{ s.index }}: return {{ sil }}_sp_out{{ s.index }};
{% endfor %}
    default: return 0;
    }
}

int {{ sil }}_work({{ sil }}_int *sz_arg, {{ sil }}_int *sz_res, {{ sil }}_int *sz_iw, {{ sil }}_int *sz_w);
int {{ sil }}_work({{ sil }}_int *sz_arg, {{ sil }}_int *sz_res, {{ sil }}_int *sz_iw, {{ sil }}_int *sz_w)
{
    if (sz_arg) *sz_arg = {{ sil_inputs | length }};
    if (sz_res) *sz_res = {{ sil_outputs | length }};
    if (sz_iw) *sz_iw = 0;
    if (sz_w) *sz_w = 0;
    return 0;
}

/* Stateful access for tests and simulators (ctypes): the state stays in caller-owned memory. */
size_t {{ sil }}_sizeof_state(void);
size_t {{ sil }}_sizeof_state(void) { return sizeof({{ p }}_state); }
int {{ sil }}_nx(void);
int {{ sil }}_nx(void) { return {{ P }}_NX; }
int {{ sil }}_ns(void);
int {{ sil }}_ns(void) { return {{ P }}_NS; }
int {{ sil }}_nu(void);
int {{ sil }}_nu(void) { return {{ nu }}; }
int {{ sil }}_real_is_float(void);
int {{ sil }}_real_is_float(void) { return sizeof({{ p }}_real) == sizeof(float); }

{% if nu > 1 %}
/* r, u: NU doubles each. */
int {{ sil }}_step_d({{ p }}_state *st, const double *x, const double *r, double *u);
int {{ sil }}_step_d({{ p }}_state *st, const double *x, const double *r, double *u)
{
    {{ p }}_real xv[{{ P }}_NX], rv[{{ P }}_NU], uv[{{ P }}_NU];
    int i, flags;
    for (i = 0; i < {{ P }}_NX; ++i) {
        xv[i] = ({{ p }}_real)x[i];
    }
    for (i = 0; i < {{ P }}_NU; ++i) {
        rv[i] = ({{ p }}_real)r[i];
    }
    flags = (int){{ p }}_step(st, xv, rv, uv);
    for (i = 0; i < {{ P }}_NU; ++i) {
        u[i] = (double)uv[i];
    }
    return flags;
}

/* out = (s[0..NS-1], u[NU], d_hat[NU], u_raw[NU], flags, n_rejected, fault_level, faulted) */
void {{ sil }}_get(const {{ p }}_state *st, double *out);
void {{ sil }}_get(const {{ p }}_state *st, double *out)
{
    {{ p }}_real dh[{{ P }}_NU];
    int i;
    for (i = 0; i < {{ P }}_NS; ++i) {
        out[i] = (double)st->s[i];
    }
    {{ p }}_d_hat(st, dh);
    for (i = 0; i < {{ P }}_NU; ++i) {
        out[{{ P }}_NS + i] = (double)st->u[i];
        out[{{ P }}_NS + {{ P }}_NU + i] = (double)dh[i];
        out[{{ P }}_NS + 2 * {{ P }}_NU + i] = (double)st->u_raw[i];
    }
    out[{{ P }}_NS + 3 * {{ P }}_NU] = (double)st->flags;
    out[{{ P }}_NS + 3 * {{ P }}_NU + 1] = (double)st->n_rejected;
    out[{{ P }}_NS + 3 * {{ P }}_NU + 2] = (double)st->fault_level;
    out[{{ P }}_NS + 3 * {{ P }}_NU + 3] = (double){{ p }}_faulted(st);
}

/* {{ p }}_rearm from doubles (u_applied: NU of them): its return code. */
int {{ sil }}_rearm_d({{ p }}_state *st, const double *x, const double *u_applied);
int {{ sil }}_rearm_d({{ p }}_state *st, const double *x, const double *u_applied)
{
    {{ p }}_real xv[{{ P }}_NX], uv[{{ P }}_NU];
    int i;
    for (i = 0; i < {{ P }}_NX; ++i) {
        xv[i] = ({{ p }}_real)x[i];
    }
    for (i = 0; i < {{ P }}_NU; ++i) {
        uv[i] = ({{ p }}_real)u_applied[i];
    }
    return {{ p }}_rearm(st, xv, uv);
}
{% else %}
int {{ sil }}_step_d({{ p }}_state *st, const double *x, double r, double *u);
int {{ sil }}_step_d({{ p }}_state *st, const double *x, double r, double *u)
{
    {{ p }}_real xv[{{ P }}_NX], uv;
    int i, flags;
    for (i = 0; i < {{ P }}_NX; ++i) {
        xv[i] = ({{ p }}_real)x[i];
    }
    flags = (int){{ p }}_step(st, xv, ({{ p }}_real)r, &uv);
    *u = (double)uv;
    return flags;
}

/* out = (s[0..NS-1], u, d_hat, u_raw, flags, n_rejected, fault_level, faulted) */
void {{ sil }}_get(const {{ p }}_state *st, double *out);
void {{ sil }}_get(const {{ p }}_state *st, double *out)
{
    int i;
    for (i = 0; i < {{ P }}_NS; ++i) {
        out[i] = (double)st->s[i];
    }
    out[{{ P }}_NS] = (double)st->u;
    out[{{ P }}_NS + 1] = (double){{ p }}_d_hat(st);
    out[{{ P }}_NS + 2] = (double)st->u_raw;
    out[{{ P }}_NS + 3] = (double)st->flags;
    out[{{ P }}_NS + 4] = (double)st->n_rejected;
    out[{{ P }}_NS + 5] = (double)st->fault_level;
    out[{{ P }}_NS + 6] = (double){{ p }}_faulted(st);
}

/* {{ p }}_rearm from doubles: its return code. */
int {{ sil }}_rearm_d({{ p }}_state *st, const double *x, double u_applied);
int {{ sil }}_rearm_d({{ p }}_state *st, const double *x, double u_applied)
{
    {{ p }}_real xv[{{ P }}_NX];
    int i;
    for (i = 0; i < {{ P }}_NX; ++i) {
        xv[i] = ({{ p }}_real)x[i];
    }
    return {{ p }}_rearm(st, xv, ({{ p }}_real)u_applied);
}
{% endif %}

void {{ sil }}_set_s({{ p }}_state *st, const double *s);
void {{ sil }}_set_s({{ p }}_state *st, const double *s)
{
    {{ sil }}_load_s(st, s);
}
{% if params %}

/* The numbers pv[] in parameter_layout order, into a {{ p }}_params field by field. */
static void {{ sil }}_pack({{ p }}_params *prm, const double *pv)
{
{% if parameters | selectattr("size", "gt", 1) | list %}
    int i;
{% endif %}
{% for f in parameters %}
{% if f.size == 1 %}
    prm->{{ f.name }} = ({{ p }}_real)pv[{{ f.offset }}];
{% else %}
    for (i = 0; i < {{ f.size }}; ++i) {
        prm->{{ f.name }}[i] = ({{ p }}_real)pv[{{ f.offset ~ " + " if f.offset else "" }}i];
    }
{% endif %}
{% endfor %}
}

/* {{ p }}_params_set on pv[]: its return code (the candidate is checked, nothing is kept). */
int {{ sil }}_params_set_d(const double *pv);
int {{ sil }}_params_set_d(const double *pv)
{
    {{ p }}_params src, dst = {{ p }}_params_default;
    {{ sil }}_pack(&src, pv);
    return {{ p }}_params_set(&dst, &src);
}

/* {{ p }}_step_params with the numbers pv[] as they are (unchecked: the step's own check is under test). */
{% if nu > 1 %}
int {{ sil }}_step_params_d({{ p }}_state *st, const double *pv, const double *x, const double *r, double *u);
int {{ sil }}_step_params_d({{ p }}_state *st, const double *pv, const double *x, const double *r, double *u)
{
    {{ p }}_params prm;
    {{ p }}_real xv[{{ P }}_NX], rv[{{ P }}_NU], uv[{{ P }}_NU];
    int i, flags;
    {{ sil }}_pack(&prm, pv);
    for (i = 0; i < {{ P }}_NX; ++i) {
        xv[i] = ({{ p }}_real)x[i];
    }
    for (i = 0; i < {{ P }}_NU; ++i) {
        rv[i] = ({{ p }}_real)r[i];
    }
    flags = (int){{ p }}_step_params(st, &prm, xv, rv, uv);
    for (i = 0; i < {{ P }}_NU; ++i) {
        u[i] = (double)uv[i];
    }
    return flags;
}
{% else %}
int {{ sil }}_step_params_d({{ p }}_state *st, const double *pv, const double *x, double r, double *u);
int {{ sil }}_step_params_d({{ p }}_state *st, const double *pv, const double *x, double r, double *u)
{
    {{ p }}_params prm;
    {{ p }}_real xv[{{ P }}_NX], uv;
    int i, flags;
    {{ sil }}_pack(&prm, pv);
    for (i = 0; i < {{ P }}_NX; ++i) {
        xv[i] = ({{ p }}_real)x[i];
    }
    flags = (int){{ p }}_step_params(st, &prm, xv, ({{ p }}_real)r, &uv);
    *u = (double)uv;
    return flags;
}
{% endif %}
{% endif %}
