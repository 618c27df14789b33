"""Certificates, checked with numpy from the solution matrices, never from the solver's status.

Every check is an eigenvalue computation with a strict margin; every result says what was checked,
the number found and whether it holds. Three groups:

- LQR (eq. 20-23): ``X > 0``; robust decrease ``He(Acl(F) X) < 0`` (continuous) or
  ``Acl X Acl' - X < 0`` (sampled) at ``F = -1, +1``; and, up to solver tolerance, the LMI with the
  initial-error term ``G``, which is what makes ``trace((Q + K'RK) X)`` a bound on the cost. The
  optimum makes that last LMI tight, so it is checked as ``<= 0`` within a tolerance, not strictly.
- Observer (eq. 31, 37): ``P~ > 0``; ``Phi(F) < 0`` at ``F = -1, +1`` (``Phi`` is affine in ``F``, so the
  two vertices cover ``|F| <= 1``); and (37).
- Sampled loop: spectral radius of the loop as it runs at ``Ts`` (ZOH plant, discrete reference
  model and observer, controller) for ``F`` in ``{-1, 0, +1}``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..axis import Axis, ReferenceModel
from ..sampling import zoh, zoh_cost
from .controller import DiscreteController, closed_loop_matrix
from .dob import DobDesign
from .lqr import LqrDesign

__all__ = ["Check", "LqrCertificate", "DobCertificate", "SampledLoopCertificate", "certify_lqr", "certify_dob", "certify_sampled"]

# A definite matrix must clear zero by this fraction of its largest entry: well above rounding.
STRICT = 1e-10
# A tight LMI (the cost bound's) may exceed zero by this fraction: the solver's own tolerance.
TIGHT = 1e-6
VERTICES = (-1.0, 1.0)


@dataclass(frozen=True)
class Check:
    """One eigenvalue test.

    ``margin`` is dimensionless: ``-max eig / scale`` for ``M < 0``, ``min eig / scale`` for ``M > 0``
    (``scale``: the largest entry of the terms that make up ``M``), ``1 - rho`` for a spectral radius.
    A strict check holds when ``margin > 1e-10``; a tight one (``strict=False``, the LMI that an
    optimum makes active) when ``margin >= -1e-6``, the solver's tolerance.
    """

    name: str
    margin: float
    holds: bool
    strict: bool = True


def _negdef(name: str, M: np.ndarray, *, tol: float = STRICT, strict: bool = True, scale: float = 0.0) -> Check:
    """``M < 0`` (or ``M <= 0`` within ``tol``), relative to ``scale``: the size of the terms summed into ``M``."""
    M = (M + M.T) / 2
    lam = float(np.linalg.eigvalsh(M).max())
    scale = max(scale, float(np.abs(M).max()), 1e-300)
    margin = -lam / scale
    return Check(name, margin, bool(margin > tol if strict else margin >= -tol), strict)


def _posdef(name: str, M: np.ndarray) -> Check:
    return _negdef(name, -M)


@dataclass(frozen=True)
class LqrCertificate:
    """Checks of the LQR gain and its cost bound ``trace((Q + K'RK) X)`` against ``gamma``."""

    checks: tuple[Check, ...]
    cost_bound: float
    cost_nominal: float
    gamma: float

    @property
    def holds(self) -> bool:
        return all(c.holds for c in self.checks)

    @property
    def gamma_met(self) -> bool:
        return self.cost_bound < self.gamma


@dataclass(frozen=True)
class DobCertificate:
    """Checks of the observer LMIs; ``l2linf_bound = gamma sqrt(mu)``."""

    checks: tuple[Check, ...]
    mu: float
    l2linf_bound: float

    @property
    def holds(self) -> bool:
        return all(c.holds for c in self.checks)


@dataclass(frozen=True)
class SampledLoopCertificate:
    """Spectral radius of the sampled loop at each uncertainty value."""

    Ts: float
    spectral_radius: dict[float, float]

    @property
    def checks(self) -> tuple[Check, ...]:
        return tuple(Check(f"rho(F={F:+g}) < 1", 1.0 - rho, rho < 1.0 - 1e-12) for F, rho in self.spectral_radius.items())

    @property
    def rho(self) -> float:
        return max(self.spectral_radius.values())

    @property
    def holds(self) -> bool:
        return all(c.holds for c in self.checks)


def _vertices(axis: Axis):
    return VERTICES if np.any(axis.D2) and np.any(axis.E1) else (0.0,)


def certify_lqr(axis: Axis, Q: np.ndarray, R: np.ndarray, lqr: LqrDesign, gamma: float) -> LqrCertificate:
    """Check the LQR certificate ``(K, X)`` and compute the cost bound and the nominal cost."""
    K, X, G = lqr.K, lqr.X, lqr.G
    checks = [_posdef("X > 0", X)]
    sampled = lqr.kind == "sampled"
    for F in _vertices(axis):
        if sampled:
            Phi, Gam = zoh(axis.A(F), axis.B1, lqr.Ts)
            Acl = Phi + Gam @ K
            AX = Acl @ X @ Acl.T
            decrease = AX - X
        else:
            Acl = axis.A(F) + axis.B1 @ K
            AX = Acl @ X
            decrease = AX + AX.T
        scale = max(np.abs(AX).max(), np.abs(X).max(), np.abs(G).max())
        checks.append(_negdef(f"decrease(F={F:+g}) < 0", decrease))
        checks.append(_negdef(f"bound LMI(F={F:+g}) <= 0", decrease + G, tol=TIGHT, strict=False, scale=scale))
    if sampled:
        Qd, Rd, Nd = zoh_cost(axis.A1, axis.B1, Q, R, lqr.Ts)
        W = np.block([[Qd, Nd], [Nd.T, Rd]])
        IK = np.vstack([np.eye(axis.nx), K])
        Wcl = IK.T @ W @ IK
        Phi, Gam = zoh(axis.A1, axis.B1, lqr.Ts)
        Acl = Phi + Gam @ K
        nominal = _dlyap_cost(Acl, G, Wcl)
    else:
        Wcl = Q + K.T @ R @ K
        nominal = _clyap_cost(axis.A1 + axis.B1 @ K, G, Wcl)
    return LqrCertificate(tuple(checks), float(np.trace(Wcl @ X)), nominal, float(gamma))


def _clyap_cost(Acl, G, W) -> float:
    import scipy.linalg as sla

    if np.max(np.linalg.eigvals(Acl).real) >= 0:
        return float("inf")
    return float(np.trace(W @ sla.solve_continuous_lyapunov(Acl, -G)))


def _dlyap_cost(Acl, G, W) -> float:
    import scipy.linalg as sla

    if np.max(np.abs(np.linalg.eigvals(Acl))) >= 1:
        return float("inf")
    return float(np.trace(W @ sla.solve_discrete_lyapunov(Acl, G)))


def phi_matrix(axis: Axis, ref: ReferenceModel, K, L, P1, P2, P3, F: float) -> np.ndarray:
    """``Phi`` of eq. (31) at uncertainty ``F``: ``[[P~Ae + Ae'P~ + Ce'Ce, P~De], [*, -I]]``.

    ``Ae, De, Ce`` are those of eq. (27) with the disturbance channel ``d'`` (ERRATA.md).
    """
    nx, nw = axis.nx, axis.nw
    dA = F * (axis.D2 @ axis.E1)
    B1, Z = axis.B1, np.zeros
    Ae = np.block([[axis.A1 + B1 @ K + dA, B1, dA], [-L @ dA, -L @ B1, -L @ dA], [Z((nx, nx)), Z((nx, 1)), ref.Ar]])
    De = np.block(
        [[axis.Dw, Z((nx, 1)), Z((nx, 1))], [-L @ axis.Dw, np.eye(1), Z((1, 1))], [Z((nx, nw)), Z((nx, 1)), ref.Br]]
    )
    Ce = np.hstack([axis.C1, Z((1, 1)), axis.C1])
    P = np.block([[P1, Z((nx, 1)), Z((nx, nx))], [Z((1, nx)), P2, Z((1, nx))], [Z((nx, nx)), Z((nx, 1)), P3]])
    top = P @ Ae + Ae.T @ P + Ce.T @ Ce
    return np.block([[top, P @ De], [De.T @ P, -np.eye(De.shape[1])]])


def certify_dob(axis: Axis, ref: ReferenceModel, K: np.ndarray, dob: DobDesign) -> DobCertificate:
    """Check ``P~ > 0``, ``Phi(F = -1, +1) < 0`` (eq. 31) and eq. (37) for the observer gain."""
    P1, P2, P3, L = dob.P1, dob.P2, dob.P3, dob.L
    checks = [_posdef("P1 > 0", P1), _posdef("P2 > 0", P2), _posdef("P3 > 0", P3)]
    for F in VERTICES:
        checks.append(_negdef(f"Phi(F={F:+g}) < 0", phi_matrix(axis, ref, K, L, P1, P2, P3, F)))
    CC = axis.C1.T @ axis.C1
    g2 = dob.gamma**2
    nx = axis.nx
    Z = np.zeros
    M37 = np.block([[CC - g2 * P1, Z((nx, 1)), CC], [Z((1, nx)), -g2 * P2, Z((1, nx))], [CC, Z((nx, 1)), CC - g2 * P3]])
    checks.append(_negdef("eq. (37) < 0", M37))
    return DobCertificate(tuple(checks), dob.mu, dob.gamma * float(np.sqrt(max(dob.mu, 0.0))))


def certify_sampled(axis: Axis, ctrl: DiscreteController) -> SampledLoopCertificate:
    """Spectral radius of the loop sampled at ``ctrl.Ts`` for ``F`` in ``{-1, 0, +1}``."""
    values = (-1.0, 0.0, 1.0) if np.any(axis.D2) and np.any(axis.E1) else (0.0,)
    rho = {F: float(np.max(np.abs(np.linalg.eigvals(closed_loop_matrix(axis, ctrl, F))))) for F in values}
    return SampledLoopCertificate(ctrl.Ts, rho)
