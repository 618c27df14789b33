"""The paper's pipeline for both axes of a tip-tilt mirror: two inputs, two outputs, one controller.

On the coupled plant ``x' = A x + B (u + d)``, ``B = diag(B_tip, B_tilt) M``
(:class:`~lqrdob_casadi.model.tiptilt.TipTilt`):

1. **Model matching** against the decoupled reference model ``diag(Ar_tip, Ar_tilt)``:
   ``K1 = B^+ (Ar - A)``, ``K2 = B^+ Br``, checked exactly (:func:`.matching.match_reference`);
   with ``M`` invertible the matching is exact whenever each axis alone matches, and ``K1``, ``K2``
   undo the coupling.
2. **LQR by LMI**, sampled at ``Ts`` (:func:`.lqr.lqr_lmi`), ``Q = diag(Q_tip, Q_tilt)``,
   ``R = diag(R_tip, R_tilt)``, with a common ``X`` at every corner of the uncertainty: each axis's
   ``|F_i| <= 1`` and the coupling's ``+-coupling_uncertainty`` on ``m12, m21``. Each axis's ``R`` is
   the one its own ``[lqr] targets`` choose for it alone (synthesis/targets.py), so a decoupled mirror
   gets exactly its two one-axis gains.
3. **Observer**: ``L = W B^+`` with ``W = diag(wo_tip, wo_tilt)`` (each axis's ``[observer]
   bandwidth``), so ``L B = W``: each axis's disturbance estimate has its own bandwidth, the coupling
   undone by the pseudo-inverse.
4. **Certificates, checked in numpy**: the LQR's (cost decrease at every corner), the sampled loop's
   spectral radius at every corner and the nominal plant, and a common quadratic Lyapunov function
   of the whole sampled loop (plant, observer, LQR) at every corner, found by an LMI and checked
   with numpy: ``P > 0``, ``M_v' P M_v - P < 0``.

Not done for two inputs: the paper's continuous observer LMI (33)/(37). Its L2-Linf bound is
replaced by the sampled loop's Lyapunov certificate, which is stronger about the loop that runs (it
sees ``Ts`` and the delay) and says nothing about a disturbance-to-error bound.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from .._digits import significant
from ..controllers.doblqr import DobLqr, discretize
from ..errors import CertificateError, DesignInfeasibleError, SampledLoopUnstableError
from ..lmi.linalg import sym
from ..lmi.solver import LOCK, cached_problem, solve
from ..loop.closed import closed_loop
from ..model.tiptilt_config import TipTiltConfig
from .bandwidth import check_observer_pole
from .certify import (
    Check,
    LqrCertificate,
    LyapunovCertificate,
    SampledLoopCertificate,
    _negdef,
    _posdef,
    certify_lqr,
    certify_sampled,
    loop_states,
)
from .certify import vertex_label as _label
from .lqr import LqrDesign, lqr_lmi, riccati_gain
from .matching import match_reference
from .summary import CertificateSummary, TipTiltSummary
from .targets import TargetsInfeasibleError

__all__ = [
    "TipTiltDesign",
    "TipTiltSummary",
    "design_at",
    "design_tip_tilt",
    "observer_gain",
    "summary",
]

LMI_MARGIN = 1e-7  # M'PM - P <= -margin * trace(P)/n * I: strict, relative to P's own size
LYAPUNOV_ROUNDS = 3  # solves of the common Lyapunov LMI at most: the first coordinates, then refined


@dataclass(frozen=True, eq=False)
class TipTiltDesign:
    """A two-axis DOB-LQR and the certificates that back it.

    Attributes
    ----------
    config : TipTiltConfig
    K1, K2 : arrays
        Model-matching gains, ``(2, nx)`` and ``(2, 2)``.
    lqr : LqrDesign
    L : (2, nx) array
    controller : DobLqr
        One step for both axes (``nu = 2``): what the simulator runs and the C generator generates.
    lqr_certificate : LqrCertificate
    lyapunov : LyapunovCertificate
    sampled : SampledLoopCertificate
    R_scale : (float, float)
        The factor on each axis's ``[lqr] R`` its own targets chose (1 without targets).
    warnings : tuple of str
        Certified but perhaps unfit, as :class:`~lqrdob_casadi.synthesis.pipeline.Design` has them:
        the fitness rules are the one-axis loop's, so none yet.
    """

    config: TipTiltConfig
    K1: np.ndarray
    K2: np.ndarray
    lqr: LqrDesign
    L: np.ndarray
    controller: DobLqr
    lqr_certificate: LqrCertificate
    lyapunov: LyapunovCertificate
    sampled: SampledLoopCertificate
    R_scale: tuple[float, float] = (1.0, 1.0)
    warnings: tuple[str, ...] = ()

    @property
    def plant(self):
        return self.config.plant

    @property
    def K(self) -> np.ndarray:
        return self.lqr.K

    @property
    def certified(self) -> bool:
        return self.lqr_certificate.holds and self.lyapunov.holds and self.sampled.holds

    def failed_checks(self) -> list[Check]:
        return [c for c in (*self.lqr_certificate.checks, *self.lyapunov.checks, *self.sampled.checks) if not c.holds]

    def summary(self) -> TipTiltSummary:
        """What ``lqrdob design`` reports of it, as ``Design.summary`` does of one axis."""
        return summary(self)


def observer_gain(plant, bandwidths) -> np.ndarray:
    """``L = diag(bandwidths) B^+``: ``L B = diag(bandwidths)``, the least-norm gain that gives it.

    ``B = diag(b_tip, b_tilt) M`` with ``M`` invertible, so ``B^+ = M^-1 diag(b_tip^+, b_tilt^+)``
    exactly: the structural zeros stay zeros (a pseudo-inverse by SVD leaves 1e-17 in them, which
    would follow the machine's BLAS into the generated C).
    """
    Bd_plus = sla.block_diag(*(b.T / float((b.T @ b)[0, 0]) for b in (plant.tip.B1, plant.tilt.B1)))
    return np.diag(np.asarray(bandwidths, float)) @ np.linalg.solve(plant.coupling, Bd_plus)


def _axis_R(cfg) -> tuple[np.ndarray, float]:
    """An axis's ``R`` as its own ``[lqr] targets`` choose it (the one-axis design), and the factor."""
    if not cfg.lqr.targets:
        return cfg.lqr.R, 1.0
    from .pipeline import design

    d = design(cfg)
    return d.config.lqr.R, float(d.config.lqr.R[0, 0] / cfg.lqr.R[0, 0])


def design_tip_tilt(config: TipTiltConfig, *, strict: bool = True) -> TipTiltDesign:
    """The two-axis pipeline with both axes' ``R`` scaled up until the coupled loop meets the targets.

    The targets are the one-axis ``[lqr] targets`` (or :data:`.tiptilt_targets.DEFAULT_TARGETS`),
    held against the coupled loop as :mod:`.tiptilt_targets` says, at the nominal coupling and at
    every corner of ``[axis] coupling_uncertainty`` (:func:`.tiptilt_targets.coupling_corners`): the
    design knows ``M`` and leans on it, so its margins must hold for every coupling it claims to cover.
    ``R_scale`` of the result records the factor on each axis's ``[lqr] R``.

    Raises
    ------
    TargetsInfeasibleError
        When the targets still miss after :data:`.tiptilt_targets.MAX_STEPS` steps up.
    """
    from .tiptilt_targets import MAX_STEPS, STEP_UP, coupling_corners, loop_of, misses, targets_of

    targets, factor = targets_of(config), 1.0
    axis_R = (_axis_R(config.tip), _axis_R(config.tilt))  # each axis's own choice: once, not per step up
    for _ in range(MAX_STEPS):
        d = design_at(config, strict=strict, R_factor=factor, axis_R=axis_R)
        missed = [
            f"{m} (coupling {_label(F)})" if F != d.plant.nominal else m
            for F in coupling_corners(d.plant)
            for m in misses(loop_of(d.plant, d.controller, F), targets)
        ]
        if not missed:
            return d
        factor *= STEP_UP
    raise TargetsInfeasibleError(
        f"the two-axis loop misses the targets {targets.table()} with both axes' R scaled {factor / STEP_UP:.4g} "
        "times: " + "; ".join(missed),
        best={},
        targets=targets.table(),
    )


def design_at(
    config: TipTiltConfig, *, strict: bool = True, R_factor: float = 1.0, axis_R: tuple | None = None
) -> TipTiltDesign:
    """Run the two-axis pipeline (the module's docstring) once, at one scale on ``R``.

    Parameters
    ----------
    config : TipTiltConfig
    strict : bool
        Raise instead of returning a design whose certificates fail.
    R_factor : float
        A further factor on both axes' ``R`` (the margin-target search of the coupled loop).
    axis_R : ((R, scale), (R, scale)), optional
        Each axis's ``R`` as its own targets choose it and the factor on its ``[lqr] R`` (default:
        chosen here, by each axis's one-axis design).

    Raises
    ------
    MatchingError, DesignInfeasibleError
        From the steps.
    SampledLoopUnstableError, CertificateError
        When a certificate fails in numpy (``strict`` only).
    """
    plant, ref = config.plant, config.ref
    tip, tilt = config.axes
    Ts = config.loop.Ts
    (R_tip, s_tip), (R_tilt, s_tilt) = (_axis_R(tip), _axis_R(tilt)) if axis_R is None else axis_R
    Q = sla.block_diag(tip.lqr.Q, tilt.lqr.Q)
    R = sla.block_diag(R_tip, R_tilt) * R_factor
    K1, K2 = (significant(M) for M in match_reference(plant, ref))
    # Newton's iteration from the axes' own gains decoupled through M^-1 (each axis's loop as if alone):
    # two alike axes give the Riccati pencil every eigenvalue twice, which the Schur method cannot order.
    K_axes = [
        riccati_gain(c.axis.A1, c.axis.B1, c.lqr.Q, Rc * R_factor, Ts=Ts)[0] for c, Rc in ((tip, R_tip), (tilt, R_tilt))
    ]
    K0 = np.linalg.solve(plant.coupling, sla.block_diag(*K_axes))
    lqr = lqr_lmi(plant, Q, R, Ts=Ts, initial_error="identity", robust=True, solver=config.solver, K0=K0)
    L = significant(observer_gain(plant, (tip.observer.bandwidth, tilt.observer.bandwidth)))
    ctrl = discretize(plant, ref, K1, K2, lqr.K, L, Ts, u_max=config.loop.u_max, delay=config.loop.delay)
    ctrl = dataclasses.replace(ctrl, name="DOB-LQR (two-axis)")
    for i, cfg in enumerate(config.axes):  # each axis's sampled observer pole, 1 - (L Gamma)_ii, as for one axis
        check_observer_pole(cfg.axis, cfg.observer.bandwidth, L[i : i + 1], ctrl.Gamma[:, i : i + 1], Ts)
    sampled = certify_sampled(plant, ctrl)
    lyap = lyapunov_certificate(plant, ctrl, solver=config.solver) if sampled.holds else _unstable(sampled)
    d = TipTiltDesign(
        config=config,
        K1=K1,
        K2=K2,
        lqr=lqr,
        L=L,
        controller=ctrl,
        lqr_certificate=certify_lqr(plant, Q, R, lqr, tip.lqr.gamma),
        lyapunov=lyap,
        sampled=sampled,
        R_scale=(s_tip * R_factor, s_tilt * R_factor),
    )
    if strict:
        if not sampled.holds:
            raise SampledLoopUnstableError(
                f"the two-axis loop sampled at Ts = {Ts:g} s is unstable: spectral radius {sampled.rho:.6g} >= 1; "
                "lower the observer bandwidths, soften Q relative to R, or shorten Ts"
            )
        failed = d.failed_checks()
        if failed:
            names = ", ".join(f"{c.name} (margin {c.margin:.3g})" for c in failed)
            raise CertificateError(f"the two-axis design's certificate checks fail in numpy: {names}")
    return d


def _unstable(sampled: SampledLoopCertificate) -> LyapunovCertificate:
    return LyapunovCertificate((Check("a stable sampled loop to seek P for", -1.0, False),), P=np.zeros((0, 0)))


def _loop_matrices(plant, ctrl: DobLqr) -> list[tuple[object, np.ndarray]]:
    idx = loop_states(ctrl)
    return [(F, closed_loop(plant, ctrl, F)[np.ix_(idx, idx)]) for F in plant.vertices(nominal=True)]


def lyapunov_certificate(plant, ctrl: DobLqr, *, solver: str | None = None) -> LyapunovCertificate:
    """``P > 0`` with ``M_v' P M_v - P < 0`` at every corner ``v``, by LMI, checked in numpy.

    With one corner (a mirror without uncertainty) ``P`` solves the discrete Lyapunov equation
    ``M' P M - P = -I`` exactly. Otherwise the LMI is solved in the coordinates in which the
    nominal loop's Lyapunov solution has a unit diagonal (the loop's states span decades of scale).
    """
    loops = _loop_matrices(plant, ctrl)
    M0 = loops[0][1]
    n = M0.shape[0]
    P0 = sym(sla.solve_discrete_lyapunov(M0.T, np.eye(n)))
    if len(loops) == 1:
        return _checked(P0, loops)
    # The solver's answer can miss its own inequalities by its tolerance where the loop is slow (a
    # spectral radius near 1 leaves M'PM - P of order 1 - rho): then the coordinates are refined from
    # that answer, so its P has a unit diagonal, and the LMI solved again (as the observer LMIs are).
    T = np.diag(1.0 / np.sqrt(np.abs(np.diag(P0))))  # x = T z: P_z = T' P T
    cert = None
    for _ in range(LYAPUNOV_ROUNDS):
        P_new = _solve_lyapunov(T, loops, n, solver)
        cert = _checked(P_new, loops)
        if cert.holds:
            return cert
        T = np.diag(1.0 / np.sqrt(np.abs(np.diag(P_new))))
    assert cert is not None
    return cert


def _solve_lyapunov(T: np.ndarray, loops, n: int, solver) -> np.ndarray:
    """One solve of the common Lyapunov LMI in the coordinates ``x = T z``; ``P`` in the user's."""
    problem, par, P = cached_problem(("lyapunov", n, len(loops)), lambda: _lyapunov_problem(n, len(loops)))
    with LOCK:
        for p, (_, M) in zip(par, loops, strict=True):
            p.value = np.linalg.solve(T, M @ T)
        solve(
            problem,
            what="the sampled loop's common Lyapunov LMI",
            relax="the corners of the uncertainty have no common quadratic Lyapunov function: reduce "
            "coupling_uncertainty or the axes' D2 E1, or lower the observer bandwidths",
            solver=solver,
        )
        if P.value is None:
            raise DesignInfeasibleError("the solver returned no P for the common Lyapunov LMI despite its status")
        Pz = np.asarray(P.value, float)
    Ti = np.linalg.inv(T)
    return sym(Ti.T @ Pz @ Ti)


def _lyapunov_problem(n: int, n_vertices: int):
    import cvxpy as cp

    P = cp.Variable((n, n), symmetric=True)
    Ms = [cp.Parameter((n, n)) for _ in range(n_vertices)]
    t = cp.trace(P) / n
    cons = [P >> np.eye(n)]
    for M in Ms:
        # M'PM - P < 0 as its Schur complement, strict by a margin relative to P's size.
        cons.append(cp.bmat([[P - LMI_MARGIN * t * np.eye(n), M.T @ P], [P @ M, P]]) >> 0)
    return cp.Problem(cp.Minimize(cp.trace(P)), cons), Ms, P


def _checked(P: np.ndarray, loops) -> LyapunovCertificate:
    checks = [_posdef("P > 0", P)]
    checks += [_negdef(f"M'PM - P (F={_label(F)}) < 0", M.T @ P @ M - P) for F, M in loops]
    return LyapunovCertificate(tuple(checks), P=P)


def summary(d: TipTiltDesign) -> TipTiltSummary:
    """The report of ``d``."""
    p = d.plant
    return TipTiltSummary(
        name=d.config.name,
        Ts=d.config.loop.Ts,
        u_max=d.config.loop.u_max,
        delay=d.config.loop.delay,
        coupling=p.coupling,
        coupling_uncertainty=p.coupling_uncertainty,
        corners=len(p.vertices()),
        K1=d.K1,
        K2=d.K2,
        K=d.K,
        L=d.L,
        observer_bandwidth_rad_s=np.diag(d.L @ p.B1).copy(),
        R_scale=d.R_scale,
        lqr_source=d.lqr.source.value,
        lqr_certificate=CertificateSummary.of(d.lqr_certificate.checks),
        lyapunov_certificate=CertificateSummary.of(d.lyapunov.checks),
        sampled_spectral_radius=d.sampled.rho,
        certified=d.certified,
    )
