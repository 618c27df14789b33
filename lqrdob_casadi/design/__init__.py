"""The design pipeline: model matching, LQR by LMI, observer by LMI, certificates.

``design(config)`` runs steps 1-4 of the paper and checks every result with numpy; with
``strict=True`` (the default) it never returns a controller whose certificates fail.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..model.axis import Axis, ReferenceModel
from ..model.config import Config
from ..errors import CertificateError, ConfigError, SampledLoopUnstableError
from .certify import (
    Check,
    DobCertificate,
    LqrCertificate,
    SampledLoopCertificate,
    certify_dob,
    certify_lqr,
    certify_sampled,
)
from .controller import DiscreteController, closed_loop_matrix, discretize
from .dob import DobDesign, bandwidth_gain, dob_lmi
from .lqr import LqrDesign, lqr_lmi, riccati_gain
from .matching import match_reference

__all__ = [
    "Design",
    "design",
    "cross_checks",
    "match_reference",
    "lqr_lmi",
    "riccati_gain",
    "dob_lmi",
    "bandwidth_gain",
    "discretize",
    "closed_loop_matrix",
    "DiscreteController",
    "LqrDesign",
    "DobDesign",
    "Check",
    "LqrCertificate",
    "DobCertificate",
    "SampledLoopCertificate",
    "certify_lqr",
    "certify_dob",
    "certify_sampled",
]


@dataclass(frozen=True, eq=False)
class Design:
    """A designed controller and the certificates that back it.

    Attributes
    ----------
    config : Config
    K1, K2 : arrays
        Model-matching gains (Assumption 2).
    lqr : LqrDesign
    dob : DobDesign
    controller : DiscreteController
        The numbers of the controller step at ``Ts``.
    lqr_certificate, dob_certificate, sampled : certificates
    """

    config: Config
    K1: np.ndarray
    K2: np.ndarray
    lqr: LqrDesign
    dob: DobDesign
    controller: DiscreteController
    lqr_certificate: LqrCertificate
    dob_certificate: DobCertificate
    sampled: SampledLoopCertificate
    cross_checks: dict = field(default_factory=dict)
    # With [lqr] targets: the weighting chosen for them (design/targets.py TargetDesign), else None.
    weighting: object = None

    @property
    def axis(self) -> Axis:
        return self.config.axis

    @property
    def ref(self) -> ReferenceModel:
        return self.config.ref

    @property
    def K(self) -> np.ndarray:
        return self.lqr.K

    @property
    def L(self) -> np.ndarray:
        return self.dob.L

    @property
    def certified(self) -> bool:
        """Every certificate holds: LQR, observer and the sampled loop (the cost level is not one)."""
        return self.lqr_certificate.holds and self.dob_certificate.holds and self.sampled.holds

    def failed_checks(self) -> list[Check]:
        groups = (self.lqr_certificate.checks, self.dob_certificate.checks, self.sampled.checks)
        return [c for g in groups for c in g if not c.holds]


def design(config: Config, *, strict: bool = True, cross_check: bool = False) -> Design:
    """Run the design pipeline on a validated config.

    Parameters
    ----------
    config : Config
    strict : bool
        Raise instead of returning a design whose certificates fail.
    cross_check : bool
        Also compute the Riccati cross-checks (see :func:`cross_checks`).

    Raises
    ------
    MatchingError, ModelError, DesignInfeasibleError, SolverMissingError
        From the steps.
    SampledLoopUnstableError
        When the loop sampled at ``Ts`` is not asymptotically stable (``strict`` only).
    CertificateError
        When an LMI certificate fails the numpy check (``strict`` only).
    """
    if config.lqr.targets and config.lqr.method == "sampled":
        # Frequency-domain targets: choose R for them first, then design as below (design/targets.py).
        # A config derived with another method (the baselines' given or continuous K) has no R to choose.
        from .targets import design_for_targets

        return design_for_targets(config, strict=strict, cross_check=cross_check)

    ax, ref, lc, oc = config.axis, config.ref, config.lqr, config.observer
    Ts = config.loop.Ts
    K1, K2 = match_reference(ax, ref)
    kw = dict(initial_error=lc.initial_error, robust=lc.robust, solver=config.solver)
    if lc.method == "given":
        # The printed gain is analysed with the LMI of the loop it runs in: the sampled one.
        lqr = lqr_lmi(ax, lc.Q, lc.R, Ts=Ts, K=lc.K, **kw)
    else:
        lqr = lqr_lmi(ax, lc.Q, lc.R, Ts=Ts if lc.method == "sampled" else None, **kw)
    K = lqr.K
    L = oc.L if oc.method == "given" else bandwidth_gain(ax, oc.bandwidth)
    ctrl = discretize(ax, ref, K1, K2, K, L, Ts, config.loop.u_max, delay=config.loop.delay)
    if oc.method != "given":
        # L Gamma < 1 keeps the discrete observer pole 1 - L Gamma inside (0, 1): no ringing.
        LG = float((L @ ctrl.Gamma)[0, 0])
        if not 0 < LG < 1:
            raise ConfigError(
                f"[observer] bandwidth = {oc.bandwidth:g} rad/s is too fast for Ts = {Ts:g} s: the discrete "
                f"observer pole 1 - L Gamma = {1 - LG:.3g} must lie in (0, 1); keep the bandwidth well below "
                f"1/Ts = {1 / Ts:g} rad/s (default {2 * np.pi / Ts / 50:.4g})"
            )
    dob = dob_lmi(ax, ref, K, gamma=oc.gamma, L=L, method=oc.method, solver=config.solver)
    result = Design(
        config=config,
        K1=K1,
        K2=K2,
        lqr=lqr,
        dob=dob,
        controller=ctrl,
        lqr_certificate=certify_lqr(ax, lc.Q, lc.R, lqr, lc.gamma),
        dob_certificate=certify_dob(ax, ref, K, dob),
        sampled=certify_sampled(ax, ctrl),
        cross_checks=cross_checks(config) if cross_check else {},
    )
    if strict:
        _raise_if_uncertified(result)
    return result


def _raise_if_uncertified(d: Design) -> None:
    if not d.sampled.holds:
        advice = (
            "the continuous LQR gain ignores the sample rate: use [lqr] method = 'sampled'"
            if d.config.lqr.method == "continuous"
            else "lower the observer bandwidth, soften Q relative to R, or shorten Ts"
        )
        raise SampledLoopUnstableError(
            f"the loop sampled at Ts = {d.sampled.Ts:g} s is unstable: spectral radius {d.sampled.rho:.6g} >= 1 "
            f"(K = {np.round(d.K, 6).tolist()}, L = {np.round(d.L, 6).tolist()}); {advice}"
        )
    failed = d.failed_checks()
    if failed:
        names = ", ".join(f"{c.name} (margin {c.margin:.3g})" for c in failed)
        raise CertificateError(
            f"the solver reported success but these certificate checks fail in numpy: {names}; the "
            "problem is badly conditioned for the solver: rescale the axis' units or relax gamma"
        )


def cross_checks(config: Config) -> dict:
    """The second-method checks the design report shows.

    - the continuous LMI without uncertainty vs ``solve_continuous_are`` (relative gain error);
    - the sampled LMI without uncertainty vs ``solve_discrete_are`` on the ZOH plant;
    - the continuous Riccati gain run at ``Ts``: its sampled spectral radius (unstable for the paper).
    """
    ax, lc, Ts = config.axis, config.lqr, config.loop.Ts
    nominal = Axis(ax.A1, ax.B1, ax.C1, 0 * ax.D2, 0 * ax.E1, ax.Dw, ax.state_names)
    out = {}
    for key, T in (("continuous", None), ("sampled", Ts)):
        K_lmi = lqr_lmi(nominal, lc.Q, lc.R, Ts=T, solver=config.solver).K
        K_are, _ = riccati_gain(ax.A1, ax.B1, lc.Q, lc.R, Ts=T)
        out[key] = {
            "K_lmi": K_lmi.ravel().tolist(),
            "K_riccati": K_are.ravel().tolist(),
            "relative_error": float(np.abs(K_lmi - K_are).max() / np.abs(K_are).max()),
        }
    K_c = np.array(out["continuous"]["K_riccati"]).reshape(1, -1)
    from ..model.sampling import zoh

    Phi, Gam = zoh(ax.A1, ax.B1, Ts)
    out["continuous_riccati_at_Ts"] = {
        "spectral_radius": float(np.max(np.abs(np.linalg.eigvals(Phi + Gam @ K_c)))),
        "fastest_pole_rad_s": float(np.min(np.linalg.eigvals(ax.A1 + ax.B1 @ K_c).real)),
    }
    return out
