"""The spectrum DOB-LQR at a weight pair: its observer from the scenario's spectrum, its gains, its certificate.

The weights are co-designed by :func:`lqrdob_casadi.spectral.search.design_spectrum_dob`.

**The model.** :func:`~lqrdob_casadi.model.augmented.augmented_model` of the scenario: the ZOH
axis, a resonator per spectral line whose free response decays in ``line_settling`` (default
0.5 s, so every line's estimate settles within a few seconds of record), the ``1/f^2`` floor's
shaping filter, the sensor noise as it is (a differenced speed carries nothing the position samples
do not, so the position alone is measured; a rate sensor is a measurement of its own).

**The gains at a weight pair** ``(rho, s)``: ``K`` is the plant block of the sampled LQR for
``E[p^2] + rho E[u^2]`` (:func:`~lqrdob_casadi.model.augmented.regulator_gain`; the plant's
own Riccati equation, so ``K`` does not depend on the spectrum), and ``M`` the steady-state
current estimator (Kalman filter) for the process noise of the model and the measurement noise
``s V`` (:func:`~lqrdob_casadi.model.augmented.filter_gain`). Each is H2-optimal for its
weight: together they would be the LQG of least ``E[p^2] + rho E[u^2]`` if the compensation were the
LQR's own feedforward ``Kd``; the paper's structure replaces it by the cancellation ``-Gamma^+ G eta``
(:mod:`~lqrdob_casadi.controllers.spectrum`), and :attr:`SpectrumDesign.feedforward_gap`
measures how far that is.

**Certificate** (:func:`certify_spectrum_loop`): a discrete Lyapunov matrix ``P > 0`` with
``Acl' P Acl - P < 0`` for the sampled loop at ``F = -1, 0, +1``, checked by eigenvalues in numpy.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla

from .._digits import significant
from ..controllers.spectrum import SpectrumDobLqr, cancellation_row
from ..lmi.linalg import jacobi_max_eig
from ..loop.frequency import sampled_loop
from ..model.augmented import AugmentedModel, filter_gain, regulator_gain
from ..model.axis import Axis
from ..model.config import Config
from ..model.sampling import zoh
from ..model.tiptilt import TipTilt
from ..model.tiptilt_config import TipTiltConfig
from ..synthesis.certify import STRICT, Check, LyapunovCertificate, vertex_label
from ..synthesis.matching import match_reference
from ..synthesis.tiptilt_targets import loop_of

__all__ = [
    "NAME",
    "SpectrumWeights",
    "certify_spectrum_loop",
    "lyapunov_checks",
    "spectrum_dob_lqr",
]

NAME = "DOB-LQR (spectrum)"


def spectrum_dob_lqr(
    config: Config | TipTiltConfig,
    model: AugmentedModel,
    rho: float,
    scale: float,
    *,
    K=None,
    M=None,
    name: str = NAME,
) -> SpectrumDobLqr:
    """The :class:`SpectrumDobLqr` of ``model`` at the weights ``(rho, scale)`` on ``config``'s loop.

    ``K`` (the whole regulator gain on the augmented model, :func:`regulator_gain`; its plant block
    is used) and ``M`` (:func:`filter_gain`), if given, are reused by a search. A tip-tilt config
    gives the two-input controller of its coupled mirror (``model`` of that plant), matched to the
    decoupled reference model (``K1 = B^+ (Ar - A)``, ``K2 = B^+ Br``).
    """
    ax, lp = config.plant, config.loop
    nx = ax.nx
    K_full = regulator_gain(model, rho) if K is None else np.atleast_2d(K)
    M = filter_gain(model, scale) if M is None else M
    # Every number of the step to the controller's digits where it is made (lqrdob_casadi._digits;
    # significant digits, their entries being of different units), so the step that is certified,
    # simulated and generated as C is the same on every machine. ``model`` is rounded already.
    K1, K2 = (significant(G) for G in match_reference(ax, config.ref))
    Phi_r, Gamma_r = (significant(G) for G in zoh(config.ref.Ar, config.ref.Br, lp.Ts))
    return SpectrumDobLqr(
        name,
        lp.Ts,
        lp.u_max,
        lp.delay,
        nx,
        float(rho),
        "rho (rad^2/V^2)",
        np.atleast_2d(K1),
        np.atleast_2d(K2),
        significant(K_full[:, :nx]),
        significant(M),
        model.Phi,
        model.Gamma,
        model.Cm,
        model.select,
        significant(cancellation_row(model.Phi, model.Gamma, nx)),
        Phi_r,
        Gamma_r,
        float(rho),
        float(scale),
        fraction=lp.fraction,  # when the output is written: every loop of it sees it (its jitter model refuses it)
    )


@dataclass(frozen=True)
class SpectrumWeights:
    """What every summary of a co-designed spectrum DOB-LQR starts with, on one axis or two: its two
    weights (``rho`` on the control, the scale ``s`` on the sensor noise), the speed sensor and line
    width of its model, the controllers the search judged, and whether its certificate holds."""

    rho: float
    noise_scale: float
    speed_sensor: str
    line_settling: float
    evaluations: int
    certificate_holds: bool

    @staticmethod
    def of(controller: SpectrumDobLqr, model: AugmentedModel, evaluations: int, certificate) -> dict:
        """The fields of a design's summary that this names (to splat into a summary that extends it)."""
        return dict(
            rho=controller.rho,
            noise_scale=controller.scale,
            speed_sensor=model.sensor,
            line_settling=model.settling,
            evaluations=evaluations,
            certificate_holds=certificate.holds,
        )


def lyapunov_checks(Acl: np.ndarray, label: str) -> tuple[Check, Check]:
    """``(P > 0, Acl' P Acl - P < 0)`` for the ``P`` of ``Acl' P Acl - P = -I`` on the balanced ``Acl``."""
    Ab, _ = sla.matrix_balance(Acl, permute=False)
    # solve_discrete_lyapunov(a, q) solves a X a' - X + q = 0: a = Ab' gives Ab' P Ab - P = -I.
    P = sla.solve_discrete_lyapunov(Ab.T, np.eye(Ab.shape[0]))
    P = (P + P.T) / 2
    pos = -jacobi_max_eig(-P)
    dec = -jacobi_max_eig(Ab.T @ P @ Ab - P)
    return (
        Check(f"P > 0 ({label})", pos, bool(np.isfinite(pos) and pos > STRICT)),
        Check(f"Acl' P Acl - P < 0 ({label})", dec, bool(np.isfinite(dec) and dec > STRICT)),
    )


def certify_spectrum_loop(axis: Axis | TipTilt, controller: SpectrumDobLqr) -> LyapunovCertificate:
    """The :class:`LyapunovCertificate` of ``controller``'s sampled loop at every corner of the uncertainty.

    One axis: ``F`` in ``{-1, 0, +1}``, the loop :func:`~lqrdob_casadi.loop.frequency.sampled_loop`'s.
    A tip-tilt mirror: the nominal plant and every corner of its box (each axis's ``F_i`` and the
    coupling's ``+-``, :meth:`~lqrdob_casadi.model.tiptilt.TipTilt.vertices`), the loop
    :func:`~lqrdob_casadi.synthesis.tiptilt_targets.loop_of`'s. Either way the controller's state
    space is its step's Jacobian: the loop that is analysed and simulated. Each corner has its own
    ``P`` (a certificate of each loop's stability, not a common Lyapunov function).
    """
    checks: list[Check] = []
    radius = {}
    loops: list[tuple[Any, np.ndarray]]
    if isinstance(axis, TipTilt):
        loops = [(F, loop_of(axis, controller, F).A_cl) for F in axis.vertices(nominal=True)]
    else:
        loops = [(F, sampled_loop(axis, controller, F=F).A_cl) for F in axis.vertices(nominal=True)]
    for F, Acl in loops:
        checks.extend(lyapunov_checks(Acl, f"F={vertex_label(F)}"))
        radius[F] = float(np.max(np.abs(np.linalg.eigvals(Acl))))
    return LyapunovCertificate(tuple(checks), spectral_radius=radius)
