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
from enum import StrEnum

import numpy as np

from ..errors import DesignInfeasibleError
from ..model.axis import Axis, ReferenceModel
from ._sdp import solve

__all__ = ["ObserverMethod", "DobDesign", "dob_lmi", "bandwidth_gain"]


class ObserverMethod(StrEnum):
    """Where ``L`` came from: the ``[observer] method`` of a config (a ``str``, so it compares equal to one)."""

    BANDWIDTH = "bandwidth"
    """The least-norm gain for ``[observer] bandwidth`` (:func:`bandwidth_gain`)."""
    GIVEN = "given"
    """A printed or hand-tuned ``L``, certified as it is."""


# Strictness margin of the solved LMIs relative to trace(P~): (33) is homogeneous in P~, so an
# absolute margin would vanish relative to a P~ that the solver happens to scale up.
LMI_MARGIN = 1e-7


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


def bandwidth_gain(axis: Axis, bandwidth: float) -> np.ndarray:
    """The least-norm observer gain with ``L B1 = bandwidth`` (rad/s).

    See Also
    --------
    dob_lmi : certifies the gain.
    lqrdob_casadi.design.hinf.hinf_dob : the baseline's gain for the same bandwidth cap.
    """
    B1 = axis.B1
    return bandwidth * B1.T / (B1.T @ B1)[0, 0]


def _he(M):
    return M + M.T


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
        When no storage function exists; the message says what to relax.

    See Also
    --------
    bandwidth_gain : the default ``L``.
    lqrdob_casadi.design.certify.certify_dob : the numpy check of the returned certificate.
    """
    import cvxpy as cp

    nx, nw = axis.nx, axis.nw
    A1, B1, C1, D2, E1, Dw = axis.A1, axis.B1, axis.C1, axis.D2, axis.E1, axis.Dw
    Ar, Br = ref.Ar, ref.Br
    P1 = cp.Variable((nx, nx), symmetric=True)
    P2 = cp.Variable((1, 1), symmetric=True)
    P3 = cp.Variable((nx, nx), symmetric=True)
    b1, b2, b3, a4 = (cp.Variable(nonneg=True) for _ in range(4))
    mu = cp.Variable(nonneg=True)
    L = np.asarray(L, dtype=float).reshape(1, nx)
    Lt = P2 @ L
    EE = E1.T @ E1
    Z = np.zeros
    I1 = np.eye(1)
    # Block order: e_x, e_d, x_r, w, d', r, the two slack pairs of Lemma 2 for P1 D2 and L~ D2.
    top = [
        _he(P1 @ (A1 + B1 @ K)) + (b1 + b3) * EE,
        P1 @ B1,
        Z((nx, nx)),
        P1 @ Dw,
        Z((nx, 1)),
        Z((nx, 1)),
        cp.hstack([P1 @ D2, P1 @ D2]),
        Z((nx, 2)),
    ]
    rows = [
        top,
        [None, -_he(Lt @ B1), Z((1, nx)), -Lt @ Dw, P2, Z((1, 1)), Z((1, 2)), cp.hstack([Lt @ D2, Lt @ D2])],
        [None, None, _he(P3 @ Ar) + (b2 + a4) * EE, Z((nx, nw)), Z((nx, 1)), P3 @ Br, Z((nx, 2)), Z((nx, 2))],
        [None] * 3 + [-mu * np.eye(nw), Z((nw, 1)), Z((nw, 1)), Z((nw, 2)), Z((nw, 2))],
        [None] * 4 + [-mu * I1, Z((1, 1)), Z((1, 2)), Z((1, 2))],
        [None] * 5 + [-mu * I1, Z((1, 2)), Z((1, 2))],
        [None] * 6 + [-cp.diag(cp.hstack([b1, b2])), Z((2, 2))],
        [None] * 7 + [-cp.diag(cp.hstack([b3, a4]))],
    ]
    for i in range(len(rows)):
        for j in range(i):
            rows[i][j] = rows[j][i].T
    Lam = cp.bmat(rows)
    CC = C1.T @ C1
    M37 = cp.bmat(
        [
            [CC - gamma**2 * P1, Z((nx, 1)), CC],
            [Z((1, nx)), -(gamma**2) * P2, Z((1, nx))],
            [CC, Z((nx, 1)), CC - gamma**2 * P3],
        ]
    )
    n_lam = Lam.shape[0]
    eps = LMI_MARGIN * (cp.trace(P1) + cp.trace(P2) + cp.trace(P3))
    cons = [
        Lam << -eps * np.eye(n_lam),
        M37 << -(gamma**2) * eps * np.eye(2 * nx + 1),
        P1 >> eps * np.eye(nx),
        P2 >> eps,
        P3 >> eps * np.eye(nx),
    ]
    objective = mu
    what = "the observer LMIs (33) and (37)"
    relax = (
        "the loop A1 + B1 K, the observer pole -L B1 or the reference model is not robustly stable "
        "in continuous time for the uncertainty D2, E1: check the sign of L B1, soften the LQR "
        "weights, or reduce the uncertainty"
    )
    solve(cp.Problem(cp.Minimize(objective), cons), what=what, relax=relax, solver=solver)
    return DobDesign(
        L=L,
        P1=_sym(P1.value),
        P2=_sym(P2.value),
        P3=_sym(P3.value),
        mu=float(_solved(mu)),
        gamma=float(gamma),
        method=ObserverMethod(method),
    )


def _solved(v) -> np.ndarray:
    """The value of a variable of a problem that ``solve`` has accepted (so it has one)."""
    if v.value is None:
        raise DesignInfeasibleError(f"the solver returned no value for {v.name()} despite its status")
    return np.asarray(v.value, dtype=float)


def _sym(M):
    M = np.asarray(M, dtype=float)
    return (M + M.T) / 2
