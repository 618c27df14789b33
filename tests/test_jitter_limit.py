"""The jitter limit (the best augmented LQG within the targets) and the knob search, against second methods.

- the regulator's split Riccati/Stein solve against scipy's Riccati equation on the whole model;
- the limit against the unconstrained H2 optimum of the same augmented model, built here from
  scipy's Riccati equations and closed by a discrete Lyapunov equation of our own;
- the limit controller simulated by the project's simulator against its predicted residual,
  within the record's own scatter;
- the limit's two-weight search against a product grid of the same weights;
- both sensor cases: the speed differenced from the position sensor (paper-jitter) and a gyro;
- every family's tuned knob against a fine grid of the same rule, and a search that a target
  stops ending on that target.
"""

import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg as sla

from lqrdob_casadi._json import to_jsonable
from lqrdob_casadi.analysis.simulate import simulate
from lqrdob_casadi.loop.targets import Targets
from lqrdob_casadi.model.augmented import augmented_model, speed_sensor
from lqrdob_casadi.model.config import load, load_preset
from lqrdob_casadi.selection.jitter import compare_jitter
from lqrdob_casadi.tuning.knob_default import filter_noise
from lqrdob_casadi.tuning.limit import jitter_limit, limit_controller, regulator_gain
from lqrdob_casadi.tuning.registry import FAMILIES, build
from lqrdob_casadi.tuning.rule import evaluate, tune

from conftest import TS

GYRO = "docs/examples/jitter-gyro.toml"


@pytest.fixture(scope="module")
def cfg():
    return load_preset("paper-jitter")


# Both sensor models: the speed differenced from the position sensor, and a gyro of its own.
@pytest.fixture(scope="module", params=["paper-jitter", GYRO])
def case(request):
    c = load_preset(request.param) if request.param == "paper-jitter" else load(request.param)
    return c, jitter_limit(c, c.scenario)


def test_the_speed_sensor_is_read_from_the_noise(cfg):
    assert speed_sensor(cfg.axis, cfg.scenario.noise_std, TS) == "differenced"
    gyro = load(GYRO)
    assert speed_sensor(gyro.axis, gyro.scenario.noise_std, TS) == "independent"
    # A differenced speed carries nothing the position samples do not: the controller ignores it.
    m = augmented_model(cfg.axis, cfg.scenario, TS)
    _, Bc, _, Dc = limit_controller(cfg, m, 1e-14, 1.0).state_space()
    assert np.all(Bc[:, 1] == 0) and Dc[0, 1] == 0 and np.any(Bc[:, 0] != 0)


def test_regulator_gain_is_the_riccati_gain_of_the_whole_augmented_model(cfg):
    m = augmented_model(cfg.axis, cfg.scenario, TS)
    rho = 1e-12
    P = sla.solve_discrete_are(m.Phi, m.Gamma, m.Cp.T @ m.Cp, np.array([[rho]]))
    K = -np.linalg.solve(rho + m.Gamma.T @ P @ m.Gamma, m.Gamma.T @ P @ m.Phi)
    np.testing.assert_allclose(regulator_gain(m, rho), K, rtol=1e-6, atol=1e-9 * np.max(np.abs(K)))


def _closed_loop(m, controller, N):
    """``(E p^2, E u^2)`` of ``controller`` on the augmented model with its true noise, by Lyapunov."""
    Ac, Bc, Cc, Dc = controller.state_space()
    na, nx, nc = m.Phi.shape[0], m.nx, Ac.shape[0]
    Sx = np.hstack([np.eye(nx), np.zeros((nx, na - nx))])  # the plant's x, measured with noise n
    A = np.block([[m.Phi + m.Gamma @ Dc @ Sx, m.Gamma @ Cc], [Bc @ Sx, Ac]])
    B = np.block([[np.eye(na), m.Gamma @ Dc], [np.zeros((nc, na)), Bc]])
    S = sla.solve_discrete_lyapunov(A, B @ sla.block_diag(m.W, N) @ B.T)
    Cp = np.hstack([m.Cp, np.zeros((1, nc))])
    Cu = np.hstack([Dc @ Sx, Cc])
    return float((Cp @ S @ Cp.T)[0, 0]), float((Cu @ S @ Cu.T + Dc @ N @ Dc.T)[0, 0])


def _h2_optimum(m, rho):
    """``min E[p^2] + rho E[u^2]`` over every causal linear controller: the current-estimator LQG.

    Built here from scipy's two Riccati equations on the whole model, the measurement at the
    sample used (``u_k`` from ``y_0..y_k``, as the limit's controller), closed by Lyapunov.
    """
    P = sla.solve_discrete_are(m.Phi, m.Gamma, m.Cp.T @ m.Cp, np.array([[rho]]))
    K = -np.linalg.solve(rho + m.Gamma.T @ P @ m.Gamma, m.Gamma.T @ P @ m.Phi)
    Pf = sla.solve_discrete_are(m.Phi.T, m.Cm.T, m.W, m.V)
    M = Pf @ m.Cm.T @ np.linalg.inv(m.Cm @ Pf @ m.Cm.T + m.V)
    na, nx = m.Phi.shape[0], m.nx
    F = m.Phi + m.Gamma @ K
    I_MC = np.eye(na) - M @ m.Cm
    # Controller state: the predicted estimate xp; it reads the measured x through m.select.
    Ac, Bc = F @ I_MC, F @ M @ m.select
    Cc, Dc = K @ I_MC, K @ M @ m.select
    S = np.hstack([np.eye(nx), np.zeros((nx, na - nx))])
    A = np.block([[m.Phi + m.Gamma @ Dc @ S, m.Gamma @ Cc], [Bc @ S, Ac]])
    return A, (Ac, Bc, Cc, Dc)


def test_the_limit_is_not_below_the_unconstrained_h2_optimum(case):
    cfg, limit = case
    m = limit.model
    std = np.asarray(cfg.scenario.noise_std, float)
    N = np.diag(std**2)
    # E_C[p^2] + rho E_C[u^2] >= J*(rho) for every controller C, so E_C[p^2] >= J*(rho) - rho E_C[u^2]:
    # the bound on the residual alone, tight as rho -> 0.
    p2, u2 = _closed_loop(m, limit.controller, N)
    rho = 1e-3 * limit.controller.rho

    class Optimal:
        def __init__(self, ss):
            self.ss = ss

        def state_space(self):
            return self.ss

    _, ss = _h2_optimum(m, rho)
    p2_opt, u2_opt = _closed_loop(m, Optimal(ss), N)
    bound = p2_opt + rho * u2_opt - rho * u2
    assert bound > 0
    assert p2 >= bound


def test_the_limit_meets_the_targets(case):
    cfg, limit = case
    an, pred = limit.tuned.analysis, limit.tuned.prediction
    t = Targets()
    assert limit.tuned.feasible and an.stable
    assert an.peak_sensitivity_db <= t.peak_sensitivity_db
    assert an.delay_margin_samples >= t.delay_margin_samples
    assert t.u_peak_sigmas * pred.u_rms <= cfg.loop.u_max
    # Below every tuned competitor of the rule on the same scenario: it is the yardstick.
    pid = tune("PID", cfg, K=None, L=None)  # the PID reads neither gain
    assert limit.residual_rms < pid.prediction.residual_rms


def test_the_limit_controller_simulated_leaves_its_predicted_residual(case):
    cfg, limit = case
    sc = dataclasses.replace(cfg.scenario, duration=22.0)
    c = limit.controller
    res = simulate(cfg.axis, c, sc, step=c.step_function(), compiled=False)
    keep = res.t >= 2.0
    z = res.z[keep]
    rms = float(np.sqrt(np.mean(z**2)))
    # The record's own scatter: the mean square over 1 s batches, whose spread gives the standard
    # error of the whole record's mean square (the residual's correlation time is well below 1 s).
    batches = (z[: z.size // 5000 * 5000] ** 2).reshape(-1, 5000).mean(axis=1)
    se = float(np.std(batches, ddof=1) / math.sqrt(batches.size))
    tol = 3 * 0.5 * se / np.mean(batches)  # d(rms)/rms = d(ms) / (2 ms)
    assert 0 < tol < 0.2
    assert rms == pytest.approx(limit.residual_rms, rel=tol)


def _fine_grid_optimum(family, cfg, K, L, lo, hi, n=100, refine=60):
    """The least feasible predicted residual on an n-point log grid and a refine-point grid around its best."""
    t = Targets()

    def at(k):
        # Built as the rule builds it: the sensors as the scenario says (an LQG with a differenced speed
        # reads the position alone), so the grid searches the same controller family as the rule.
        c = build(family, cfg, float(k), K=K, L=L, noise_std=filter_noise(cfg, family))
        return evaluate(cfg.axis, c, cfg.scenario, t)

    grid = np.geomspace(lo, hi, n)
    pts = [at(k) for k in grid]
    ok = [i for i, p in enumerate(pts) if p.feasible]
    i = min(ok, key=lambda j: pts[j].prediction.residual_rms)
    fine = np.geomspace(grid[max(i - 1, 0)], grid[min(i + 1, n - 1)], refine)
    pts += [at(k) for k in fine]
    return min(p.prediction.residual_rms for p in pts if p.feasible)


@pytest.mark.parametrize("family", list(FAMILIES))
def test_tuned_knob_is_within_one_percent_of_a_fine_grid_optimum(family, cfg, paper_design):
    K, L = paper_design.K, paper_design.L
    fam = FAMILIES[family]
    tuned = tune(family, cfg, K=K, L=L)
    assert tuned.feasible
    best = _fine_grid_optimum(family, cfg, K, L, fam.lo, fam.hi)
    assert tuned.prediction.residual_rms <= 1.01 * best


def test_a_search_ending_on_a_target_ends_on_its_boundary(cfg):
    # The PID's residual falls with its crossover until peak |S| stops it (docs/jitter.md): the
    # search must end at 6 dB to within what 0.1 % of the crossover moves it, and a crossover
    # 0.5 % higher must miss the target.
    t = tune("PID", cfg, K=None, L=None)
    assert t.analysis.peak_sensitivity_db == pytest.approx(Targets().peak_sensitivity_db, abs=0.01)
    above = evaluate(cfg.axis, build("PID", cfg, t.controller.knob * 1.005), cfg.scenario, Targets())
    assert not above.feasible


def test_a_floor_the_augmented_lqg_does_not_model_leaves_its_row_out_and_the_limit_in(cfg):
    # The augmented LQG models a 1/f^2 floor only; the convex limit sums the spectrum as it is.
    d = dataclasses.replace(cfg.scenario.d, slope=1.5)
    c = dataclasses.replace(cfg, scenario=dataclasses.replace(cfg.scenario, d=d))
    cmp = compare_jitter(c, duration=3.0, families=("PID",))
    assert "slope 1.5" in cmp.augmented_note
    assert not any(r.family == "lqg-augmented" for r in cmp.runs)
    assert cmp.limit is not None and cmp.limit_note is None
    assert all("ratio_to_limit" in to_jsonable(row) for row in cmp.rows())


def test_no_point_of_a_weight_grid_beats_the_limit(case):
    # The limit's two-weight search against a product grid over the same (rho, scale) ranges: no
    # feasible grid point may leave more than 1 % less than the search found.
    from lqrdob_casadi.tuning.limit import RHO_RANGE, SCALE_RANGE, filter_gain

    cfg, limit = case
    m, t = limit.model, Targets()
    best = math.inf
    for scale in np.geomspace(*SCALE_RANGE, 9):
        M = filter_gain(m, scale)
        for rho in np.geomspace(*RHO_RANGE, 15):
            p = evaluate(cfg.axis, limit_controller(cfg, m, rho, scale, M=M), cfg.scenario, t)
            if p.feasible:
                best = min(best, p.prediction.residual_rms)
    assert math.isfinite(best)
    assert limit.residual_rms <= 1.01 * best
