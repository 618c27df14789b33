"""Every family's second knob (tuning/two_knobs.py): the nested search against a fine grid.

The expected optimum is a brute-force product grid over both knobs, computed here with nothing
but the family's constructor and the rule's :func:`evaluate`; the search must be within 1 % of it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from lqrdob_casadi.controllers.lqg import augmented_model, kalman_gain
from lqrdob_casadi.loop.targets import Targets
from lqrdob_casadi.model.config import load_preset
from lqrdob_casadi.modes import Family
from lqrdob_casadi.synthesis.pipeline import design
from lqrdob_casadi.tuning.registry import FAMILIES, build
from lqrdob_casadi.tuning.rule import evaluate, tune
from lqrdob_casadi.tuning.search import bracket_and_refine_2d
from lqrdob_casadi.tuning.two_knobs import tune_two_knobs


@pytest.fixture(scope="module")
def cfg():
    return load_preset("paper-jitter")


@pytest.fixture(scope="module")
def gains(cfg):
    d = design(cfg)
    return d.K, d.L


def _grid_optimum(family, cfg, K, L, knob2s, n1=60, refine=30):
    """The least feasible predicted residual over ``knob2s`` x (an n1-point grid of the first knob
    over its range, then refine points between the best's neighbours)."""
    fam, t = FAMILIES[family], Targets()
    best = math.inf
    for k2 in knob2s:

        def at(k1, k2=k2):
            c = build(family, cfg, float(k1), K=K, L=L, noise_std=cfg.scenario.noise_std, knob2=float(k2))
            p = evaluate(cfg.axis, c, cfg.scenario, t)
            return p.prediction.residual_rms if p.feasible else math.inf

        grid = np.geomspace(fam.lo, fam.hi, n1)
        res = [at(k) for k in grid]
        i = int(np.argmin(res))
        if not math.isfinite(res[i]):
            continue
        fine = np.geomspace(grid[max(i - 1, 0)], grid[min(i + 1, n1 - 1)], refine)
        best = min(best, res[i], *(at(k) for k in fine))
    return best


@pytest.mark.slow  # a fine grid of PID tunings
def test_the_pid_s_two_knobs_are_within_one_percent_of_a_fine_grid(cfg, gains):
    K, L = gains
    two = tune_two_knobs(Family.PID, cfg, K=K, L=L)
    assert two.tuned.feasible
    second = FAMILIES[Family.PID].second
    coarse = np.geomspace(second.lo, second.hi, 16)
    best = _grid_optimum(Family.PID, cfg, K, L, coarse)
    # Then the integral ratio finer around the grid's best region (the search's own k2 is not used).
    j = int(np.argmin([_grid_optimum(Family.PID, cfg, K, L, [k], n1=30, refine=15) for k in coarse]))
    fine = np.geomspace(coarse[max(j - 1, 0)], coarse[min(j + 1, 15)], 12)
    best = min(best, _grid_optimum(Family.PID, cfg, K, L, fine))
    assert two.tuned.prediction.residual_rms <= 1.01 * best
    # The second knob pays: issue 20 measured the fixed integral ratio's cost at 27 %.
    one = tune(Family.PID, cfg, K=K, L=L)
    assert two.tuned.prediction.residual_rms < 0.8 * one.prediction.residual_rms


def test_the_nested_search_finds_a_known_constrained_optimum():
    # cost = (log a - 1)^2 + (log b - 2)^2 with the constraint log a <= 0.5: the optimum is on the
    # boundary, at (e^0.5, e^2), cost 0.25.
    def at(a, b):
        return (a, b)

    def cost(p):
        a, b = p
        return math.inf if math.log(a) > 0.5 else (math.log(a) - 1) ** 2 + (math.log(b) - 2) ** 2

    best, _ = bracket_and_refine_2d(at, cost, (1e-2, 1e2), (1e-2, 1e3), outer_rtol=1e-3)
    assert best is not None
    assert math.log(best[0]) == pytest.approx(0.5, abs=1e-3)
    assert math.log(best[1]) == pytest.approx(2.0, abs=1e-2)
    assert cost(best) == pytest.approx(0.25, abs=1e-3)


def test_lqg_s_noise_scale_is_no_second_knob(cfg):
    # With the disturbance a random walk the Kalman gain depends on q / scale only: scaling the
    # process and the measurement noise together leaves it unchanged (so LQG's second knob is its
    # LQR's R scale instead).
    Aa, _, Ca, G = augmented_model(cfg.axis, cfg.loop.Ts)
    V = np.diag(np.asarray(cfg.scenario.noise_std) ** 2)
    M1, _ = kalman_gain(Aa, Ca, G, 1e-6, V)
    M2, _ = kalman_gain(Aa, Ca, G, 1e-6 * 37.0, 37.0 * V)
    np.testing.assert_allclose(M1, M2, rtol=1e-8, atol=1e-12 * np.max(np.abs(M1)))


def test_at_its_default_the_second_knob_gives_the_one_knob_controller(cfg, gains):
    K, L = gains
    for family, entry in FAMILIES.items():
        default = entry.second.default(cfg)
        if default is None:  # LQG: the config's own LQR gain
            continue
        a = build(family, cfg, entry.lo * 10, K=K, L=L, noise_std=cfg.scenario.noise_std)
        b = build(family, cfg, entry.lo * 10, K=K, L=L, noise_std=cfg.scenario.noise_std, knob2=default)
        for m1, m2 in zip(a.state_space(), b.state_space()):
            np.testing.assert_allclose(m1, m2, rtol=1e-12, atol=0)
