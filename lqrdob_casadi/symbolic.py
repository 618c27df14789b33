"""The named CasADi Functions: plant (eq. 6), reference model (eq. 7), observer (eq. 25) and the
controller step at ``Ts``.

``controller_step`` is the single definition of what the controller computes in one sample: the
simulator evaluates it and the C generator generates it; every linear loop is built from its
Jacobian (:mod:`lqrdob_casadi.loop.closed`). Three references write the step again, on purpose,
each as a second method that must agree with it:

- ``tests/oracles.py`` (``closed_loop_matrix``), the linear loop without saturation written out by
  hand, that the one loop builder the certificates read is tested against;
- ``benchmarks/numpy_impl.py`` (``NumpyStep``), the per-sample numpy baseline of the benchmarks;
- ``benchmarks/c/hand_step.c``, the hand-written C the generated C is timed against.

The benchmark references are checked against this step to 1e-12 by ``tests/test_benchmarks.py``; a
change to the step that they miss fails there, not silently.
"""

from __future__ import annotations

import math
from typing import Protocol

import casadi as ca
import numpy as np

from .model.axis import Axis, ReferenceModel


class StepNumbers(Protocol):
    """What the DOB-LQR step reads of its controller: the numbers of :func:`parameter_layout` (``K1``,
    ``K2``, ``K``, ``L``, the sampled plant and reference model, ``u_max``) and its shape. The
    controller that has them is :class:`lqrdob_casadi.controllers.doblqr.DobLqr`; the step needs no
    controller module to be written."""

    @property
    def nx(self) -> int: ...

    @property
    def nu(self) -> int: ...

    @property
    def ns(self) -> int: ...

    @property
    def delay(self) -> int: ...

    @property
    def u_max(self) -> float: ...


__all__ = [
    "plant_function",
    "reference_function",
    "observer_function",
    "controller_step",
    "controller_parameters",
    "parameter_layout",
]


def plant_function(axis: Axis) -> ca.Function:
    """``x' = (A1 + D2 F E1) x + B1 (u + d) + Dw w`` as ``plant(x, u, d, w, F) -> xdot``.

    ``u`` and ``d`` have ``axis.nu`` entries (2 for a :class:`~lqrdob_casadi.model.tiptilt.TipTilt`,
    whose block-diagonal ``D2 F E1`` puts the one ``F`` on each axis's own uncertainty).
    """
    nx, nu, nw = axis.nx, axis.nu, axis.nw
    x, u, d = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("d", nu)
    w, F = ca.SX.sym("w", nw), ca.SX.sym("F")
    A1, B1, D2, E1, Dw = (ca.DM(m) for m in (axis.A1, axis.B1, axis.D2, axis.E1, axis.Dw))
    xdot = ca.mtimes(A1, x) + ca.mtimes(D2, F * ca.mtimes(E1, x)) + ca.mtimes(B1, u + d) + ca.mtimes(Dw, w)
    return ca.Function("plant", [x, u, d, w, F], [xdot], ["x", "u", "d", "w", "F"], ["xdot"])


def reference_function(ref: ReferenceModel) -> ca.Function:
    """``xr' = Ar xr + Br r`` as ``reference(xr, r) -> xr_dot``."""
    nx = ref.Ar.shape[0]
    xr, r = ca.SX.sym("xr", nx), ca.SX.sym("r")
    return ca.Function(
        "reference", [xr, r], [ca.mtimes(ca.DM(ref.Ar), xr) + ca.mtimes(ca.DM(ref.Br), r)], ["xr", "r"], ["xr_dot"]
    )


def observer_function(axis: Axis, L: np.ndarray) -> ca.Function:
    """Eq. (25) fed the applied control: ``observer(sigma, x, u) -> (sigma_dot, d_hat)``."""
    nx = axis.nx
    sigma, x, u = ca.SX.sym("sigma"), ca.SX.sym("x", nx), ca.SX.sym("u")
    Lm, A1, B1 = ca.DM(L), ca.DM(axis.A1), ca.DM(axis.B1)
    d_hat = sigma + ca.mtimes(Lm, x)
    sigma_dot = -ca.mtimes(Lm, ca.mtimes(A1, x) + ca.mtimes(B1, u) + ca.mtimes(B1, d_hat))
    return ca.Function("observer", [sigma, x, u], [sigma_dot, d_hat], ["sigma", "x", "u"], ["sigma_dot", "d_hat"])


def parameter_layout(nx: int, nu: int = 1) -> list[tuple[str, tuple[int, int]]]:
    """Names and shapes of the entries of the parameter vector ``p``, in order (column-major each).

    ``nu`` inputs (2 for a tip-tilt mirror): the same numbers, each gain with a row per input.
    """
    return [
        ("K1", (nu, nx)),
        ("K2", (nu, nu)),
        ("K", (nu, nx)),
        ("L", (nu, nx)),
        ("Phi_minus_I", (nx, nx)),
        ("Gamma", (nx, nu)),
        ("Phi_r_minus_I", (nx, nx)),
        ("M_r", (nx, nu)),
        ("Phi_r_M_r", (nx, nu)),
        ("u_max", (1, 1)),
    ]


def controller_parameters(ctrl: StepNumbers) -> np.ndarray:
    """The controller's numbers flattened in :func:`parameter_layout` order."""
    parts = []
    for name, shape in parameter_layout(ctrl.nx, ctrl.nu):
        v = np.asarray(getattr(ctrl, name), dtype=float).reshape(shape)
        parts.append(v.ravel(order="F"))
    return np.concatenate(parts)


def _unpack(p, nx, nu):
    out, k = {}, 0
    for name, (r, c) in parameter_layout(nx, nu):
        out[name] = ca.reshape(p[k : k + r * c], r, c)
        k += r * c
    return out


def controller_step(ctrl: StepNumbers, *, parametric: bool = False, name: str = "lqrdob_step") -> ca.Function:
    """One sample of the controller: ``step(x, r, s[, p]) -> (u, s_next, d_hat, u_raw)``.

    ``s = (e_r, sigma, r_prev)`` has ``nx + 2 nu`` entries, ``nx + 3 nu`` with ``u_prev`` for a
    controller designed for one sample of delay (``ctrl.ns``); ``r``, ``u``, ``d_hat`` and ``u_raw``
    have ``nu`` entries (1, or 2 for both axes of a tip-tilt mirror: one step, both axes).

    Parameters
    ----------
    ctrl : StepNumbers
        :class:`~lqrdob_casadi.controllers.doblqr.DobLqr`, whose numbers the step folds in or takes as ``p``.
    parametric : bool
        If True the gains and matrices come in through a parameter vector ``p``
        (:func:`controller_parameters`) instead of being constants folded into the expressions.
    name : str
        Function name (the C symbol of the generated core).

    Notes
    -----
    The step (see :mod:`lqrdob_casadi.controllers.doblqr`, which also says why the reference model
    is kept as a deviation ``e_r`` from its equilibrium)::

        xr      = e_r + M_r r_prev
        d_hat   = sigma + L x
        u_raw   = K1 xr + K2 r + K (x - xr) - d_hat
        u       = min(max(u_raw, -u_max), u_max)
        sigma'  = sigma - (L (Phi - I) x + L Gamma (u + d_hat))
        e_r'    = e_r + ((Phi_r - I) e_r + Phi_r M_r (r_prev - r))
        r_prev' = r

    With ``ctrl.delay = 1`` the step acts on the predicted next state and feeds the observer the
    control applied now, ``u_prev`` (see :mod:`lqrdob_casadi.controllers.doblqr`).

    Saturation is written with comparisons (``if_else``), so the generated C needs no libm, and the
    observer sees the saturated ``u``. Increments are formed before they are added to the state, so
    single precision keeps them.
    """
    nx, nu = ctrl.nx, ctrl.nu
    x, r, s = ca.SX.sym("x", nx), ca.SX.sym("r", nu), ca.SX.sym("s", ctrl.ns)
    if parametric:
        p = ca.SX.sym("p", int(controller_parameters(ctrl).size))
        m = _unpack(p, nx, nu)
        u_max = m["u_max"]
        saturate = True
    else:
        m = {
            name_: ca.DM(np.asarray(getattr(ctrl, name_), float).reshape(shape))
            for name_, shape in parameter_layout(nx, nu)
        }
        u_max = ctrl.u_max
        saturate = math.isfinite(u_max)
    e_r, sigma, r_prev = s[:nx], s[nx : nx + nu], s[nx + nu : nx + 2 * nu]
    xr = e_r + ca.mtimes(m["M_r"], r_prev)
    d_hat = sigma + ca.mtimes(m["L"], x)
    d_er = ca.mtimes(m["Phi_r_minus_I"], e_r) + ca.mtimes(m["Phi_r_M_r"], r_prev - r)
    # L (Phi - I) and L Gamma are per-sample quantities of order Ts: fold them before they meet x.
    L_PmI, L_Gam = ca.mtimes(m["L"], m["Phi_minus_I"]), ca.mtimes(m["L"], m["Gamma"])
    if ctrl.delay:
        # u acts from the next sample on: act on the predicted state, with the control applied now.
        u_now = s[nx + 2 * nu : nx + 3 * nu]
        x_act = x + ca.mtimes(m["Phi_minus_I"], x) + ca.mtimes(m["Gamma"], u_now + d_hat)
        xr_act = e_r + d_er + ca.mtimes(m["M_r"], r)
    else:
        x_act, xr_act = x, xr
    u_raw = ca.mtimes(m["K1"], xr_act) + ca.mtimes(m["K2"], r) + ca.mtimes(m["K"], x_act - xr_act) - d_hat
    if saturate:  # each input to its own limit
        u = ca.vertcat(*(ca.if_else(v > u_max, u_max, ca.if_else(v < -u_max, -u_max, v)) for v in ca.vertsplit(u_raw)))
    else:
        u = u_raw
    u_applied = u_now if ctrl.delay else u  # what the plant gets over this sample: the observer's input
    d_sigma = ca.mtimes(L_PmI, x) + ca.mtimes(L_Gam, u_applied + d_hat)
    s_next = ca.vertcat(e_r + d_er, sigma - d_sigma, r, *([u] if ctrl.delay else []))
    ins, names = [x, r, s], ["x", "r", "s"]
    if parametric:
        ins.append(p)
        names.append("p")
    return ca.Function(name, ins, [u, s_next, d_hat, u_raw], names, ["u", "s_next", "d_hat", "u_raw"])
