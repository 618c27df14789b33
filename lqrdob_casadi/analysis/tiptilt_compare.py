"""What the coupling costs: the two-axis DOB-LQR against two one-axis DOB-LQRs on the coupled mirror.

The engineer's alternative is to design each axis alone (:func:`lqrdob_casadi.synthesis.pipeline.design`
on each axis's config) and run the two side by side, blind to the coupling
(:class:`~lqrdob_casadi.controllers.pair.AxisPair`). Both are judged on the same coupled plant by the
same analysis (:func:`.tiptilt.analyze_tip_tilt`) and the same steps (:func:`.tiptilt.step_cross_talk`).

**The coupling that breaks the pair.** The pair does not change with the coupling (it never saw
it); the plant's coupling grows, ``M = [[1, m], [m, 1]]`` (symmetric: each drive reaches the other
axis) or ``[[1, m], [-m, 1]]`` (a rotated frame: the drives' axes turned by ``atan(m)``), until the
loop no longer meets the one-axis designs' own ``[lqr] targets`` (peak ``sigma_max(S)``, delay
margin and disk alpha at each input with the other loop closed, the delay margin with both inputs
delayed together; :func:`.tiptilt.meets_targets`).
That ``m`` is found by bisection. The two-axis design, which knows ``M``, is designed anew at each
coupling of the sweep.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from .._json import SKIP
from ..controllers.base import Controller
from ..controllers.pair import AxisPair
from ..loop.targets import Targets
from ..synthesis.pipeline import design
from ..synthesis.tiptilt import design_tip_tilt
from ..synthesis.tiptilt_targets import targets_of
from .tiptilt import CoupledLoopAnalysis, analyze_tip_tilt, meets_targets, step_cross_talk

__all__ = [
    "KINDS",
    "CouplingComparison",
    "CoupledRow",
    "SweepPoint",
    "compare_tip_tilt",
    "critical_coupling",
    "coupling_of",
]

KINDS = ("symmetric", "rotation")
BISECTIONS = 30  # on m in [0, M_MAX]: 1e-9 of resolution
M_MAX = 0.9  # below the symmetric coupling's singular m = 1


def coupling_of(kind: str, m: float) -> np.ndarray:
    """``[[1, m], [m, 1]]`` (symmetric) or ``[[1, m], [-m, 1]]`` (rotation)."""
    return np.array([[1.0, m], [m if kind == "symmetric" else -m, 1.0]])


@dataclass(frozen=True)
class CoupledRow:
    """One controller on the config's coupled mirror (the two-axis design or the pair): its analysis and
    its steps' cross-talk."""

    name: str
    analysis: CoupledLoopAnalysis
    step_cross_talk: list
    meets_targets: bool


@dataclass(frozen=True)
class SweepPoint:
    """Multiloop disk alpha and whether the targets hold, at one coupling ``m``, for both controllers."""

    kind: str
    m: float
    pair_alpha: float
    pair_meets_targets: bool
    two_axis_alpha: float
    two_axis_meets_targets: bool


@dataclass(frozen=True)
class CouplingComparison:
    """The table, the coupling at which the pair loses its targets (per kind; None: not within ``m <= M_MAX``)
    and the sweep behind the figure."""

    name: str
    targets: dict
    rows: tuple[CoupledRow, ...]
    critical_coupling: dict
    sweep: tuple[SweepPoint, ...] = field(default=(), metadata=SKIP)


def pair_of(config) -> AxisPair:
    """The two one-axis DOB-LQRs, each designed on its axis alone (with its own targets)."""
    return AxisPair.of(design(config.tip).controller, design(config.tilt).controller)


def critical_coupling(config, pair: AxisPair, kind: str, targets: Targets | None = None) -> float | None:
    """The least ``m`` at which ``pair`` on the coupled plant misses ``targets`` (default the config's,
    :func:`~lqrdob_casadi.synthesis.tiptilt_targets.targets_of`; None within ``m <= M_MAX``)."""
    targets = targets_of(config) if targets is None else targets

    def ok(m):
        return meets_targets(config.plant.with_coupling(coupling_of(kind, m)), pair, targets)

    if ok(M_MAX):
        return None
    lo, hi = 0.0, M_MAX
    for _ in range(BISECTIONS):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return hi


def _sweep_point(config, pair, kind: str, m: float, targets: Targets) -> SweepPoint:
    plant = config.plant.with_coupling(coupling_of(kind, m))
    ap = analyze_tip_tilt(plant, pair)
    two = design_tip_tilt(dataclasses.replace(config, plant=plant), strict=False)
    at = analyze_tip_tilt(plant, two.controller)
    return SweepPoint(
        kind,
        float(m),
        ap.multiloop_disk_margin.alpha,
        meets_targets(plant, pair, targets),
        at.multiloop_disk_margin.alpha,
        meets_targets(plant, two.controller, targets) and two.certified,
    )


def compare_tip_tilt(
    config,
    *,
    lines_hz=(1.0, 10.0, 29.0, 100.0),
    sweep=None,
    step_s: float = 2.0,
    two_axis: Controller | None = None,
    pair: AxisPair | None = None,
) -> CouplingComparison:
    """The two-axis design and the one-axis pair on ``config``'s mirror; ``sweep``: couplings ``m`` for the figure.

    ``two_axis`` and ``pair`` are the controllers compared (default: the paper's two-axis design and
    :func:`pair_of`; the CLI passes the spectrum ones for ``[observer] method = "spectrum"``). The
    critical coupling is the pair's; the sweep redesigns the paper's two-axis DOB-LQR at each ``m``.
    """
    targets = targets_of(config)
    two = design_tip_tilt(config).controller if two_axis is None else two_axis
    pair = pair_of(config) if pair is None else pair
    rows = []
    for c in (two, pair):
        a = analyze_tip_tilt(config.plant, c, scenario=config.scenario, lines_hz=lines_hz)
        met = meets_targets(config.plant, c, targets)
        rows.append(CoupledRow(c.name, a, step_cross_talk(config.plant, c, duration=step_s), met))
    critical = {k: critical_coupling(config, pair, k) for k in KINDS}
    points = tuple(
        _sweep_point(config, pair, k, float(m), targets) for k in KINDS for m in (() if sweep is None else sweep)
    )
    return CouplingComparison(config.name, targets.table(), tuple(rows), critical, points)
