"""Every family's natural second knob searched: the one tuning rule over two knobs.

The one-knob rule (:mod:`.rule`) fixes each family's shape around its knob: the PID's integral
zero at ``wc / 10``, the resonant PID's peak filters at 5 % of the gain at crossover, ADRC's
``wo = 5 wc``, LQG's LQR gain the config's, DOB-LQR's observer at the config's
bandwidth. Issue 20 measured what that costs (the PID's fixed integral ratio 27 %), so a fair
comparison frees the natural second knob of each family
(:class:`~lqrdob_casadi.tuning.registry.SecondKnob`) and applies the same rule: the least
predicted residual within the targets.

**The search** is :func:`~.search.bracket_and_refine_2d`, the one the limit's two weights use
(:func:`~.limit.search_weights`): for each value of the second knob the first is bracketed and
refined to the constraint boundary exactly as the one-knob rule does (16 grid points, 0.1 % of the
knob), and the second knob is bracketed (:data:`OUTER_POINTS` over its range) and refined to
:data:`OUTER_RTOL` around the best. The one-knob optimum (the second knob at its default) is a
candidate too, so a two-knob row never leaves more than its one-knob row.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import ConfigError, ScenarioError
from ..loop.targets import Targets
from ..model.config import Config
from ..model.scenario import Scenario
from ..model.scenario.spectrum import check_spectral
from ..modes import Family
from .registry import FAMILIES, build, family_of
from .rule import GRID_POINTS, Tuned, evaluate, tune
from .search import bracket_and_refine_2d

__all__ = ["OUTER_POINTS", "OUTER_RTOL", "TwoKnobTuned", "tune_two_knobs"]

OUTER_POINTS = 6  # the second knob's bracketing grid over its range
OUTER_RTOL = 0.02  # the second knob's final bracket: its optimum is interior and flat


@dataclass(frozen=True, eq=False)
class TwoKnobTuned:
    """A controller at its two knobs, with its margins and predicted jitter.

    Attributes
    ----------
    tuned : Tuned
        The controller (its ``knob`` the first knob), margins, prediction and verdict.
    knob2 : float or None
        The second knob's value (None: the config's own, where the one-knob point won and the
        default is the design's, as LQG's LQR gain).
    knob2_name : str
        What the second knob is, with its unit.
    evaluations : int
        Controllers analysed by the search.
    """

    tuned: Tuned
    knob2: float | None
    knob2_name: str
    evaluations: int


def tune_two_knobs(
    family: Family | str,
    config: Config,
    *,
    K,
    L,
    scenario: Scenario | None = None,
    targets: Targets | None = None,
) -> TwoKnobTuned:
    """The controller of ``family`` whose two knobs give the least predicted jitter within ``targets``.

    Parameters
    ----------
    family : Family or str
        A family with a second knob (every family of
        :data:`~lqrdob_casadi.tuning.registry.FAMILIES` has one).
    config : Config
        The axis, the loop and, unless ``scenario`` is given, the scenario.
    K, L : arrays
        The config's designed LQR and observer gains, as for :func:`~.rule.tune`.
    scenario : Scenario, optional
        The spectral scenario to tune on (default the config's).
    targets : Targets, optional
        Default :class:`~.rule.Targets`\\ ().

    Returns
    -------
    TwoKnobTuned
        The best feasible pair; if none is feasible, the one-knob rule's fallback at the default.
    """
    targets = Targets() if targets is None else targets
    family = family_of(family)
    fam = FAMILIES[family]
    if fam.second is None:
        raise ConfigError(f"the {fam.name} family has no second knob")
    second = fam.second
    scenario = config.scenario if scenario is None else scenario
    if scenario is None:
        raise ScenarioError("tuning needs a scenario: the config has no [scenario] and none was given")
    check_spectral(scenario)
    ax = config.axis
    noise = scenario.sensor_noise(config.loop.Ts, ax.A1, ax.B1, ax.C1)  # the sensors as the scenario has them
    count = 0

    def at(k1: float, k2: float) -> tuple[Tuned, float | None]:
        nonlocal count
        count += 1
        c = build(family, config, float(k1), K=K, L=L, noise_std=noise, knob2=float(k2))
        return evaluate(config.axis, c, scenario, targets), float(k2)

    def cost(p: tuple[Tuned, float | None] | None) -> float:
        return p[0].prediction.residual_rms if p is not None and p[0].feasible else math.inf

    found, _ = bracket_and_refine_2d(
        at,
        cost,
        second.first_range or (fam.lo, fam.hi),
        (second.lo, second.hi),
        inner_points=GRID_POINTS,
        outer_points=OUTER_POINTS,
        outer_rtol=OUTER_RTOL,
    )
    one = tune(family, config, K=K, L=L, scenario=scenario, targets=targets)
    default = (one, second.default(config))
    best = default if found is None or cost(default) <= cost(found) else found
    return TwoKnobTuned(best[0], best[1], second.name, count)
