{% from "_macros.in" import banner with context %}
{{ banner(fname) }}
#include "{{ p }}.h"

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

/* What one evaluation of the core writes: the results of {{ core.signature }},
   held here until the step's checks commit them to the state. */
typedef struct {
{% for o in core.outputs %}
    {{ p }}_real {{ o.name }}{{ "[" ~ o.size ~ "]" if o.size > 1 }};
{% endfor %}
} {{ p }}_result;

/*
 * The body is CasADi's code of {{ core.signature }}
 * (lqrdob_casadi.ccode.core says what was rewritten; nothing else was touched).
{% if params %}
 * The numbers come in through p, in the order of {{ p }}_params ({{ p }}.h).
{% else %}
 * The numbers are folded into its constants:
{% for f in constants %}
 *   {{ f.name }} ({{ f.rows }}x{{ f.cols }}): {{ f.doc }}
{% endfor %}
{% for n in notes %}
 *   {{ n }}
{% endfor %}
{% endif %}
 * Called once, from the step, so the compiler inlines it: the results stay in registers.
 */
static void {{ core.name }}({% for i in core.inputs %}{{ p ~ "_real " ~ i.name if i.size == 1 else "const " ~ p ~ "_real " ~ i.name ~ "[" ~ i.size ~ "]" }}, {% endfor %}{{ p }}_result *out)
{
{{ core.body }}
}

/* 1 if -lim <= v <= lim, else 0: NaN fails every comparison, +-Inf fails for a finite lim. No libm. */
static int {{ p }}_in_range({{ p }}_real v, {{ p }}_real lim)
{
    return ((v <= lim) && (v >= -lim)) ? 1 : 0;
}

/* The controller at rest: every state at zero, output 0. */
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
    {{ p }}_result res;
{% if params %}
    {{ p }}_real pv[{{ P }}_NP];
    int i;
{% endif %}
    {{ p }}_real z;
    uint32_t flags = 0u;
    int ok;

    if ((s->flags & {{ P }}_FLAG_FAULT) != 0u) {
        s->flags = {{ P }}_FLAG_FAULT;
        *u = ({{ p }}_real)0;
        flags = {{ P }}_FLAG_FAULT;
{% if params %}
    } else if (!(prm->u_max > ({{ p }}_real)0)) { /* NaN, 0 or negative: the limit would act wrongly */
        flags = {{ p }}_reject(s, u, {{ P }}_FLAG_REJECTED_PARAMS);
{% endif %}
    } else {
        /* Each input on its own (a sum could overflow where every input is plausible). */
        ok = {{ p }}_in_range(r, {{ P }}_INPUT_MAX);
{% for v in x %}
        ok = (ok != 0) ? {{ p }}_in_range(x[{{ v.index }}], {{ P }}_INPUT_MAX) : 0;
{% endfor %}
        if (ok == 0) {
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
{% set bind_in = {"x": "x", "r": "r", "s": "s->s", "p": "pv"} %}
            {{ core.name }}({% for i in core.inputs %}{{ bind_in[i.name] }}, {% endfor %}&res);
{% set copied = core.copies | map("first") | list %}
{% set results = [] %}
{% for o in core.outputs %}
{% for j in range(o.size) %}
{% set f = o.name ~ ("[" ~ j ~ "]" if o.size > 1 else "") %}
{% if f not in copied %}
{% set _ = results.append("res." ~ f) %}
{% endif %}
{% endfor %}
{% endfor %}
            /* Each result on its own, with a fast path: a finite sum means every result is finite (an
               Inf or NaN among them makes the sum Inf or NaN). Only a sum that is not finite (a result
               is not, or finite results overflowed the sum) has each result tested: a test on the sum
               alone rejected a state whose sum overflowed, and so the same held state, for ever.{% if core.copies %}

               Not tested again, the core writes them as copies of what was tested:{% for f, src in core.copies %} {{ f }} = {{ src }}{{ "," if not loop.last else "." }}{% endfor %}{% endif %} */
{% for e in results %}
            {{ "z = " if loop.first else "    + " }}{{ e }}{{ ";" if loop.last }}
{% endfor %}
            ok = {{ p }}_in_range(z, {{ P }}_REAL_MAX);
            if (ok == 0) {
{% for e in results %}
                ok = {{ "(ok != 0) ? " if not loop.first }}{{ p }}_in_range({{ e }}, {{ P }}_REAL_MAX){{ " : 0" if not loop.first }};
{% endfor %}
            }
            if (ok == 0) {
                /* The state that overflowed means nothing any more: restart from rest, from which a
                   plausible sample cannot overflow, so the next one is accepted. */
                {{ p }}_rest(s);
                flags = {{ p }}_reject(s, u, {{ P }}_FLAG_REJECTED_RESULT);
            } else {
{% if u_max is not none or params %}
                if (res.u != res.u_raw) {
                    flags = {{ P }}_FLAG_SATURATED;
                }
{% endif %}
{% for j in range(ns) %}
                s->s[{{ j }}] = res.s_next[{{ j }}];
{% endfor %}
                s->u = res.u;
                s->d_hat = res.d_hat;
                s->u_raw = res.u_raw;
                s->n_in_a_row = 0u;
                s->flags = flags;
                *u = res.u;
            }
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
