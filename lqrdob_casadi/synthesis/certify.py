"""Certificates, checked with numpy from the solution matrices, never from the solver's status.

Every check is an eigenvalue computation with a strict margin; every result says what was checked,
the number found and whether it holds. Three groups:

- LQR (eq. 20-23): ``X > 0``; robust decrease ``He(Acl(F) X) < 0`` (continuous) or
  ``Acl X Acl' - X < 0`` (sampled) at ``F = -1, +1``. The cost bound ``trace((Q + K'RK) c X)`` uses
  the smallest ``c`` for which ``c X`` satisfies the LMI with the initial-error term ``G`` exactly,
  found by numpy, so the bound does not rest on the solver's tolerance.
- Observer (eq. 31, 37): ``P~ > 0``; ``Phi(F) < 0`` at ``F = -1, +1`` (``Phi`` is affine in ``F``, so the
  two vertices cover ``|F| <= 1``); and (37). Their L2-Linf bound ``gamma sqrt(mu)`` is reported
  against ``gamma``, like the LQR cost bound, and is not part of ``holds``.
- Sampled loop: spectral radius of the loop as it runs at ``Ts`` (ZOH plant, discrete reference
  model and observer, controller) for ``F`` in ``{-1, 0, +1}``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as sla

from ..controllers.doblqr import DobLqr
from ..lmi.linalg import jacobi_max_eig
from ..loop.closed import closed_loop
from ..model.axis import Axis, ReferenceModel
from ..model.sampling import zoh, zoh_cost
from ..model.tiptilt import Plant
from .dob import DobDesign
from .lqr import LqrDesign

__all__ = [
    "Check",
    "LyapunovCertificate",
    "LqrCertificate",
    "DobCertificate",
    "SampledLoopCertificate",
    "certify_lqr",
    "certify_dob",
    "certify_sampled",
]

# A definite matrix must clear zero by this much after Jacobi scaling (unit diagonal): a hundred
# times the rounding error of a symmetric eigenvalue solve of these sizes.
STRICT = 1e-12
VERTICES = (-1.0, 1.0)


@dataclass(frozen=True)
class Check:
    """One eigenvalue test.

    ``margin`` is dimensionless: ``-max eig(D M D)`` for ``M < 0`` and ``min eig(D M D)`` for ``M > 0``,
    with ``D = diag(|M_ii|)^-1/2`` (the Jacobi scaling, which keeps the sign of every eigenvalue, as
    any congruence does, and makes the test independent of the user's units), ``1 - rho`` for a
    spectral radius. It holds when ``margin > 1e-12``.
    """

    name: str
    margin: float
    holds: bool


def vertex_label(F) -> str:
    """How a check names a value of the uncertainty: ``+1`` for one axis's ``F``, ``(+1, -1, ...)`` for a
    vertex of a tip-tilt mirror's several uncertain parameters."""
    if isinstance(F, tuple):
        return "(" + ", ".join(f"{v:+g}" for v in F) + ")"
    return f"{F:+g}"


def _negdef(name: str, M: np.ndarray) -> Check:
    """``M < 0`` with a margin relative to its own diagonal (Jacobi scaling)."""
    lam = jacobi_max_eig(M)
    return Check(name, -lam, bool(-lam > STRICT))


def _posdef(name: str, M: np.ndarray) -> Check:
    return _negdef(name, -M)


@dataclass(frozen=True, eq=False)
class LyapunovCertificate:
    """Lyapunov checks of the sampled loop at the nominal plant and every corner of its uncertainty,
    computed in numpy.

    Two kinds, one type: with ``P``, one matrix for every corner (``P > 0``, ``M_v' P M_v - P < 0``
    at each: a quadratic Lyapunov function of the uncertain loop, which the two-axis paper design
    finds by LMI); without, each corner's own ``P`` (each loop's stability; the spectrum design's,
    ``spectral_radius`` beside it, by corner, not part of ``holds``).
    """

    checks: tuple[Check, ...]
    P: np.ndarray | None = None
    spectral_radius: dict = field(default_factory=dict)

    @property
    def holds(self) -> bool:
        return all(c.holds for c in self.checks)


@dataclass(frozen=True)
class LqrCertificate:
    """Checks of the LQR gain and its cost bound ``trace((Q + K'RK) X)`` against ``gamma``."""

    checks: tuple[Check, ...]
    cost_bound: float
    cost_nominal: float
    gamma: float
    scale: float = 1.0
    """The factor ``c`` by which the solver's ``X`` was scaled to make it an exact bound."""

    @property
    def holds(self) -> bool:
        return all(c.holds for c in self.checks)

    @property
    def gamma_met(self) -> bool:
        return self.cost_bound < self.gamma


@dataclass(frozen=True)
class DobCertificate:
    """Checks of the observer LMIs, and the L2-Linf bound ``gamma sqrt(mu)`` against ``gamma``."""

    checks: tuple[Check, ...]
    mu: float
    gamma: float

    @property
    def holds(self) -> bool:
        return all(c.holds for c in self.checks)

    @property
    def l2linf_bound(self) -> float:
        return self.gamma * float(np.sqrt(max(self.mu, 0.0)))

    @property
    def gamma_met(self) -> bool:
        """The paper's form of (33), ``-I`` blocks, holds: the bound is at most ``gamma``."""
        return self.mu <= 1.0

    def warnings(self) -> tuple[str, ...]:
        """The level ``[observer] gamma`` asked for and not reached: certified stable, a promise unkept.

        A design warning, not a line beside "certified: yes": the certificate is of stability, and
        ``gamma`` is what the user asked of the disturbance-to-error gain.
        """
        if self.gamma_met:
            return ()
        return (
            f"the observer's L2-Linf bound gamma*sqrt(mu) = {self.l2linf_bound:.4g} exceeds [observer] gamma = "
            f"{self.gamma:g}: the estimate's error level asked for is not certified (its stability is); raise "
            "[observer] gamma to the bound, or change [observer] bandwidth",
        )


@dataclass(frozen=True)
class SampledLoopCertificate:
    """Spectral radius of the sampled loop at each uncertainty value.

    ``spectral_radius`` is of the whole loop, reference model included: the reference model drives
    the loop and is not driven by it, so its poles (``Phi_r``) are the loop's too, and they are the
    slowest in a good design. ``loop_spectral_radius`` is of the feedback alone, the error dynamics
    with the reference model's states removed: that is what the gains did.
    """

    Ts: float
    spectral_radius: dict[Any, float]  # by the uncertainty's value: F, or a tip-tilt vertex
    loop_spectral_radius: dict[Any, float] = field(default_factory=dict)
    # With [loop] sensors = "position" or "differenced": P > 0 and M' P M - P < 0 at each vertex, in numpy.
    lyapunov: tuple[Check, ...] = ()

    @property
    def checks(self) -> tuple[Check, ...]:
        return tuple(
            Check(f"rho(F={vertex_label(F)}) < 1", 1.0 - rho, rho < 1.0 - 1e-12)
            for F, rho in self.spectral_radius.items()
        ) + tuple(self.lyapunov)

    @property
    def rho(self) -> float:
        return max(self.spectral_radius.values())

    @property
    def holds(self) -> bool:
        return all(c.holds for c in self.checks)

    @property
    def loop_rho(self) -> float:
        """Spectral radius of the feedback loop alone (nan when not computed)."""
        return max(self.loop_spectral_radius.values()) if self.loop_spectral_radius else float("nan")

    @property
    def loop_time_constant(self) -> float:
        """Slowest time constant of the feedback loop, s: ``-Ts / ln(rho)`` (inf at rho >= 1, 0 at rho = 0)."""
        rho = self.loop_rho
        if not rho < 1:
            return float("inf")
        return 0.0 if rho == 0 else -self.Ts / float(np.log(rho))


def loop_states(ctrl: DobLqr) -> np.ndarray:
    """Indices of the certified loop's state (:func:`~lqrdob_casadi.loop.closed.closed_loop`) that are the feedback's.

    ``z = (x[, u_old], e_r, sigma, r_prev[, u_prev])``: ``e_r`` and ``r_prev`` evolve on their own
    (block triangular), so the loop's own modes are the eigenvalues of the rest (``u_old``, the
    plant's hold with a fractional latency, is the loop's).
    """
    if ctrl.ny != ctrl.nx:  # z = (x, e, e_r, sigma, r_prev[, u_prev]): controllers/measured.py
        from ..controllers.measured import MeasuredDobLqr
        from ..controllers.measured import loop_states as measured_states

        assert isinstance(ctrl, MeasuredDobLqr)
        return _past_hold(measured_states(ctrl), ctrl.nx, ctrl.nu, ctrl.fraction)
    nx, nu = ctrl.nx, ctrl.nu
    idx = [*range(nx), *range(2 * nx, 2 * nx + nu)] + ([*range(2 * nx + 2 * nu, 2 * nx + 3 * nu)] if ctrl.delay else [])
    return _past_hold(np.array(idx), nx, nu, ctrl.fraction)


def _past_hold(idx: np.ndarray, nx: int, nu: int, fraction: float) -> np.ndarray:
    """``idx`` of a loop without ``u_old`` moved past it, and ``u_old`` kept (a fractional latency)."""
    if fraction == 0.0:
        return idx
    return np.concatenate([idx[idx < nx], np.arange(nx, nx + nu), idx[idx >= nx] + nu])


def certify_lqr(axis: Plant, Q: np.ndarray, R: np.ndarray, lqr: LqrDesign, gamma: float) -> LqrCertificate:
    """Check the LQR certificate ``(K, X)`` and compute the cost bound and the nominal cost."""
    K, X, G = lqr.K, lqr.X, lqr.G
    checks = [_posdef("X > 0", X)]
    Ts = lqr.Ts  # None: the continuous LMI's certificate
    # The optimum makes the cost LMI "decrease + G <= 0" tight, so the solver leaves it off by its
    # own tolerance. Instead of trusting that, scale X by the smallest c with c*decrease + G <= 0,
    # which numpy finds from the strict decrease: c X is then an exact gramian bound.
    c = 0.0
    for F in axis.vertices():
        if Ts is not None:
            Phi, Gam = zoh(axis.A(F), axis.B(F), Ts)
            Acl = Phi + Gam @ K
            decrease = Acl @ X @ Acl.T - X
        else:
            Acl = axis.A(F) + axis.B(F) @ K
            decrease = Acl @ X + X @ Acl.T
        check = _negdef(f"decrease(F={vertex_label(F)}) < 0", decrease)
        checks.append(check)
        if check.holds:
            c = max(c, float(sla.eigh(G, -(decrease + decrease.T) / 2, eigvals_only=True).max()))
        else:
            c = float("inf")
    if Ts is not None:
        Qd, Rd, Nd = zoh_cost(axis.A1, axis.B1, Q, R, Ts)
        W = np.block([[Qd, Nd], [Nd.T, Rd]])
        IK = np.vstack([np.eye(axis.nx), K])
        Wcl = IK.T @ W @ IK
        Phi, Gam = zoh(axis.A1, axis.B1, Ts)
        Acl = Phi + Gam @ K
        nominal = _dlyap_cost(Acl, G, Wcl)
    else:
        Wcl = Q + K.T @ R @ K
        nominal = _clyap_cost(axis.A1 + axis.B1 @ K, G, Wcl)
    return LqrCertificate(tuple(checks), c * float(np.trace(Wcl @ X)), nominal, float(gamma), c)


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


def phi_matrix(axis: Axis, ref: ReferenceModel, K, L, P1, P2, P3, F: float, mu: float = 1.0) -> np.ndarray:
    """``Phi`` of eq. (31) at uncertainty ``F``: ``[[P~Ae + Ae'P~, P~De], [*, -mu I]]``.

    ``Ae, De`` are those of eq. (27) with the disturbance channel ``d'`` (docs/paper-notes.md); ``mu = 1`` is the
    paper's form. The ``Ce'Ce`` term of the printed (31) is left out (see :mod:`.dob`).
    """
    nx, nw = axis.nx, axis.nw
    dA = F * (axis.D2 @ axis.E1)
    B1, Z = axis.B1, np.zeros
    Ae = np.block([[axis.A1 + B1 @ K + dA, B1, dA], [-L @ dA, -L @ B1, -L @ dA], [Z((nx, nx)), Z((nx, 1)), ref.Ar]])
    De = np.block(
        [[axis.Dw, Z((nx, 1)), Z((nx, 1))], [-L @ axis.Dw, np.eye(1), Z((1, 1))], [Z((nx, nw)), Z((nx, 1)), ref.Br]]
    )
    P = np.block([[P1, Z((nx, 1)), Z((nx, nx))], [Z((1, nx)), P2, Z((1, nx))], [Z((nx, nx)), Z((nx, 1)), P3]])
    top = P @ Ae + Ae.T @ P
    return np.block([[top, P @ De], [De.T @ P, -mu * np.eye(De.shape[1])]])


def certify_dob(axis: Axis, ref: ReferenceModel, K: np.ndarray, dob: DobDesign) -> DobCertificate:
    """Check ``P~ > 0``, ``Phi(F = -1, +1) < 0`` (eq. 31) and eq. (37) for the observer gain."""
    P1, P2, P3, L = dob.P1, dob.P2, dob.P3, dob.L
    checks = [_posdef("P1 > 0", P1), _posdef("P2 > 0", P2), _posdef("P3 > 0", P3)]
    for F in VERTICES:
        checks.append(_negdef(f"Phi(F={F:+g}) < 0", phi_matrix(axis, ref, K, L, P1, P2, P3, F, dob.mu)))
    CC = axis.C1.T @ axis.C1
    g2 = dob.gamma**2
    nx = axis.nx
    Z = np.zeros
    M37 = np.block([[CC - g2 * P1, Z((nx, 1)), CC], [Z((1, nx)), -g2 * P2, Z((1, nx))], [CC, Z((nx, 1)), CC - g2 * P3]])
    checks.append(_negdef("eq. (37) < 0", M37))
    return DobCertificate(tuple(checks), dob.mu, dob.gamma)


def certify_sampled(axis: Plant, ctrl: DobLqr) -> SampledLoopCertificate:
    """Spectral radius of the loop sampled at ``ctrl.Ts`` for ``F`` in ``{-1, 0, +1}``."""
    idx = loop_states(ctrl)
    rho, loop = {}, {}
    lyapunov: list[Check] = []
    for F in axis.vertices(nominal=True):
        M = closed_loop(axis, ctrl, F)
        rho[F] = float(np.max(np.abs(np.linalg.eigvals(M))))
        loop[F] = float(np.max(np.abs(np.linalg.eigvals(M[np.ix_(idx, idx)]))))
        if ctrl.ny != ctrl.nx:  # the estimator's loop, from the step's Jacobian: a Lyapunov certificate too
            lyapunov += lyapunov_checks(M, vertex_label(F))
    return SampledLoopCertificate(ctrl.Ts, rho, loop, tuple(lyapunov))


def lyapunov_checks(M: np.ndarray, label: str) -> list[Check]:
    """``P > 0`` and ``M' P M - P < 0``, ``P`` from ``M' P M - P = -I`` (scipy), both checked by eigenvalues.

    The margins are relative to ``P``'s scale: the smallest eigenvalue of ``P`` and of ``P - M' P M``
    over the largest of ``P``, all in the coordinates that balance ``M``.
    """
    # In balanced coordinates Mb = T^-1 M T (the states' units span decades); Pb certifies Mb, and
    # P = T^-T Pb T^-1 certifies M by congruence, so the checks are of the same inequality.
    M, _ = sla.matrix_balance(M, permute=False)
    P = sla.solve_discrete_lyapunov(M.T, np.eye(M.shape[0]))
    P = (P + P.T) / 2
    scale = float(np.max(np.abs(np.linalg.eigvalsh(P))))
    dec = P - M.T @ P @ M
    pos, neg = (float(np.linalg.eigvalsh(X).min()) / scale for X in (P, (dec + dec.T) / 2))
    return [Check(f"P(F={label}) > 0", pos, pos > 0), Check(f"M'PM - P (F={label}) < 0", neg, neg > 0)]
