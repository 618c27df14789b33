"""The coupling's spread: the two-axis DOB-LQR and the one-axis pair, unchanged, on drawn couplings.

``[robustness] coupling = s`` of a tip-tilt config: ``m12`` and ``m21`` are drawn independently and
uniformly in ``+-s`` about the model's (a mirror as built differs from the one identified), the
axes kept nominal; each controller, as designed for the model, runs on each drawn mirror and is
judged as the design judges it (:func:`~lqrdob_casadi.design.tiptilt_targets.misses`): stable, the
targets met, its multiloop disk margin. The axes' own spread is the one-axis study's
(``lqrdob robust`` on each axis's config).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..design.tiptilt_targets import loop_of, misses, targets_of
from ..loop.mimo import multiloop_disk_margin

__all__ = ["CouplingRow", "CouplingStudy", "coupling_study"]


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


def coupling_study(config, design, *, samples: int = 200, seed: int = 0) -> CouplingStudy:
    """Draw ``samples`` couplings of ``config``'s spread and judge the two-axis design and the pair on each."""
    from .tiptilt_compare import pair_of

    s = float(config.coupling_spread)
    rng = np.random.default_rng(seed)
    draws = rng.uniform(-s, s, size=(samples, 2))
    targets = targets_of(config)
    rows = []
    for ctrl in (design.controller, pair_of(config)):
        stable, met, alpha = [], [], []
        for d12, d21 in draws:
            M = config.plant.coupling + np.array([[0.0, d12], [d21, 0.0]])
            loop = loop_of(config.plant.with_coupling(M), ctrl)
            stable.append(loop.stable)
            met.append(not misses(loop, targets))
            alpha.append(multiloop_disk_margin(loop).alpha if loop.stable else 0.0)
        a = np.asarray(alpha)
        rows.append(
            CouplingRow(ctrl.name, float(np.mean(stable)), float(np.mean(met)), float(a.min()), float(np.median(a)))
        )
    return CouplingStudy(s, int(samples), int(seed), tuple(rows))
