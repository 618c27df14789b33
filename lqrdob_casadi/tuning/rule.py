"""The one tuning rule for every family: the knob of least predicted residual within the targets.

**Tuning rule** (the same for every family): over the family's one knob, minimise the predicted
residual rms subject to a stable loop, peak ``|S| <= 6 dB``, delay margin ``>= 1`` sample and the
control's predicted peak ``4 u_rms <= u_max`` (:class:`~lqrdob_casadi.loop.targets.Targets`, the
one rule of every loop's targets); the margins are those of
:func:`lqrdob_casadi.loop.margins.analyze_loop`, on the loop broken at the plant input. A log
grid brackets the knob's optimum and golden-section search refines it to the constraint boundary
(:func:`~lqrdob_casadi.tuning.search.bracket_and_refine`), not to the nearest grid point.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from ..analysis.jitter import JitterPrediction, predict_jitter, record_residual, shared_input_loop
from ..controllers.base import Controller
from ..errors import ScenarioError
from ..loop.frequency import default_frequencies
from ..loop.margins import LoopAnalysis, analyze_loop
from ..loop.targets import Targets, loop_figures
from ..model.config import Config
from ..model.scenario import Scenario
from ..model.scenario.spectrum import check_spectral
from ..modes import Family
from .registry import FAMILIES, build, family_of
from .search import bracket_and_refine

__all__ = ["GRID_POINTS", "Targets", "Tuned", "evaluate", "tune"]

GRID_POINTS = 16  # log grid over each family's knob range, to bracket the optimum
# Frequency grid of the margins during the search, four decades below Nyquist: crossings and peaks
# are refined on the exact response anyway, and each point near a plant mode costs an expm.
ANALYSIS_POINTS, ANALYSIS_DECADES = 250, 4.0


@dataclass(frozen=True, eq=False)
class Tuned:
    """A controller at its knob, with its margins and predicted jitter.

    Attributes
    ----------
    controller : Controller
    analysis : LoopAnalysis
    prediction : JitterPrediction
    feasible : bool
        Whether it meets the targets.
    violations : tuple of str
        The targets it misses (empty when feasible).
    """

    controller: Controller
    analysis: LoopAnalysis
    prediction: JitterPrediction
    feasible: bool
    violations: tuple[str, ...]

    @property
    def name(self) -> str:
        return self.controller.name


def evaluate(
    axis, controller: Controller, scenario: Scenario, targets: Targets, *, frequencies=None, settle: float | None = None
) -> Tuned:
    """Margins, predicted jitter and the targets' verdict for one controller; with ``settle`` (s) the
    prediction's ``record_rms`` too (:func:`~lqrdob_casadi.analysis.jitter.record_residual`)."""
    loop = shared_input_loop(axis, controller)
    f = (
        default_frequencies(controller.Ts, ANALYSIS_POINTS, decades=ANALYSIS_DECADES)
        if frequencies is None
        else frequencies
    )
    an = analyze_loop(loop, f)
    pred = predict_jitter(loop, scenario)
    if settle is not None:
        pred = dataclasses.replace(pred, record_rms=record_residual(loop, scenario, settle))
    bad = targets.unstable(an.spectral_radius) if not an.stable else targets.misses(loop_figures(an))
    bad += targets.u_misses((pred.u_rms,), controller.u_max)
    return Tuned(controller, an, pred, not bad, tuple(bad))


def tune(
    family: Family | str,
    config: Config,
    *,
    K,
    L,
    scenario: Scenario | None = None,
    targets: Targets | None = None,
    lo: float | None = None,
    hi: float | None = None,
) -> Tuned:
    """The controller of ``family`` whose knob gives the least predicted jitter within ``targets``.

    Parameters
    ----------
    family : str
        A key of :data:`lqrdob_casadi.tuning.registry.FAMILIES`.
    config : Config
        The axis, the loop (``Ts``, ``u_max``, ``delay``) and, unless ``scenario`` is given, the scenario.
    K, L : arrays
        The config's designed LQR and observer gains (LQG shares ``K``; DOB-LQR keeps ``L``).
    lo, hi : float, optional
        The knob's search range (default the family's).

    Returns
    -------
    Tuned
        The best feasible point; if none is feasible, the one that misses the targets least (its
        ``feasible`` is False and ``violations`` says why).
    """
    family = family_of(family)
    fam = FAMILIES[family]
    targets = Targets() if targets is None else targets
    scenario = config.scenario if scenario is None else scenario
    if scenario is None:
        raise ScenarioError("tuning needs a scenario: the config has no [scenario] and none was given")
    check_spectral(scenario)
    lo = fam.lo if lo is None else lo
    hi = fam.hi if hi is None else hi
    ax = config.axis
    noise = scenario.sensor_noise(config.loop.Ts, ax.A1, ax.B1, ax.C1)  # the sensors as the scenario has them

    def at(knob: float) -> Tuned:
        c = build(family, config, float(knob), K=K, L=L, noise_std=noise)
        return evaluate(config.axis, c, scenario, targets)

    def cost(t: Tuned) -> float:
        return t.prediction.residual_rms if t.feasible else math.inf

    best, points = bracket_and_refine(at, cost, lo, hi, points=GRID_POINTS)
    return best if best is not None else _best(points)


def _best(points: list[Tuned]) -> Tuned:
    ok = [p for p in points if p.feasible]
    if ok:
        return min(ok, key=lambda p: p.prediction.residual_rms)
    # None meets the targets: the one with the fewest violations, then the most sensitivity headroom.
    return min(points, key=lambda p: (len(p.violations), p.analysis.peak_sensitivity_db))
