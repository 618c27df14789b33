"""Write ``design.h``: a design's numbers as C initialisers for the hand-written reference code."""

from __future__ import annotations

import numpy as np

from lqrdob_casadi.design import Design


def _init(v) -> str:
    return "{" + ", ".join(f"{x:.17g}" for x in np.asarray(v, dtype=float).ravel()) + "}"


def design_header(d: Design) -> str:
    """C macros for ``hand_step.c`` and ``hand_loop.c`` (row-major matrices)."""
    c, ax = d.controller, d.axis
    if ax.nx != 2:
        raise ValueError(f"the hand-written reference is for two-state axes; this one has {ax.nx}")
    u_max = c.u_max if np.isfinite(c.u_max) else 3e38  # representable in float too
    lines = {
        "D_K1": _init(c.K1), "D_K2": f"((REAL){c.K2[0, 0]:.17g})", "D_K": _init(c.K), "D_L": _init(c.L),
        "D_LPMI": _init(c.L @ c.Phi_minus_I), "D_LG": f"((REAL){(c.L @ c.Gamma)[0, 0]:.17g})",
        "D_PRMI": _init(c.Phi_r_minus_I), "D_GR": _init(c.Gamma_r), "D_UMAX": f"((REAL){u_max:.9g})",
        "D_TS": f"{c.Ts:.17g}", "D_A1": _init(ax.A1), "D_B1": _init(ax.B1), "D_DE": _init(ax.D2 @ ax.E1),
        "D_DW": _init(ax.Dw[:, 0]),
    }
    body = "\n".join(f"#define {k} {v}" for k, v in lines.items())
    return f"/* written by benchmarks/design_header.py for {d.config.name!r} */\n{body}\n"
