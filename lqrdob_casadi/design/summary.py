"""What the design report shows, as one frozen dataclass: the human report formats it, JSON walks it.

``to_jsonable(design.summary())`` (:func:`lqrdob_casadi._json.to_jsonable`) is the JSON of
``lqrdob design --json``, key for key; a report formats the same object's attributes, so the two
cannot drift apart.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from .._json import FLAT, JSON
from ..modes import LqrKind, LqrSource, ObserverMethod
from .certify import Check
from .lqr import CrossChecks

if TYPE_CHECKING:
    from .pipeline import Design
    from .targets import WeightingSummary

__all__ = ["DesignSummary", "LqrCertificateSummary", "DobCertificateSummary", "FeedbackLoopSummary", "summarize"]


@dataclass(frozen=True)
class LqrCertificateSummary:
    """The LQR certificate as reported: its checks, and the cost bound against ``gamma``.

    ``bound_scale`` is the factor by which the solver's ``X`` was scaled to an exact bound.
    """

    holds: bool
    checks: tuple[Check, ...]
    cost_bound: float
    cost_nominal: float
    gamma: float
    gamma_met: bool
    bound_scale: float


@dataclass(frozen=True, eq=False)
class DobCertificateSummary:
    """The observer certificate as reported: its checks, the L2-Linf bound and the storage matrix blocks."""

    holds: bool
    checks: tuple[Check, ...]
    mu: float
    l2linf_bound: float
    gamma: float
    gamma_met: bool
    P1: np.ndarray
    P2: float
    P3: np.ndarray


@dataclass(frozen=True)
class FeedbackLoopSummary:
    """The feedback loop alone: the sampled loop with the reference model's states removed.

    ``slowest_time_constant_s`` is ``inf`` (``null`` in JSON) when the loop does not decay.
    """

    spectral_radius: float
    slowest_time_constant_s: float
    reference_model_spectral_radius: float


def _empty_when_none(value):
    # The report has always printed {} for a design without cross-checks; scripts may test for it.
    return {} if value is None else value


@dataclass(frozen=True, eq=False)
class DesignSummary:
    """Everything ``lqrdob design`` reports.

    Attributes
    ----------
    name : str
        The config's name.
    Ts : float
        Sample period, s.
    u_max : float
        Actuator limit, V (``inf``: none; ``null`` in JSON).
    lqr_method : LqrKind
    lqr_source : LqrSource
        Where the digits of ``K`` came from (the Riccati optimum, the certified nominal gain, the
        solver's synthesis, or given).
    observer_method : ObserverMethod
    K1, K2, K, L
        The gains (``K1, K, L`` as flat rows in JSON).
    observer_bandwidth : float
        ``L B1``, rad/s.
    certified : bool
    sampled_spectral_radius : float
        The worst over the uncertainty's values.
    sampled_spectral_radius_by_F : dict of str to float
        Keyed ``"-1"``, ``"+0"``, ``"+1"``.
    feedback_loop : FeedbackLoopSummary
    warnings : tuple of str
        Why the certified loop may still not do its job (:func:`lqrdob_casadi.design.pipeline.fitness_warnings`).
    lqr_certificate : LqrCertificateSummary
    dob_certificate : DobCertificateSummary
    cross_checks : CrossChecks or None
        ``{}`` in JSON when not computed.
    weighting : dict or None
        With ``[lqr] targets``: the weighting chosen for them (:meth:`TargetDesign.summary`).

    See Also
    --------
    summarize : builds it from a :class:`~lqrdob_casadi.design.pipeline.Design`.
    """

    name: str
    Ts: float
    u_max: float
    lqr_method: LqrKind
    lqr_source: LqrSource
    observer_method: ObserverMethod
    K1: np.ndarray = field(metadata=FLAT)
    K2: float
    K: np.ndarray = field(metadata=FLAT)
    L: np.ndarray = field(metadata=FLAT)
    observer_bandwidth: float
    certified: bool
    sampled_spectral_radius: float
    sampled_spectral_radius_by_F: dict[str, float]
    feedback_loop: FeedbackLoopSummary
    warnings: tuple[str, ...]
    lqr_certificate: LqrCertificateSummary
    dob_certificate: DobCertificateSummary
    cross_checks: CrossChecks | None = field(default=None, metadata={JSON: _empty_when_none})
    weighting: WeightingSummary | None = None


def summarize(d: Design) -> DesignSummary:
    """The report's view of a design (also :meth:`lqrdob_casadi.design.pipeline.Design.summary`)."""
    c = d.config
    lc, dc, sc = d.lqr_certificate, d.dob_certificate, d.sampled
    return DesignSummary(
        name=c.name,
        Ts=c.loop.Ts,
        u_max=c.loop.u_max,
        lqr_method=d.lqr.kind,
        lqr_source=d.lqr.source,
        observer_method=d.dob.method,
        K1=d.K1,
        K2=float(d.K2[0, 0]),
        K=d.K,
        L=d.L,
        observer_bandwidth=float((d.L @ d.axis.B1)[0, 0]),
        certified=d.certified,
        sampled_spectral_radius=sc.rho,
        sampled_spectral_radius_by_F={f"{F:+g}": v for F, v in sc.spectral_radius.items()},
        feedback_loop=FeedbackLoopSummary(
            spectral_radius=sc.loop_rho,
            slowest_time_constant_s=sc.loop_time_constant,
            reference_model_spectral_radius=float(
                np.max(np.abs(np.linalg.eigvals(np.eye(d.axis.nx) + d.controller.Phi_r_minus_I)))
            ),
        ),
        warnings=tuple(d.warnings),
        lqr_certificate=LqrCertificateSummary(
            holds=lc.holds,
            checks=lc.checks,
            cost_bound=lc.cost_bound,
            cost_nominal=lc.cost_nominal,
            gamma=lc.gamma,
            gamma_met=lc.gamma_met,
            bound_scale=lc.scale,
        ),
        dob_certificate=DobCertificateSummary(
            holds=dc.holds,
            checks=dc.checks,
            mu=dc.mu,
            l2linf_bound=dc.l2linf_bound,
            gamma=dc.gamma,
            gamma_met=dc.gamma_met,
            P1=d.dob.P1,
            P2=float(d.dob.P2[0, 0]),
            P3=d.dob.P3,
        ),
        cross_checks=d.cross_checks,
        weighting=None if d.weighting is None else d.weighting.summary(),
    )
