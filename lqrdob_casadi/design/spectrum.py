"""The spectrum DOB-LQR at a weight pair: its observer from the scenario's spectrum, its gains, its certificate.

The weights are co-designed by :func:`lqrdob_casadi.tuning.spectrum.design_spectrum_dob`.

**The model.** :func:`~lqrdob_casadi.design.augmented.augmented_model` of the scenario: the ZOH
axis, a resonator per spectral line whose free response decays in ``line_settling`` (default
0.5 s, so every line's estimate settles within a few seconds of record), the ``1/f^2`` floor's
shaping filter, the sensor noise as it is (a differenced speed carries nothing the position samples
do not, so the position alone is measured; a rate sensor is a measurement of its own).

**The gains at a weight pair** ``(rho, s)``: ``K`` is the plant block of the sampled LQR for
``E[p^2] + rho E[u^2]`` (:func:`~lqrdob_casadi.design.augmented.regulator_gain`; the plant's
own Riccati equation, so ``K`` does not depend on the spectrum), and ``M`` the steady-state
current estimator (Kalman filter) for the process noise of the model and the measurement noise
``s V`` (:func:`~lqrdob_casadi.design.augmented.filter_gain`). Each is H2-optimal for its
weight: together they would be the LQG of least ``E[p^2] + rho E[u^2]`` if the compensation were the
LQR's own feedforward ``Kd``; the paper's structure replaces it by the cancellation ``-Gamma^+ G eta``
(:mod:`~lqrdob_casadi.controllers.spectrum`), and :attr:`SpectrumDesign.feedforward_gap`
measures how far that is.

**Certificate** (:func:`certify_spectrum_loop`): a discrete Lyapunov matrix ``P > 0`` with
``Acl' P Acl - P < 0`` for the sampled loop at ``F = -1, 0, +1``, checked by eigenvalues in numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..controllers.spectrum import SpectrumDobLqr, cancellation_row
from ..loop.frequency import sampled_loop
from ..model.axis import Axis
from ..model.config import Config
from ..model.sampling import zoh
from ._linalg import jacobi_max_eig
from .augmented import AugmentedModel, filter_gain, regulator_gain
from .certify import STRICT, Check
from .matching import match_reference

__all__ = ["NAME", "LyapunovCertificate", "certify_spectrum_loop", "lyapunov_checks", "spectrum_dob_lqr"]

NAME = "DOB-LQR (spectrum)"


def spectrum_dob_lqr(
    config: Config, model: AugmentedModel, rho: float, scale: float, *, K=None, M=None, name: str = NAME
) -> SpectrumDobLqr:
    """The :class:`SpectrumDobLqr` of ``model`` at the weights ``(rho, scale)`` on ``config``'s loop.

    ``K`` (the whole regulator gain on the augmented model, :func:`regulator_gain`; its plant block
    is used) and ``M`` (:func:`filter_gain`), if given, are reused by a search.
    """
    ax, lp = config.axis, config.loop
    nx = ax.nx
    K_full = regulator_gain(model, rho) if K is None else np.atleast_2d(K)
    M = filter_gain(model, scale) if M is None else M
    K1, K2 = match_reference(ax, config.ref)
    Phi_r, Gamma_r = zoh(config.ref.Ar, config.ref.Br, lp.Ts)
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
        K_full[:, :nx],
        M,
        model.Phi,
        model.Gamma,
        model.Cm,
        model.select,
        cancellation_row(model.Phi, model.Gamma, nx),
        Phi_r,
        Gamma_r,
        float(rho),
        float(scale),
    )


@dataclass(frozen=True)
class LyapunovCertificate:
    """``P > 0`` and ``Acl' P Acl - P < 0`` for the sampled loop at each uncertainty value.

    ``P`` solves ``Acl' P Acl - P = -I`` in the loop's balanced coordinates (the states are rad, V
    and the filters' own units, orders of magnitude apart); a similarity keeps both tests' verdict.
    ``spectral_radius`` is reported beside them, not part of ``holds``.
    """

    checks: tuple[Check, ...]
    spectral_radius: dict[float, float]

    @property
    def holds(self) -> bool:
        return all(c.holds for c in self.checks)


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


def certify_spectrum_loop(axis: Axis, controller: SpectrumDobLqr) -> LyapunovCertificate:
    """The :class:`LyapunovCertificate` of ``controller``'s sampled loop for ``F`` in ``{-1, 0, +1}``.

    The loop is :func:`~lqrdob_casadi.loop.frequency.sampled_loop`'s, the controller's state
    space being its step's Jacobian: the loop that is analysed and simulated.
    """
    checks: list[Check] = []
    radius = {}
    for F in axis.vertices(nominal=True):
        Acl = sampled_loop(axis, controller, F=F).A_cl
        checks.extend(lyapunov_checks(Acl, f"F={F:+g}"))
        radius[F] = float(np.max(np.abs(np.linalg.eigvals(Acl))))
    return LyapunovCertificate(tuple(checks), radius)
