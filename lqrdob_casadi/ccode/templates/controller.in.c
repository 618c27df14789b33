{% from "_macros.in" import banner with context %}
{% set ix = [] %}{% for j in range(nu) %}{% set _ = ix.append("[" ~ j ~ "]" if nu > 1 else "") %}{% endfor %}
{{ banner(fname) }}
#include "{{ p }}.h"

#if defined(__FAST_MATH__) || (defined(__FINITE_MATH_ONLY__) && (__FINITE_MATH_ONLY__ != 0))
#error "{{ p }}.c: -ffast-math / -ffinite-math-only remove the NaN/Inf checks of {{ p }}_step; build without them"
#endif
{% if target != "host" or real == "double" %}
/* Built for 32-bit Arm, {{ real }} must be in the FPU's hardware (ACLE __ARM_FP: bit 2 single, bit 3 double
   precision), or every operation is a soft-float library call ({{ "__aeabi_f*" if real == "float" else "__aeabi_d*" }}): several times the code,
   the stack and the cycles the step was measured with. {{ "Generated for " ~ target if target != "host" else "Checked for a double build whatever --target said" }};
   other hosts: no check. */
#if defined(__arm__) || defined(__thumb__)
#if !defined(__ARM_FP) || ((__ARM_FP & {{ "0x4" if real == "float" else "0x8" }}) == 0)
{% if target != "host" %}
#error "{{ p }}.c: generated for {{ target }} with real = {{ real }}, which needs the {{ target_fpu }} FPU: build with {{ target_flags }}"
{% else %}
#error "{{ p }}.c: real = double on an Arm core without a double-precision FPU (__ARM_FP bit 3) would be soft-float __aeabi_d* calls: generate with --real float (--target cortex-m4f) for a single-precision FPU, or build for a double-precision one (--target cortex-m7: -mfpu=fpv5-d16 -mfloat-abi=hard)"
{% endif %}
#endif
#endif
{% endif %}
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
    /* Written out: gcc -O2 turns a loop of this many stores into a call of memset, a library
       dependency the step must not have and a loop a static timing bound cannot price. */
{% for i in range(ns) %}
    s->s[{{ i }}] = ({{ p }}_real)0;
{% endfor %}
{% if nu > 1 %}
{% for k in range(nu) %}
    s->u[{{ k }}] = ({{ p }}_real)0;
    s->d_hat[{{ k }}] = ({{ p }}_real)0;
    s->u_raw[{{ k }}] = ({{ p }}_real)0;
{% endfor %}
{% else %}
    s->u = ({{ p }}_real)0;
    s->d_hat = ({{ p }}_real)0;
    s->u_raw = ({{ p }}_real)0;
{% endif %}
}

/* v limited to [-lim, lim] by comparison; a NaN lim (refused before it gets here) would leave v. */
static {{ p }}_real {{ p }}_clamp({{ p }}_real v, {{ p }}_real lim)
{
    {{ p }}_real out = v;
    if (v > lim) {
        out = lim;
    } else if (v < -lim) {
        out = -lim;
    } else {
        /* within the limit: unchanged */
    }
    return out;
}

/* A rejected sample: the held output (limited to the u_max in force now), or the safe output once
   the leaky bucket is full. Each rejection adds {{ P }}_FAULT_UP; the bucket never exceeds
   {{ P }}_FAULT_LIMIT, a multiple of it, so the sum cannot wrap. */
static uint32_t {{ p }}_reject({{ p }}_state *s, {{ u_arg }}, uint32_t flag, {{ p }}_real u_lim)
{
    uint32_t flags = flag;
    s->n_rejected++;
    if (s->fault_level < {{ P }}_FAULT_LIMIT) {
        s->fault_level += {{ P }}_FAULT_UP;
    }
    if (s->fault_level >= {{ P }}_FAULT_LIMIT) {
        flags |= {{ P }}_FLAG_FAULT;
        s->armed = 0u; /* latched: only {{ p }}_init or {{ p }}_rearm write {{ P }}_ARMED back */
{% for j in ix %}
        s->u{{ j }} = {{ P }}_SAFE_OUTPUT;
{% endfor %}
    } else {
{% for j in ix %}
        s->u{{ j }} = {{ p }}_clamp(s->u{{ j }}, u_lim);
{% endfor %}
    }
    s->flags = flags;
{% if nu > 1 %}
{% for j in ix %}
    u{{ j }} = s->u{{ j }};
{% endfor %}
{% else %}
    *u = s->u;
{% endif %}
    return flags;
}

void {{ p }}_init({{ p }}_state *s)
{
    {{ p }}_rest(s);
    s->n_rejected = 0u;
    s->fault_level = 0u;
    s->flags = 0u;
    s->armed = {{ P }}_ARMED;
}

int {{ p }}_faulted(const {{ p }}_state *s)
{
    return (s->armed == {{ P }}_ARMED) ? 0 : 1;
}
{% if params %}

/* 0 if every number is finite and u_max is a usable limit within the design's hard limit, else the
   {{ P }}_PARAMS_* error. Every comparison is false for NaN, so a NaN is refused wherever it is. */
static int {{ p }}_params_check(const {{ p }}_params *src)
{
    int ok = 1;
    int status;
{% for f in parameters if f.name != "u_max" %}
{% if f.size == 1 %}
    ok = (ok != 0) ? {{ p }}_in_range(src->{{ f.name }}, {{ P }}_REAL_MAX) : 0;
{% else %}
{% for i in range(f.size) %}
    ok = (ok != 0) ? {{ p }}_in_range(src->{{ f.name }}[{{ i }}], {{ P }}_REAL_MAX) : 0;
{% endfor %}
{% endif %}
{% endfor %}
    if (ok == 0) {
        status = {{ P }}_PARAMS_NOT_FINITE;
    } else if (!((src->u_max > ({{ p }}_real)0) && (src->u_max >= {{ safe_abs }}))) { /* NaN fails this too */
        status = {{ P }}_PARAMS_BAD_U_MAX;
    } else if (!(src->u_max <= {{ P }}_U_MAX_HARD)) { /* +Inf too: a limit the driver cannot take is no limit */
        status = {{ P }}_PARAMS_U_MAX_ABOVE_HARD;
    } else {
        status = {{ P }}_PARAMS_OK;
    }
    return status;
}
{% endif %}
{% if rearm_map %}
{% include "_rearm_map.in" %}
{% elif rearm and nu > 1 %}
{% include "_rearm_nu.in" %}
{% elif rearm %}

{% if params %}
int {{ p }}_rearm_params({{ p }}_state *s, const {{ p }}_params *prm, const {{ p }}_real x[{{ P }}_NX], {{ p }}_real u_applied)
{% else %}
int {{ p }}_rearm({{ p }}_state *s, const {{ p }}_real x[{{ P }}_NX], {{ p }}_real u_applied)
{% endif %}
{
    {{ p }}_real d;
    {{ p }}_real lx;
    {{ p }}_real ua;
{% if params %}
    {{ p }}_real gg = ({{ p }}_real)0;
    {{ p }}_real gi;
{% endif %}
    int ok;
    int status;

    ok = {{ p }}_in_range(u_applied, {{ P }}_REAL_MAX);
{% for v in x %}
    ok = (ok != 0) ? {{ p }}_in_range(x[{{ v.index }}], {{ P }}_X_MAX_{{ v.macro }}) : 0;
{% endfor %}
{% if params %}
    if ((ok != 0) && ({{ p }}_params_check(prm) != {{ P }}_PARAMS_OK)) {
        ok = 0;
    }
{% endif %}
    status = {{ P }}_REARM_BAD_INPUT;
    if (ok != 0) {
        /* The disturbance that holds the plant where it is under the applied output, in the least-squares
           sense: (Phi - I) x + Gamma (u_applied + d) = 0, so d = -Gamma' (Phi - I) x / (Gamma' Gamma) - u_applied.
           At rest that is the true d; d_hat starts there instead of at L x. */
        d = -u_applied;
        lx = ({{ p }}_real)0;
{% if params %}
        /* Written out, as every loop of the re-arm: no loop for a static timing bound to need a trip
           count for, none for gcc to turn into a library call. */
{% for j in range(nx) %}
        gg += prm->Gamma[{{ j }}] * prm->Gamma[{{ j }}];
{% endfor %}
        if (!(gg > ({{ p }}_real)0)) {
            gg = ({{ p }}_real)1; /* Gamma = 0 (no input): d is not observable; the result test below refuses */
            d = {{ P }}_REAL_MAX * ({{ p }}_real)2;
        }
{% for i in range(nx) %}
        gi = ({{ p }}_real)0;
{% for j in range(nx) %}
        gi += prm->Gamma[{{ j }}] * prm->Phi_minus_I[{{ j + nx * i }}];
{% endfor %}
        d -= (gi / gg) * x[{{ i }}];
        lx += prm->L[{{ i }}] * x[{{ i }}];
{% endfor %}
        ua = {{ p }}_clamp(u_applied, prm->u_max);
{% else %}
{% for i in range(nx) %}
        d -= {{ rearm.g[i] }} * x[{{ i }}];
        lx += {{ rearm.L[i] }} * x[{{ i }}];
{% endfor %}
        ua = {{ p }}_clamp(u_applied, {{ u_lim }});
{% endif %}
        if (({{ p }}_in_range(d, {{ P }}_REAL_MAX) != 0) && ({{ p }}_in_range(d - lx, {{ P }}_REAL_MAX) != 0)) {
            /* The reference model starts at the measured state (xr = e_r + M_r r_prev = x with r_prev = 0), so it
               asks for no jump; the observer at d, so d_hat = sigma + L x = d. */
            /* e_r is s[0 .. NX-1] ({{ P }}_S_E_R = 0) */
{% for i in range(nx) %}
            s->s[{{ i }}] = x[{{ i }}];
{% endfor %}
            s->s[{{ P }}_S_SIGMA] = d - lx;
            s->s[{{ P }}_S_R_PREV] = ({{ p }}_real)0;
{% if delay %}
            s->s[{{ P }}_S_U_PREV] = ua; /* the control applied now, which the next step's prediction uses */
{% endif %}
            s->u = ua;
            s->d_hat = d;
            s->u_raw = ua;
            s->fault_level = 0u;
            s->flags = 0u;
            s->armed = {{ P }}_ARMED;
            status = {{ P }}_REARM_OK;
        }
    }
    return status;
}
{% if params %}

int {{ p }}_rearm({{ p }}_state *s, const {{ p }}_real x[{{ P }}_NX], {{ p }}_real u_applied)
{
    return {{ p }}_rearm_params(s, &{{ p }}_params_default, x, u_applied);
}
{% endif %}
{% else %}

int {{ p }}_rearm({{ p }}_state *s, const {{ p }}_real x[{{ P }}_NX], {{ ua_arg }})
{
    int ok;
    int status = {{ P }}_REARM_BAD_INPUT;
{% if nu > 1 %}
    ok = {{ p }}_in_range(u_applied[0], {{ P }}_REAL_MAX);
{% for k in range(1, nu) %}
    ok = (ok != 0) ? {{ p }}_in_range(u_applied[{{ k }}], {{ P }}_REAL_MAX) : 0;
{% endfor %}
{% else %}
    ok = {{ p }}_in_range(u_applied, {{ P }}_REAL_MAX);
{% endif %}
{% for v in x %}
    ok = (ok != 0) ? {{ p }}_in_range(x[{{ v.index }}], {{ P }}_X_MAX_{{ v.macro }}) : 0;
{% endfor %}
    if (ok != 0) {
        /* The {{ family }} step has no bumpless start here: it restarts at rest, as {{ p }}_init does. */
        {{ p }}_rest(s);
        s->n_rejected = 0u;
        s->fault_level = 0u;
        s->flags = 0u;
        s->armed = {{ P }}_ARMED;
        status = {{ P }}_REARM_OK;
    }
    return status;
}
{% endif %}
{% if params %}

int {{ p }}_params_set({{ p }}_params *dst, const {{ p }}_params *src)
{
    int status = {{ p }}_params_check(src);
    if (status == {{ P }}_PARAMS_OK) {
        *dst = *src;
    }
    return status;
}

void {{ p }}_params_bank_init({{ p }}_params_bank *bank)
{
    bank->set[0] = {{ p }}_params_default;
    bank->set[1] = {{ p }}_params_default;
    bank->active = 0u;
    bank->seq = 0u;
    bank->busy = 0u;
}

int {{ p }}_params_publish({{ p }}_params_bank *bank, const {{ p }}_params *src)
{
    /* Volatile lvalues: the compiler keeps the claim, the seq stores, every store to the idle set and the
       switch in this order (the bank's rule in {{ p }}.h). */
    volatile {{ p }}_params *dst;
    volatile uint32_t *active = &bank->active;
    volatile uint32_t *seq = &bank->seq;
    volatile uint32_t *busy = &bank->busy;
    uint32_t idle;
{% if parameters | selectattr("size", "gt", 1) | list %}
    int i;
{% endif %}
    int status = {{ p }}_params_check(src);
    if ((status == {{ P }}_PARAMS_OK) && (*busy != 0u)) {
        /* This publish preempted another one, which would resume into the set this one writes. */
        status = {{ P }}_PARAMS_BUSY;
    }
    if (status == {{ P }}_PARAMS_OK) {
        /* A publish preempting us from here on sees busy. One that preempted us between the test and this
           store ran to completion first, so the index read below is already its. */
        *busy = 1u;
        *seq = *seq + 1u; /* odd: a step copying from now on copies again */
        if (*active == 0u) {
            idle = 1u;
        } else {
            idle = 0u;
        }
        dst = &bank->set[idle];
{% for f in parameters %}
{% if f.size == 1 %}
        dst->{{ f.name }} = src->{{ f.name }};
{% else %}
        for (i = 0; i < {{ f.size }}; ++i) {
            dst->{{ f.name }}[i] = src->{{ f.name }}[i];
        }
{% endif %}
{% endfor %}
        *active = idle; /* one aligned 32-bit store: the new set is whole before it is in force */
        *seq = *seq + 1u; /* even again: one publish more */
        *busy = 0u;
    }
    return status;
}

/* One copy of the set in force into *dst between two reads of bank->seq; 1 if seq did not change (no
   publish ran amid the copy, so *dst is one whole set), else 0. A publish this preempted writes the idle
   set, not the one copied; one that preempts this changes seq. The stores are written out, one a number:
   no loop, so the static search of codegen/m4cycles.py bounds every path of the steps that call it. */
static int {{ p }}_params_copy(const {{ p }}_params_bank *bank, {{ p }}_params *dst)
{
    const volatile {{ p }}_params *src;
    const volatile uint32_t *active = &bank->active;
    const volatile uint32_t *seq = &bank->seq;
    uint32_t before;
    uint32_t k;
    int whole = 0;
    before = *seq;
    k = *active;
    src = &bank->set[(k == 0u) ? 0 : 1];
{% for f in parameters %}
{% if f.size == 1 %}
    dst->{{ f.name }} = src->{{ f.name }};
{% else %}
{% for j in range(f.size) %}
    dst->{{ f.name }}[{{ j }}] = src->{{ f.name }}[{{ j }}];
{% endfor %}
{% endif %}
{% endfor %}
    if (*seq == before) {
        whole = 1;
    }
    return whole;
}

/* The set in force copied into *dst, up to {{ P }}_BANK_TRIES copies (1 to {{ MAX_BANK_TRIES }}, written out by the
   preprocessor rather than looped, for the same static bound); 1 once a copy is whole, else 0. */
static int {{ p }}_params_snapshot(const {{ p }}_params_bank *bank, {{ p }}_params *dst)
{
    int whole = {{ p }}_params_copy(bank, dst);
{% for t in range(1, MAX_BANK_TRIES) %}
#if {{ P }}_BANK_TRIES > {{ t }}
    if (whole == 0) {
        whole = {{ p }}_params_copy(bank, dst);
    }
#endif
{% endfor %}
    return whole;
}
{% if rearm or rearm_map %}

int {{ p }}_rearm_bank({{ p }}_state *s, const {{ p }}_params_bank *bank, const {{ p }}_real x[{{ P }}_NX], {{ ua_arg }})
{
    {{ p }}_params prm;
    int status = {{ P }}_REARM_BUSY;
    if ({{ p }}_params_snapshot(bank, &prm) != 0) {
        status = {{ p }}_rearm_params(s, &prm, x, u_applied);
    }
    return status;
}
{% endif %}
{% endif %}

{% if params %}
uint32_t {{ p }}_step_params({{ p }}_state *s, const {{ p }}_params *prm, const {{ p }}_real x[{{ P }}_NX], {{ r_arg }}, {{ u_arg }})
{% else %}
uint32_t {{ p }}_step({{ p }}_state *s, const {{ p }}_real x[{{ P }}_NX], {{ r_arg }}, {{ u_arg }})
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

    if (s->armed != {{ P }}_ARMED) { /* latched, or a state never initialised: the safe output */
        s->flags = {{ P }}_FLAG_FAULT;
{% for j in ix %}
        s->u{{ j }} = {{ P }}_SAFE_OUTPUT;
        {{ "*u" if nu == 1 else "u" ~ j }} = {{ P }}_SAFE_OUTPUT;
{% endfor %}
        flags = {{ P }}_FLAG_FAULT;
{% if params %}
    } else if (!((prm->u_max > ({{ p }}_real)0) && (prm->u_max >= {{ safe_abs }}) && (prm->u_max <= {{ P }}_U_MAX_HARD))) {
        /* NaN, 0, negative, +Inf or above the hard limit: the limit would act wrongly */
        flags = {{ p }}_reject(s, u, {{ P }}_FLAG_REJECTED_PARAMS, {{ P }}_REAL_MAX);
{% endif %}
    } else {
        /* Each input on its own (a sum could overflow where every input is plausible). */
{% for j in ix %}
        ok = {{ "(ok != 0) ? " if not loop.first }}{{ p }}_in_range(r{{ j }}, {{ P }}_INPUT_MAX){{ " : 0" if not loop.first }};
{% endfor %}
{% for v in x %}
        ok = (ok != 0) ? {{ p }}_in_range(x[{{ v.index }}], {{ P }}_X_MAX_{{ v.macro }}) : 0;
{% endfor %}
        if (ok == 0) {
            flags = {{ p }}_reject(s, u, {{ P }}_FLAG_REJECTED_INPUT, {{ u_lim }});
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
            {{ core.name }}({% for i in core.inputs %}{{ "x[0]" if i.name == "x" and i.size == 1 else bind_in[i.name] }}, {% endfor %}&res);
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
{% for j in ix %}
                s->u{{ j }} = {{ P }}_SAFE_OUTPUT;
{% endfor %}
                flags = {{ p }}_reject(s, u, {{ P }}_FLAG_REJECTED_RESULT, {{ u_lim }});
            } else {
{% if u_max is not none or params %}
                if ({% for j in ix %}{{ " || " if not loop.first }}{{ "(" if nu > 1 }}res.u{{ j }} != res.u_raw{{ j }}{{ ")" if nu > 1 }}{% endfor %}) {
                    flags = {{ P }}_FLAG_SATURATED;
                }
{% endif %}
{% for j in range(ns) %}
                s->s[{{ j }}] = res.s_next[{{ j }}];
{% endfor %}
{% for j in ix %}
                s->u{{ j }} = res.u{{ j }};
                s->d_hat{{ j }} = res.d_hat{{ j }};
                s->u_raw{{ j }} = res.u_raw{{ j }};
{% endfor %}
                s->fault_level = (s->fault_level > {{ P }}_FAULT_DOWN) ? (s->fault_level - {{ P }}_FAULT_DOWN) : 0u;
                s->flags = flags;
{% for j in ix %}
                {{ "*u" if nu == 1 else "u" ~ j }} = res.u{{ j }};
{% endfor %}
            }
        }
    }
    return flags;
}
{% if params %}

uint32_t {{ p }}_step({{ p }}_state *s, const {{ p }}_real x[{{ P }}_NX], {{ r_arg }}, {{ u_arg }})
{
    return {{ p }}_step_params(s, &{{ p }}_params_default, x, r, u);
}

uint32_t {{ p }}_step_bank({{ p }}_state *s, const {{ p }}_params_bank *bank, const {{ p }}_real x[{{ P }}_NX], {{ r_arg }}, {{ u_arg }})
{
    /* The whole sample runs on a private copy of one set, whatever a publisher does meanwhile. */
    {{ p }}_params prm;
    uint32_t flags;
    if ({{ p }}_params_snapshot(bank, &prm) != 0) {
        flags = {{ p }}_step_params(s, &prm, x, r, u);
    } else {
        /* Held: the last output (within the u_max of the set it was computed with), not a rejection. */
        flags = {{ P }}_FLAG_PARAMS_BUSY;
        if (s->armed != {{ P }}_ARMED) {
            flags |= {{ P }}_FLAG_FAULT;
        }
        s->flags = flags;
{% for j in ix %}
        {{ "*u" if nu == 1 else "u" ~ j }} = s->u{{ j }};
{% endfor %}
    }
    return flags;
}
{% endif %}

{% if nu > 1 %}
void {{ p }}_d_hat(const {{ p }}_state *s, {{ p }}_real d_hat[{{ P }}_NU])
{
    int i;
    for (i = 0; i < {{ P }}_NU; ++i) {
        d_hat[i] = s->d_hat[i];
    }
}
{% else %}
{{ p }}_real {{ p }}_d_hat(const {{ p }}_state *s)
{
    return s->d_hat;
}
{% endif %}
