{% from "_macros.in" import banner with context %}
{{ banner(fname) }}
/*
 * The body is CasADi's code of {{ core.signature }}
 * (lqrdob_casadi.ccode.core says what was rewritten; nothing else was touched).
{% if params %}
 * The numbers come in through arg[{{ P }}_CORE_IN_P], in the order of {{ p }}_params ({{ p }}.h).
{% else %}
 * The numbers are folded into its constants:
{% for f in parameters %}
 *   {{ f.name }} ({{ f.rows }}x{{ f.cols }}): {{ f.doc }}
{% endfor %}
 *   L (Phi - I) and L Gamma = {{ L_Gamma }} are formed once, before they meet x (they are of order Ts).
{% endif %}
 */
#include "{{ p }}_core.h"

void {{ core.name }}(const {{ p }}_real *const arg[{{ P }}_CORE_N_IN], {{ p }}_real *const res[{{ P }}_CORE_N_OUT])
{
{{ core.body }}
}
