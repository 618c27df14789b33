"""The design pipeline: model matching, LQR by LMI, observer by LMI, certificates.

``design(config)`` runs steps 1-4 of the paper and checks every result with numpy; with
``strict=True`` (the default) it never returns a controller whose certificates fail.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass

import numpy as np

from .._digits import significant
from ..controllers.doblqr import DobLqr, discretize
from ..controllers.position import from_loop
from ..errors import (
    CertificateError,
    ConfigError,
    DesignInfeasibleError,
    LqrdobError,
    SampledLoopUnstableError,
    SolverFailedError,
)
from ..loop.targets import UPPER, Targets, bound
from ..model.axis import Axis, ReferenceModel
from ..model.config import Config
from ..modes import LqrKind, LqrSource, ObserverMethod
from .bandwidth import bandwidth_gain, check_observer_pole, design_warnings
from .certify import (
    Check,
    DobCertificate,
    LqrCertificate,
    SampledLoopCertificate,
    certify_dob,
    certify_lqr,
    certify_sampled,
)
from .dob import DobDesign, dob_lmi
from .lqr import CrossChecks, LqrDesign, RiccatiCheck, SampledRiccati, lqr_lmi, riccati_gain
from .matching import match_reference
from .reach import choose, knobbed, robust_gain_missed
from .summary import DesignSummary, DobCertificateSummary, FeedbackLoopSummary, LqrCertificateSummary
from .targets import (
    CHOSEN,
    MAX_STEPS,
    STEP_UP,
    TargetDesign,
    TargetsInfeasibleError,
    cache_key,
    figures_of,
    targets_of,
)

__all__ = [
    "Design",
    "DesignSummary",
    "design",
    "cross_checks",
    "match_reference",
    "lqr_lmi",
    "riccati_gain",
    "dob_lmi",
    "bandwidth_gain",
    "discretize",
    "DobLqr",
    "LqrKind",
    "LqrSource",
    "LqrDesign",
    "CrossChecks",
    "RiccatiCheck",
    "SampledRiccati",
    "ObserverMethod",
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
    controller : DobLqr
        The numbers of the controller step at ``Ts``.
    lqr_certificate, dob_certificate, sampled : certificates
    cross_checks : CrossChecks or None
        The Riccati cross-checks, when asked for (``design(..., cross_check=True)``).
    warnings : tuple of str
        Certified but unfit: the sample rate, the loop's speed, the observer bandwidth (rules in
        :func:`~lqrdob_casadi.synthesis.bandwidth.fitness_warnings`).
    """

    config: Config
    K1: np.ndarray
    K2: np.ndarray
    lqr: LqrDesign
    dob: DobDesign
    controller: DobLqr
    lqr_certificate: LqrCertificate
    dob_certificate: DobCertificate
    sampled: SampledLoopCertificate
    cross_checks: CrossChecks | None = None
    # With [lqr] targets: the weighting chosen for them (synthesis/targets.py TargetDesign), else None.
    weighting: TargetDesign | None = None
    warnings: tuple[str, ...] = ()
    """Why a certified controller may still not do its job; ``codegen`` repeats them.

    See :func:`lqrdob_casadi.synthesis.bandwidth.fitness_warnings`.
    """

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

    def summary(self) -> DesignSummary:
        """What ``lqrdob design`` reports; ``to_jsonable(d.summary())`` is its JSON."""
        d, c = self, self.config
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
                gamma_asked=c.observer.gamma_asked,
                P1=d.dob.P1,
                P2=float(d.dob.P2[0, 0]),
                P3=d.dob.P3,
            ),
            cross_checks=d.cross_checks,
            weighting=None if d.weighting is None else d.weighting.summary(),
        )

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
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        # Overflow and invalid-value warnings of numpy or scipy carry no advice of their own: a
        # non-finite intermediate surfaces as a failed certificate, which names the check.
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            if config.lqr.targets and config.lqr.method == LqrKind.SAMPLED:
                # Frequency-domain targets: choose R for them first, then design as below (synthesis/targets.py).
                # A config derived with another method (the baselines' given or continuous K) has no R to choose.
                return design_for_targets(config, strict=strict, cross_check=cross_check)
            result = _design(config, cross_check=cross_check)
        except (np.linalg.LinAlgError, ValueError, ArithmeticError) as exc:
            if isinstance(exc, LqrdobError):
                raise
            raise SolverFailedError(
                f"the design failed numerically ({type(exc).__name__}: {exc}); the axis' numbers span more than a "
                "double-precision design carries (docs/config.md gives the ranges it is tested on)"
            ) from None
    if strict:
        _raise_if_uncertified(result)
    return result


def _design(config: Config, *, cross_check: bool) -> Design:
    ax, ref, lc, oc = config.axis, config.ref, config.lqr, config.observer
    Ts = config.loop.Ts
    K1, K2 = (significant(M) for M in match_reference(ax, ref))
    kind = LqrKind(lc.method)
    # A given gain is analysed with the LMI of the loop it runs in: the sampled one.
    lqr = lqr_lmi(
        ax,
        lc.Q,
        lc.R,
        Ts=None if kind is LqrKind.CONTINUOUS else Ts,
        K=lc.K if kind is LqrKind.GIVEN else None,
        initial_error=lc.initial_error,
        robust=lc.robust,
        solver=config.solver,
    )
    K = lqr.K
    if oc.method != ObserverMethod.GIVEN:
        L = significant(bandwidth_gain(ax, oc.bandwidth))
    elif oc.L is None:  # the config parser requires it; a hand-built ObserverConfig may not have it
        raise ConfigError("[observer] method = 'given' needs L = [l1, l2, ...]; got none")
    else:
        L = oc.L
    ctrl = from_loop(ax, ref, K1, K2, K, L, config.loop)
    if oc.method != ObserverMethod.GIVEN:
        check_observer_pole(ax, oc.bandwidth, L, ctrl.Gamma, Ts)
    dob = dob_lmi(ax, ref, K, gamma=oc.gamma, L=L, method=oc.method, solver=config.solver)
    sampled = certify_sampled(ax, ctrl)
    dob_certificate = certify_dob(ax, ref, K, dob)
    return Design(
        config=config,
        K1=K1,
        K2=K2,
        lqr=lqr,
        dob=dob,
        controller=ctrl,
        lqr_certificate=certify_lqr(ax, lc.Q, lc.R, lqr, lc.gamma),
        dob_certificate=dob_certificate,
        sampled=sampled,
        cross_checks=cross_checks(config) if cross_check else None,
        warnings=design_warnings(config, L, sampled, lqr, dob_certificate),
    )


def _raise_if_uncertified(d: Design) -> None:
    if not d.sampled.holds:
        advice = (
            "the continuous LQR gain ignores the sample rate: use [lqr] method = 'sampled'"
            if d.lqr.kind is LqrKind.CONTINUOUS
            else "lower the observer bandwidth, soften Q relative to R, or shorten Ts"
        )
        raise SampledLoopUnstableError(
            f"the loop sampled at Ts = {d.sampled.Ts:g} s is unstable: spectral radius {d.sampled.rho:.6g} >= 1 "
            f"(K = {np.round(d.K, 6).tolist()}, L = {np.round(d.L, 6).tolist()}); {advice}"
        )
    failed = d.failed_checks()
    lqr_failed = [c for c in d.lqr_certificate.checks if not c.holds]
    if lqr_failed and not d.config.lqr.robust and np.any(d.axis.D2) and np.any(d.axis.E1):
        names = ", ".join(f"{c.name} (margin {c.margin:.3g})" for c in lqr_failed)
        raise CertificateError(
            "[lqr] robust = false designed the nominal gain, and the certificate checks it against the "
            f"uncertainty dA1 = D2 F E1, |F| <= 1, of [axis]: it fails there ({names}); set robust = true "
            "to design for the uncertainty, or give D2 and E1 the uncertainty the axis really has"
        )
    if failed:
        names = ", ".join(f"{c.name} (margin {c.margin:.3g})" for c in failed)
        raise CertificateError(
            f"the solver reported success but these certificate checks fail in numpy: {names}; the solver's "
            "solution (computed in balanced coordinates) is not strictly feasible in the user's units: lower "
            "[observer] bandwidth or soften the LQR weights, which move the loop away from the LMIs' boundary"
        )


def cross_checks(config: Config) -> CrossChecks:
    """The second-method checks the design report shows.

    - the continuous LMI without uncertainty vs ``solve_continuous_are`` (relative gain error);
    - the sampled LMI without uncertainty vs ``solve_discrete_are`` on the ZOH plant;
    - the continuous Riccati gain run at ``Ts``: its sampled spectral radius (unstable for the paper).
    """
    ax, lc, Ts = config.axis, config.lqr, config.loop.Ts
    nominal = Axis(ax.A1, ax.B1, ax.C1, 0 * ax.D2, 0 * ax.E1, ax.Dw, ax.state_names)
    checks = {}
    for key, T in (("continuous", None), ("sampled", Ts)):
        K_are, _ = riccati_gain(ax.A1, ax.B1, lc.Q, lc.R, Ts=T)
        try:
            K_lmi = lqr_lmi(nominal, lc.Q, lc.R, Ts=T, solver=config.solver, exact=False).K
        except (DesignInfeasibleError, SolverFailedError) as exc:
            checks[key] = RiccatiCheck(None, K_are, float("nan"), failed=str(exc))
            continue
        checks[key] = RiccatiCheck(K_lmi, K_are, float(np.abs(K_lmi - K_are).max() / np.abs(K_are).max()))
    K_c = checks["continuous"].K_riccati
    from ..model.sampling import zoh

    Phi, Gam = zoh(ax.A1, ax.B1, Ts)
    at_Ts = SampledRiccati(
        spectral_radius=float(np.max(np.abs(np.linalg.eigvals(Phi + Gam @ K_c)))),
        fastest_pole_rad_s=float(np.min(np.linalg.eigvals(ax.A1 + ax.B1 @ K_c).real)),
    )
    return CrossChecks(checks["continuous"], checks["sampled"], at_Ts, R=float(np.ravel(lc.R)[0]))


def design_for_targets(config: Config, *, strict: bool = True, cross_check: bool = False):
    """:func:`~lqrdob_casadi.synthesis.pipeline.design` with ``R`` chosen for ``config.lqr.targets``.

    Returns the certified :class:`~lqrdob_casadi.synthesis.pipeline.Design` of the chosen ``R``, its config
    carrying the chosen ``R`` (and the targets), and ``weighting`` the :class:`TargetDesign`.

    Raises
    ------
    TargetsInfeasibleError
        When no scale on ``R`` meets the targets (with the best figures reached), or when the LMI
        gain misses them after the steps up.
    """
    targets = dict(targets_of(config))
    R0 = float(config.lqr.R[0, 0])
    key = cache_key(config)
    rho, at_bound, binding, below, knobs = CHOSEN.get(key, lambda: choose(config))
    rho0, worst, base = rho, dict[str, float](), knobbed(config, *knobs)  # observer, speed weight: synthesis/reach.py
    for _ in range(MAX_STEPS):
        cfg = dataclasses.replace(base, lqr=dataclasses.replace(base.lqr, R=config.lqr.R * rho, targets=None))
        d = design(cfg, strict=strict, cross_check=cross_check)
        reached = figures_of(config, d.controller)  # config: its lines for sensitivity_at; the same axis and Ts
        if Targets.of(targets).meets(reached):
            break
        worst = {k: (max if k in UPPER else min)(worst.get(k, v), v) for k, v in reached.items()}
        rho *= STEP_UP
    else:
        msg = robust_gain_missed(targets, R0, rho0, rho / STEP_UP, binding, worst)
        raise TargetsInfeasibleError(msg, best=reached, targets=targets)
    CHOSEN.put(key, (rho, at_bound, binding, below, knobs))  # the R the steps up arrived at: the next call starts there
    choice = TargetDesign(targets, R0, R0 * rho, rho, reached, binding, at_bound, below, knobs)
    final_cfg = dataclasses.replace(cfg, lqr=dataclasses.replace(cfg.lqr, targets=targets))
    warn: tuple[str, ...] = ()
    if at_bound:
        warn = (
            f"[lqr] targets do not bind: R = {R0 * rho:.3g} ({rho:.0e} x the config's) still meets "
            + ", ".join(f"{k} {bound(k, v):g}" for k, v in targets.items())
            + "; the search stops there because a lower R gives a gain the double-precision design cannot carry "
            "(or a 1e-8 x R the loop would not need). Tighten the targets, or raise Q's weight on the error you "
            "want rejected",
        )
    # The warnings again with the targets in the config: its remedies then name what the targets did to R.
    again = design_warnings(final_cfg, d.L, d.sampled, d.lqr, d.dob_certificate)
    return dataclasses.replace(d, config=final_cfg, weighting=choice, warnings=again + warn)
