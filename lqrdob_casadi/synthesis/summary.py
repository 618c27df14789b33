"""What the design report shows, as one frozen dataclass: the human report formats it, JSON walks it.

One axis: :class:`DesignSummary` (built by the pipeline); both axes of a tip-tilt mirror:
:class:`TipTiltSummary` (built by :func:`lqrdob_casadi.synthesis.tiptilt.summary`).

``to_jsonable(design.summary())`` (:func:`lqrdob_casadi._json.to_jsonable`) is the JSON of
``lqrdob design --json``, key for key; a report formats the same object's attributes, so the two
cannot drift apart.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._json import FLAT, JSON
from ..modes import LqrKind, LqrSource, ObserverMethod
from .certify import Check
from .lqr import CrossChecks
from .targets import WeightingSummary

__all__ = [
    "DesignSummary",
    "LqrCertificateSummary",
    "DobCertificateSummary",
    "FeedbackLoopSummary",
    "CertificateSummary",
    "TipTiltSummary",
]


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
    gamma_asked: bool = True  # False: [observer] gamma was left to its default, and unmet is no warning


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
        Why the certified loop may still not do its job (:func:`lqrdob_casadi.synthesis.bandwidth.fitness_warnings`).
    lqr_certificate : LqrCertificateSummary
    dob_certificate : DobCertificateSummary
    cross_checks : CrossChecks or None
        ``{}`` in JSON when not computed.
    weighting : dict or None
        With ``[lqr] targets``: the weighting chosen for them (:meth:`TargetDesign.summary`).

    See Also
    --------
    lqrdob_casadi.synthesis.pipeline.Design.summary : builds it.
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


@dataclass(frozen=True)
class CertificateSummary:
    """A group of checks in the report: whether all hold, how many, the smallest margin and where."""

    holds: bool
    checks: int
    smallest_margin: float
    smallest_at: str

    @classmethod
    def of(cls, checks) -> CertificateSummary:
        worst = min(checks, key=lambda c: c.margin)
        return cls(all(c.holds for c in checks), len(checks), float(worst.margin), worst.name)


@dataclass(frozen=True)
class TipTiltSummary:
    """What ``lqrdob design`` shows of a two-axis design; ``--json`` walks it."""

    name: str
    Ts: float
    u_max: float
    delay: int
    coupling: np.ndarray
    coupling_uncertainty: float
    corners: int
    K1: np.ndarray
    K2: np.ndarray
    K: np.ndarray
    L: np.ndarray
    observer_bandwidth_rad_s: np.ndarray
    R_scale: tuple[float, float]
    lqr_source: str
    lqr_certificate: CertificateSummary
    lyapunov_certificate: CertificateSummary
    sampled_spectral_radius: float
    certified: bool
