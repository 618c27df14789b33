"""The augmented LQG: the best vibration-model LQG whose lines settle in a given time, within the targets.

Until issue 29 this was the comparison's limit; it is the best of one model class, not of every
controller (that is :mod:`lqrdob_casadi.limits`), and is now the row ``lqg-augmented``: an LQG on an
*augmented* model of this plant, spectrum and sensor noise (the vibration-model LQG of
adaptive-optics tip-tilt control, e.g. Petit, Kulcsar, Conan et al.), whose weights are searched
until the sampled loop meets the rule's targets. Its two-weight search is also the spectrum
DOB-LQR's (:func:`search_weights`).

**The model** is :func:`~lqrdob_casadi.model.augmented.augmented_model`: the ZOH axis with a
resonator per vibration line, the floor's shaping filter, and the sensors as measured (a speed
differenced from the position carries nothing the position does not).

**The controller**: the current estimator (the sample just read is used) with the regulator gain
for ``E[p^2] + rho E[u^2]``, ``p`` the sampled position; with ``delay = 1`` it predicts one sample,
as the table's LQG does. Two weights are searched: ``rho``, and ``s``, the scale of the measurement
noise the filter assumes (``s V``; above 1 the filter trusts the sensors less, slower and with more
margin). For each ``s`` the ``rho`` of least predicted residual within the targets is found by
:func:`~lqrdob_casadi.tuning.search.bracket_and_refine`, and ``s`` by the same over its own
range. The residual is :func:`~lqrdob_casadi.analysis.jitter.predict_jitter` on the scenario's own
spectrum (the metric of every row), the margins those of ``analyze_loop``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

import casadi as ca
import numpy as np

from ..controllers.base import CDoc, Controller, saturate
from ..controllers.spectrum import current_estimate
from ..errors import ScenarioError
from ..loop.frequency import default_frequencies
from ..loop.targets import Targets
from ..model.augmented import AugmentedModel, augmented_model, filter_gain, regulator_gain
from ..model.config import Config
from ..model.scenario import Scenario
from .rule import Tuned, evaluate
from .search import bracket_and_refine_2d

__all__ = [
    "Limit",
    "LimitLqg",
    "jitter_limit",
    "limit_controller",
    "search_weight_pairs",
    "search_weights",
]

T = TypeVar("T")

RHO_RANGE, RHO_POINTS = (1e-20, 1e-6), 8  # rad^2 per V^2: from cheap control to a loop that barely acts
SCALE_RANGE, SCALE_POINTS = (1e-1, 1e4), 5  # the measurement-noise scale the filter assumes


@dataclass(frozen=True, eq=False)
class LimitLqg(Controller):
    """The augmented LQG as a controller of the comparison: ``u = K xf``, ``xf`` the filtered estimate.

    Attributes
    ----------
    K : (1, na) array
    M : (na, ny) array
    Phi, Gamma, Cm, select : arrays
        The augmented model and what is measured (:class:`AugmentedModel`).
    Cd : (1, na) array
        The disturbance estimate's row (the step's ``d_hat``).
    rho, scale : float
        The weights.
    """

    K: np.ndarray
    M: np.ndarray
    Phi: np.ndarray
    Gamma: np.ndarray
    Cm: np.ndarray
    select: np.ndarray
    Cd: np.ndarray
    rho: float
    scale: float

    @property
    def nc(self) -> int:
        return self.Phi.shape[0]

    def _step(self, x, r, s, *, sat: bool):
        na = self.nc
        Phi, Gam, K = ca.DM(self.Phi), ca.DM(self.Gamma), ca.DM(self.K)
        xp = s[:na]
        xf = current_estimate(self, x, xp)
        e1 = ca.DM.eye(na)[:, 0]
        d_hat = ca.mtimes(ca.DM(self.Cd), xf)
        if self.delay:
            xn = ca.mtimes(Phi, xf) + Gam * s[na]  # the estimate at the sample where u will act
            u_raw = ca.mtimes(K, xn - r * e1)
            u = saturate(u_raw, self.u_max, sat)
            return u, ca.vertcat(xn, u), d_hat, u_raw
        u_raw = ca.mtimes(K, xf - r * e1)
        u = saturate(u_raw, self.u_max, sat)
        return u, ca.mtimes(Phi, xf) + Gam * u, d_hat, u_raw

    def _c_doc(self) -> CDoc:
        raise NotImplementedError("the jitter limit is a yardstick, not generated as C")


def limit_controller(config: Config, model: AugmentedModel, rho: float, scale: float, *, K=None, M=None) -> LimitLqg:
    """The :class:`LimitLqg` of ``model`` at the weights ``(rho, scale)``, on ``config``'s loop.

    ``K`` and ``M``, if given, are :func:`regulator_gain` at ``rho`` and :func:`filter_gain` at
    ``scale`` (a search reuses each across the other weight).
    """
    lp = config.loop
    return LimitLqg(
        "limit (augmented LQG)",
        lp.Ts,
        lp.u_max,
        lp.delay,
        config.axis.nx,
        float(rho),
        "rho (rad^2/V^2)",
        regulator_gain(model, rho) if K is None else K,
        filter_gain(model, scale) if M is None else M,
        model.Phi,
        model.Gamma,
        model.Cm,
        model.select,
        model.Cd,
        float(rho),
        float(scale),
    )


@dataclass(frozen=True, eq=False)
class Limit:
    """The augmented LQG of least predicted residual within the targets, and how it was found.

    Attributes
    ----------
    tuned : Tuned
        The limit controller with its margins (full analysis grid) and predicted jitter.
    model : AugmentedModel
    evaluations : int
        Controllers analysed by the search.
    """

    tuned: Tuned
    model: AugmentedModel
    evaluations: int

    @property
    def controller(self) -> LimitLqg:
        assert isinstance(self.tuned.controller, LimitLqg)
        return self.tuned.controller

    @property
    def residual_rms(self) -> float:
        return self.tuned.prediction.residual_rms


def search_weights(
    config: Config,
    scenario: Scenario,
    targets: Targets,
    model: AugmentedModel,
    make: Callable[[float, float, np.ndarray, np.ndarray], Controller],
    *,
    settle: float | None = None,
) -> tuple[Tuned | None, int]:
    """The controller ``make(rho, scale, K, M)`` of least predicted residual within ``targets``, and the count.

    With ``settle`` (s) the residual is the protocol's record from rest
    (:func:`~lqrdob_casadi.analysis.jitter.record_residual`): a line estimate still converging when
    the record starts is charged for it, as the convex limit charges it.

    The search both weighted designs on the augmented model share (the limit here, the spectrum
    DOB-LQR of :mod:`lqrdob_casadi.spectral.search`): for each noise scale ``s`` the best ``rho`` is
    bracketed and refined (:func:`~lqrdob_casadi.tuning.search.bracket_and_refine`), and
    ``s`` by the same over the best ``rho``'s residual. ``K`` is :func:`regulator_gain` at ``rho``
    (computed once per ``rho``) and ``M`` :func:`filter_gain` at ``scale`` (once per scale). Each
    point is the H2-optimal pair for its weights; the targets are checked on the sampled loop as
    run (the delay included) by :func:`~lqrdob_casadi.tuning.rule.evaluate`, on its search grid.

    Returns
    -------
    best : Tuned or None
        The best point that meets the targets (None if none does).
    evaluations : int
        Controllers analysed.
    """

    def at(rho: float, scale: float, K: np.ndarray, M: np.ndarray) -> Tuned:
        return evaluate(config.axis, make(rho, scale, K, M), scenario, targets, settle=settle)

    def cost(t: Tuned) -> float:
        if not t.feasible:
            return math.inf
        return t.prediction.residual_rms if t.prediction.record_rms is None else t.prediction.record_rms

    def least_sensitive(seen: list[Tuned]) -> Tuned:  # no rho met the targets at this scale
        return min(seen, key=lambda t: t.analysis.peak_sensitivity_db)

    return search_weight_pairs(model, at, cost, least_sensitive)


def search_weight_pairs(
    model: AugmentedModel,
    at: Callable[[float, float, np.ndarray, np.ndarray], T],
    cost: Callable[[T], float],
    fallback: Callable[[list[T]], T],
) -> tuple[T | None, int]:
    """:func:`search_weights` for any judge of a point: ``at(rho, scale, K, M)`` judged, ``cost`` its
    residual (``inf`` where it misses the targets), ``fallback`` the point a scale stands for when no
    ``rho`` meets them. The two-axis co-design (:mod:`lqrdob_casadi.spectral.tiptilt`) judges
    its points on the coupled loop with this same search.
    """
    gains: dict[float, np.ndarray] = {}
    filters: dict[float, np.ndarray] = {}
    count = 0

    def point(rho: float, scale: float) -> T:
        nonlocal count
        count += 1
        if rho not in gains:
            gains[rho] = regulator_gain(model, rho)
        if scale not in filters:
            filters[scale] = filter_gain(model, scale)
        return at(rho, scale, gains[rho], filters[scale])

    searched = bracket_and_refine_2d(
        point,
        cost,
        RHO_RANGE,
        SCALE_RANGE,
        inner_points=RHO_POINTS,
        outer_points=SCALE_POINTS,
        inner_rtol=0.1,
        outer_rtol=0.25,
        fallback=fallback,
    )
    return searched[0], count


def jitter_limit(config: Config, scenario: Scenario, targets: Targets | None = None, **model_options) -> Limit:
    """Search the augmented LQG's ``(rho, scale)`` for the least predicted residual within ``targets``.

    The search is :func:`search_weights`; the result is analysed again on the full frequency grid.
    """
    targets = Targets() if targets is None else targets
    model = augmented_model(config.axis, scenario, config.loop.Ts, **model_options)

    def make(rho: float, scale: float, K: np.ndarray, M: np.ndarray) -> LimitLqg:
        return limit_controller(config, model, rho, scale, K=K, M=M)

    found, count = search_weights(config, scenario, targets, model, make)
    if found is None:
        raise ScenarioError("no augmented LQG meets the targets: the limit is undefined for this config")
    final = evaluate(config.axis, found.controller, scenario, targets, frequencies=default_frequencies(config.loop.Ts))
    return Limit(final, model, count)
