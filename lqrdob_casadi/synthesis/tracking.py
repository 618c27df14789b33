"""The tracking DOB-LQR's certificate: its sampled loop stable at every offset of the schedule and between them.

The step of :class:`~lqrdob_casadi.controllers.tracking.TrackingDobLqr` runs, at each sample, the
spectrum DOB-LQR frozen at its estimate ``x_hat``: the loop ``z+ = A(x_hat) z``, with ``x_hat``
clipped to the table's range and moved by the estimator at whatever rate it likes. One quadratic
Lyapunov function for every ``A(x)`` of the range makes that loop exponentially stable for *any*
sequence of ``x_hat`` in the range (no slow-variation assumption); the estimator's own states are
stable filters of the loop's signals that feed back only through ``x_hat``, which the clip keeps
in the range, so they cannot destabilise it.

**How it is found and checked.** ``P`` comes from an LMI (Clarabel through cvxpy): ``A_k' P A_k <=
gamma^2 P`` at the table's points and the midpoints between them (in the nominal loop's balanced
coordinates; ``gamma`` the largest contraction found among a few tried). Then numpy, not the
solver, decides: on each interval of the table the interpolation weights are affine, so ``A`` is a
polynomial in the position ``t`` within it (of degree 2 without delay and 3 with it, ``Phi`` times
``M`` times ``Dplus``); its coefficients are fitted from four points and checked at a fifth (a
wrong degree fails the certificate), and

    sup_t ||A(t)||_P <= max_j ||A(t_j)||_P + (1 / (2 m)) sup_t ||A'(t)||_P,
    ||A'(t)||_P <= ||A_1||_P + 2 ||A_2||_P + 3 ||A_3||_P

on ``m`` evenly spaced points ``t_j`` (centres of ``m`` cells): ``||A||_P = ||R A R^-1||_2`` with
``P = R' R``, and ``A' P A < P`` is ``||A||_P < 1``. The certificate holds when that bound is below 1
on every interval, at every corner ``F = -1, 0, +1`` of the uncertainty (a ``P`` for each).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..controllers.tracking import TrackingDobLqr
from ..loop.frequency import sampled_loop
from ..model.axis import Axis
from ._sdp import solve
from .certify import Check, vertex_label

__all__ = ["ScheduleCertificate", "certify_schedule"]

CELLS = 8  # points a table interval is checked on, besides its polynomial's derivative bound
CONTRACTIONS = (0.5, 0.2, 0.1, 0.05, 0.02)  # gamma = 1 - c (1 - worst radius), tried in order


@dataclass(frozen=True)
class ScheduleCertificate:
    """A common Lyapunov matrix over the schedule's range, per uncertainty corner, checked in numpy.

    Attributes
    ----------
    checks : tuple of Check
        Per corner: ``sup ||A(x)||_P < 1`` over the range (its value is ``1 -`` the bound).
    bound : dict
        Corner -> the bound on ``sup_x ||A(x)||_P``.
    radius : dict
        Corner -> the largest spectral radius of the frozen loops on the table's points.
    """

    checks: tuple[Check, ...]
    bound: dict
    radius: dict

    @property
    def holds(self) -> bool:
        return all(c.holds for c in self.checks)


def _loop(axis: Axis, c: TrackingDobLqr, x: float, F: float) -> np.ndarray:
    return sampled_loop(axis, c.frozen(x), F=F).A_cl


def _common_p(mats: list[np.ndarray], gamma: float) -> np.ndarray | None:
    import cvxpy as cp

    n = mats[0].shape[0]
    P = cp.Variable((n, n), symmetric=True)
    cons = [P >> np.eye(n)]
    for A in mats:
        M = cp.bmat([[gamma**2 * P, A.T @ P], [P @ A, P]])
        cons.append((M + M.T) / 2 >> 0)
    prob = cp.Problem(cp.Minimize(cp.trace(P) / n), cons)
    try:
        solve(prob, what="the schedule's common Lyapunov matrix", relax="a wider contraction")
    except Exception:  # infeasible at this gamma: the caller tries a looser one
        return None
    if P.value is None:
        return None
    Pv = (P.value + P.value.T) / 2
    return Pv if np.all(np.linalg.eigvalsh(Pv) > 0) else None


def _pnorm(R: np.ndarray, Ri: np.ndarray, A: np.ndarray) -> float:
    return float(np.linalg.norm(R @ A @ Ri, 2))


def _interval_bound(At, R, Ri, degree: int) -> float:
    """Bound of ``sup ||A(t)||_P`` on ``t in [0, 1]`` for ``A`` a polynomial of ``degree`` (see the module)."""
    nodes = np.linspace(0.0, 1.0, degree + 1)
    V = np.vander(nodes, degree + 1, increasing=True)
    samples = np.stack([At(t) for t in nodes])
    coef = np.tensordot(np.linalg.inv(V), samples, 1)  # A(t) = sum_k coef[k] t^k
    probe = 0.37  # off the nodes: the fitted polynomial must be the loop there too
    fitted = sum(coef[k] * probe**k for k in range(degree + 1))
    true = At(probe)
    if not np.allclose(fitted, true, rtol=1e-7, atol=1e-9 * max(1.0, float(np.max(np.abs(true))))):
        return np.inf  # not the polynomial it was assumed to be: no bound
    centres = (np.arange(CELLS) + 0.5) / CELLS
    worst = max(_pnorm(R, Ri, sum(coef[k] * t**k for k in range(degree + 1))) for t in centres)
    slope = sum(k * _pnorm(R, Ri, coef[k]) for k in range(1, degree + 1))
    return worst + slope / (2 * CELLS)


def certify_schedule(axis: Axis, controller: TrackingDobLqr) -> ScheduleCertificate:
    """The :class:`ScheduleCertificate` of ``controller``'s schedule at every corner of the uncertainty."""
    grid = controller.grid
    points = np.concatenate([grid, (grid[1:] + grid[:-1]) / 2])
    degree = 3 if controller.delay else 2
    checks, bounds, radius = [], {}, {}
    for F in axis.vertices(nominal=True):
        # One diagonal scaling for the range, from the nominal loop: rad, V and filter units differ by decades.
        A0 = _loop(axis, controller, 0.0, F)
        _, (scale, _) = sla.matrix_balance(A0, permute=False, separate=True)
        T, Ti = np.diag(scale), np.diag(1.0 / scale)

        def At(x: float, F=F, T=T, Ti=Ti) -> np.ndarray:
            return Ti @ _loop(axis, controller, x, F) @ T

        mats = [At(float(x)) for x in points]
        rho = max(float(np.max(np.abs(np.linalg.eigvals(A)))) for A in mats)
        radius[F] = rho
        best = np.inf
        for c in CONTRACTIONS if rho < 1 else ():
            P = _common_p(mats, 1.0 - c * (1.0 - rho))
            if P is None:
                continue
            R = np.linalg.cholesky(P).T  # P = R' R
            Ri = np.linalg.inv(R)
            b = max(
                _interval_bound(lambda t, a=a, h=h: At(a + t * h), R, Ri, degree)
                for a, h in zip(grid[:-1], np.diff(grid))
            )
            best = min(best, b)
            if best < 1:
                break
        bounds[F] = best
        label = f"sup ||A(x)||_P < 1 over x in [{grid[0]:+g}, {grid[-1]:+g}] (F={vertex_label(F)})"
        checks.append(Check(label, 1.0 - best, bool(np.isfinite(best) and best < 1.0)))
    return ScheduleCertificate(tuple(checks), bounds, radius)
