"""The spectrum DOB-LQR's design: its observer from the scenario's spectrum, its two weights co-designed.

**The model.** :func:`~lqrdob_casadi.analysis.jitter_limit.augmented_model` of the scenario: the ZOH
axis, a resonator per spectral line whose free response decays in ``line_settling`` (default
0.5 s, so every line's estimate settles within a few seconds of record), the ``1/f^2`` floor's
shaping filter, the sensor noise as it is (a differenced speed carries nothing the position samples
do not, so the position alone is measured; a rate sensor is a measurement of its own).

**The gains at a weight pair** ``(rho, s)``: ``K`` is the plant block of the sampled LQR for
``E[p^2] + rho E[u^2]`` (:func:`~lqrdob_casadi.analysis.jitter_limit.regulator_gain`; the plant's
own Riccati equation, so ``K`` does not depend on the spectrum), and ``M`` the steady-state
current estimator (Kalman filter) for the process noise of the model and the measurement noise
``s V`` (:func:`~lqrdob_casadi.analysis.jitter_limit.filter_gain`). Each is H2-optimal for its
weight: together they would be the LQG of least ``E[p^2] + rho E[u^2]`` if the compensation were the
LQR's own feedforward ``Kd``; the paper's structure replaces it by the cancellation ``-Gamma^+ G eta``
(:mod:`~lqrdob_casadi.design.competitors.spectrum`), and :attr:`SpectrumDesign.feedforward_gap`
measures how far that is.

**Co-design** (the method): ``rho`` and ``s`` are searched together for the least predicted
residual (:func:`~lqrdob_casadi.analysis.jitter.predict_jitter`, the sampled position's rms on
the scenario's own spectrum and noise: the H2 norm of the loop from the shaped disturbance and the
noise to ``p``) subject to the rule's targets, peak ``|S| <= 6 dB``, delay margin ``>= 1`` sample and
``4 u_rms <= u_max``, checked on the sampled loop as it runs (with ``delay = 1`` the delayed,
predicting loop) by :func:`~lqrdob_casadi.analysis.jitter.evaluate`. The search is the limit's own
(:func:`~lqrdob_casadi.analysis.jitter_limit.search_weights`: bracket and refine ``rho`` for each
``s``, and ``s`` over the best ``rho``), so the two differ only in the compensation's structure.
This is not an LMI co-design: the LMIs of issue 20 would bound the H2 norm and the sensitivity
conservatively; here each weight pair is exactly optimal for its weights and the margins are
exact on the sampled loop, and the search ends on the constraint boundary.

**Certificate** (:func:`certify_spectrum_loop`): a discrete Lyapunov matrix ``P > 0`` with
``Acl' P Acl - P < 0`` for the sampled loop at ``F = -1, 0, +1``, checked by eigenvalues in numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..analysis.frequency import default_frequencies, sampled_loop
from ..analysis.jitter import Targets, Tuned, evaluate
from ..analysis.jitter_limit import (
    LINE_SETTLING,
    AugmentedModel,
    augmented_model,
    filter_gain,
    regulator_gain,
    search_weights,
)
from ..errors import ScenarioError
from ..model.axis import Axis
from ..model.config import Config
from ..model.sampling import zoh
from ..model.scenario import Scenario
from ._linalg import jacobi_max_eig
from .certify import STRICT, Check
from .competitors.spectrum import SpectrumDobLqr, cancellation_row
from .matching import match_reference

__all__ = [
    "LyapunovCertificate",
    "SpectrumDesign",
    "certify_spectrum_loop",
    "design_spectrum_dob",
    "lyapunov_checks",
    "spectrum_dob_lqr",
]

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

    The loop is :func:`~lqrdob_casadi.analysis.frequency.sampled_loop`'s, the controller's state
    space being its step's Jacobian: the loop that is analysed and simulated.
    """
    checks: list[Check] = []
    radius = {}
    for F in axis.vertices(nominal=True):
        Acl = sampled_loop(axis, controller, F=F).A_cl
        checks.extend(lyapunov_checks(Acl, f"F={F:+g}"))
        radius[F] = float(np.max(np.abs(np.linalg.eigvals(Acl))))
    return LyapunovCertificate(tuple(checks), radius)


@dataclass(frozen=True, eq=False)
class SpectrumDesign:
    """The co-designed spectrum DOB-LQR, how it was found, and its certificate.

    Attributes
    ----------
    tuned : Tuned
        The controller with its margins (full analysis grid) and predicted jitter.
    model : AugmentedModel
    evaluations : int
        Controllers analysed by the search.
    certificate : LyapunovCertificate
    Kd : (1, nf) array
        The LQR's optimal feedforward on the filter states at the chosen ``rho``: what the
        cancellation row ``-Gamma^+ G`` stands in for.
    """

    tuned: Tuned
    model: AugmentedModel
    evaluations: int
    certificate: LyapunovCertificate
    Kd: np.ndarray

    @property
    def controller(self) -> SpectrumDobLqr:
        assert isinstance(self.tuned.controller, SpectrumDobLqr)
        return self.tuned.controller

    @property
    def feedforward_gap(self) -> float:
        """``|Kd + Gamma^+ G| / |Kd|`` in the filter states' stationary covariance: 0 if the cancellation is optimal."""
        c = self.controller
        # Weigh each filter state by its open-loop stationary rms, so the gap is in volts of u, not units of eta.
        Ad, W = self.model.Phi[c.nx :, c.nx :], self.model.W[c.nx :, c.nx :]
        X = sla.solve_discrete_lyapunov(Ad, W)
        diff = self.Kd + c.Dplus
        return float(np.sqrt((diff @ X @ diff.T)[0, 0] / (self.Kd @ X @ self.Kd.T)[0, 0]))

    def as_dict(self) -> dict:
        c = self.controller
        return {
            "rho": c.rho,
            "noise_scale": c.scale,
            "speed_sensor": self.model.sensor,
            "evaluations": self.evaluations,
            "certificate_holds": self.certificate.holds,
            "feedforward_gap": self.feedforward_gap,
        }


def design_spectrum_dob(
    config: Config,
    scenario: Scenario | None = None,
    targets: Targets | None = None,
    *,
    line_settling: float = LINE_SETTLING,
    sensor: str | None = None,
) -> SpectrumDesign:
    """Co-design the spectrum DOB-LQR for ``scenario`` (default the config's) within ``targets``.

    Parameters
    ----------
    config : Config
    scenario : Scenario, optional
        Its spectra and sensor noise are the observer's model and the residual's metric.
    targets : Targets, optional
        Default the rule's: 6 dB, one sample, ``4 u_rms <= u_max``.
    line_settling : float
        Each line resonator's decay time constant, s.
    sensor : str, optional
        ``"differenced"`` or ``"independent"``, overriding what the noise says
        (:func:`~lqrdob_casadi.analysis.jitter_limit.speed_sensor`).

    Raises
    ------
    ScenarioError
        When the scenario is not spectral, has no sensor noise, or no weight pair meets the targets.
    """
    targets = Targets() if targets is None else targets
    scenario = config.scenario if scenario is None else scenario
    if scenario is None:
        raise ScenarioError("the spectrum DOB-LQR needs a [scenario] with d or w of kind 'psd' and sensor noise")
    if not (line_settling > 0 and np.isfinite(line_settling)):
        raise ScenarioError(f"line_settling must be a positive number of seconds; got {line_settling!r}")
    model = augmented_model(config.axis, scenario, config.loop.Ts, settling=line_settling, sensor=sensor)

    def make(rho: float, scale: float, K: np.ndarray, M: np.ndarray) -> SpectrumDobLqr:
        return spectrum_dob_lqr(config, model, rho, scale, K=K, M=M)

    found, count = search_weights(config, scenario, targets, model, make)
    if found is None:
        raise ScenarioError("no spectrum DOB-LQR meets the targets for this config")
    final = evaluate(config.axis, found.controller, scenario, targets, frequencies=default_frequencies(config.loop.Ts))
    c = final.controller
    assert isinstance(c, SpectrumDobLqr)
    Kd = regulator_gain(model, c.rho)[:, config.axis.nx :]
    return SpectrumDesign(final, model, count, certify_spectrum_loop(config.axis, c), Kd)
