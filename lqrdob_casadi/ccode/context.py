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

from ..errors import CodegenError, ConfigError
from ..modes import Real
from .bound import magnitude_bound
from .core import CoreSource, c_literal
from .options import ARMED_WORD, FAULT_DOWN, FAULT_UP, TARGETS, CodegenOptions
from .plausible import x_bounds
from .target import Target, u_limit

__all__ = ["context", "casadi_int_type", "state_units"]

# The margin kept below the largest real: the bound on every number the step computes from rest
# must stay a thousand times below it, so rounding in the bound itself cannot matter.
OVERFLOW_MARGIN = 1e-3

# Units of the states the axis models name (model.axis.from_transfer_function / from_motor_constants:
# position and speed of the mirror, and the lagged motor voltage); u is the motor voltage there.
_UNITS = {"position": "rad", "speed": "rad/s", "lag": "V"}


def state_units(axis) -> tuple[list[str | None], str | None]:
    """Units of ``x`` and of ``u`` where the axis's state names tell them (None: the model's units).

    A tip-tilt plant names its states ``tip.position`` ...: the unit is the one-axis name's."""
    units = [_UNITS.get(n.rsplit(".", 1)[-1]) for n in axis.state_names]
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


def _unit(kind: str, u_unit, r_unit) -> str:
    """A state entry's unit from its kind (:class:`~.target.StateEntry`), in the axis's units where known."""
    per = {"y": "", "y/s": "/s", "y/s^2": "/s^2"}
    if kind == "u":
        return u_unit or "units of u"
    if kind == "x":
        return "units of x"
    if kind == "1":  # a flag ([loop] sensors = "differenced": whether a sample has been read)
        return "1, a flag"
    if kind in per:
        return f"{r_unit}{per[kind]}" if r_unit else "units of C1 x" + per[kind].replace("/", " per ")
    raise CodegenError(f"unknown unit kind {kind!r} of a state entry")


def _state_layout(target: Target, u_unit, r_unit):
    rows, i = [], 0
    for e in target.state:
        rows.append(
            dict(macro=e.macro, symbol=e.name, index=i, size=e.size, doc=e.doc, unit=_unit(e.unit, u_unit, r_unit))
        )
        i += e.size
    ns = int(target.controller.ns)
    if i != ns:
        raise CodegenError(f"the state layout covers {i} of the step's {ns} states")
    return rows


def _r_unit(axis, x_units, nu: int):
    """The unit of ``r`` (that of ``C1 x``) when each row of ``C1`` picks one state of the same unit."""
    C1 = np.asarray(axis.C1, float)
    if nu == 1:
        return x_units[0] if (C1[0, 0] == 1.0 and np.count_nonzero(C1) == 1) else None
    picked = [int(np.flatnonzero(row)[0]) for row in C1 if np.count_nonzero(row) == 1 and row.max() == 1.0]
    units = {x_units[j] for j in picked}
    return units.pop() if len(picked) == C1.shape[0] and len(units) == 1 else None


def _recovery_bound(step: ca.Function, params, input_max: float, real: str, x_max=None) -> None:
    """Refuse an ``input_max`` from which a step at rest could overflow: that is what makes recovery provable.

    :func:`.bound.magnitude_bound` follows the generated step's own instructions with magnitudes,
    from rest (``s = 0``) with every ``x_i`` and ``r`` within ``input_max`` (and the default
    parameters, with ``--params``): every number the code computes stays below that bound. A
    parameter that is not finite is ``u_max`` of a design without a limit (``REAL_MAX`` in C, the
    largest a parameter set may carry there, ``<PREFIX>_U_MAX_HARD``): it is only compared with and
    selected against ``u_raw``, and never selected for a finite ``u_raw``, so it counts as 0.
    """
    xb = np.full(1, input_max) if x_max is None else np.asarray(x_max, float)
    if math.isinf(input_max) or not np.all(np.isfinite(xb)):
        return
    p = 0.0 if params is None else np.where(np.isfinite(params), np.abs(params), 0.0)
    bounds = {"x": xb if xb.size > 1 else float(xb[0]), "r": input_max, "s": 0.0, "p": p}
    bound = magnitude_bound(step, [bounds[step.name_in(i)] for i in range(step.n_in())])
    real_max = float(np.finfo(np.float32 if real == Real.FLOAT else np.float64).max)
    if not bound < OVERFLOW_MARGIN * real_max:
        raise CodegenError(
            f"input_max = {input_max:g} is too large for real = {real}: a step from rest could overflow "
            f"(bound {bound:.3g} against {real_max:.3g}); give a smaller plausibility bound"
        )


def _rearm(ctrl, lit) -> dict | None:
    """The numbers of a bumpless re-arm (:meth:`Controller.bumpless_start`), as literals; None without one."""
    start = ctrl.bumpless_start()
    if start is None:
        return None
    g, L = start
    if np.ndim(g) == 2:  # nu inputs: a row of literals per input
        return {"g": [[lit(float(v)) for v in row] for row in g], "L": [[lit(float(v)) for v in row] for row in L]}
    return {"g": [lit(float(v)) for v in g], "L": [lit(float(v)) for v in L]}


def _rearm_map(target: Target, lit) -> dict | None:
    """The spectrum step's bumpless start (:func:`.spectrum.rearm_map`; a line-tracking step's,
    :func:`.spectrum.tracking_rearm_map`) as sparse rows of literals."""
    from ..controllers.tracking import TrackingDobLqr
    from .spectrum import REARM_DOC, TRACKING_REARM_DOC, rearm_map, tracking_rearm_map

    doc: tuple[str, ...] = REARM_DOC
    if isinstance(target.controller, TrackingDobLqr):
        m, doc = tracking_rearm_map(target.controller), REARM_DOC + TRACKING_REARM_DOC
    elif target.spectrum:
        m = rearm_map(target.controller)
    else:
        return None

    def terms(row, var):
        return [(var, j, lit(float(v))) for j, v in enumerate(row) if v != 0.0]

    rows = [terms(m["R"][i], "x") + terms(m["Q"][i], "ua") for i in range(m["R"].shape[0])]
    delayed = ""
    if target.controller.delay:
        delayed = " (u_prev = u_applied, and Dplus Ad eta = d: the predicted estimate reads d)"
    return {
        "s": rows,
        "g": [[lit(float(v)) for v in row] for row in m["g"]],
        "doc": [ln.format(delayed) for ln in doc],
    }


def _blocks(layout, values, lit):
    """``parameter_layout``-shaped rows (name, rows, cols, size, offset, doc[, literals])."""
    out, k = [], 0
    for name, rows, cols, doc in layout:
        n = rows * cols
        row = dict(name=name, rows=rows, cols=cols, size=n, offset=k, doc=doc)
        if values is not None:
            row["literals"] = [lit(float(v)) for v in values[k : k + n]]
        out.append(row)
        k += n
    return out


def context(target: Target, options: CodegenOptions, core: CoreSource, step: ca.Function) -> dict:
    """Everything the templates print, for this controller and these options (without the hash)."""
    ctrl, axis = target.controller, target.axis
    p, real = options.prefix, options.real
    P = p.upper()
    nx = int(ctrl.ny)  # the plant's first ny states are the step's input ([loop] sensors = "position": 1)
    u_max = u_limit(target)
    values = target.parameters()
    if options.params and values is None:
        target.step(parametric=True)  # raises: only a layout can be retuned
    x_units, u_unit = state_units(axis)
    nu = target.nu
    if nu > 2 and options.params:
        raise CodegenError(f"--params with {nu} inputs: the bumpless re-arm is written for at most 2 inputs")
    r_unit = _r_unit(axis, x_units, nu)
    x_max = x_bounds(target, options)
    _recovery_bound(step, values, float(options.input_max), real, x_max)

    def lit(v: float) -> str:
        return c_literal(v, real) if math.isfinite(v) else f"{P}_REAL_MAX"

    params = _blocks(target.layout, values, lit) if values is not None else []
    safe = float(options.safe_output)
    if not abs(safe) <= u_max:
        raise ConfigError(
            f"safe_output (--safe-output) must lie within [-u_max, u_max] = [{-u_max:g}, {u_max:g}]; got {safe:g}"
        )
    fault_after = options.fault_samples(ctrl.Ts)
    bounded = u_max < math.inf or options.params
    sat = (
        "u       = min(max(u_raw, -u_max), u_max)       (by comparison; no libm)"
        if bounded
        else "u       = u_raw                                (no actuator limit)"
    )
    ins, outs = core.inputs, core.outputs
    # The signatures' r, u and u_applied: scalars for one input (the one-axis API), arrays for nu.
    arr = f"{P}_NU"
    r_arg = f"{p}_real r" if nu == 1 else f"const {p}_real r[{arr}]"
    u_arg = f"{p}_real *u" if nu == 1 else f"{p}_real u[{arr}]"
    ua_arg = f"{p}_real u_applied" if nu == 1 else f"const {p}_real u_applied[{arr}]"
    return {
        "format": 3,
        "name": target.name,
        "family": target.family,
        "source": target.source,
        "knob": None if target.knob is None else f"{target.knob_name} = {target.knob:.6g}",
        "law": [sat if ln == "{sat}" else ln for ln in target.law],
        "constants": _blocks(target.constants, None, lit),
        "notes": list(target.notes),
        "p": p,
        "P": P,
        "real": real,
        "target": options.target,
        "target_flags": TARGETS[options.target].flags,
        "target_fpu": TARGETS[options.target].fpu,
        "real_max": "FLT_MAX" if real == Real.FLOAT else "DBL_MAX",
        "params": bool(options.params),
        "delay": int(ctrl.delay),
        # A fractional [loop] delay: when into the sample the firmware writes u (none for a whole one).
        "output_at": c_literal(float(f"{ctrl.latency * ctrl.Ts:.12g}"), real) if ctrl.fraction else None,
        "output_at_text": _output_at_text(ctrl),
        "latency": f"{ctrl.latency:g}",
        "nx": nx,
        "nu": nu,
        "r_arg": r_arg,
        "u_arg": u_arg,
        "ua_arg": ua_arg,
        "ns": int(ctrl.ns),
        "np": 0 if values is None else int(values.size),
        "Ts": c_literal(ctrl.Ts, real),
        "Ts_hex": float(ctrl.Ts).hex(),
        "rate_hz": f"{1 / ctrl.Ts:g}",
        "u_max": c_literal(u_max, real) if math.isfinite(u_max) else None,
        "input_max": c_literal(options.input_max, real) if math.isfinite(options.input_max) else None,
        "fault_after": fault_after,
        "fault_after_ms": f"{fault_after * ctrl.Ts * 1e3:g}",
        "fault_up": FAULT_UP,
        "fault_down": FAULT_DOWN,
        "fault_limit": fault_after * FAULT_UP,
        "fault_ratio": f"{(FAULT_UP + FAULT_DOWN) / FAULT_DOWN:g}",
        "armed_word": f"0x{ARMED_WORD:08X}",
        "safe_output": c_literal(safe, real),
        "safe_output_hex": safe.hex(),
        "safe_abs": c_literal(abs(safe), real),
        "u_lim": "prm->u_max" if options.params else (f"{P}_U_MAX" if math.isfinite(u_max) else f"{P}_REAL_MAX"),
        "rearm": None if target.spectrum else _rearm(ctrl, lit),
        "rearm_map": _rearm_map(target, lit),
        "parameters": params,
        "parameters_hex": [] if values is None else [float(v).hex() for v in values],
        "x": [
            dict(index=i, name=n, macro=_ident(n), unit=x_units[i], x_max=lit(x_max[i]), x_max_hex=x_max[i].hex())
            for i, n in enumerate(axis.state_names[:nx])
        ],
        # Only with [loop] sensors = "position" / "differenced", so the hash of every other design is unchanged.
        **({"measured": True} if nx < int(ctrl.nx) and getattr(ctrl, "sensors", "") != "differenced" else {}),
        **({"differenced": True} if getattr(ctrl, "sensors", "") == "differenced" else {}),
        "u_unit": u_unit,
        "r_unit": r_unit,
        "state": _state_layout(target, u_unit, r_unit),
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


def _output_at_text(ctrl) -> str:
    """When the design assumes the driver takes ``u``, in words, for the header (a fractional latency)."""
    if ctrl.delay:
        return f"{ctrl.fraction:g} of a sample after the next sample's read (held a sample in s[U_PREV])"
    return f"{ctrl.fraction:g} of a sample after this sample's read, in the same interrupt"
