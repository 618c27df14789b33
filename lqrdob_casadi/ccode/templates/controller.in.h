{% from "_macros.in" import banner, unit with context %}
{{ banner(fname) }}
#ifndef {{ P }}_H
#define {{ P }}_H

#include <float.h>  /* {{ real_max }}: the finiteness bound of results; no libm */
#include <stdint.h> /* uint32_t: the counters and flags have one size on host and target */

/*
 * One sample of the {{ family }} {{ "tracking " if family == "DOB-LQR" }}controller, for a loop at {{ P }}_TS s.
 *
 * The caller owns every byte of state (a {{ p }}_state); the code has no heap, no mutable globals and no
 * I/O, so it is reentrant: two {{ p }}_state run independently, and the step may be called from an ISR.
 * Call {{ p }}_init once, then {{ p }}_step once per sample.
{% if u_max is none %}
 *
 * WARNING: OUTPUT UNBOUNDED. The design has no actuator limit ([loop] u_max not set): nothing here
{% if params %}
 * bounds u unless {{ p }}_params.u_max is set ({{ p }}_params_set). Give [loop] u_max, the mirror
{% else %}
 * bounds u and {{ P }}_FLAG_SATURATED is never returned. Regenerate with [loop] u_max, the mirror
{% endif %}
 * driver's range in {{ unit(u_unit, "units of u") }}, before this drives hardware.
{% endif %}
 *
 * What {{ p }}_step does, in this order:
 *   0. While the fault is latched (below), *u = {{ P }}_SAFE_OUTPUT and {{ P }}_FLAG_FAULT is returned; nothing else.
{% if params %}
 *      With {{ p }}_step_params, a u_max that is not > 0 (NaN, 0, negative) or above {{ P }}_U_MAX_HARD rejects the sample as in 1,
 *      with {{ P }}_FLAG_REJECTED_PARAMS; {{ p }}_params_set refuses such parameters up front.
{% endif %}
 *   1. If any x[i] or r is NaN, +-Inf or beyond its plausibility bound ({{ P }}_X_MAX_*, {{ P }}_INPUT_MAX for r), the
 *      sample is rejected: *u is the last safe output (0 before the first accepted sample), limited to the
 *      u_max in force, the controller state s is not advanced, {{ P }}_FLAG_REJECTED_INPUT is returned.
 *   2. Otherwise the step computes, with s = ({% for r in state %}{{ r.symbol }}{{ ", " if not loop.last }}{% endfor %}):
{% for line in law %}
 *        {{ line }}
{% endfor %}
 *   3. Each result (u, d_hat, u_raw, every s') is tested on its own: if one is not finite the step
 *      overflowed, the state is no longer meaningful and is restarted at rest (as by {{ p }}_init, the
 *      counters aside), *u = {{ P }}_SAFE_OUTPUT and {{ P }}_FLAG_REJECTED_RESULT is returned. From rest a sample within
 *      {{ P }}_INPUT_MAX cannot overflow (the generator checked{{ ", for the default parameters" if params }}), so the next
 *      plausible sample is accepted.
 *   4. Otherwise the state advances, *u = u, and the return value is 0, or {{ P }}_FLAG_SATURATED when
 *      u != u_raw (the actuator limit was applied).
 * Faults are counted in a leaky bucket, s->fault_level: each rejected sample adds {{ P }}_FAULT_UP, each
 * accepted one drains {{ P }}_FAULT_DOWN. When it reaches {{ P }}_FAULT_LIMIT ({{ P }}_FAULT_AFTER rejections in a
 * row from empty, {{ fault_after_ms }} ms;) the
 * step latches {{ P }}_FLAG_FAULT and outputs {{ P }}_SAFE_OUTPUT until {{ p }}_rearm ({{ "bumpless" if (rearm or rearm_map) else "a restart at rest" }}) or {{ p }}_init.
 * Intermittent faults latch: over a long run the bucket fills whenever more than
 * {{ P }}_FAULT_DOWN / ({{ P }}_FAULT_UP + {{ P }}_FAULT_DOWN) = 1 in {{ fault_ratio }} samples is rejected.
 * The latch is s->armed, a check word: the step runs only while it holds {{ P }}_ARMED, so a state that was
 * zeroed, never initialised or overwritten by accident outputs the safe value too ({{ p }}_faulted reads it).
 * s->flags holds the return value of the last call (informational: writing it changes nothing),
 * s->n_rejected counts rejected samples (wraps).
 *
 * The tests are comparisons (v <= lim && v >= -lim), false for NaN under IEEE 754. -ffast-math and
 * -ffinite-math-only let the compiler assume there are no NaN/Inf and remove them: they are not
 * supported, and {{ p }}.c refuses to compile under them.
 */

#ifdef __cplusplus
extern "C" {
#endif

typedef {{ real }} {{ p }}_real;

{% if differenced is defined %}
/* [loop] sensors = "differenced": the step reads the position alone, x[0] = C1 x (the measured
 * position, x[{{ P }}_X_*] below), and differences it for the speed, (y - y_prev) / Ts: no model,
 * half a sample of lag in the speed term (y_prev in s[{{ P }}_S_Y_PREV]; the first difference
 * after {{ p }}_init or {{ p }}_rearm is 0, s[{{ P }}_S_PRIMED]). */
#define {{ P }}_NX {{ nx }} /* measured states fed to the step: the position alone, x[{{ P }}_X_*] */
{% elif measured is defined %}
/* [loop] sensors = "position": the step reads the position alone, x[0] = C1 x (the measured
 * position, x[{{ P }}_X_*] below); it estimates the rest of the state itself (a current estimator,
 * its prediction in s[{{ P }}_S_X_P]). */
#define {{ P }}_NX {{ nx }} /* measured states fed to the step: the position alone, x[{{ P }}_X_*] */
{% else %}
#define {{ P }}_NX {{ nx }} /* plant states fed to the step, x[{{ P }}_X_*] */
{% endif %}
{% if nu > 1 %}
#define {{ P }}_NU {{ nu }} /* inputs, one per axis (0 tip, 1 tilt): r[i], u[i], d_hat[i], u_raw[i]; each u[i] is limited on its own */
{% endif %}
{% for v in x %}
#define {{ P }}_X_{{ v.macro }} {{ v.index }} /* {{ v.name }}, {{ unit(v.unit, "units of the model") }} */
{% endfor %}
{% for v in x %}
#define {{ P }}_X_MAX_{{ v.macro }} {{ v.x_max }} /* plausibility bound on |x[{{ P }}_X_{{ v.macro }}]|, {{ unit(v.unit, "units of the model") }} */
{% endfor %}
#define {{ P }}_NS {{ ns }} /* controller states, s[{{ P }}_S_*] */
{% for r in state %}
#define {{ P }}_S_{{ r.macro }} {{ r.index }} /* {{ r.doc }}; {{ r.unit }} */
{% endfor %}
#define {{ P }}_TS {{ Ts }} /* s, the sample period the gains were computed for */
{% if output_at %}
/* [loop] delay = {{ latency }}: the design's loop, margins and golden vectors assume the driver takes u
 * {{ output_at_text }}: write it then (codegen/README.md, the ISR recipe). */
#define {{ P }}_OUTPUT_AT_S {{ output_at }} /* s after the sample's read that u reaches the driver */
{% endif %}
#define {{ P }}_REAL_MAX {{ real_max }} /* largest finite {{ p }}_real: results beyond it are rejected */
{% if u_max is none %}
/* No actuator limit ([loop] u_max not set): the output is UNBOUNDED. */
{% else %}
#define {{ P }}_U_MAX {{ u_max }} /* {{ "default of " ~ p ~ "_params.u_max" if params else "actuator limit" }}: |u| <= {{ P }}_U_MAX, {{ unit(u_unit, "units of u") }} */
{% endif %}
{% if input_max is none %}
#define {{ P }}_INPUT_MAX {{ P }}_REAL_MAX /* no plausibility bound: only NaN and Inf are rejected */
{% else %}
#define {{ P }}_INPUT_MAX {{ input_max }} /* plausibility bound on |r| (and a cap on each X_MAX), units of r */
{% endif %}
#define {{ P }}_FAULT_AFTER {{ fault_after }}u /* rejections in a row, from an empty bucket, that latch the fault ({{ fault_after_ms }} ms) */
#define {{ P }}_FAULT_UP {{ fault_up }}u /* added to s->fault_level by each rejected sample */
#define {{ P }}_FAULT_DOWN {{ fault_down }}u /* drained from s->fault_level by each accepted sample */
#define {{ P }}_FAULT_LIMIT {{ fault_limit }}u /* = FAULT_AFTER * FAULT_UP: the level that latches the fault */
#define {{ P }}_ARMED {{ armed_word }}u /* s->armed while the controller runs; any other value is a latched fault */
#define {{ P }}_SAFE_OUTPUT ({{ safe_output }}) /* *u while the fault is latched and after an overflow, {{ unit(u_unit, "units of u") }} */
#define {{ P }}_FLAG_SATURATED 1u /* |u_raw| > u_max: *u is the limit +-u_max (apply it) */
#define {{ P }}_FLAG_REJECTED_INPUT 2u /* NaN/Inf/implausible x or r: output held, state not advanced */
#define {{ P }}_FLAG_REJECTED_RESULT 4u /* the step overflowed: state restarted at rest, *u = 0 */
#define {{ P }}_FLAG_REJECTED_PARAMS 8u /* {{ p }}_step_params: u_max not > 0 or above the hard limit: output held, state not advanced */
#define {{ P }}_FLAG_FAULT 16u /* latched (bucket full): *u = {{ P }}_SAFE_OUTPUT until {{ p }}_rearm or {{ p }}_init */
#define {{ P }}_REARM_OK 0 /* {{ p }}_rearm: running again */
#define {{ P }}_REARM_BAD_INPUT (-1) /* {{ p }}_rearm: an x[i] beyond {{ P }}_X_MAX_*, u_applied or parameters not finite; still latched */
#define {{ P }}_DESIGN_SHA256 "{{ design_hash }}"
#define {{ P }}_GENERATOR_VERSION "{{ version }}"

/* The controller's state. Owned by the caller; set by {{ p }}_init, written only by the step. */
typedef struct {
    {{ p }}_real s[{{ P }}_NS]; /* s[{{ P }}_S_*]: {% for r in state %}{{ r.symbol }}{{ ", " if not loop.last }}{% endfor %} */
{% set nu_ = "[" ~ P ~ "_NU]" if nu > 1 else "" %}
    {{ p }}_real u{{ nu_ }}; /* last safe output, {{ unit(u_unit, "units of u") }}: the control of the last accepted sample (0 after init) */
    {{ p }}_real d_hat{{ nu_ }}; /* disturbance estimate of the last accepted sample, {{ unit(u_unit, "units of u") }} */
    {{ p }}_real u_raw{{ nu_ }}; /* control before the actuator limit, last accepted sample */
    uint32_t n_rejected; /* samples rejected since init (wraps around) */
    uint32_t fault_level; /* leaky bucket: +{{ P }}_FAULT_UP a rejection, -{{ P }}_FAULT_DOWN an accepted sample */
    uint32_t flags; /* return value of the last {{ p }}_step (informational) */
    uint32_t armed; /* {{ P }}_ARMED while running: the fault latch; read it with {{ p }}_faulted */
} {{ p }}_state;
{% if params %}

#define {{ P }}_NP {{ np }} /* numbers in {{ p }}_params */
#define {{ P }}_PARAMS_OK 0 /* {{ p }}_params_set: accepted */
#define {{ P }}_PARAMS_NOT_FINITE (-1) /* {{ p }}_params_set: a number is NaN or Inf (u_max aside) */
#define {{ P }}_PARAMS_BAD_U_MAX (-2) /* {{ p }}_params_set: u_max is not > 0 or below |{{ P }}_SAFE_OUTPUT| */
#define {{ P }}_PARAMS_U_MAX_ABOVE_HARD (-3) /* {{ p }}_params_set: u_max above {{ P }}_U_MAX_HARD (+Inf included) */
#define {{ P }}_PARAMS_BUSY (-4) /* {{ p }}_params_publish: it preempted another publish; nothing changed, publish again */
#define {{ P }}_FLAG_PARAMS_BUSY 32u /* {{ p }}_step_bank: no whole set could be read (publishes amid the copy): output held, state not advanced */
{% if rearm or rearm_map %}
#define {{ P }}_REARM_BUSY (-2) /* {{ p }}_rearm_bank: no whole set could be read; still latched, try again */
{% endif %}
#ifndef {{ P }}_BANK_TRIES
#define {{ P }}_BANK_TRIES 2 /* {{ p }}_step_bank: copies of the active set it tries before it holds (1 to {{ MAX_BANK_TRIES }}) */
#endif
#if ({{ P }}_BANK_TRIES < 1) || ({{ P }}_BANK_TRIES > {{ MAX_BANK_TRIES }})
#error "{{ P }}_BANK_TRIES must be 1 to {{ MAX_BANK_TRIES }}: the copies are written out, so the step's every path has a static cycle bound"
#endif
{% if u_max is none %}
#define {{ P }}_U_MAX_HARD {{ P }}_REAL_MAX /* no [loop] u_max: the largest u_max a parameter set may carry */
{% else %}
#define {{ P }}_U_MAX_HARD {{ u_max }} /* the design's [loop] u_max: a parameter set may lower the limit, never raise it, {{ unit(u_unit, "units of u") }} */
{% endif %}

/* The controller's numbers (lqrdob_casadi.symbolic.parameter_layout), to retune without recompiling. */
typedef struct {
{% for f in parameters %}
{% if f.size == 1 %}
    {{ p }}_real {{ f.name }}; /* {{ f.doc }} */
{% else %}
    {{ p }}_real {{ f.name }}[{{ f.size }}]; /* ({{ f.rows }}, {{ f.cols }}){{ " column-major" if f.rows > 1 and f.cols > 1 }}: {{ f.doc }} */
{% endif %}
{% endfor %}
} {{ p }}_params;

/* The designed values; {{ p }}_step uses them. */
extern const {{ p }}_params {{ p }}_params_default;

/* Copies *src into *dst if every number is finite (u_max included), u_max > 0, u_max >= |{{ P }}_SAFE_OUTPUT| and
 * u_max <= {{ P }}_U_MAX_HARD; otherwise leaves *dst as it was. Returns {{ P }}_PARAMS_OK or the
 * {{ P }}_PARAMS_* error: _NOT_FINITE (a gain), _BAD_U_MAX (NaN, <= 0, below the safe output), _U_MAX_ABOVE_HARD.
 * NOT safe while a step reads *dst from an interrupt: the step can see half the copy. To retune a running
 * loop use a {{ p }}_params_bank. */
int {{ p }}_params_set({{ p }}_params *dst, const {{ p }}_params *src);

/* {{ p }}_step with the numbers in *prm (set through {{ p }}_params_set; not written during the call). */
uint32_t {{ p }}_step_params({{ p }}_state *s, const {{ p }}_params *prm, const {{ p }}_real x[{{ P }}_NX], {{ r_arg }}, {{ u_arg }});

/*
 * Retuning a running loop: two parameter sets, the index of the one in force, a publish count and a flag.
 *
 *   {{ p }}_params_bank_init(&bank);                    once, before any step or publish: both sets = default
 *   {{ p }}_step_bank(&ctl, &bank, x, r, &u);           copies the set in force between two reads of bank->seq and
 *                                                     steps on the copy; seq changed = a publish ran amid the copy:
 *                                                     copy again, up to {{ P }}_BANK_TRIES times, then hold the output
 *                                                     and return {{ P }}_FLAG_PARAMS_BUSY (state not advanced)
 *   {{ p }}_params_publish(&bank, &candidate);          validates; returns {{ P }}_PARAMS_BUSY if it preempted another
 *                                                     publish (bank->busy set); else seq odd, writes the idle set,
 *                                                     switches with one aligned 32-bit store, seq even
 *
 * Guarantee, on one core: every {{ p }}_step_bank computes with exactly one set a publish completed (or the
 * initial one), or holds and says so; every publish either takes effect whole or returns {{ P }}_PARAMS_BUSY and
 * changes nothing. Any number of publishing contexts and one stepping context, at any interrupt priorities
 * (the step may preempt a publish, a publish the step or another publish), provided that
 *   - a context that preempts another runs to completion before that one resumes (interrupts, nested or not;
 *     not time-sliced threads of equal priority: there, wrap publish in the RTOS's mutex);
 *   - aligned 32-bit loads and stores are single instructions (Cortex-M, x86; not 8/16-bit cores);
 *   - the core sees its own accesses in program order (true on one core; volatile keeps the compiler's order).
 * Multicore (the step on another core): not enough; both sides need the core's barrier (a DMB on Arm) around
 * the seq and index accesses, which C99 cannot express: that is the integrator's code.
 */
typedef struct {
    {{ p }}_params set[2];
    uint32_t active; /* 0 or 1: the set in force; written only by {{ p }}_params_publish */
    uint32_t seq; /* odd while a publish writes, +2 per publish that completes (wraps around) */
    uint32_t busy; /* 1 while a publish runs: a publish that finds it set returns {{ P }}_PARAMS_BUSY */
} {{ p }}_params_bank;

void {{ p }}_params_bank_init({{ p }}_params_bank *bank);
/* Validates *src as {{ p }}_params_set does: {{ P }}_PARAMS_OK, or the {{ P }}_PARAMS_* error (_BUSY included) and
 * nothing changes (the active set stays in force). */
int {{ p }}_params_publish({{ p }}_params_bank *bank, const {{ p }}_params *src);
/* {{ p }}_step_params on a whole copy of the set in force, or *u held and {{ P }}_FLAG_PARAMS_BUSY (with
 * {{ P }}_FLAG_FAULT if latched): see the bank above. */
uint32_t {{ p }}_step_bank({{ p }}_state *s, const {{ p }}_params_bank *bank, const {{ p }}_real x[{{ P }}_NX], {{ r_arg }}, {{ u_arg }});
{% endif %}

/* Puts the controller at rest: every state at zero, output 0, no flags, fault cleared. */
void {{ p }}_init({{ p }}_state *s);

{% if rearm_map %}
/* Clears a latched fault bumplessly, from the measured state x and the output{{ "s" if nu > 1 }} u_applied the driver applies now
 * (limited to the u_max in force{{ ", each on its own" if nu > 1 }}; it becomes the last safe output).
{% for ln in rearm_map.doc %}
 * {{ ln }}
{% endfor %}
 * R, Q and Gamma^+ (Phi - I) are the design's, baked in{{ " (a published set's gains and Dplus act from the first step on)" if params }}.
 * Returns {{ P }}_REARM_OK, or {{ P }}_REARM_BAD_INPUT (an x[i] beyond its {{ P }}_X_MAX_* or not finite, u_applied not
 * finite{{ ", the parameters not valid" if params }}, or a start that is not finite) and leaves *s as it was. */
int {{ p }}_rearm({{ p }}_state *s, const {{ p }}_real x[{{ P }}_NX], {{ ua_arg }});
{% if params %}
int {{ p }}_rearm_params({{ p }}_state *s, const {{ p }}_params *prm, const {{ p }}_real x[{{ P }}_NX], {{ ua_arg }});
int {{ p }}_rearm_bank({{ p }}_state *s, const {{ p }}_params_bank *bank, const {{ p }}_real x[{{ P }}_NX], {{ ua_arg }});
{% endif %}
{% elif rearm and nu > 1 %}
/* Clears a latched fault bumplessly, from the measured state x and the outputs u_applied[{{ P }}_NU] the driver
 * applies now (the last safe output becomes u_applied, each limited to u_max): the reference model starts at x
 * (e_r = x, r_prev = 0: xr = x, it asks for no jump) and the observer at the disturbance that holds the plant
 * at x under u_applied in the least-squares sense, d_hat = -Gamma^+ (Phi - I) x - u_applied with
 * Gamma^+ = (Gamma' Gamma)^-1 Gamma' (the true d at rest; sigma = d_hat - L x){{ "; with a delay u_prev = u_applied" if delay }}.
{% if params %}
 * Gamma' Gamma (2 x 2) is formed from prm->Gamma and inverted here; a singular one (the inputs do not act
 * independently) returns {{ P }}_REARM_BAD_INPUT.
{% else %}
 * Gamma^+ (Phi - I) and L are baked in.
{% endif %}
 * Returns {{ P }}_REARM_OK, or {{ P }}_REARM_BAD_INPUT (an x[i] beyond its {{ P }}_X_MAX_* or not finite, a
 * u_applied[k] not finite{{ ", the parameters not valid" if params }}, or a start that is not finite) and leaves *s as it was. */
int {{ p }}_rearm({{ p }}_state *s, const {{ p }}_real x[{{ P }}_NX], {{ ua_arg }});
{% if params %}
int {{ p }}_rearm_params({{ p }}_state *s, const {{ p }}_params *prm, const {{ p }}_real x[{{ P }}_NX], {{ ua_arg }});
int {{ p }}_rearm_bank({{ p }}_state *s, const {{ p }}_params_bank *bank, const {{ p }}_real x[{{ P }}_NX], {{ ua_arg }});
{% endif %}
{% elif rearm %}
/* Clears a latched fault bumplessly, from the measured state x and the output u_applied the driver applies
 * now: the reference model starts at x (xr = x, it asks for no jump) and the observer at the disturbance
 * that holds the plant at x under u_applied (d_hat = -Gamma'(Phi - I) x / Gamma'Gamma - u_applied, the true d
 * at rest){{ "; with a delay u_prev = u_applied" if delay }}. Returns {{ P }}_REARM_OK, or {{ P }}_REARM_BAD_INPUT
 * (an x[i] beyond its {{ P }}_X_MAX_* or not finite, u_applied not finite) and leaves *s as it was. */
int {{ p }}_rearm({{ p }}_state *s, const {{ p }}_real x[{{ P }}_NX], {{ ua_arg }});
{% if params %}
int {{ p }}_rearm_params({{ p }}_state *s, const {{ p }}_params *prm, const {{ p }}_real x[{{ P }}_NX], {{ ua_arg }});
int {{ p }}_rearm_bank({{ p }}_state *s, const {{ p }}_params_bank *bank, const {{ p }}_real x[{{ P }}_NX], {{ ua_arg }});
{% endif %}
{% else %}
/* Clears a latched fault: the {{ family }} step restarts at rest (as {{ p }}_init; no bumpless start for it).
 * Returns {{ P }}_REARM_OK, or {{ P }}_REARM_BAD_INPUT (x or u_applied not plausible) and leaves *s as it was. */
int {{ p }}_rearm({{ p }}_state *s, const {{ p }}_real x[{{ P }}_NX], {{ ua_arg }});
{% endif %}

/* 1 while the fault is latched (s->armed is not {{ P }}_ARMED), else 0. */
int {{ p }}_faulted(const {{ p }}_state *s);

{% if nu > 1 %}
/* One sample of both axes: reads x (the measured plant state, x[{{ P }}_X_*]) and r[{{ P }}_NU] (each axis's
 * reference, {{ unit(r_unit, "units of C1 x") }}), writes each axis's control ({{ unit(u_unit, "units of u") }}) to u[{{ P }}_NU]
 * and returns 0 or a combination of the {{ P }}_FLAG_* bits: a rejection holds both outputs, and
 * {{ P }}_FLAG_SATURATED says that at least one u[i] was limited. s, x, r and u must be valid. */
uint32_t {{ p }}_step({{ p }}_state *s, const {{ p }}_real x[{{ P }}_NX], {{ r_arg }}, {{ u_arg }});

/* The disturbance estimates d_hat[{{ P }}_NU] (input-referred, {{ unit(u_unit, "units of u") }}) of the last accepted sample. */
void {{ p }}_d_hat(const {{ p }}_state *s, {{ p }}_real d_hat[{{ P }}_NU]);
{% else %}
/* One sample: reads x (the measured plant state, x[{{ P }}_X_*]) and r (the reference, {{ unit(r_unit, "units of C1 x") }}),
 * writes the control ({{ unit(u_unit, "units of u") }}) to *u and returns 0 or a combination of the
 * {{ P }}_FLAG_* bits. s and u must be valid; x must hold {{ P }}_NX values. */
uint32_t {{ p }}_step({{ p }}_state *s, const {{ p }}_real x[{{ P }}_NX], {{ p }}_real r, {{ p }}_real *u);

/* The disturbance estimate d_hat (input-referred, {{ unit(u_unit, "units of u") }}) of the last accepted sample. */
{{ p }}_real {{ p }}_d_hat(const {{ p }}_state *s);
{% endif %}

#ifdef __cplusplus
} /* extern "C" */
#endif

#endif /* {{ P }}_H */
