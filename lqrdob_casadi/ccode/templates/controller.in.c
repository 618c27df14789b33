{% from "_macros.in" import banner with context %}
{{ banner(fname) }}
#include "{{ p }}.h"
#include "{{ p }}_core.h"

#if defined(__FAST_MATH__) || (defined(__FINITE_MATH_ONLY__) && (__FINITE_MATH_ONLY__ != 0))
#error "{{ p }}.c: -ffast-math / -ffinite-math-only remove the NaN/Inf checks of {{ p }}_step; build without them"
#endif
{% if params %}

const {{ p }}_params {{ p }}_params_default = {
{% for f in parameters %}
{% if f.size == 1 %}
    {{ f.literals[0] }}, /* {{ f.name }} */
{% else %}
    { {{ f.literals | join(", ") }} }, /* {{ f.name }} */
{% endif %}
{% endfor %}
};
{% endif %}

/* 1 if -lim <= v <= lim, else 0: NaN fails every comparison, +-Inf fails for a finite lim. No libm. */
static int {{ p }}_in_range({{ p }}_real v, {{ p }}_real lim)
{
    return ((v <= lim) && (v >= -lim)) ? 1 : 0;
}

/* The controller at rest: reference model and observer at zero, output 0. */
static void {{ p }}_rest({{ p }}_state *s)
{
    int i;
    for (i = 0; i < {{ P }}_NS; ++i) {
        s->s[i] = ({{ p }}_real)0;
    }
    s->u = ({{ p }}_real)0;
    s->d_hat = ({{ p }}_real)0;
    s->u_raw = ({{ p }}_real)0;
}

/* A rejected sample: the output held, or 0 once {{ P }}_FAULT_AFTER samples in a row were rejected. */
static uint32_t {{ p }}_reject({{ p }}_state *s, {{ p }}_real *u, uint32_t flag)
{
    uint32_t flags = flag;
    s->n_rejected++;
    if (s->n_in_a_row < {{ P }}_FAULT_AFTER) {
        s->n_in_a_row++;
    }
    if (s->n_in_a_row >= {{ P }}_FAULT_AFTER) {
        flags |= {{ P }}_FLAG_FAULT;
        s->u = ({{ p }}_real)0;
    }
    s->flags = flags;
    *u = s->u;
    return flags;
}

void {{ p }}_init({{ p }}_state *s)
{
    {{ p }}_rest(s);
    s->n_rejected = 0u;
    s->n_in_a_row = 0u;
    s->flags = 0u;
}
{% if params %}

int {{ p }}_params_set({{ p }}_params *dst, const {{ p }}_params *src)
{
    int ok = 1;
    int status;
{% if parameters | selectattr("size", "gt", 1) | list %}
    int i;
{% endif %}
{% for f in parameters if f.name != "u_max" %}
{% if f.size == 1 %}
    ok = (ok != 0) ? {{ p }}_in_range(src->{{ f.name }}, {{ P }}_REAL_MAX) : 0;
{% else %}
    for (i = 0; i < {{ f.size }}; ++i) {
        ok = (ok != 0) ? {{ p }}_in_range(src->{{ f.name }}[i], {{ P }}_REAL_MAX) : 0;
    }
{% endif %}
{% endfor %}
    if (ok == 0) {
        status = {{ P }}_PARAMS_NOT_FINITE;
    } else if (!(src->u_max > ({{ p }}_real)0)) { /* NaN fails this too */
        status = {{ P }}_PARAMS_BAD_U_MAX;
    } else {
        *dst = *src;
        status = {{ P }}_PARAMS_OK;
    }
    return status;
}
{% endif %}

{% if params %}
uint32_t {{ p }}_step_params({{ p }}_state *s, const {{ p }}_params *prm, const {{ p }}_real x[{{ P }}_NX], {{ p }}_real r, {{ p }}_real *u)
{% else %}
uint32_t {{ p }}_step({{ p }}_state *s, const {{ p }}_real x[{{ P }}_NX], {{ p }}_real r, {{ p }}_real *u)
{% endif %}
{
{% set bind_in = {"x": "x", "r": "&r", "s": "s->s", "p": "pv"} %}
{% set bind_out = {"u": "&u_new", "s_next": "s_next", "d_hat": "&d_hat", "u_raw": "&u_raw"} %}
    const {{ p }}_real *arg[{{ P }}_CORE_N_IN];
    {{ p }}_real *res[{{ P }}_CORE_N_OUT];
    {{ p }}_real s_next[{{ P }}_NS];
    {{ p }}_real u_new = ({{ p }}_real)0;
    {{ p }}_real d_hat = ({{ p }}_real)0;
    {{ p }}_real u_raw = ({{ p }}_real)0;
{% if params %}
    {{ p }}_real pv[{{ P }}_NP];
{% endif %}
    uint32_t flags = 0u;
    int i;
    int ok;

    /* Each input on its own (a sum could overflow where every input is plausible). */
    ok = {{ p }}_in_range(r, {{ P }}_INPUT_MAX);
    for (i = 0; i < {{ P }}_NX; ++i) {
        ok = (ok != 0) ? {{ p }}_in_range(x[i], {{ P }}_INPUT_MAX) : 0;
    }
    if ((s->flags & {{ P }}_FLAG_FAULT) != 0u) {
        s->flags = {{ P }}_FLAG_FAULT;
        *u = ({{ p }}_real)0;
        flags = {{ P }}_FLAG_FAULT;
{% if params %}
    } else if (!(prm->u_max > ({{ p }}_real)0)) { /* NaN, 0 or negative: the limit would act wrongly */
        flags = {{ p }}_reject(s, u, {{ P }}_FLAG_REJECTED_PARAMS);
{% endif %}
    } else if (ok == 0) {
        flags = {{ p }}_reject(s, u, {{ P }}_FLAG_REJECTED_INPUT);
    } else {
{% if params %}
        /* The core reads the numbers as one vector, in parameter_layout order. */
{% for f in parameters %}
{% if f.size == 1 %}
        pv[{{ f.offset }}] = prm->{{ f.name }};
{% else %}
        for (i = 0; i < {{ f.size }}; ++i) {
            pv[{{ f.offset ~ " + " if f.offset else "" }}i] = prm->{{ f.name }}[i];
        }
{% endif %}
{% endfor %}
{% endif %}
{% for slot in core.inputs %}
        arg[{{ P }}_CORE_IN_{{ slot.name | upper }}] = {{ bind_in[slot.name] }};
{% endfor %}
{% for slot in core.outputs %}
        res[{{ P }}_CORE_OUT_{{ slot.name | upper }}] = {{ bind_out[slot.name] }};
{% endfor %}
        {{ core.name }}(arg, res);

        /* Each result on its own: a sum of finite results can overflow, and then a test on the sum
           would reject the same held state forever. */
        ok = {{ p }}_in_range(u_new, {{ P }}_REAL_MAX);
        ok = (ok != 0) ? {{ p }}_in_range(d_hat, {{ P }}_REAL_MAX) : 0;
        ok = (ok != 0) ? {{ p }}_in_range(u_raw, {{ P }}_REAL_MAX) : 0;
        for (i = 0; i < {{ P }}_NS; ++i) {
            ok = (ok != 0) ? {{ p }}_in_range(s_next[i], {{ P }}_REAL_MAX) : 0;
        }
        if (ok == 0) {
            /* The state that overflowed means nothing any more: restart from rest, from which a
               plausible sample cannot overflow, so the next one is accepted. */
            {{ p }}_rest(s);
            flags = {{ p }}_reject(s, u, {{ P }}_FLAG_REJECTED_RESULT);
        } else {
            if (u_new != u_raw) {
                flags = {{ P }}_FLAG_SATURATED;
            }
            for (i = 0; i < {{ P }}_NS; ++i) {
                s->s[i] = s_next[i];
            }
            s->u = u_new;
            s->d_hat = d_hat;
            s->u_raw = u_raw;
            s->n_in_a_row = 0u;
            s->flags = flags;
            *u = u_new;
        }
    }
    return flags;
}
{% if params %}

uint32_t {{ p }}_step({{ p }}_state *s, const {{ p }}_real x[{{ P }}_NX], {{ p }}_real r, {{ p }}_real *u)
{
    return {{ p }}_step_params(s, &{{ p }}_params_default, x, r, u);
}
{% endif %}

{{ p }}_real {{ p }}_d_hat(const {{ p }}_state *s)
{
    return s->d_hat;
}
