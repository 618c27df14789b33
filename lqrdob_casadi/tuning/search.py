"""Knob search that ends on the constraint boundary: a log grid, then golden section; two knobs nested.

A tuning knob's best feasible value is usually where a margin binds: the residual keeps improving
as the knob pushes the loop harder, until peak ``|S|``, the delay margin or the actuator budget
stops it. A fixed grid stops up to one grid step short of that boundary (issue 20 measured 7-13 %
of residual lost that way). Here the grid only *brackets* the optimum; golden-section search on
``log knob`` then refines it. An infeasible point counts as ``+inf``, so a residual that falls up to
the boundary and is ``+inf`` beyond is unimodal on the bracket, and the section closes on the
boundary itself, to a relative knob tolerance :data:`KNOB_RTOL`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TypeVar

import numpy as np

__all__ = ["KNOB_RTOL", "bracket_and_refine", "bracket_and_refine_2d"]

P = TypeVar("P")

KNOB_RTOL = 1e-3  # relative width of the final bracket in the knob
_INV_PHI = (math.sqrt(5.0) - 1.0) / 2.0


def bracket_and_refine(
    at: Callable[[float], P],
    cost: Callable[[P], float],
    lo: float,
    hi: float,
    *,
    points: int = 16,
    rtol: float = KNOB_RTOL,
) -> tuple[P | None, list[P]]:
    """The point of least ``cost`` over ``knob`` in ``[lo, hi]`` (log scale), refined to ``rtol``.

    Parameters
    ----------
    at : callable
        ``knob -> point`` (the controller evaluated at that knob).
    cost : callable
        ``point -> float``, ``+inf`` where the point is infeasible.
    lo, hi : float
        The search range, ``0 < lo < hi``.
    points : int
        Points of the bracketing log grid.
    rtol : float
        Relative width of the final bracket in the knob.

    Returns
    -------
    best : point or None
        The least-cost point evaluated, or None if none has a finite cost.
    evaluated : list
        Every point evaluated, in order (for a fallback when nothing is feasible).
    """
    grid = np.geomspace(lo, hi, points)
    evaluated = [at(float(k)) for k in grid]
    costs = [cost(p) for p in evaluated]
    i = int(np.argmin(costs))
    if not math.isfinite(costs[i]):
        return None, evaluated
    best, best_cost = evaluated[i], costs[i]
    # The minimum of a unimodal cost lies between the best grid point's neighbours.
    a, b = math.log(grid[max(i - 1, 0)]), math.log(grid[min(i + 1, points - 1)])
    c, d = b - _INV_PHI * (b - a), a + _INV_PHI * (b - a)
    pc, pd = at(math.exp(c)), at(math.exp(d))
    fc, fd = cost(pc), cost(pd)
    evaluated += [pc, pd]
    while b - a > math.log1p(rtol):
        if fc <= fd:  # the minimum is in [a, d]
            b, d, pd, fd = d, c, pc, fc
            c = b - _INV_PHI * (b - a)
            pc = at(math.exp(c))
            fc = cost(pc)
            evaluated.append(pc)
        else:  # in [c, b]
            a, c, pc, fc = c, d, pd, fd
            d = a + _INV_PHI * (b - a)
            pd = at(math.exp(d))
            fd = cost(pd)
            evaluated.append(pd)
        for p, f in ((pc, fc), (pd, fd)):
            if f < best_cost:
                best, best_cost = p, f
    return best, evaluated


def bracket_and_refine_2d(
    at: Callable[[float, float], P],
    cost: Callable[[P], float],
    inner: tuple[float, float],
    outer: tuple[float, float],
    *,
    inner_points: int = 16,
    outer_points: int = 6,
    inner_rtol: float = KNOB_RTOL,
    outer_rtol: float = 0.05,
    fallback: Callable[[list[P]], P] | None = None,
) -> tuple[P | None, list[P]]:
    """The point of least ``cost`` over two knobs: :func:`bracket_and_refine` of one inside the other's.

    For each value of the outer knob the inner one is bracketed and refined to its constraint
    boundary (or interior optimum); the outer knob is then bracketed and refined on the best inner
    point's cost. Where a target binds, the inner search ends on it, so the pair ends on the
    boundary too; the outer knob, whose optimum is usually interior and flat, needs a looser
    ``outer_rtol``.

    Parameters
    ----------
    at : callable
        ``(inner_knob, outer_knob) -> point``.
    cost : callable
        ``point -> float``, ``+inf`` where infeasible.
    inner, outer : (lo, hi)
        The knobs' ranges (log scale).
    inner_points, outer_points : int
        Points of each bracketing grid.
    inner_rtol, outer_rtol : float
        Relative widths of the final brackets.
    fallback : callable, optional
        ``evaluated -> point``, the point an outer value stands for when no inner value is feasible
        (default: the first evaluated; its cost is ``+inf`` either way).

    Returns
    -------
    best : point or None
        The least-cost point, or None if none is feasible.
    evaluated : list
        The outer search's points (each the best of its inner search).
    """

    def best_inner(k_out: float) -> P:
        best, seen = bracket_and_refine(
            lambda k_in: at(k_in, k_out), cost, *inner, points=inner_points, rtol=inner_rtol
        )
        if best is not None:
            return best
        return fallback(seen) if fallback is not None else seen[0]

    return bracket_and_refine(best_inner, cost, *outer, points=outer_points, rtol=outer_rtol)
