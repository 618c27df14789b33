"""The mirror's spread: the two-axis DOB-LQR and the one-axis pair, unchanged, on drawn mirrors.

``[robustness] coupling = s`` of a tip-tilt config: ``m12`` and ``m21`` are drawn independently and
uniformly in ``+-s`` about the model's (a mirror as built differs from the one identified). Each
axis is drawn too, from its own ``[robustness]`` (``K, a, b``, the lag, the entries: the one-axis
study's plant, :func:`~lqrdob_casadi.analysis.robust.engine.perturbed_axis`; the tip axis's draws
are the one-axis study's, the tilt axis's from a stream of its own, so the two axes of one mirror
differ); ``axes = False`` keeps them nominal (the coupling alone). The latency and ``F`` draws are
the one-axis study's alone: one interrupt runs both axes, and ``F`` scales a scenario this study
does not run. Each controller, as designed for the model, runs on each drawn mirror and is judged as
the design judges it (:func:`~lqrdob_casadi.synthesis.tiptilt_targets.misses`): stable, the targets
met, its multiloop disk margin.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ...loop.mimo import multiloop_disk_margin
from ...model.tiptilt import AXES
from ...synthesis.tiptilt_targets import loop_of, misses, targets_of

__all__ = ["CouplingRow", "CouplingStudy", "coupling_study", "drawn_mirror"]


@dataclass(frozen=True)
class CouplingRow:
    """One controller over the drawn couplings."""

    name: str
    stable_fraction: float
    targets_met_fraction: float
    alpha_min: float
    alpha_median: float


@dataclass(frozen=True)
class CouplingStudy:
    """The study: its spread, samples and seed, and a row per controller."""

    spread: float
    samples: int
    seed: int
    rows: tuple[CouplingRow, ...]
    axes_drawn: bool = False  # each axis drawn from its own [robustness] as well as the coupling


def drawn_mirror(config, index: int):
    """Sample ``index`` of each axis's ``[robustness]``, as a :class:`~lqrdob_casadi.model.tiptilt.TipTilt`
    with the model's coupling.

    Stream 0 for the tip axis (its draws are `lqrdob robust`'s on its own config), 1 for the tilt axis:
    two axes built alike are not alike, so the tilt is not the tip drawn twice.
    """
    from .engine import perturbed_axis

    drawn = {
        name: perturbed_axis(c, c.robustness.draw(index, stream=k))
        for k, (name, c) in enumerate(zip(AXES, config.axes))
    }
    return dataclasses.replace(config.plant, **drawn)


def coupling_study(config, design, *, samples: int = 200, seed: int = 0, axes: bool = True) -> CouplingStudy:
    """Draw ``samples`` mirrors of ``config``'s spread and judge the two-axis design and the pair on each.

    Parameters
    ----------
    config : TipTiltConfig
    design : the controller that runs (two-axis DOB-LQR, or the spectrum pair's).
    samples, seed : int
        The couplings' draws (``seed``); each axis's own draws are its ``[robustness]`` seed's.
    axes : bool
        Also draw each axis from its ``[robustness]`` (the default, when the config has one).
    """
    from ..tiptilt_compare import pair_of

    s = float(config.coupling_spread)
    rng = np.random.default_rng(seed)
    draws = rng.uniform(-s, s, size=(samples, 2))
    axes = axes and all(c.robustness is not None for c in config.axes)
    plants = [drawn_mirror(config, i) if axes else config.plant for i in range(samples)]
    targets = targets_of(config)
    rows = []
    for ctrl in (design.controller, pair_of(config)):
        stable, met, alpha = [], [], []
        for plant, (d12, d21) in zip(plants, draws):
            M = config.plant.coupling + np.array([[0.0, d12], [d21, 0.0]])
            loop = loop_of(plant.with_coupling(M), ctrl)
            stable.append(loop.stable)
            met.append(not misses(loop, targets))
            alpha.append(multiloop_disk_margin(loop).alpha if loop.stable else 0.0)
        a = np.asarray(alpha)
        rows.append(
            CouplingRow(ctrl.name, float(np.mean(stable)), float(np.mean(met)), float(a.min()), float(np.median(a)))
        )
    return CouplingStudy(s, int(samples), int(seed), tuple(rows), axes)
