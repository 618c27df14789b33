"""The spectrum DOB-LQR against second methods.

- its observer on the paper's slow-``d`` model (no line, no floor, ``d`` a random walk) is scipy's
  Kalman current estimator, and the whole controller is then the LQG competitor, sample by sample;
- the loop that is analysed (the state space from the step's Jacobian) is the loop that runs: both
  against a numpy transcription of the module's equations, written here once, with and without
  the sample of delay;
- the Lyapunov certificate holds for the design and fails for a destabilised gain;
- the predicted residual is not below the limit's (the limit's LQG has the optimal feedforward
  where this has the paper's cancellation), lies within the goal's 1.25x of it, and the simulated
  residual agrees with the prediction within the record's own scatter;
- both sensor cases (a speed differenced from the position sensor, and a rate sensor) meet the targets;
- its ``_c_doc`` renders as C through the competitors' generator, and the compiled step replays the
  CasADi step (the CLI's ``codegen`` is not wired to it).
"""

import dataclasses
import math
import shutil

import numpy as np
import pytest
import scipy.linalg as sla
from codegen_support import fresh_sil_cache  # noqa: F401  (an autouse fixture, by import)

from lqrdob_casadi.analysis.simulate import simulate
from lqrdob_casadi.controllers.lqg import Lqg
from lqrdob_casadi.loop.targets import Targets
from lqrdob_casadi.model.augmented import AugmentedModel
from lqrdob_casadi.model.config import load, load_preset
from lqrdob_casadi.model.sampling import zoh
from lqrdob_casadi.spectral.design import certify_spectrum_loop, spectrum_dob_lqr
from lqrdob_casadi.spectral.search import design_spectrum_dob
from lqrdob_casadi.tuning.limit import jitter_limit

GYRO = "docs/examples/jitter-gyro.toml"
GOAL = 1.25  # issue 20: within 1.25x of the limit


@pytest.fixture(scope="module", params=["paper-jitter", GYRO])
def case(request):
    cfg = load_preset(request.param) if request.param == "paper-jitter" else load(request.param)
    return cfg, design_spectrum_dob(cfg), jitter_limit(cfg, cfg.scenario)


@pytest.fixture(scope="module")
def paper():
    cfg = load_preset("paper-jitter")
    return cfg, design_spectrum_dob(cfg)


def _random_walk_model(cfg, q: float, std) -> AugmentedModel:
    """The paper's observer's model of ``d``: one state, constant over each sample, driven by white noise ``q``."""
    ax, Ts = cfg.axis, cfg.loop.Ts
    nx = ax.nx
    Phi, Gam = zoh(ax.A1, ax.B1, Ts)
    Pa = np.block([[Phi, Gam], [np.zeros((1, nx)), np.ones((1, 1))]])
    Ga = np.vstack([Gam, [[0.0]]])
    W = np.zeros((nx + 1, nx + 1))
    W[nx, nx] = q
    Cm = np.hstack([np.eye(nx), np.zeros((nx, 1))])
    Cp = np.hstack([ax.C1, [[0.0]]])
    Cd = np.eye(nx + 1)[nx : nx + 1]
    return AugmentedModel(Pa, Ga, W, Cm, np.diag(np.asarray(std, float) ** 2), np.eye(nx), Cp, Cd, "independent")


def test_without_lines_or_floor_the_observer_is_the_kalman_current_estimator_and_the_law_the_lqg(paper):
    cfg, _ = paper
    std = [1e-6, 1e-4]
    m = _random_walk_model(cfg, 1e-10, std)
    # scipy's Riccati equation of the filter (the dual pair), and the current estimator's gain from it.
    P = sla.solve_discrete_are(m.Phi.T, m.Cm.T, m.W, m.V)
    M = P @ m.Cm.T @ np.linalg.inv(m.Cm @ P @ m.Cm.T + m.V)
    c = spectrum_dob_lqr(cfg, m, 1e-12, 1.0)
    np.testing.assert_allclose(c.M, M, rtol=1e-8, atol=1e-12 * np.abs(M).max())
    # d as a random walk is constant over the sample: Gamma^+ G = Gamma^+ Gamma = 1, the paper's d_hat.
    np.testing.assert_allclose(c.Dplus, [[1.0]], rtol=1e-12)
    # The whole step is then the LQG competitor's (u = K xf_x - xf_d) with the same K and M (the
    # spectrum's own M: scipy's Newton-refined, checked against it above; the law is compared here).
    lqg = Lqg("LQG", c.Ts, math.inf, 0, c.nx, None, "q", c.K, c.M, m.Phi, m.Gamma, 1e-10)
    f, g = dataclasses.replace(c, u_max=math.inf).step_function(), lqg.step_function()
    rng = np.random.default_rng(3)
    s, sl = np.zeros(c.ns), np.zeros(lqg.ns)
    for _ in range(200):
        x = rng.normal(size=c.nx) * [1e-5, 1e-2]
        u, s_next, _, _ = f(x, 0.0, s)
        ul, sl_next, _, _ = g(x, 0.0, sl)
        assert float(u) == pytest.approx(float(ul), rel=1e-9, abs=1e-15)
        s, sl = np.array(s_next).ravel(), np.array(sl_next).ravel()


def _numpy_state_space(c):
    """``(Ac, Bc, Cc, Dc)`` of the module's equations at ``r = 0``, written out in numpy."""
    na, nx = c.na, c.nx
    Ka = np.hstack([c.K, -c.Dplus])  # u = K x_hat - Gamma^+ G eta (+ the reference terms)
    IMC = np.eye(na) - c.M @ c.Cm
    MS = c.M @ c.select
    Kr = c.K1 - c.K
    Z = np.zeros
    if not c.delay:
        F = c.Phi + c.Gamma @ Ka
        Ac = np.block([[F @ IMC, c.Gamma @ Kr], [Z((nx, na)), c.Phi_r]])
        Bc = np.vstack([F @ MS, Z((nx, nx))])
        return Ac, Bc, np.hstack([Ka @ IMC, Kr]), Ka @ MS
    # s = (xp, xr, u_prev): xn = Phi (IMC xp + MS x) + Gamma u_prev, xr_n = Phi_r xr, u = Ka xn + Kr xr_n.
    Xn = np.hstack([c.Phi @ IMC, Z((na, nx)), c.Gamma])
    Xr = np.hstack([Z((nx, na)), c.Phi_r, Z((nx, 1))])
    U = Ka @ Xn + Kr @ Xr
    Ac = np.vstack([Xn, Xr, U])
    Bx = c.Phi @ MS
    Bc = np.vstack([Bx, Z((nx, nx)), Ka @ Bx])
    Cc = np.zeros((1, c.ns))
    Cc[0, -1] = 1.0
    return Ac, Bc, Cc, np.zeros((1, nx))


def _numpy_step(c, x, r, s):
    """One sample of the module's equations in numpy: ``(u, s_next)``, no saturation."""
    na, nx = c.na, c.nx
    xp, xr = s[:na], s[na : na + nx]
    xf = xp + c.M @ (c.select @ x - c.Cm @ xp)
    if c.delay:
        xa = c.Phi @ xf + c.Gamma[:, 0] * s[-1]
        xr_a = c.Phi_r @ xr + c.Gamma_r[:, 0] * r
    else:
        xa, xr_a = xf, xr
    u = float((c.K1 @ xr_a + c.K2[0, 0] * r + c.K @ (xa[:nx] - xr_a) - c.Dplus @ xa[nx:])[0])
    if c.delay:
        return u, np.concatenate([xa, xr_a, [u]])
    return u, np.concatenate([c.Phi @ xf + c.Gamma[:, 0] * u, c.Phi_r @ xr + c.Gamma_r[:, 0] * r])


@pytest.mark.parametrize("delay", [0, 1])
def test_the_analysed_loop_is_the_simulated_loop(paper, delay):
    _, d = paper
    c = dataclasses.replace(d.controller, delay=delay, u_max=math.inf)
    for got, want in zip(c.state_space(reference=True), _numpy_state_space(c)):
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12 * max(np.abs(want).max(), 1e-300))
    step = c.step_function()
    rng = np.random.default_rng(7)
    s = s_np = np.zeros(c.ns)
    for k in range(300):
        x, r = rng.normal(size=c.nx) * [1e-5, 1e-2], (1e-4 if k > 50 else 0.0)
        u, s_next, _, _ = step(x, r, s)
        u_np, s_np = _numpy_step(c, x, r, s_np)
        assert float(u) == pytest.approx(u_np, rel=1e-9, abs=1e-14)
        s = np.array(s_next).ravel()
        np.testing.assert_allclose(s, s_np, rtol=1e-9, atol=1e-14)


def test_the_certificate_holds_for_the_design_and_fails_for_a_destabilised_gain(paper):
    cfg, d = paper
    assert d.certificate.holds
    assert max(d.certificate.spectral_radius.values()) < 1
    # Positive feedback on the tracking error: the loop is unstable, and no P > 0 exists.
    bad = dataclasses.replace(d.controller, K=-d.controller.K)
    cert = certify_spectrum_loop(cfg.axis, bad)
    assert max(cert.spectral_radius.values()) > 1
    assert not cert.holds
    assert not all(ch.holds for ch in cert.checks if ch.name.startswith("P > 0"))


def test_the_residual_is_within_the_goal_of_the_limit_and_not_below_it(case):
    _, d, limit = case
    ours, lim = d.tuned.prediction.residual_rms, limit.residual_rms
    # The limit is the augmented LQG with the LQR's optimal feedforward Kd; the cancellation
    # -Gamma^+ G eta is one choice of that row, so on the same search it cannot do better.
    assert ours >= lim
    assert ours <= GOAL * lim
    assert 0 <= d.feedforward_gap < 1


def test_both_sensor_cases_meet_the_targets(case):
    cfg, d, _ = case
    an, pred, t = d.tuned.analysis, d.tuned.prediction, Targets()
    assert d.tuned.feasible and an.stable and d.certificate.holds
    assert an.peak_sensitivity_db <= t.peak_sensitivity_db
    assert an.delay_margin_samples >= t.delay_margin_samples
    assert t.u_peak_sigmas * pred.u_rms <= cfg.loop.u_max
    # The differenced speed is not read at all (it carries nothing the position does not).
    _, Bc, _, Dc = d.controller.state_space()
    differenced = d.model.sensor == "differenced"
    assert differenced == (cfg.scenario.noise_std[1] > 1e-3)
    assert (np.all(Bc[:, 1] == 0) and Dc[0, 1] == 0) == differenced


def test_the_simulated_residual_is_the_predicted_one(case):
    cfg, d, _ = case
    c = d.controller
    res = simulate(cfg.axis, c, cfg.scenario, step=c.step_function(), compiled=False)
    z = res.z[res.t >= 2.0]
    rms = float(np.sqrt(np.mean(z**2)))
    # Tolerance from the record's own scatter: 1 s batches of the mean square (the residual's
    # correlation time is far below 1 s), three standard errors of the whole record's rms.
    n = round(1.0 / cfg.loop.Ts)
    batches = (z[: z.size // n * n] ** 2).reshape(-1, n).mean(axis=1)
    tol = 3 * 0.5 * float(np.std(batches, ddof=1) / math.sqrt(batches.size)) / float(np.mean(batches))
    assert 0 < tol < 0.2
    assert rms == pytest.approx(d.tuned.prediction.residual_rms, rel=tol)


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is needed to build the generated C")
def test_the_generated_c_replays_the_step(paper):
    from lqrdob_casadi.ccode import sil
    from lqrdob_casadi.ccode.target import target_of

    cfg, d = paper
    c = d.controller
    f, f_c = c.step_function(), sil.compiled_step(target_of(cfg, c))
    rng = np.random.default_rng(11)
    s = np.zeros(c.ns)
    for k in range(300):
        x, r = rng.normal(size=c.nx) * [1e-5, 1e-2], (1e-4 if k > 50 else 0.0)
        u, s_next, _, _ = f(x, r, s)
        u_c, s_next_c, _, _ = f_c(x, r, s)
        assert float(u_c) == pytest.approx(float(u), rel=1e-12, abs=1e-15)
        np.testing.assert_allclose(np.array(s_next_c).ravel(), np.array(s_next).ravel(), rtol=1e-12, atol=1e-18)
        s = np.array(s_next).ravel()
