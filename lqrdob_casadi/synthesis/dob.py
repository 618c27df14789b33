"""Step 4: the disturbance-observer gain ``L`` by LMI (eq. 33 and 37, as corrected in docs/paper-notes.md).

The observer (25) is ``d_hat = sigma + L x``, ``sigma' = -L (A1 x + B1 u + B1 d_hat)``; its error
``e_d = d - d_hat`` obeys ``e_d' = -L B1 e_d - L dA1 x - L Dw w + d'``, so the scalar ``L B1`` is
the observer's bandwidth (rad/s). The LMIs only ask that the augmented error system (27) have a
storage function ``e' diag(P1, P2, P3) e`` and be L2-Linf stable; they hold for bandwidths from a
few rad/s to far beyond what a sampled loop can run, so they do not choose ``L`` by themselves.

This module makes the choice explicit:

- ``method="bandwidth"`` (default): ``L = wo B1^+`` (the least-norm gain with ``L B1 = wo``, which
  passes the least measurement noise into ``d_hat``); the LMI then certifies it.
- ``method="given"``: a printed or hand-tuned ``L`` is certified as it is.

Leaving ``L~ = P2 L`` free, as the paper does, was tried and rejected: with ``L~ B1 = wo P2``
pinned, ``mu`` is flat in the other directions of ``L`` and the solver returns an arbitrary
position gain, which feeds position noise into ``d_hat`` and changes with solver tolerances
(docs/design.md gives the gain it returned on the paper's axis).

In every case the disturbance inputs' blocks of (33) carry ``-mu I`` instead of ``-I`` and ``mu`` is
minimised. The storage inequality ``V' < mu w1'w1`` and (37), ``z'z < gamma^2 V``, give the L2-Linf
bound ``|z(t)|^2 < gamma^2 mu int |w1|^2`` from ``w1 = (w, d', r)`` to ``z``. (33) is homogeneous in
``(P~, betas, mu)``, so only ``gamma sqrt(mu)`` is meaningful: the paper's condition (``-I`` blocks)
is ``mu <= 1``, i.e. a bound of at most ``gamma``. The bound is reported against ``gamma``, like the
LQR cost, and the stability part of the certificate does not depend on it.

The printed Phi of eq. (31) also carries ``Ce' Ce``; that term belongs to an H-infinity argument,
not to the L2-Linf proof of (34), which uses ``J1 = V - int w1'w1`` alone, and with it the LMI would
demand an H-infinity gain below one from ``r`` to ``z`` (false for any reference model with unit
DC gain and some overshoot). It is left out, as in the typeset (32)-(33).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import DesignInfeasibleError
from ..lmi.linalg import jacobi_max_eig, sym
from ..lmi.solver import LOCK, cached_problem, solve
from ..model.axis import Axis, ReferenceModel
from ..modes import ObserverMethod

__all__ = ["DobDesign", "dob_lmi"]


# Strictness margin of the solved LMIs in the balanced coordinates, relative to each block's own
# variable ((33) is homogeneous in P~): far above the solver's tolerance.
LMI_MARGIN = 1e-6
ROUNDS = 3  # solves of the observer LMIs at most: the first coordinates, then refined from the answer


@dataclass(frozen=True, eq=False)
class DobDesign:
    """An observer gain with its LMI certificate.

    Attributes
    ----------
    L : (1, nx) array
    P1, P2, P3 : arrays
        Blocks of the storage matrix ``P~ = diag(P1, P2, P3)`` (eq. 28).
    mu : float
        Attenuation level of the disturbance channels; ``mu <= 1`` meets the paper's LMI.
    gamma : float
        The L2-Linf level of eq. (37); ``gamma sqrt(mu)`` is the certified bound.
    method : ObserverMethod
    """

    L: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    P3: np.ndarray
    mu: float
    gamma: float
    method: ObserverMethod


def _he(M):
    return M + M.T


def _pow2(x: float) -> float:
    """The power of two nearest ``x > 0``: a scaling by it is exact in floating point."""
    return float(2.0 ** round(np.log2(x))) if np.isfinite(x) and x > 0 else 1.0


@dataclass(frozen=True)
class ObserverScaling:
    """The coordinates of the observer LMIs: ``e_x = Tx z_x``, ``e_d = td z_d``, ``x_r = Tr z_r``, ``t = tau / omega``.

    The LMIs are congruences of themselves under these maps (``P_z = T' P T``; the whole of (33) divided
    by ``omega`` and its input rows multiplied by ``sqrt(omega)``), so ``mu`` and the storage function
    are the same: only the numbers the solver sees change. Every factor is a power of two, so the map
    back is exact.
    """

    Tx: np.ndarray
    td: float
    Tr: np.ndarray
    omega: float

    def refined(self, P1: np.ndarray, P2: np.ndarray, P3: np.ndarray) -> ObserverScaling:
        """The coordinates in which the storage ``P1, P2, P3`` (user units) has a unit diagonal (powers of two)."""

        def unit(P):
            return np.diag([_pow2(1.0 / np.sqrt(p)) if p > 0 else 1.0 for p in np.diag(P)])

        return ObserverScaling(
            unit(P1), _pow2(1.0 / np.sqrt(float(P2[0, 0]))) if P2[0, 0] > 0 else 1.0, unit(P3), self.omega
        )

    def spread(self) -> float:
        """Decades between the largest and the smallest state scale: how badly scaled the user's units are."""
        t = np.concatenate([np.diag(self.Tx), [self.td], np.diag(self.Tr)])
        return float(np.log10(t.max() / t.min()))


def observer_scaling(axis: Axis, ref: ReferenceModel, K: np.ndarray, L: np.ndarray) -> ObserverScaling:
    """Balanced coordinates for the observer LMIs, from the loop's own matrices.

    ``Tx`` and ``Tr`` balance the closed loop ``A1 + B1 K`` and the reference model (row and column
    norms equalised, ``scipy.linalg.matrix_balance``), each then normalised so the output ``C1 T`` has
    unit size; ``td`` makes the coupling ``B1`` of ``e_d`` into ``e_x`` unit size; ``omega`` is the
    geometric mean of the loop's fastest and slowest rates, so time runs in units of the loop's own. A fast
    steering mirror in SI units has ``b = w0^2`` up to 4e7 and a speed a thousand times its position:
    in these coordinates both are of order one.
    """
    import scipy.linalg as sla

    Acl = axis.A1 + axis.B1 @ K
    rates = np.abs(np.concatenate([np.linalg.eigvals(Acl), np.linalg.eigvals(ref.Ar), (L @ axis.B1).ravel()]))
    rates = rates[rates > 0]
    # The geometric mean of the fastest and the slowest mode: both then sit as far from one as the
    # loop's own spread of rates requires, and no block's inequality is swamped by another's.
    omega = _pow2(float(np.sqrt(rates.max() * rates.min()))) if rates.size else 1.0

    def balanced(A):
        _, T = sla.matrix_balance(A, permute=False, separate=True)
        t = np.asarray(T[0], dtype=float)
        size = float(np.abs(axis.C1 @ np.diag(t)).max())
        return np.diag(t / _pow2(size)) if size > 0 else np.diag(t)

    Tx, Tr = balanced(Acl), balanced(ref.Ar)
    coupling = float(np.abs(np.linalg.solve(Tx, axis.B1)).max()) / omega
    return ObserverScaling(Tx, _pow2(1.0 / coupling) if coupling > 0 else 1.0, Tr, omega)


def dob_lmi(
    axis: Axis,
    ref: ReferenceModel,
    K: np.ndarray,
    *,
    gamma: float,
    L: np.ndarray,
    method: ObserverMethod | str = ObserverMethod.GIVEN,
    solver: str | None = None,
) -> DobDesign:
    """Solve the observer LMIs (33) + (37) for a fixed LQR gain ``K``.

    The LMIs are solved in the balanced coordinates of :func:`observer_scaling` and the storage
    matrices mapped back; the numpy certificate (:func:`~lqrdob_casadi.synthesis.certify.certify_dob`)
    checks them in the user's units.

    Parameters
    ----------
    axis, ref : Axis, ReferenceModel
    K : (1, nx) array
        The LQR gain from step 3 (``K3`` in eq. 32-33).
    gamma : float
        The L2-Linf level in eq. (37).
    L : (1, nx) array
        The observer gain to certify (from :func:`bandwidth_gain` or given).
    method : ObserverMethod or str
        Where ``L`` came from, recorded in the result.

    Raises
    ------
    DesignInfeasibleError
        When no storage function exists; the message says which part of the loop stops it.

    See Also
    --------
    bandwidth_gain : the default ``L``.
    lqrdob_casadi.synthesis.certify.certify_dob : the numpy check of the returned certificate.
    """
    nx = axis.nx
    L = np.asarray(L, dtype=float).reshape(1, nx)
    sc = observer_scaling(axis, ref, K, L)
    # The solver's answer can still miss its own inequalities where the storage's blocks must differ
    # by decades (a slow reference model coupled through the uncertainty): then the coordinates are
    # refined from that answer, so its storage has a unit diagonal, and the LMIs solved again. Where
    # the solver gives up without an answer, the next coordinates come from each block's own
    # Lyapunov storage, the shape the LMIs' storage takes when the couplings are weak.
    for attempt in range(ROUNDS):
        try:
            P1, P2, P3, mu, miss = _solve_scaled(axis, ref, K, L, gamma, sc, solver)
        except DesignInfeasibleError:
            if attempt == ROUNDS - 1:
                raise
            sc = sc.refined(*_block_storages(axis, ref, K, L))
            continue
        if miss <= 0:
            break
        sc = sc.refined(P1, P2, P3)
    return DobDesign(L=L, P1=P1, P2=P2, P3=P3, mu=mu, gamma=float(gamma), method=ObserverMethod(method))


def _block_storages(axis: Axis, ref: ReferenceModel, K, L) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each block's own Lyapunov storage: ``He(P1 Acl) = -I``, ``P2 = 1 / (2 L B1)``, ``He(P3 Ar) = -I``."""
    import scipy.linalg as sla

    Acl = axis.A1 + axis.B1 @ K
    nx = axis.nx
    P1 = sla.solve_continuous_lyapunov(Acl.T, -np.eye(nx))
    P3 = sla.solve_continuous_lyapunov(ref.Ar.T, -np.eye(nx))
    LB1 = float((L @ axis.B1)[0, 0])
    return sym(P1), np.array([[1.0 / (2.0 * LB1) if LB1 > 0 else 1.0]]), sym(P3)


def _solve_scaled(axis: Axis, ref: ReferenceModel, K, L, gamma: float, sc: ObserverScaling, solver):
    """One solve of (33) + (37) in the coordinates ``sc``: ``(P1, P2, P3, mu, miss)``, the storage in user units.

    ``miss`` is the largest eigenvalue, after Jacobi scaling, by which the solver's answer violates
    its own inequalities in the scaled coordinates (``<= 0``: none).
    """
    nx, nw = axis.nx, axis.nw
    Tx, td, Tr, om = sc.Tx, sc.td, sc.Tr, sc.omega
    Txi, Tri, rt = np.linalg.inv(Tx), np.linalg.inv(Tr), np.sqrt(om)
    C1x, C1r = axis.C1 @ Tx, axis.C1 @ Tr
    # The loop's blocks in the scaled coordinates (see ObserverScaling).
    data = {
        "Acl": Txi @ (axis.A1 + axis.B1 @ K) @ Tx / om,
        "B1": Txi @ axis.B1 * td / om,
        "LB1": float((L @ axis.B1)[0, 0]) / om,
        "Dw": Txi @ axis.Dw / rt,
        "LDw": L @ axis.Dw / (td * rt),
        "D2": Txi @ axis.D2 / rt,
        "LD2": L @ axis.D2 / (td * rt),
        "EEx": Tx.T @ axis.E1.T @ axis.E1 @ Tx / om,
        "EEr": Tr.T @ axis.E1.T @ axis.E1 @ Tr / om,
        "Ar": Tri @ ref.Ar @ Tr / om,
        "Br": Tri @ ref.Br / rt,
        "dprime": 1.0 / (td * rt),
        "CCxx": C1x.T @ C1x,
        "CCxr": C1x.T @ C1r,
        "CCrr": C1r.T @ C1r,
        "g2": float(gamma) ** 2,
    }
    problem, par, var, Lam, M37 = cached_problem(("observer", nx, nw), lambda: _observer_problem(nx, nw))
    with LOCK:
        for k, v in data.items():
            par[k].value = v
        solve(
            problem,
            what="the observer LMIs (33) and (37)",
            relax=lambda: _observer_remedy(axis, ref, K, L, gamma, sc),
            solver=solver,
        )
        P1z, P2z, P3z = _solved(var["P1"]), _solved(var["P2"]), _solved(var["P3"])
        miss = max(jacobi_max_eig(M) for M in (Lam.value, M37.value, -P1z, -P2z, -P3z))
        mu = float(_solved(var["mu"]))
    return (sym(Txi.T @ P1z @ Txi), sym(P2z / td**2), sym(Tri.T @ P3z @ Tri), mu, miss)


def _observer_problem(nx: int, nw: int):
    """(33) + (37) for ``nx`` states and ``nw`` inputs of ``w``, the loop's blocks as cvxpy Parameters (DPP).

    Returns ``(problem, parameters, variables, Lam, M37)``; the parameters are named as in
    ``_solve_scaled``'s ``data``.
    """
    import cvxpy as cp

    shapes = {
        "Acl": (nx, nx), "B1": (nx, 1), "LB1": (), "Dw": (nx, nw), "LDw": (1, nw), "D2": (nx, 1), "LD2": (1, 1),
        "EEx": (nx, nx), "EEr": (nx, nx), "Ar": (nx, nx), "Br": (nx, 1), "dprime": (), "CCxx": (nx, nx),
        "CCxr": (nx, nx), "CCrr": (nx, nx), "g2": (),
    }  # fmt: skip
    q = {k: cp.Parameter(v) for k, v in shapes.items()}
    P1 = cp.Variable((nx, nx), symmetric=True)
    P2 = cp.Variable((1, 1), symmetric=True)
    P3 = cp.Variable((nx, nx), symmetric=True)
    b1, b2, b3, a4, mu = (cp.Variable() for _ in range(5))
    Z = np.zeros
    # Block order: e_x, e_d, x_r, w, d', r, the two slack pairs of Lemma 2 for P1 D2 and L~ D2.
    top = [
        _he(P1 @ q["Acl"]) + (b1 + b3) * q["EEx"],
        P1 @ q["B1"],
        Z((nx, nx)),
        P1 @ q["Dw"],
        Z((nx, 1)),
        Z((nx, 1)),
        cp.hstack([P1 @ q["D2"]] * 2),
        Z((nx, 2)),
    ]
    e_d = [None, -2 * q["LB1"] * P2, Z((1, nx)), -P2 @ q["LDw"], q["dprime"] * P2, Z((1, 1)), Z((1, 2))]
    x_r = [None, None, _he(P3 @ q["Ar"]) + (b2 + a4) * q["EEr"], Z((nx, nw)), Z((nx, 1)), P3 @ q["Br"]]
    rows = [
        top,
        [*e_d, cp.hstack([P2 @ q["LD2"]] * 2)],
        [*x_r, Z((nx, 2)), Z((nx, 2))],
        [None] * 3 + [-mu * np.eye(nw), Z((nw, 1)), Z((nw, 1)), Z((nw, 2)), Z((nw, 2))],
        [None] * 4 + [-mu * np.eye(1), Z((1, 1)), Z((1, 2)), Z((1, 2))],
        [None] * 5 + [-mu * np.eye(1), Z((1, 2)), Z((1, 2))],
        [None] * 6 + [-cp.diag(cp.hstack([b1, b2])), Z((2, 2))],
        [None] * 7 + [-cp.diag(cp.hstack([b3, a4]))],
    ]
    for i in range(len(rows)):
        for j in range(i):
            rows[i][j] = rows[j][i].T
    Lam = cp.bmat(rows)
    g2 = q["g2"]
    M37 = cp.bmat(
        [
            [q["CCxx"] - g2 * P1, Z((nx, 1)), q["CCxr"]],
            [Z((1, nx)), -g2 * P2, Z((1, nx))],
            [q["CCxr"].T, Z((nx, 1)), q["CCrr"] - g2 * P3],
        ]
    )
    # (33) is homogeneous in (P~, betas, mu), and the loop's parts may need storage of very different
    # sizes (a slow reference model coupled through the uncertainty asks for a large P3): every
    # block's margin is relative to that block's own variable, so no part's margin is set by another's.
    t1, t2, t3 = cp.trace(P1) / nx, cp.trace(P2), cp.trace(P3) / nx
    eps = LMI_MARGIN
    lam_margin = cp.hstack([t1] * nx + [t2] + [t3] * nx + [mu] * (nw + 2) + [b1, b2, b3, a4])
    cons = [
        Lam << -eps * cp.diag(lam_margin),
        M37 << -eps * g2 * cp.diag(cp.hstack([t1] * nx + [t2] + [t3] * nx)),
        P1 >> eps * t1 * np.eye(nx),
        P2 >> eps * t2 * np.eye(1),
        P3 >> eps * t3 * np.eye(nx),
        *(b >= 0 for b in (b1, b2, b3, a4)),
    ]
    variables = {"P1": P1, "P2": P2, "P3": P3, "mu": mu}
    return cp.Problem(cp.Minimize(mu), cons), q, variables, Lam, M37


def _observer_remedy(axis: Axis, ref: ReferenceModel, K, L, gamma: float, sc: ObserverScaling) -> str:
    """What stops the observer LMIs, found by checking each part of the loop they need stable."""
    LB1 = float((L @ axis.B1)[0, 0])
    worst = max(float(np.max(np.linalg.eigvals(axis.A(F) + axis.B1 @ K).real)) for F in axis.vertices(nominal=True))
    if LB1 <= 0:
        return (
            f"the observer pole -L B1 = {-LB1:+.4g} rad/s is unstable: check the sign of L B1 ({LB1:.4g}), "
            "which must be positive"
        )
    if worst >= 0:
        where = "at a vertex of the uncertainty D2 F E1" if axis.is_uncertain else "for the nominal axis"
        return (
            f"the continuous loop A1 + B1 K is not stable {where} (largest real part {worst:.4g} rad/s); the LMIs (33) "
            "certify the continuous loop, which a gain designed for the sampled one need not stabilise: lower the "
            "LQR's bandwidth (raise R) or sample faster"
        )
    if float(np.max(np.linalg.eigvals(ref.Ar).real)) >= 0:
        return "the reference model is not stable: give it positive wn and zeta"
    cause = (
        "the uncertainty D2 F E1 may be too large for a common storage function: reduce it, or lower the "
        "observer bandwidth"
        if axis.is_uncertain
        else "the loop, the observer and the reference model are each stable, so the LMIs should hold: report this"
    )
    return (
        f"{cause} (the LMIs were solved in balanced coordinates spanning {sc.spread():.1f} decades of state scale, "
        f"time in units of 1/{sc.omega:.4g} s, gamma = {gamma:g})"
    )


def _solved(v) -> np.ndarray:
    """The value of a variable of a problem that ``solve`` has accepted (so it has one)."""
    if v.value is None:
        raise DesignInfeasibleError(f"the solver returned no value for {v.name()} despite its status")
    return np.asarray(v.value, dtype=float)
