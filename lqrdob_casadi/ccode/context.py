"""The one context the C templates are rendered from: every number, name, unit and switch of the step.

Everything a template prints comes from here; everything here is JSON (strings, numbers, lists,
dicts), so :func:`lqrdob_casadi.ccode.generate.design_hash` can hash it whole.
"""

from __future__ import annotations

import functools
import math
import re

import casadi as ca
import numpy as np

from ..errors import CodegenError
from ..symbolic import controller_parameters, parameter_layout
from .core import CoreSource, c_literal
from .options import CodegenOptions

__all__ = ["context", "casadi_int_type", "state_units", "PARAMETER_DOCS"]

# What each entry of symbolic.parameter_layout is (the comments of <prefix>_params and of the core).
PARAMETER_DOCS = {
    "K1": "model-matching gain on the reference state xr (Assumption 2)",
    "K2": "model-matching gain on the reference r",
    "K": "LQR gain on the tracking error x - xr",
    "L": "observer gain, d_hat = sigma + L x (eq. 25)",
    "Phi_minus_I": "Phi - I: the plant's ZOH over Ts less the identity, the per-sample increment",
    "Gamma": "the plant's ZOH input matrix over Ts; L Gamma is the observer's gain per sample",
    "Phi_r_minus_I": "Phi_r - I: the reference model's ZOH over Ts less the identity",
    "M_r": "equilibrium of the sampled reference model per unit r, (I - Phi_r)^-1 Gamma_r = -Ar^-1 Br",
    "Phi_r_M_r": "Phi_r M_r, the reference model's response to a change of r",
    "u_max": "actuator limit, |u| <= u_max (units of u); REAL_MAX for none",
}
# Units of the states the axis models name (model.axis.from_transfer_function / from_motor_constants:
# position and speed of the mirror, and the lagged motor voltage); u is the motor voltage there.
_UNITS = {"position": "rad", "speed": "rad/s", "lag": "V"}


def state_units(axis) -> tuple[list[str | None], str | None]:
    """Units of ``x`` and of ``u`` where the axis's state names tell them (None: the model's units)."""
    units = [_UNITS.get(n) for n in axis.state_names]
    return units, ("V" if all(u is not None for u in units) else None)


@functools.lru_cache(maxsize=1)
def casadi_int_type() -> str:
    """The ``casadi_int`` of the CasADi that will load a SIL library, as its own code generator writes it."""
    x = ca.SX.sym("x")
    gen = ca.CodeGenerator("probe.c", {})
    gen.add(ca.Function("probe", [x], [x]))
    m = re.search(r"^#define casadi_int (.+)$", gen.dump(), re.M)
    if not m:
        raise CodegenError("CasADi's generated code does not define casadi_int; its output format changed")
    return m.group(1).strip()


def _ident(name: str) -> str:
    out = re.sub(r"\W+", "_", name).strip("_").upper()
    return out if out and not out[0].isdigit() else f"X_{out}"


def _state_layout(ctrl, x_units, u_unit, r_unit):
    nx = ctrl.nx
    rows = [
        (
            "E_R",
            0,
            nx,
            "e_r[0..NX-1]: reference model state minus its equilibrium, xr = e_r + M_r r_prev",
            "units of x",
        ),
        ("SIGMA", nx, 1, "observer state, d_hat = sigma + L x", u_unit or "units of u"),
        ("R_PREV", nx + 1, 1, "the reference of the previous sample", r_unit or "units of r"),
    ]
    if ctrl.delay:
        rows.append(
            ("U_PREV", nx + 2, 1, "the control computed last sample, applied over this one", u_unit or "units of u")
        )
    if sum(n for _, _, n, _, _ in rows) != ctrl.ns:
        raise CodegenError(f"the state layout covers {sum(n for *_, n, _, _ in rows)} of the step's {ctrl.ns} states")
    return [dict(macro=m, index=i, size=n, doc=doc, unit=unit) for m, i, n, doc, unit in rows]


def _recovery_bound(values, nx: int, input_max: float, real: str) -> None:
    """Refuse an ``input_max`` from which a step at rest could overflow: that is what makes recovery provable.

    From rest every result is a sum of at most ``nx + 3`` products of at most four parameters with
    one input; ``(1 + sum |p|)^4 (nx + 3) input_max`` bounds them all.
    """
    if math.isinf(input_max):
        return
    finite = np.abs(values[np.isfinite(values)])
    bound = (1.0 + float(finite.sum())) ** 4 * (nx + 3) * input_max
    real_max = float(np.finfo(np.float32 if real == "float" else np.float64).max)
    if not bound < 1e-3 * real_max:
        raise CodegenError(
            f"input_max = {input_max:g} is too large for real = {real}: a step from rest could overflow "
            f"(bound {bound:.3g} against {real_max:.3g}); give a smaller plausibility bound"
        )


def context(design, options: CodegenOptions, core: CoreSource, step: ca.Function) -> dict:
    """Everything the templates print, for this design and these options (without the hash)."""
    ctrl, axis = design.controller, design.axis
    p, real = options.prefix, options.real
    P = p.upper()
    nx = ctrl.nx
    values = controller_parameters(ctrl)
    u_max = float(ctrl.u_max)
    if math.isnan(u_max) or u_max <= 0:
        raise CodegenError(f"u_max must be positive or inf; got {u_max!r}")
    x_units, u_unit = state_units(axis)
    r_unit = x_units[0] if (axis.C1[0, 0] == 1.0 and np.count_nonzero(axis.C1) == 1) else None
    _recovery_bound(values, nx, float(options.input_max), real)

    def lit(v: float) -> str:
        return c_literal(v, real) if math.isfinite(v) else f"{P}_REAL_MAX"

    params, k = [], 0
    for name, (rows, cols) in parameter_layout(nx):
        n = rows * cols
        vals = values[k : k + n]
        params.append(
            dict(
                name=name,
                rows=rows,
                cols=cols,
                size=n,
                offset=k,
                doc=PARAMETER_DOCS[name],
                literals=[lit(float(v)) for v in vals],
            )
        )
        k += n
    L = np.asarray(ctrl.L, float)
    ins, outs = core.inputs, core.outputs
    return {
        "format": 2,
        "name": design.config.name,
        "p": p,
        "P": P,
        "real": real,
        "real_max": "FLT_MAX" if real == "float" else "DBL_MAX",
        "params": bool(options.params),
        "delay": int(ctrl.delay),
        "nx": nx,
        "ns": int(ctrl.ns),
        "np": int(values.size),
        "Ts": c_literal(ctrl.Ts, real),
        "Ts_hex": float(ctrl.Ts).hex(),
        "rate_hz": f"{1 / ctrl.Ts:g}",
        "u_max": c_literal(u_max, real) if math.isfinite(u_max) else None,
        "input_max": c_literal(options.input_max, real) if math.isfinite(options.input_max) else None,
        "fault_after": options.fault_samples(ctrl.Ts),
        "fault_after_ms": f"{options.fault_samples(ctrl.Ts) * ctrl.Ts * 1e3:g}",
        "parameters": params,
        "parameters_hex": [float(v).hex() for v in values],
        "L_Gamma": f"{float((L @ ctrl.Gamma)[0, 0]):.6g}",
        "x": [dict(index=i, name=n, macro=_ident(n), unit=x_units[i]) for i, n in enumerate(axis.state_names)],
        "u_unit": u_unit,
        "r_unit": r_unit,
        "state": _state_layout(ctrl, x_units, u_unit, r_unit),
        "core": dict(
            name=core.name,
            body=core.body,
            signature=str(step).rsplit(" ", 1)[0],
            inputs=[s.__dict__ for s in ins],
            outputs=[s.__dict__ for s in outs],
            sz_iw=core.sz_iw,
            sz_w=core.sz_w,
            copies=[list(c) for c in core.copies],
        ),
    }
