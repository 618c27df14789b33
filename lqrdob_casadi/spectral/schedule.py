"""The tracking DOB-LQR's certificate: its sampled loop stable at every offset of the schedule and between them.

The step of :class:`~lqrdob_casadi.controllers.tracking.TrackingDobLqr` runs, at each sample, the
spectrum DOB-LQR frozen at its scheduled offset ``x_hat``: the loop ``z+ = A(x_hat) z``, ``x_hat``
in the table's range and moved by at most ``max_rate`` a sample (its slew limit). Two certificates,
the first that holds is kept; both are decided by numpy, not by a solver's status:

**A common Lyapunov matrix** (any rate). ``P`` from an LMI (Clarabel through cvxpy), ``A_k' P A_k <=
gamma^2 P`` at the table's points and midpoints, in the nominal loop's balanced coordinates. On each
interval of the table the interpolation weights are affine, so ``A`` is a polynomial in the position
(degree 2 without delay, 3 with it: ``Phi`` times ``M`` times ``Dplus``), fitted from ``degree + 1``
points and checked at one more (a wrong degree fails). On each of ``m`` cells, ``A = C0 + C1 s + C2
s^2 + C3 s^3`` for ``s`` in ``[0, 1]``, and

    sup_s ||A||_P <= max(||C0||_P, ||C0 + C1||_P) + ||C2||_P + ||C3||_P

(the norm of the affine part is convex in ``s``, so its largest value is at an end; ``C2, C3`` shrink
as ``1 / m^2``), ``||A||_P = ||R A R^-1||_2`` with ``P = R' R``; ``A' P A < P`` is ``||A||_P < 1``.
Then ``x_hat`` may move at any rate. It exists when the line models are wide (0.5 s on paper-jitter);
for narrow ones it does not, and cannot: an almost undamped resonator whose frequency is switched at
the right moments gains energy (a swing pumped), so no quadratic function decreases for every
sequence of frequencies.

**A slow-variation bound** (the schedule's rate). With ``P(x)`` of ``A(x)' P A(x) - P = -I`` at each
point of a dense grid (four cells an interval) and ``|x_k+1 - x_k| <= r``,

    V_k+1 - V_k = -|z|^2 + z' A' (P(x_k+1) - P(x_k)) A z <= -(1 - r L_P max ||A||^2) |z|^2

for ``V_k = z' P(x_k) z``: exponentially stable while ``r < 1 / (L_P max ||A||^2)``, ``L_P`` the
slope of ``P(x)`` taken on the dense grid's differences times :data:`SAFETY` (a bound read on a
grid, not proved between its points). The design sets the step's slew limit at half that rate.

The estimator's own states are stable filters of the loop's signals that feed back only through
``x_hat``, which the clip and the slew limit keep within what is certified. Checked at every corner
``F = -1, 0, +1`` of the uncertainty.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from .._digits import significant
from ..controllers.tracking import TrackingDobLqr
from ..lmi.solver import solve
from ..loop.frequency import sampled_loop
from ..model.axis import Axis
from ..synthesis.certify import Check, vertex_label

__all__ = ["ScheduleCertificate", "certify_schedule"]

CELLS = 8  # cells a table interval is first cut into; four times more while the bound is not below 1
MAX_CELLS = 2048
# The common Lyapunov matrix's gamma = 1 - c (1 - worst radius), tried tightest first: at 0.5 the LMI
# can sit at the edge of what the solver finds, and a looser gamma still certifies any rate while the
# interval bound stays below 1.
CONTRACTIONS = (0.5, 0.25, 0.1)
DENSE = 4  # points a table interval is cut into for the slow-variation bound
SAFETY = 2.0  # on the finite-difference slope of P(x): the bound is read on the dense grid


@dataclass(frozen=True)
class ScheduleCertificate:
    """The schedule's loop stable over its range: at every point, and for the estimate's rate, checked in numpy.

    Attributes
    ----------
    checks : tuple of Check
        Per corner: every frozen loop of the dense grid Lyapunov-stable; and the controller's slew
        limit within the certified rate.
    bound : dict
        Corner -> the common Lyapunov matrix's bound on ``sup_x ||A(x)||_P`` (``inf``: none found).
    rate : dict
        Corner -> the certified rate (a fraction a sample): ``inf`` with a common Lyapunov matrix,
        else the slow-variation bound ``1 / (L_P max ||A||^2)``.
    radius : dict
        Corner -> the largest spectral radius of the frozen loops on the dense grid.
    """

    checks: tuple[Check, ...]
    bound: dict
    rate: dict
    radius: dict

    @property
    def holds(self) -> bool:
        return all(c.holds for c in self.checks)

    @property
    def spectral_radius(self) -> dict:
        """Corner -> the largest spectral radius of its frozen loops: what a
        :class:`~lqrdob_casadi.synthesis.certify.LyapunovCertificate` gives by corner."""
        return self.radius

    def with_slew(self, max_rate: float) -> ScheduleCertificate:
        """This certificate judged for a schedule slewing at most ``max_rate`` a sample (the stability
        checks kept, the slew checks made again): the rate does not change the frozen loops."""
        kept = [c for c in self.checks if not c.name.startswith("the schedule's slew")]
        for F, rate in self.rate.items():
            margin = 1.0 - max_rate / rate if rate > 0 else -math.inf
            what = (
                "any rate (a common Lyapunov matrix)" if math.isinf(rate) else f"{rate:.3g} a sample (slow variation)"
            )
            kept.append(
                Check(
                    f"the schedule's slew {max_rate:.3g} within {what} (F={vertex_label(F)})", margin, max_rate <= rate
                )
            )
        return dataclasses.replace(self, checks=tuple(kept))

    @property
    def certified_rate(self) -> float:
        """The rate (a fraction a sample) the scheduled offset may move at for every corner."""
        return min(self.rate.values())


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
    Pc = np.stack([R @ c @ Ri for c in coef])  # the coefficients in the norm of P
    best = np.inf
    cells = CELLS
    while cells <= MAX_CELLS:
        best = min(best, max(_cell_bound(Pc, j / cells, 1.0 / cells) for j in range(cells)))
        if best < 1:
            break
        cells *= 4
    return best


def _cell_bound(Pc: np.ndarray, t0: float, h: float) -> float:
    """``max(||C0||, ||C0 + C1||) + sum_k>=2 ||C_k||`` for ``A(t0 + h s) = sum_k C_k s^k``, ``s in [0, 1]``:
    the norm of the affine part is convex in ``s``, so its largest value is at an end."""
    n = Pc.shape[0]
    C = [sum(Pc[i] * math.comb(i, k) * t0 ** (i - k) for i in range(k, n)) * h**k for k in range(n)]
    affine = max(np.linalg.norm(C[0], 2), np.linalg.norm(C[0] + C[1], 2))
    return float(affine + sum(np.linalg.norm(c, 2) for c in C[2:]))


def _slow_variation_rate(mats: list[np.ndarray], xs: np.ndarray) -> tuple[float, bool]:
    """``1 / (L_P max ||A||^2)`` for ``P(x)`` of ``A(x)' P A(x) - P = -I`` on the dense grid, and whether
    every ``P(x) > 0`` (see the module): ``V = z' P(x_k) z`` falls by ``|z|^2 (1 - r L_P ||A||^2)`` a
    sample while the offset moves by at most ``r``."""
    Ps = []
    for A in mats:
        P = sla.solve_discrete_lyapunov(A.T, np.eye(A.shape[0]))
        Ps.append((P + P.T) / 2)
    positive = all(np.all(np.linalg.eigvalsh(P) > 0) for P in Ps)
    slopes = [np.linalg.norm(b - a, 2) / (x1 - x0) for a, b, x0, x1 in zip(Ps[:-1], Ps[1:], xs[:-1], xs[1:])]
    L = SAFETY * max(slopes)
    a2 = max(float(np.linalg.norm(A, 2)) ** 2 for A in mats)
    return (math.inf if L == 0 else 1.0 / (L * a2)), positive


def certify_schedule(axis: Axis, controller: TrackingDobLqr) -> ScheduleCertificate:
    """The :class:`ScheduleCertificate` of ``controller``'s schedule at every corner of the uncertainty."""
    grid = controller.grid
    dense = np.linspace(grid[0], grid[-1], (grid.size - 1) * DENSE + 1)
    points = np.concatenate([grid, (grid[1:] + grid[:-1]) / 2])
    degree = 3 if controller.delay else 2
    checks, bounds, rates, radius = [], {}, {}, {}
    for F in axis.vertices(nominal=True):
        # One diagonal scaling for the range, from the nominal loop: rad, V and filter units differ by decades.
        A0 = _loop(axis, controller, 0.0, F)
        _, (scale, _) = sla.matrix_balance(A0, permute=False, separate=True)
        T, Ti = np.diag(scale), np.diag(1.0 / scale)

        def At(x: float, F=F, T=T, Ti=Ti) -> np.ndarray:
            return Ti @ _loop(axis, controller, x, F) @ T

        mats = [At(float(x)) for x in dense]
        rho = max(float(np.max(np.abs(np.linalg.eigvals(A)))) for A in mats)
        radius[F] = rho
        label = f"F={vertex_label(F)}"
        best = np.inf
        # The LMI's data to 12 digits, so that every BLAS kernel poses the solver the same problem (its
        # matrices and rho otherwise differ in the 13th digit, enough to flip a solve at the edge).
        lmi_mats = [significant(At(float(x)), 12) for x in points]
        for c in CONTRACTIONS if rho < 1 else ():
            P = _common_p(lmi_mats, float(significant(1.0 - c * (1.0 - rho), 12)))
            if P is None:
                continue
            R = np.linalg.cholesky(P).T  # P = R' R
            Ri = np.linalg.inv(R)
            best = max(
                _interval_bound(lambda t, a=a, h=h: At(a + t * h), R, Ri, degree)
                for a, h in zip(grid[:-1], np.diff(grid))
            )
            if best < 1:
                break
        bounds[F] = best
        rate, positive = (math.inf, True) if best < 1 else _slow_variation_rate(mats, dense)
        stable = rho < 1 and positive
        rates[F] = rate if stable else 0.0
        checks.append(
            Check(f"every frozen loop on x in [{grid[0]:+g}, {grid[-1]:+g}] stable ({label})", 1.0 - rho, stable)
        )
    return ScheduleCertificate(tuple(checks), bounds, rates, radius).with_slew(controller.max_rate)
