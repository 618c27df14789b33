"""The LQR LMIs as the solver sees them: in coordinates ``x = S z``, the sampled one compiled once per shape.

:func:`~lqrdob_casadi.synthesis.lqr.lqr_lmi` chooses what to solve and :func:`solve_scaled` solves it:
the paper's continuous LMI (21)-(23) built anew (only the paper's continuous design and the
cross-check use it), the sampled LMI at the vertices as a cvxpy DPP problem kept in
:func:`~lqrdob_casadi.lmi.solver.cached_problem`. Both return ``X`` and ``K`` in the user's coordinates.
"""

from __future__ import annotations

import numpy as np

from ..model.sampling import zoh, zoh_cost
from .linalg import psd_sqrt, sym
from .solver import LOCK, cached_problem, solve

__all__ = ["solve_scaled"]


def solve_scaled(axis, Q, R, G, S, *, Ts, robust, K, solver):
    """One LMI solve in coordinates ``x = S z``; returns ``((X, K), alpha)`` in the original ones."""
    Si = np.linalg.inv(S)
    Gz = Si @ G @ Si.T
    if Ts is None:
        return _solve_continuous(axis, Q, R, Gz, S, robust=robust, K=K, solver=solver)
    return _solve_sampled(axis, Q, R, Gz, S, Ts=Ts, robust=robust, K=K, solver=solver), float("nan")


def _solve_continuous(axis, Q, R, Gz, S, *, robust, K, solver):
    """The paper's LMI (21)-(23) in coordinates ``x = S z``: ``((X, K), alpha)``.

    Built anew each time: only the paper's continuous design and the cross-check solve it.
    """
    import cvxpy as cp

    nx = axis.nx
    Si = np.linalg.inv(S)
    Xz = cp.Variable((nx, nx), symmetric=True)
    Y = cp.Variable((1, 1), symmetric=True)
    Az, Bz = Si @ axis.A1 @ S, Si @ axis.B1
    Wz = cp.Variable((1, nx)) if K is None else (np.asarray(K, float).reshape(1, -1) @ S) @ Xz
    Qh, Rh = psd_sqrt(S @ Q @ S), psd_sqrt(R)
    lyap = Az @ Xz + Xz @ Az.T + Bz @ Wz + (Bz @ Wz).T + Gz
    alpha = cp.Variable(nonneg=True)
    if robust:
        Dz, Ez = Si @ axis.D2, axis.E1 @ S
        cons = [cp.bmat([[lyap + alpha * (Dz @ Dz.T), Xz @ Ez.T], [Ez @ Xz, -alpha * np.eye(1)]]) << 0]
    else:
        cons = [lyap << 0]
    cons.append(cp.bmat([[Y, Rh @ Wz], [(Rh @ Wz).T, Xz]]) >> 0)
    problem = cp.Problem(cp.Minimize(cp.trace(Qh @ Xz @ Qh) + cp.trace(Y)), cons)
    solve(problem, what="the LQR LMI (eq. 21-23)", relax=_relax(K), solver=solver)
    Wv = Wz.value if K is None else np.asarray(Wz.value)
    a = float("nan") if alpha.value is None or not robust else float(alpha.value)
    return _unscaled(S, Xz.value, Wv, np.zeros((1, nx))), a


def _relax(K) -> str:
    if K is not None:
        return "the given K does not robustly stabilise the error system; choose another K"
    return "check that (A1, B1) is controllable, or reduce the uncertainty D2, E1"


def _unscaled(S, Xz, Wz, Kshift):
    """``(X, K)`` in the user's coordinates from the scaled solution."""
    Xv = sym(S @ Xz @ S.T)
    return Xv, (Wz @ S.T) @ np.linalg.inv(Xv) + Kshift


def _sampled_problem(nx: int, nu: int, n_vertices: int, given: bool):
    """The sampled LQR LMI for ``nx`` states, ``nu`` inputs and ``n_vertices`` vertices, its data as cvxpy Parameters.

    Synthesis (``given=False``): ``Az, Bz`` per vertex and ``Rh``; with a given gain the loop
    ``Acl = Az + Bz Kv`` per vertex and ``RK = Rh Kv`` (a product of data is one Parameter, as DPP needs).
    """
    import cvxpy as cp

    Xz = cp.Variable((nx, nx), symmetric=True)
    Y = cp.Variable((nu, nu), symmetric=True)
    Gz = cp.Parameter((nx, nx))
    QQ = cp.Parameter((nx, nx))
    par: dict = {"Gz": Gz, "QQ": QQ}
    cons = []
    if given:
        par["Acl"] = [cp.Parameter((nx, nx)) for _ in range(n_vertices)]
        par["RK"] = cp.Parameter((nu, nx))
        Wz = None
        RW = par["RK"] @ Xz
        Ms = [A @ Xz for A in par["Acl"]]
    else:
        par["Az"] = [cp.Parameter((nx, nx)) for _ in range(n_vertices)]
        par["Bz"] = [cp.Parameter((nx, nu)) for _ in range(n_vertices)]
        par["Rh"] = cp.Parameter((nu, nu))
        Wz = cp.Variable((nu, nx))
        RW = par["Rh"] @ Wz
        Ms = [A @ Xz + B @ Wz for A, B in zip(par["Az"], par["Bz"], strict=True)]
    for M in Ms:
        cons.append(cp.bmat([[Xz - Gz, M], [M.T, Xz]]) >> 0)
    cons.append(cp.bmat([[Y, RW], [RW.T, Xz]]) >> 0)
    problem = cp.Problem(cp.Minimize(cp.trace(QQ @ Xz) + cp.trace(Y)), cons)
    return problem, par, Xz, Wz


def _solve_sampled(axis, Q, R, Gz, S, *, Ts, robust, K, solver):
    """The sampled LMI in coordinates ``x = S z`` (``Gz`` already scaled): ``(X, K)`` in the user's.

    Robust: at every vertex of the plant's uncertainty (``axis.vertices()``: ``F = -1, +1`` for one
    axis; for a tip-tilt mirror, every corner of its axes' and its coupling's uncertainty).
    """
    nx, nu = axis.nx, axis.nu
    Si = np.linalg.inv(S)
    Qd, Rd, Nd = zoh_cost(axis.A1, axis.B1, Q, R, Ts)
    # u = Kshift x + v removes the cross term: cost x'(Qd - Nd Rd^-1 Nd')x + v'Rd v.
    Kshift = -np.linalg.solve(Rd, Nd.T)
    Qt = Qd - Nd @ np.linalg.solve(Rd, Nd.T)
    Rh = psd_sqrt(Rd)
    vertices = axis.vertices() if robust else (axis.nominal,)
    loops = []
    for F in vertices:
        Ad, Bd = zoh(axis.A(F), axis.B(F), Ts)
        loops.append((Si @ (Ad + Bd @ Kshift) @ S, Si @ Bd))
    given = K is not None
    problem, par, Xz, Wz = cached_problem(
        ("lqr-sampled", nx, nu, len(vertices), given), lambda: _sampled_problem(nx, nu, len(vertices), given)
    )
    with LOCK:
        par["Gz"].value = (Gz + Gz.T) / 2
        par["QQ"].value = S.T @ Qt @ S  # x = S z: x' Q x = z' S' Q S z (S need not be diagonal)
        if given:
            Kv = (np.asarray(K, float).reshape(nu, -1) - Kshift) @ S
            for p, (Az, Bz) in zip(par["Acl"], loops, strict=True):
                p.value = Az + Bz @ Kv
            par["RK"].value = Rh @ Kv
        else:
            for pa, pb, (Az, Bz) in zip(par["Az"], par["Bz"], loops, strict=True):
                pa.value, pb.value = Az, Bz
            par["Rh"].value = Rh
        solve(problem, what=f"the sampled LQR LMI at Ts = {Ts:g} s", relax=_relax(K), solver=solver)
        Wv = Kv @ Xz.value if given else Wz.value
        return _unscaled(S, Xz.value, Wv, Kshift)
