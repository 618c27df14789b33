"""A competitor's knob when the scenario has no spectrum to tune it on.

The jitter rule (:func:`lqrdob_casadi.tuning.rule.tune`) picks the knob with the least predicted
residual, which needs a disturbance spectrum. The paper's scenario has none (``d = sin t``), so
``--controller pid|adrc|lqg`` without ``--knob`` takes the **most aggressive knob that meets the
same margins**: peak ``|S|`` <= 6 dB and delay margin >= 1 sample (:class:`~lqrdob_casadi.loop.targets.Targets`), i.e.
the highest PID crossover, ADRC ``wc`` or LQG ``q`` whose sampled loop keeps them. That is the rule
the DOB-LQR design applies to its own ``[lqr] targets`` (the smallest ``R`` that meets them), so the
families are compared at the same robustness with the most low-frequency rejection it allows. The
control-effort target of the jitter rule (``4 u_rms <= u_max``) needs a spectrum and is not applied.

LQG's Kalman filter also needs the sensor noise it weighs; a scenario without ``noise`` gets
:data:`DEFAULT_POSITION_NOISE` on the position with the speed differenced from it (the
``paper-jitter`` preset's sensor), :func:`filter_noise`. The simulated run stays noiseless.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..controllers.base import Controller
from ..loop.margins import loop_margins
from ..loop.targets import Targets, loop_figures
from ..model.config import Config
from ..modes import Family
from .registry import FAMILIES, build, family_of
from .rule import GRID_POINTS

__all__ = [
    "AGGRESSIVE_UPWARD",
    "BISECTIONS",
    "DEFAULT_POSITION_NOISE",
    "MarginTuned",
    "filter_noise",
    "tune_for_margins",
]

DEFAULT_POSITION_NOISE = 1e-6  # rad rms a sample: the paper-jitter preset's position sensor (issue 15)


def filter_noise(config: Config, family: Family | str):
    """The sensor noise std a competitor is built for: the scenario's, or for an LQG on a 2-state
    axis whose scenario has none, 1 urad on the position and the speed differenced from it
    (``sqrt(2) 1e-6 / Ts``: the difference of two independent samples over ``Ts``, its std only: the
    LQG weighs both channels as today). A scenario's noise comes as its
    :class:`~lqrdob_casadi.model.scenario.noise.SensorNoise` (``noise.speed`` honoured)."""
    sc, ax = config.scenario, config.axis
    if sc is not None and sc.has_noise:
        return sc.sensor_noise(config.loop.Ts, ax.A1, ax.B1, ax.C1)
    noise = sc.noise_std if sc is not None else None
    if (
        family_of(family) is not Family.LQG
        or config.axis.nx != 2
        or (noise is not None and max(noise, default=0.0) > 0)
    ):
        return noise
    return (DEFAULT_POSITION_NOISE, math.sqrt(2.0) * DEFAULT_POSITION_NOISE / config.loop.Ts)


# Which way each family's knob makes the loop faster (DOB-LQR: a smaller R scale).
AGGRESSIVE_UPWARD = {
    Family.PID: True,
    Family.PID_RESONANT: True,
    Family.ADRC: True,
    Family.LQG: True,
    Family.DOB_LQR: False,
}
BISECTIONS = 12  # halvings of the log-interval between the last feasible and the first infeasible grid point


@dataclass(frozen=True)
class MarginTuned:
    """The knob chosen by the margin rule, with the margins its loop reaches.

    Attributes
    ----------
    controller : Controller
    knob : float
    peak_sensitivity_db, delay_margin_samples : float
    feasible : bool
        False when no knob in the family's range meets the targets (then the one that misses least).
    """

    controller: Controller
    knob: float
    peak_sensitivity_db: float
    delay_margin_samples: float
    feasible: bool


def tune_for_margins(family: str, config: Config, *, K, L, targets: Targets | None = None) -> MarginTuned:
    """The most aggressive knob of ``family`` whose loop meets ``targets``' margins (module docstring).

    Parameters
    ----------
    family : str
        A key of :data:`lqrdob_casadi.tuning.registry.FAMILIES`.
    config : Config
        The axis and the loop (``Ts``, ``u_max``, ``delay``).
    K, L : arrays
        The config's designed LQR and observer gains (LQG shares ``K``).
    targets : Targets, optional
        Default :class:`~lqrdob_casadi.loop.targets.Targets` (6 dB, 1 sample); the loop's targets
        alone (its control budget needs a predicted rms, which this rule has none of).

    Returns
    -------
    MarginTuned
    """
    targets = Targets() if targets is None else targets
    family = family_of(family)
    fam = FAMILIES[family]
    noise = filter_noise(config, family)
    up = AGGRESSIVE_UPWARD[family]

    def at(knob: float) -> MarginTuned:
        c = build(family, config, float(knob), K=K, L=L, noise_std=noise)
        a = loop_margins(config.axis, c, transfers=False)
        peak, dm = float(a.peak_sensitivity_db), float(a.delay_margin_samples)
        ok = bool(a.stable) and targets.meets(loop_figures(a))
        return MarginTuned(c, float(knob), peak, dm, ok)

    grid = np.geomspace(fam.lo, fam.hi, GRID_POINTS)
    if not up:
        grid = grid[::-1]  # from the gentlest knob to the most aggressive
    points = [at(k) for k in grid]
    feasible = [i for i, p in enumerate(points) if p.feasible]
    if not feasible:
        # None meets the margins: the one that misses them least, by how far the peak is over.
        return min(
            points,
            key=lambda p: (
                (p.peak_sensitivity_db - (targets.peak_sensitivity_db or 0.0))
                if math.isfinite(p.peak_sensitivity_db)
                else math.inf
            ),
        )
    i = feasible[-1]
    best = points[i]
    if i + 1 < len(points):  # the boundary lies between this grid point and the next: bisect in log
        lo, hi = math.log(best.knob), math.log(points[i + 1].knob)
        for _ in range(BISECTIONS):
            mid = at(math.exp(0.5 * (lo + hi)))
            if mid.feasible:
                best, lo = mid, math.log(mid.knob)
            else:
                hi = math.log(mid.knob)
    return best
