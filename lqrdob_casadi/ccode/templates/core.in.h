{% from "_macros.in" import banner with context %}
{{ banner(fname) }}
#ifndef {{ P }}_CORE_H
#define {{ P }}_CORE_H

/* Internal to {{ p }}.c: call {{ p }}_step, not this. */
#include "{{ p }}.h"

#ifdef __cplusplus
extern "C" {
#endif

/* The core's argument and result slots, from the CasADi Function's metadata:
 * {{ core.signature }} */
#define {{ P }}_CORE_N_IN {{ core.inputs | length }}
#define {{ P }}_CORE_N_OUT {{ core.outputs | length }}
{% for s in core.inputs %}
#define {{ P }}_CORE_IN_{{ s.name | upper }} {{ s.index }} /* {{ s.name }}[{{ s.size }}] */
{% endfor %}
{% for s in core.outputs %}
#define {{ P }}_CORE_OUT_{{ s.name | upper }} {{ s.index }} /* {{ s.name }}[{{ s.size }}] */
{% endfor %}

/* One evaluation of the step: reads every arg[i], writes every res[i]; no work arrays, no state. */
void {{ core.name }}(const {{ p }}_real *const arg[{{ P }}_CORE_N_IN], {{ p }}_real *const res[{{ P }}_CORE_N_OUT]);

#ifdef __cplusplus
} /* extern "C" */
#endif

#endif /* {{ P }}_CORE_H */
