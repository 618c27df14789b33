${banner}
#ifndef ${P}_H
#define ${P}_H

/*
 * One sample of the LQR-DOB tracking controller, for a loop at ${P}_TS s.
 *
 * The caller owns every byte of state (a ${p}_state); the code has no heap, no mutable globals and no
 * I/O, so it is reentrant: two ${p}_state run independently, and the step may be called from an ISR.
 * Call ${p}_init once, then ${p}_step once per sample.
 *
 * What ${p}_step does, in this order:
 *   1. If x[0..${P}_NX-1] or r is NaN or +-Inf (tested on their sum, so a sum that overflows, with
 *      inputs near the largest ${p}_real, is rejected too), the sample is rejected: *u is the last safe output
 *      (0 before the first accepted sample), the controller state (s, d_hat) is not advanced,
 *      ${P}_FLAG_REJECTED_INPUT is returned. The next finite sample continues from the held state.
 *   2. Otherwise the step computes, with s = (e_r, sigma, r_prev):
 *        xr      = e_r + M_r r_prev                     (reference state; e_r its deviation)
 *        d_hat   = sigma + L x
 *        u_raw   = K1 xr + K2 r + K (x - xr) - d_hat
 *        u       = min(max(u_raw, -u_max), u_max)       (by comparison; no libm)
 *        sigma'  = sigma - L (Phi - I) x - L Gamma (u + d_hat)   (the observer sees the applied u)
 *        e_r'    = e_r + (Phi_r - I) e_r + Phi_r M_r (r_prev - r)
 *        r_prev' = r
 *   3. If any result is not finite (overflow from huge finite inputs), the sample is rejected as in
 *      1 with ${P}_FLAG_REJECTED_RESULT.
 *   4. Otherwise the state advances, *u = u, and the return value is 0, or ${P}_FLAG_SATURATED when
 *      u != u_raw (the actuator limit was applied).
 * s->flags holds the return value of the last call and s->n_rejected counts rejected samples.
 *
 * The finiteness test is (v - v) == 0, which IEEE 754 arithmetic makes false for NaN and Inf.
 * -ffast-math and -ffinite-math-only let the compiler assume there are no NaN/Inf and remove it:
 * they are not supported, and ${p}.c refuses to compile under them.
 */

#ifdef __cplusplus
extern "C" {
#endif

typedef ${real} ${p}_real;

#define ${P}_NX ${nx}                  /* plant states fed to the step: ${state_names} */
#define ${P}_NS ${ns}                  /* controller states: e_r[${P}_NX], sigma, r_prev */
#define ${P}_TS ${ts_literal}           /* s, the sample period the gains were computed for */
${u_max_macro}
#define ${P}_FLAG_SATURATED 1        /* |u_raw| > u_max: *u is the limit +-u_max (apply it) */
#define ${P}_FLAG_REJECTED_INPUT 2   /* NaN/Inf in x or r: output held, state not advanced */
#define ${P}_FLAG_REJECTED_RESULT 4  /* the step overflowed: output held, state not advanced */
#define ${P}_DESIGN_SHA256 "${design_hash}"
#define ${P}_GENERATOR_VERSION "${version}"

/* The controller's state. Owned by the caller; set by ${p}_init, written only by the step. */
typedef struct {
    ${p}_real s[${P}_NS];   /* e_r: reference model minus its equilibrium, sigma: observer, r_prev */
    ${p}_real u;            /* last safe output: the control of the last accepted sample (0 after init) */
    ${p}_real d_hat;        /* disturbance estimate of the last accepted sample */
    ${p}_real u_raw;        /* control before the actuator limit, last accepted sample */
    unsigned long n_rejected; /* samples rejected since init (wraps around) */
    int flags;              /* return value of the last ${p}_step */
} ${p}_state;
${params_decl}
/* Puts the controller at rest: reference model and observer at zero, output 0, no flags. */
void ${p}_init(${p}_state *s);

/* One sample: reads x (the measured plant state) and r (the reference), writes the control to *u and
 * returns 0 or a combination of the ${P}_FLAG_* bits. s and u must be valid; x must hold ${P}_NX values. */
int ${p}_step(${p}_state *s, const ${p}_real x[${P}_NX], ${p}_real r, ${p}_real *u);

/* The disturbance estimate d_hat (input-referred, units of u) of the last accepted sample. */
${p}_real ${p}_d_hat(const ${p}_state *s);

#ifdef __cplusplus
} /* extern "C" */
#endif

#endif /* ${P}_H */
