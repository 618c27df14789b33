"""The H-infinity-performance observer gain of the paper's first baseline ("LQR + DOB, H-inf").

The paper names this baseline without giving its design; this is our reading (see
:mod:`lqrdob_casadi.analysis.baselines`): the LMI that minimises the L2 gain from ``(w, d')`` to
the observer error ``e_d`` over the nominal error dynamics (eq. 26 with ``dA1 = 0``)
``e_d' = -L B1 e_d - L Dw w + d'``. That gain is ``|[-L Dw, 1]| / (L B1)``: it falls without bound as
the observer gets faster, so the LMI takes a cap on the bandwidth ``L B1``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..lmi.solver import solve
from ..model.axis import Axis
from .certify import Check
from .dob import _solved

__all__ = ["HinfDob", "hinf_dob"]

# The margin the solved LMI keeps. The optimum makes the bounded-real LMI singular, so this margin is
# all the strictness there is: it must clear the numpy check's relative 1e-10 against the LMI's
# largest entry (2 L B1 P) while moving gamma by no more than about itself times 1e-6.
LMI_MARGIN = 1e-6


@dataclass(frozen=True, eq=False)
class HinfDob:
    """An H-infinity-performance observer gain and its certificate.

    Attributes
    ----------
    L : (1, nx) array
    P : float
        Storage function ``V = P e_d^2``.
    gamma : float
        The certified bound on the L2 gain from ``(w, d')`` to ``e_d``.
    hinf_norm : float
        That gain computed in closed form, ``|[-L Dw, 1]| / (L B1)`` (the peak of a first-order
        lag is at DC): the independent check of ``gamma``.
    bandwidth_cap : float
        The cap on ``L B1`` (rad/s).
    checks : tuple of Check
    """

    L: np.ndarray
    P: float
    gamma: float
    hinf_norm: float
    bandwidth_cap: float
    checks: tuple[Check, ...]

    @property
    def holds(self) -> bool:
        return all(c.holds for c in self.checks)


def _brl(a_P, bP, P, g, nw):
    """Bounded-real-lemma matrix of ``e' = -a e + b u``, output ``e``, in the variables ``(P a, P b, P, g)``."""
    import cvxpy as cp

    Z = np.zeros
    rows = [
        [-2 * a_P, bP, np.ones((1, 1))],
        [bP.T, -g * np.eye(nw + 1), Z((nw + 1, 1))],
        [np.ones((1, 1)), Z((1, nw + 1)), -g * np.eye(1)],
    ]
    return cp.bmat(rows) if any(isinstance(v, cp.Expression) for v in (a_P, bP, g)) else np.block(rows)


def hinf_dob(axis: Axis, *, bandwidth: float, solver: str | None = None) -> HinfDob:
    """Minimise the L2 gain from ``(w, d')`` to ``e_d`` subject to ``L B1 <= bandwidth``.

    With ``L~ = P L`` the bounded real lemma for ``e_d' = -L B1 e_d + [-L Dw, 1] (w, d')`` is the
    LMI ``[[-2 L~ B1, [-L~ Dw, P], 1], [*, -g I, 0], [*, *, -g]] < 0`` and the cap is the affine
    ``L~ B1 <= bandwidth P``; ``g`` is minimised and ``L = L~ / P``. The status is checked, then the
    LMI, ``P > 0`` and the cap are checked with numpy at the returned values, and ``g`` against the
    closed-form gain.

    Parameters
    ----------
    axis : Axis
    bandwidth : float
        The cap on the observer bandwidth ``L B1`` (rad/s): without one the optimum is an
        infinitely fast observer.
    solver : str, optional
        cvxpy solver name, default Clarabel.

    Raises
    ------
    DesignInfeasibleError
        When the solver finds no solution.

    See Also
    --------
    lqrdob_casadi.synthesis.dob.dob_lmi : the proposed observer's L2-Linf LMIs.
    lqrdob_casadi.synthesis.bandwidth.bandwidth_gain : the proposed observer's gain for the same bandwidth.
    """
    import cvxpy as cp

    nx, nw = axis.nx, axis.nw
    B1, Dw = axis.B1, axis.Dw
    P = cp.Variable((1, 1), symmetric=True)
    Lt = cp.Variable((1, nx))
    g = cp.Variable(nonneg=True)
    M = _brl(Lt @ B1, cp.hstack([-Lt @ Dw, P]), P, g, nw)
    n = M.shape[0]
    cons = [M << -LMI_MARGIN * np.eye(n), P >> LMI_MARGIN, Lt @ B1 <= bandwidth * P]
    solve(
        cp.Problem(cp.Minimize(g), cons),
        what="the H-infinity observer LMI",
        relax="raise the observer bandwidth cap",
        solver=solver,
    )
    Pv, gv = float(_solved(P)[0, 0]), float(_solved(g))
    L = _solved(Lt) / Pv
    a = float((L @ B1)[0, 0])
    Mv = _brl(np.array([[a * Pv]]), np.hstack([-Pv * L @ Dw, [[Pv]]]), Pv, gv, nw)
    lam = float(np.linalg.eigvalsh((Mv + Mv.T) / 2).max())
    scale = max(float(np.abs(Mv).max()), 1e-300)
    checks: tuple[Check, ...] = (
        Check("P > 0", Pv / max(abs(Pv), 1e-300), Pv > 0),
        Check("BRL < 0", -lam / scale, -lam / scale > 1e-10),
        Check("L B1 <= cap", 1 - a / bandwidth, a <= bandwidth * (1 + 1e-9)),
    )
    norm = float(np.linalg.norm(np.hstack([-L @ Dw, [[1.0]]])) / a) if a > 0 else float("inf")
    checks += (Check("||T||inf <= gamma", 1 - norm / gv, norm <= gv * (1 + 1e-9)),)
    return HinfDob(L, Pv, gv, norm, float(bandwidth), checks)
