"""Design for frequency-domain targets: choose the scale on ``R`` that meets them with the best rejection.

``[lqr] targets = { peak_sensitivity_db = 6.0, delay_margin_samples = 1.0 }`` (any subset of
``peak_sensitivity_db``, ``delay_margin_samples``, ``disk_alpha``, ``crossover_hz_max``) makes the
design choose ``R = rho R_config``: the **smallest** ``rho`` whose sampled loop (with the config's
delay, at every vertex ``F = -1, 0, 1`` of the uncertainty) meets every target. The smallest is the
best low-frequency rejection because on this family the rejection gets monotonically better as
``R`` falls while the peak sensitivity rises and the margins shrink: ``R`` trades the two along one
axis. That is measured, not assumed: on the paper's axis ``|S|`` at 1 and 10 Hz, the peak ``|S|``,
the delay and disk margins and the crossover are each monotone in ``R`` over ``1e-4 .. 1e7``
(docs/analysis.md has the sweep), and the search itself checks it on a grid of one point a decade
before it bisects. The search runs on the nominal plant; the chosen design is checked at every vertex.
The rejection targets (``rejection_bandwidth_hz``, ``sensitivity_at``) do not bound ``R``: with one
set, :mod:`.reach` runs this search inside a small grid over the observer and the speed weight.

The search runs on the nominal Riccati gain of the same cost (:func:`~lqrdob_casadi.synthesis.lqr.
riccati_gain`: milliseconds, where an LMI takes a few hundred), bisecting ``log rho`` to 0.1 %; the
chosen ``R`` is then designed by the LMIs and certified as usual, and its loop is checked again
with the LMI's own gain (stepping ``rho`` up by 0.5 % until it passes, a few times at most).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from .._cache import Cache
from ..controllers.position import from_loop
from ..errors import ConfigError, DesignInfeasibleError
from ..loop.frequency import default_frequencies
from ..loop.margins import loop_margins
from ..loop.targets import UNSTABLE, UPPER, Targets, bound, loop_figures
from ..model.config import Config
from ..model.sampling import zoh, zoh_cost
from ..modes import ObserverMethod
from .bandwidth import bandwidth_gain, check_observer_pole
from .matching import match_reference

__all__ = [
    "CHOSEN",
    "TargetDesign",
    "WeightingSummary",
    "TargetsInfeasibleError",
    "cache_key",
    "choose_weighting",
    "figures_of",
    "targets_of",
]

DECADES = (-4, 8)  # the first search range of rho = R / R_config, in decades
FLOOR = -8  # how far the range widens downwards while the targets still hold at its lower end
REL_TOL = 1e-3  # bisection stops when the bracket on rho is this narrow (relative)
STEP_UP = 1.005  # how rho grows when the LMI's gain misses a target the Riccati gain met
MAX_STEPS = 20
N_FREQ = 400  # the search's grid: crossings and peaks are refined off-grid, so it need not be dense
# config -> (rho, at_bound, binding, below, (observer factor, speed factor)): one search per config and process
CHOSEN: Cache[tuple[float, bool, tuple, dict | None, tuple[float, float]]] = Cache("R chosen for the targets", 64)


class TargetsInfeasibleError(DesignInfeasibleError):
    """No scale on ``R`` meets the targets; ``best`` holds the best figure each target reached."""

    def __init__(self, message: str, *, best: dict, targets: dict):
        super().__init__(message)
        self.best = best
        self.targets = targets


def _worst(figs: list[dict]) -> dict:
    return {k: (max if k in UPPER else min)(f[k] for f in figs) for k in figs[0]}


def targets_of(config: Config) -> dict:
    """``config.lqr.targets``, which every function here needs set."""
    if config.lqr.targets is None:
        raise ConfigError("[lqr] targets: a design for targets needs the table set; got none")
    return config.lqr.targets


@dataclass(frozen=True)
class TargetDesign:
    """The weighting the targets chose and what the loop reached.

    Attributes
    ----------
    targets : dict
        As configured.
    R_config, R : float
        The config's ``R`` and the chosen one, ``rho R_config``.
    rho : float
    reached : dict
        The four target figures of the designed loop (worst over the uncertainty's vertices).
    binding : tuple of str
        The targets that fail just below the chosen ``R`` (0.1 % lower): those that stop it falling.
        For the delay margin this can be the whole-sample check rather than the phase-based figure.
    at_bound : bool
        ``rho`` is the search's lower end (the targets would allow an even lower ``R``).
    below : dict or None
        The four figures just below the chosen ``R`` (the search's failing end, nominal Riccati gain),
        where the binding targets fail; None when no target binds. A binding figure can jump there
        (the whole-sample delay check, a crossover that appears): ``reached`` alone would then show
        a delay margin of 2 samples binding a target of 1 with nothing to say why.
    knobs : (float, float)
        The factors on the config's observer bandwidth and speed weight ``Q[1, 1]`` the search chose
        (:mod:`.reach`; ``(1, 1)`` without a rejection target).
    """

    targets: dict
    R_config: float
    R: float
    rho: float
    reached: dict
    binding: tuple[str, ...]
    at_bound: bool
    below: dict | None = None
    knobs: tuple[float, float] = (1.0, 1.0)

    def summary(self) -> WeightingSummary:
        """What the reports show of it, with a one-line ``text``."""
        end = " (the search's lower end)" if self.at_bound else ""
        ko, ks = self.knobs
        knobs = (
            ""
            if self.knobs == (1.0, 1.0)
            else f", the observer at {ko:g} x and the speed weight at {ks:g} x the config's"
        )
        text = (
            f"R = {self.R:.4g} = {self.rho:.4g} x the config's {self.R_config:g}{end}{knobs}; reached "
            + ", ".join(f"{k} {self.reached[k]:.4g} (target {bound(k, v):g})" for k, v in self.targets.items())
            + (f"; binding: {', '.join(_binding_text(k, self.below) for k in self.binding)}" if self.binding else "")
        )
        return WeightingSummary(
            dict(self.targets),
            self.R_config,
            self.R,
            self.rho,
            dict(self.reached),
            self.binding,
            self.at_bound,
            text,
            None if self.below is None else dict(self.below),
            self.knobs,
        )


def _binding_text(k: str, below: dict | None) -> str:
    """A binding target with what its figure is just below the chosen ``R``: where it fails."""
    if below is None:
        return k
    v = below[k]
    why = ""
    if k == "delay_margin_samples" and math.isfinite(v) and v == int(v):
        # A whole number is the whole-sample check's: that many samples more keep the loop stable.
        n = int(v) + 1
        why = ": one more sample of delay destabilises the loop" if n == 1 else f": {n} more samples destabilise it"
    return f"{k} ({v:.4g} just below this R{why})"


@dataclass(frozen=True)
class WeightingSummary:
    """The weighting of a report (``weighting`` in ``lqrdob design --json``): the targets, the config's
    and the chosen ``R`` and their ratio ``R_scale``, the figures reached (by target name), the targets
    that bind, whether the search stopped at its end, the line the human report prints, and the
    figures just below the chosen ``R`` (``below``, None when no target binds), and the factors on the
    config's observer bandwidth and speed weight (``knobs``)."""

    targets: dict
    R_config: float
    R: float
    R_scale: float
    reached: dict
    binding: tuple[str, ...]
    at_bound: bool
    text: str
    below: dict | None = None
    knobs: tuple[float, float] = (1.0, 1.0)


def figures_of(config: Config, controller, vertices=None) -> dict:
    """The target figures of ``controller``'s loop, worst over ``vertices`` (default every vertex of ``F``)."""
    f = default_frequencies(config.loop.Ts, N_FREQ)
    lines = tuple((config.lqr.targets or {}).get("sensitivity_at", {}).get("hz", ()))
    out: list[dict] = []
    if controller is None:
        return dict(UNSTABLE)
    for F in config.axis.vertices(nominal=True) if vertices is None else vertices:
        a = loop_margins(config.axis, controller, F=F, frequencies=f, transfers=False)
        if not a.stable:
            return dict(UNSTABLE)
        out.append(loop_figures(a, lines))
    return _worst(out)


def _riccati_family(ax, Q, R, Ts):
    """``rho -> K``: the nominal sampled LQR gain for ``(Q, rho R)`` (:func:`riccati_gain`'s equations).

    The sampled cost is linear in the weights, so it is sampled once for ``Q`` and once for ``R``
    and combined: a search then needs no matrix exponential per step.
    """
    Ad, Bd = zoh(ax.A1, ax.B1, Ts)
    zero = np.zeros_like(R)
    Qq, Rq, Nq = zoh_cost(ax.A1, ax.B1, Q, zero, Ts)
    Qr, Rr, Nr = zoh_cost(ax.A1, ax.B1, np.zeros_like(Q), R, Ts)

    def gain(rho: float) -> np.ndarray:
        Qd, Rd, Nd = Qq + rho * Qr, Rq + rho * Rr, Nq + rho * Nr
        P = sla.solve_discrete_are(Ad, Bd, Qd, Rd, s=Nd)
        return -np.linalg.solve(Rd + Bd.T @ P @ Bd, Bd.T @ P @ Ad + Nd.T)

    return gain


def choose_weighting(
    config: Config, targets: dict | None = None
) -> tuple[float, dict, tuple[str, ...], bool, dict | None]:
    """``(rho, figures, binding, at_bound, below)``: the smallest scale on ``R`` whose loop (nominal
    Riccati gain) meets the targets, its figures, the targets that fail just below it, whether what
    stops ``R`` is the search's floor or a Riccati solve that fails below it rather than a target,
    and the figures just below it (None when no target binds or the Riccati solve failed there).
    ``targets`` (default the config's) are those the search meets: :mod:`.reach` passes the
    robustness targets alone, the figures keeping the config's lines.

    Raises
    ------
    TargetsInfeasibleError
        When even the largest ``R`` of the search misses a target, with the best figures reached.
    """
    ax, lc, Ts = config.axis, config.lqr, config.loop.Ts
    targets = targets_of(config) if targets is None else targets
    rule = Targets.of(targets)
    K1, K2 = match_reference(ax, config.ref)
    oc = config.observer
    L = oc.L if oc.method == ObserverMethod.GIVEN else bandwidth_gain(ax, oc.bandwidth)
    R0 = float(lc.R[0, 0])

    ctrl0 = from_loop(ax, config.ref, K1, K2, np.zeros((1, ax.nx)), L, config.loop)
    if oc.method != ObserverMethod.GIVEN:
        check_observer_pole(ax, oc.bandwidth, np.asarray(L), ctrl0.Gamma, Ts)
    gain = _riccati_family(ax, lc.Q, lc.R, Ts)

    def figures(log_rho: float) -> dict:
        # Only K moves with R: the sampled matrices of the controller are those of ctrl0.
        # The nominal plant only: the vertices are checked on the chosen design (design_for_targets).
        try:
            K = gain(10.0**log_rho)
        except (np.linalg.LinAlgError, ValueError):
            # A Riccati solve that fails this far out has no loop to offer: it meets no target.
            return dict(figures_of(config, None, vertices=()), riccati_failed=True)
        ctrl = dataclasses.replace(ctrl0, K=K)
        if ctrl.ny != ctrl.nx:  # [loop] sensors = "position": the estimator's poles follow K
            ctrl = ctrl.with_gains(K=K)
        return figures_of(config, ctrl, vertices=(0.0,))

    grid = np.arange(DECADES[0], DECADES[1] + 1, dtype=float)
    figs = [figures(g) for g in grid]
    # Where even the lowest R of the range meets the targets, they do not bind there: widen the
    # range downwards (four decades at a time) until one fails or the floor is reached.
    while rule.meets(figs[0]) and grid[0] > FLOOR:
        below = np.arange(max(grid[0] - 4, FLOOR), grid[0], dtype=float)
        figs = [figures(g) for g in below] + figs
        grid = np.concatenate([below, grid])
    ok = [rule.meets(f) for f in figs]
    if not ok[-1]:
        best = {k: (min if k in UPPER else max)(f[k] for f in figs) for k in targets}
        at_top = figs[-1]
        raise TargetsInfeasibleError(
            "no weighting meets [lqr] targets "
            + ", ".join(f"{k} {bound(k, v):g}" for k, v in targets.items())
            + f": scaling R = {R0:g} from 1e{DECADES[0]} to 1e{DECADES[1]} x, the best reached is "
            + ", ".join(f"{k} {best[k]:.4g}" for k in targets)
            + f" (at R = {R0 * 10.0 ** DECADES[1]:.3g}: "
            + ", ".join(f"{k} {at_top[k]:.4g}" for k in targets)
            + "); relax a target, lower the observer bandwidth or shorten Ts",
            best=best,
            targets=dict(targets),
        )
    # The lowest grid point from which every larger one meets the targets; bisect below it.
    i = len(ok) - 1
    while i > 0 and ok[i - 1]:
        i -= 1
    if i == 0:
        return float(10.0 ** grid[0]), figs[0], (), True, None  # at the floor: design_for_targets warns
    lo, hi, f_lo, f_hi = grid[i - 1], grid[i], figs[i - 1], figs[i]
    while (hi - lo) * math.log(10) > REL_TOL:
        mid = (lo + hi) / 2
        f_mid = figures(mid)
        if rule.meets(f_mid):
            hi, f_hi = mid, f_mid
        else:
            lo, f_lo = mid, f_mid
    # The targets that fail just below the chosen R are the ones that stop it there.
    binding = tuple(k for k in targets if not rule.only(k).meets(f_lo))
    failed = bool(f_lo.get("riccati_failed", False))
    just_below = None if failed else {k: float(f_lo[k]) for k in UNSTABLE}
    return float(10.0**hi), f_hi, binding, failed, just_below


def cache_key(config: Config) -> tuple:
    ax, lc, oc, lp = config.axis, config.lqr, config.observer, config.loop
    mats = (ax.A1, ax.B1, ax.D2, ax.E1, config.ref.Ar, config.ref.Br, lc.Q, lc.R)
    L = None if oc.L is None else np.asarray(oc.L).tobytes()
    init = lc.initial_error if isinstance(lc.initial_error, str) else np.asarray(lc.initial_error).tobytes()
    return (
        tuple(np.asarray(m, float).tobytes() for m in mats),
        lp.Ts,
        lp.delay,
        lp.fraction,  # the latency's fraction: the same whole part at 0.3 samples is another loop
        lp.sensors,
        lc.method,
        lc.robust,
        str(init),
        oc.method,
        oc.bandwidth,
        L,
        tuple(sorted((k, repr(v)) for k, v in targets_of(config).items())),
        config.solver,
    )
