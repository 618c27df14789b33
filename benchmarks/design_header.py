"""Write ``design.h``: a design's numbers as C initialisers for the hand-written reference code."""

from __future__ import annotations

import numpy as np

from lqrdob_casadi.ccode import CodegenOptions
from lqrdob_casadi.synthesis.pipeline import Design


def _init(v) -> str:
    return "{" + ", ".join(f"{x:.17g}" for x in np.asarray(v, dtype=float).ravel()) + "}"


def _real(v: float) -> str:
    return f"((REAL){float(v):.17g})"


def design_header(d: Design) -> str:
    """C macros for ``hand_step.c`` and ``hand_loop.c`` (row-major matrices).

    ``D_UMAX`` is defined only for a design with an actuator limit, as the generated step
    saturates only then.
    """
    c, ax = d.controller, d.axis
    if ax.nx != 2 or ax.nw != 1:
        raise ValueError(
            f"the hand-written reference is for two-state axes with one w channel; this one has nx={ax.nx}, nw={ax.nw}"
        )
    if c.delay:
        raise ValueError(
            "the hand-written reference step is for designs without computational delay ([loop] delay = 0)"
        )
    lines = {
        "D_K1": _init(c.K1),
        "D_K2": _real(c.K2[0, 0]),
        "D_K": _init(c.K),
        "D_L": _init(c.L),
        "D_LPMI": _init(c.L @ c.Phi_minus_I),
        "D_LG": _real((c.L @ c.Gamma)[0, 0]),
        "D_PRMI": _init(c.Phi_r_minus_I),
        "D_MR": _init(c.M_r),
        "D_PRMR": _init(c.Phi_r_M_r),
        "D_TS": f"{c.Ts:.17g}",
        "D_A1": _init(ax.A1),
        "D_B1": _init(ax.B1),
        "D_D2": _init(ax.D2),
        "D_E1": _init(ax.E1),
        "D_DW": _init(ax.Dw[:, 0]),
    }
    if np.isfinite(c.u_max):
        lines["D_UMAX"] = _real(c.u_max)
    # hand_contract.c's plausibility bound and fail-safe counter: the generated step's defaults.
    opts = CodegenOptions()
    lines["D_INPUT_MAX"] = _real(opts.input_max) if np.isfinite(opts.input_max) else "REAL_MAX"
    # The per-state bounds on |x_i|: what the generated step of this design gets by default.
    from lqrdob_casadi.ccode.plausible import x_bounds
    from lqrdob_casadi.ccode.target import as_target

    for i, xm in enumerate(x_bounds(as_target(d), opts)):
        lines[f"D_X_MAX{i}"] = _real(xm)
    lines["D_FAULT_AFTER"] = f"{opts.fault_samples(c.Ts)}u"
    # The generated step's leaky bucket and latch word (ccode.options).
    from lqrdob_casadi.ccode.options import ARMED_WORD, FAULT_DOWN, FAULT_UP

    lines["D_FAULT_UP"] = f"{FAULT_UP}u"
    lines["D_FAULT_DOWN"] = f"{FAULT_DOWN}u"
    lines["D_FAULT_LIMIT"] = f"{opts.fault_samples(c.Ts) * FAULT_UP}u"
    lines["D_ARMED"] = f"0x{ARMED_WORD:08X}u"
    body = "\n".join(f"#define {k} {v}" for k, v in lines.items())
    return f"/* written by benchmarks/design_header.py for {d.config.name!r} */\n{body}\n"
