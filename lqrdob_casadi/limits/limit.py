"""The limit: the least residual any stabilising linear controller leaves within the targets, bracketed.

:func:`convex_limit` solves the program of :mod:`.program` on bases of growing level (each holds the
last, about twice its size) until doubling the basis moves the optimum by less than 1 % or the
largest level is reached, then checks the answer on the loop as it runs. It reports a bracket:

- ``achieved``: the residual of a controller that exists, the realised optimum at the converged
  level, its margins checked by the analysis of the sampled loop (:func:`~lqrdob_casadi.tuning.rule.evaluate`)
  and its residual by the prediction (and, in the comparison, by a simulation of the protocol);
- ``lower_bound``: the optimum of a relaxation of the same problem: the next level's basis, which
  holds every controller of this one, with the targets imposed only on the starting grid. No
  controller of the achieved basis, refined or not, does better. It is not a bound over every
  controller of infinite order: that the bracket has closed (``converged``: the relaxation on twice
  the basis within 1 % of ``achieved``) is the evidence that the gap to one is small. Where the
  relaxation comes out above ``achieved`` (by the solver's tolerance, about 1e-4) the bracket is
  closed at ``achieved``.

**What the limit rules out.** Every line is a pure sinusoid, and a perfect internal model would
remove it completely in the stationary metric. What stops a real controller is the time its
internal model takes to converge, which the protocol's record charges (the record after its settle
time, from rest), and the drift of the line, which ``line_drift`` charges (the worst residual over
the lines moved within ``+-delta``). The drift is charged on a grid of drifted spectra that starts
at ``0, +-delta/2, +-delta`` and grows: the achieved controller's settled residual is checked on
:data:`DRIFT_CHECK` drifts across the range, and the worst joins the program's cases until no drift
between them leaves more than the objective (a line between two narrow models is where a fixed
controller loses it).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import ScenarioError
from ..loop.frequency import default_frequencies
from ..loop.targets import Targets
from ..model.config import Config
from ..model.scenario import Scenario
from ..model.scenario.spectrum import check_spectral, spectral_lines, spectral_sources
from ..tuning.rule import Tuned, evaluate
from .basis import basis
from .maps import Maps
from .plant import centre, measured_plant
from .program import Components, Solution, realize, solve, target_use
from .record import noise_gram, stationary_rows

__all__ = ["ConvexLimit", "ConvexLimitSummary", "convex_limit", "DRIFT_POINTS"]

DRIFT_POINTS = (-1.0, -0.5, 0.0, 0.5, 1.0)  # the lines moved by these fractions of +-delta, to start
DRIFT_CHECK = 81  # the drift range checked on this many points; the worst joins the cases until none is worse
DRIFT_ROUNDS = 6
DRIFT_MAX_LEVEL = 1  # with a drift every pole pair is five, and each round a solve: the basis stops lower
BINDS = 0.99  # a target the solution uses this much of binds it
TOLERANCE = 0.01  # doubling the basis moves the optimum by less than this: converged
MAX_LEVEL = 3
CENTRE_BANDWIDTH = 0.01  # of the sample rate: the centre LQG's bandwidth (it only has to stabilise)
BASIS_BANDWIDTH = 0.1  # of the sample rate: the fastest real pole's corner


def _components(plant, scenario: Scenario, factor: float) -> Components:
    """Every sinusoid of the scenario's spectra, the lines' frequencies times ``factor``."""
    out: Components | None = None
    nw = plant.axis.nw
    for which in ("d", "w"):
        for spec, weights in spectral_sources(scenario, nw, which):
            f = np.array(spec.frequencies, dtype=float)
            n_lines = sum(1 for _, a in spec.lines if a > 0)
            f[:n_lines] *= factor
            c = Components(np.exp(2j * np.pi * f * plant.Ts), plant.continuous(f, weights), spec.power)
            out = c if out is None else out + c
    if out is None:
        return Components(np.zeros(0, complex), np.zeros((0, plant.n), complex), np.zeros(0))
    return out


def _grid(Ts: float, lines: list[float], drift: float) -> np.ndarray:
    """Where the targets are imposed: log-spaced to the Nyquist frequency, denser on each line's flanks."""
    near = [f * (1 + s * np.geomspace(1e-4, 0.3, 16)) for f in lines for s in (-1.0, 1.0)]
    near += [f * (1 + drift * np.array(DRIFT_POINTS)) for f in lines]
    g = np.concatenate([default_frequencies(Ts, 400, decades=5), *near])
    return np.unique(g[(g > 0) & (g < 0.5 / Ts)])


@dataclass(frozen=True)
class ConvexLimitSummary:
    """The ``limit`` of ``lqrdob jitter --json`` (rad, V, dB, samples).

    ``residual_rms`` equals ``achieved``; ``basis`` is the number of ``Q``'s coefficients at the
    achieved level, ``levels`` the optimum at each level solved, ``converged`` whether ``lower_bound``
    is within 1 % of ``achieved``; ``drift`` the line drift ``delta`` it holds over; ``drift_residuals`` the
    residual at each drift point (``drift_points``, fractions of ``delta``) the program charged, and
    ``drift_worst_checked`` the worst settled residual over :data:`DRIFT_CHECK` drifts across the range;
    ``target_use`` how much of each target the solution uses (``peak_sensitivity``, ``delay_margin``
    in the program's small-gain form, ``u_rms``; 1 on the bound) and ``binds`` those at 0.99 or more.
    """

    residual_rms: float
    achieved: float
    lower_bound: float
    simulated_residual_rms: float | None
    predicted_residual_rms: float
    u_rms: float
    peak_sensitivity_db: float
    delay_margin_samples: float
    meets_targets: bool
    drift: float
    drift_points: tuple[float, ...]
    drift_residuals: tuple[float, ...]
    drift_worst_checked: float
    target_use: dict[str, float]
    binds: tuple[str, ...]
    basis: int
    level: int
    levels: tuple[float, ...]
    converged: bool
    speed_sensor: str
    solve_s: float
    method: str


@dataclass(frozen=True, eq=False)
class ConvexLimit:
    """The limit's bracket, its controller and how it was found.

    Attributes
    ----------
    tuned : Tuned
        The achieved controller with its margins (full analysis grid) and predicted jitter.
    solution : Solution
        The program's answer at the converged level.
    lower_bound : float
        The relaxation's optimum, rad rms.
    levels : tuple of float
        The optimum (rad rms) at each level solved.
    """

    tuned: Tuned
    solution: Solution
    lower_bound: float
    levels: tuple[float, ...]
    level: int
    drift: float
    sensor: str
    solve_s: float
    drift_points: tuple[float, ...] = (0.0,)
    drift_worst_checked: float = 0.0
    target_use: dict[str, float] = field(default_factory=dict)
    simulated_residual_rms: float | None = None
    simulated_z: np.ndarray | None = field(default=None, repr=False)

    @property
    def controller(self):
        return self.tuned.controller

    @property
    def achieved(self) -> float:
        """The record residual the achieved controller leaves, rad rms: with a drift, the worst of the
        program's cases and of the settled residual checked across the whole range."""
        return max(math.sqrt(self.solution.value), self.drift_worst_checked)

    @property
    def residual_rms(self) -> float:
        return self.achieved

    def method(self) -> str:
        drift = f" worst over the lines moved by +-{self.drift:g}" if self.drift else ""
        reads = "the position alone" if self.sensor == "differenced" else "both states"
        return (
            f"convex program over every stabilising controller (Youla-Kucera around an LQG of the sampled "
            f"plant; Q of {self.solution.q.size} coefficients: FIR taps, real poles, pole pairs at each line "
            f"decaying in 50 ms to 50 s), minimising the protocol's record residual from rest (never below the "
            f"settled one){drift}, within peak |S|, the delay margin in small-gain form "
            f"|T| |1 - e^(-jw tau)| <= 1 and 4 u_rms <= u_max ({self.sensor} speed: the controller reads "
            f"{reads}); solved by Clarabel; lower bound: twice the basis, the targets on the grid only"
        )

    def summary(self) -> ConvexLimitSummary:
        an, pred = self.tuned.analysis, self.tuned.prediction
        return ConvexLimitSummary(
            residual_rms=self.achieved,
            achieved=self.achieved,
            lower_bound=self.lower_bound,
            simulated_residual_rms=self.simulated_residual_rms,
            predicted_residual_rms=pred.residual_rms,
            u_rms=self.solution.u_rms,
            peak_sensitivity_db=an.peak_sensitivity_db,
            delay_margin_samples=an.delay_margin_samples,
            meets_targets=self.tuned.feasible,
            drift=self.drift,
            drift_points=self.drift_points,
            drift_residuals=tuple(float(math.sqrt(v)) for v in self.solution.cases),
            drift_worst_checked=self.drift_worst_checked,
            target_use=dict(self.target_use),
            binds=tuple(k for k, v in self.target_use.items() if v >= BINDS),
            basis=int(self.solution.q.size),
            level=self.level,
            levels=self.levels,
            converged=self.lower_bound >= (1 - TOLERANCE) * self.achieved,
            speed_sensor=self.sensor,
            solve_s=self.solve_s,
            method=self.method(),
        )


def convex_limit(
    config: Config,
    scenario: Scenario,
    targets: Targets | None = None,
    *,
    settle: float = 2.0,
    drift: float = 0.0,
    sensor: str | None = None,
    max_level: int = MAX_LEVEL,
    rho_u: float = 0.0,
) -> ConvexLimit:
    """The bracketed limit of ``config``'s loop under ``scenario`` within ``targets`` (see the module).

    Parameters
    ----------
    config : Config
        The axis and the loop (``Ts``, ``u_max``, ``delay``).
    scenario : Scenario
        Its spectra and sensor noise; the record runs from ``settle`` to its ``duration``.
    targets : Targets, optional
        Default the rule's: 6 dB, one sample, ``4 u_rms <= u_max``.
    drift : float
        The lines' drift ``delta`` (a fraction) the residual is the worst over.
    sensor : str, optional
        ``"differenced"`` or ``"independent"``, overriding what the noise says.
    max_level : int
        The largest basis level tried (with a drift at most :data:`DRIFT_MAX_LEVEL`).
    rho_u : float
        Weight of the control's variance in the objective (0: the residual alone).
    """
    t0 = time.perf_counter()
    check_spectral(scenario)
    targets = Targets() if targets is None else targets
    if targets.peak_sensitivity_db is None or targets.delay_margin_samples is None:
        raise ScenarioError(
            "the convex limit holds a peak |S| and a delay margin: targets need peak_sensitivity_db and "
            f"delay_margin_samples; got {targets.table()}"
        )
    peak_db, delay_samples = targets.peak_sensitivity_db, targets.delay_margin_samples
    if not (math.isfinite(drift) and 0 <= drift < 0.5):
        raise ScenarioError(f"line_drift must be a fraction in [0, 0.5); got {drift!r}")
    lp = config.loop
    Ts = lp.Ts
    plant = measured_plant(config.axis, Ts, lp.delay, scenario.noise_std, sensor, speed=scenario.noise_speed)
    maps = Maps(centre(plant, CENTRE_BANDWIDTH / Ts))
    points = list(DRIFT_POINTS) if drift else [0.0]
    cases = [_components(plant, scenario, 1.0 + drift * p) for p in points]
    lines = spectral_lines(scenario)
    grid = _grid(Ts, lines, drift)
    # A drifting line is met by internal models across its range: the basis' pole pairs sit at the
    # lines moved by each starting drift point (one set at the line without a drift).
    poles_at = sorted({f * (1 + drift * p) for f in lines for p in points})
    settle_k = math.ceil(settle / Ts - 1e-9)
    end_k = math.floor(scenario.duration / Ts + 1e-9) + 1
    if end_k - settle_k < 2:
        raise ScenarioError(f"[scenario] duration {scenario.duration:g} s leaves no record after {settle:g} s")
    u_bound = lp.u_max / targets.u_peak_sigmas if math.isfinite(lp.u_max) else math.inf

    def at(level: int, refine: bool) -> Solution:
        return solve(
            maps,
            basis(level, Ts, poles_at, BASIS_BANDWIDTH / Ts),
            cases,
            grid,
            settle_k=settle_k,
            end_k=end_k,
            peak_db=peak_db,
            delay_samples=delay_samples,
            u_bound=u_bound,
            rho_u=rho_u,
            refine=refine,
        )

    # Each level's basis holds the last's, so each optimum is at most the last; stop when doubling
    # the basis moves it by less than TOLERANCE (or at max_level) and keep the last, the best.
    top = min(max_level, DRIFT_MAX_LEVEL) if drift else max_level
    sols = [at(0, True)]
    while len(sols) <= top:
        sols.append(at(len(sols), True))
        if abs(math.sqrt(sols[-1].value / sols[-2].value) - 1) < TOLERANCE:
            break
    level = len(sols) - 1
    sol = sols[-1]
    B = basis(level, Ts, poles_at, BASIS_BANDWIDTH / Ts)
    checked = np.linspace(-1.0, 1.0, DRIFT_CHECK) if drift else np.zeros(1)
    check_rows = [
        stationary_rows(maps, B, c.zeta, c.b, c.power, 0)
        for c in (_components(plant, scenario, 1.0 + drift * p) for p in checked)
    ]
    Gn = noise_gram(maps, B, 0)

    def settled(q: np.ndarray) -> np.ndarray:
        """The settled residual (rad^2) of ``q`` at each checked drift."""
        x = np.concatenate([[1.0], q])
        return np.array([float(np.sum((R @ x) ** 2) + x @ Gn @ x) for R in check_rows])

    worst = settled(sol.q)
    for _ in range(DRIFT_ROUNDS if drift else 0):
        over = worst > sol.value * (1 + 2 * TOLERANCE)
        if not over.any():  # no drift between the cases leaves more
            break
        # Every local peak above the objective joins the cases (the worst four).
        padded = np.concatenate([[-np.inf], worst, [-np.inf]])
        peak = over & (worst >= padded[:-2]) & (worst >= padded[2:])
        for k in np.flatnonzero(peak)[np.argsort(-worst[peak])][:4]:
            points.append(float(checked[k]))
            cases.append(_components(plant, scenario, 1.0 + drift * checked[k]))
        sol = at(level, True)
        worst = settled(sol.q)
    relaxed = at(level + 1, False)  # the lower bound: a longer basis, the targets on the grid only
    ctrl = realize(maps, B, sol.q, name="limit (convex)", u_max=lp.u_max)
    tuned = evaluate(config.axis, ctrl, scenario, targets, frequencies=default_frequencies(Ts))
    use = target_use(
        maps,
        B,
        sol,
        peak_db=peak_db,
        delay_samples=delay_samples,
        u_bound=u_bound,
    )
    # A 50 s internal model makes |S| peak within 1e-4 of its line, finer than any fixed grid: the
    # analysis refines its peaks, so its figure counts where it is the larger.
    found = 10 ** ((tuned.analysis.peak_sensitivity_db - peak_db) / 20)
    use["peak_sensitivity"] = max(use["peak_sensitivity"], found)
    return ConvexLimit(
        tuned,
        sol,
        math.sqrt(min(relaxed.value, sol.value)),
        tuple(math.sqrt(s.value) for s in sols),
        level,
        float(drift),
        plant.sensor,
        time.perf_counter() - t0,
        tuple(points),
        float(math.sqrt(worst.max())),
        use,
    )
