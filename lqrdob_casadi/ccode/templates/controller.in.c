${banner}
#include "${p}.h"
#include "${p}_core.h"
${math_include}
#if defined(__FAST_MATH__) || (defined(__FINITE_MATH_ONLY__) && __FINITE_MATH_ONLY__)
#error "${p}.c: -ffast-math / -ffinite-math-only remove the NaN/Inf check of ${p}_step; build without them"
#endif

/* The CasADi core and this wrapper must agree on the real type (casadi_real comes from ${p}_core.h). */
typedef char ${p}_core_real_matches[(sizeof(casadi_real) == sizeof(${p}_real)) ? 1 : -1];
${params_def}
/* 1 if v is finite: NaN - NaN and Inf - Inf are NaN, and NaN == 0 is false. No libm. */
static int ${p}_is_finite(${p}_real v)
{
    return (v - v) == (${p}_real)0;
}

static int ${p}_reject(${p}_state *s, ${p}_real *u, int flag)
{
    s->n_rejected++;
    s->flags = flag;
    *u = s->u;
    return flag;
}

void ${p}_init(${p}_state *s)
{
    int i;
    for (i = 0; i < ${P}_NS; ++i) {
        s->s[i] = (${p}_real)0;
    }
    s->u = (${p}_real)0;
    s->d_hat = (${p}_real)0;
    s->u_raw = (${p}_real)0;
    s->n_rejected = 0;
    s->flags = 0;
}

${step_signature}
{
    /* The core's work arrays live on this stack, at the sizes its ${p}_core_work reports. */
    const ${p}_real *arg[${sz_arg}];
    ${p}_real *res[${sz_res}];
${work_decls}    ${p}_real s_next[${P}_NS];
    ${p}_real u_new, d_hat, u_raw, check;
    int i, flags = 0;
${params_pack}
    /* One test on the sum: a NaN or Inf in any input makes it NaN or Inf. A finite sum that
       overflows (inputs beyond 1e308, 3e38 in float) is rejected too: the safe side. */
    check = r;
    for (i = 0; i < ${P}_NX; ++i) {
        check += x[i];
    }
    if (!${p}_is_finite(check)) {
        return ${p}_reject(s, u, ${P}_FLAG_REJECTED_INPUT);
    }

    arg[0] = x;
    arg[1] = &r;
    arg[2] = s->s;
${arg_params}    res[0] = &u_new;
    res[1] = s_next;
    res[2] = &d_hat;
    res[3] = &u_raw;
    if (${p}_core(arg, res, ${iw_arg}, ${w_arg}, 0) != 0) {
        return ${p}_reject(s, u, ${P}_FLAG_REJECTED_RESULT);
    }

    check = u_new + d_hat + u_raw;
    for (i = 0; i < ${P}_NS; ++i) {
        check += s_next[i];
    }
    if (!${p}_is_finite(check)) {
        return ${p}_reject(s, u, ${P}_FLAG_REJECTED_RESULT);
    }
    if (u_new != u_raw) {
        flags |= ${P}_FLAG_SATURATED;
    }

    for (i = 0; i < ${P}_NS; ++i) {
        s->s[i] = s_next[i];
    }
    s->u = u_new;
    s->d_hat = d_hat;
    s->u_raw = u_raw;
    s->flags = flags;
    *u = u_new;
    return flags;
}
${step_default}
${p}_real ${p}_d_hat(const ${p}_state *s)
{
    return s->d_hat;
}
