"""The convex limit (issue 29): each piece against a second method, and the bracket on the loop as run.

- the program's optimum without targets against the H2-optimal LQG of scipy's Riccati equations
  (white process and sensor noise, no lines), the closed loop's variance from a Lyapunov equation;
- the record's quadratic form against a direct simulation of the sampled loop from rest;
- the stationary quadratic forms against :func:`~lqrdob_casadi.analysis.jitter.predict_jitter`;
- on paper-jitter: ``lower_bound <= achieved``, the margins by the analysis, the residual by the
  project's simulator on the protocol.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg as sla

from lqrdob_casadi.analysis.jitter import predict_jitter, shared_input_loop
from lqrdob_casadi.errors import ScenarioError
from lqrdob_casadi.limits.basis import basis
from lqrdob_casadi.limits.limit import BASIS_BANDWIDTH, CENTRE_BANDWIDTH, convex_limit
from lqrdob_casadi.limits.maps import Maps
from lqrdob_casadi.limits.plant import centre, measured_plant
from lqrdob_casadi.limits.program import Components, realize, solve
from lqrdob_casadi.limits.record import noise_gram, record_gram, stationary_rows
from lqrdob_casadi.loop.targets import Targets
from lqrdob_casadi.model.config import load_preset
from lqrdob_casadi.model.scenario.parse import parse_scenario
from lqrdob_casadi.spectral.drift import drifted
from lqrdob_casadi.tuning.protocol import simulate_record as _simulate


@pytest.fixture(scope="module")
def cfg():
    return load_preset("paper-jitter")


def _maps(cfg, delay=0):
    sc, Ts = cfg.scenario, cfg.loop.Ts
    plant = measured_plant(cfg.axis, Ts, delay, sc.noise_std)
    return plant, Maps(centre(plant, CENTRE_BANDWIDTH / Ts))


def _loop_matrices(plant, ctrl):
    """The sampled closed loop of ``plant`` and the limit's controller: ``X+ = Acl X + Bw w + Bn n``.

    Written from the controller's equations (limits/controller.py), not from the program's maps.
    """
    A, B, C = plant.A, plant.B, plant.C
    n, nq, ny = A.shape[0], ctrl.Aq.shape[0], C.shape[0]
    F, H, Cq, Dq, Aq, Bq = ctrl.F, ctrl.H, ctrl.Cq, ctrl.Dq, ctrl.Aq, ctrl.Bq
    # States (x, xh, xi); e = C x + n - C xh; u = F xh + Cq xi + Dq e.
    Ue = np.hstack([Dq @ C, F - Dq @ C, Cq])  # u from the states
    Un = Dq  # u from the noise
    E = np.hstack([C, -C, np.zeros((ny, nq))])  # e from the states
    Acl = np.vstack(
        [
            np.hstack([A, np.zeros((n, n)), np.zeros((n, nq))]) + B @ Ue,
            np.hstack([np.zeros((n, n)), A, np.zeros((n, nq))]) + B @ Ue - H @ E,
            np.hstack([np.zeros((nq, 2 * n)), Aq]) + Bq @ E,
        ]
    )
    Bn = np.vstack([B @ Un, B @ Un - H, Bq])
    Bw = np.vstack([np.eye(n), np.zeros((n + nq, n))])
    Cz = np.hstack([plant.Cz, np.zeros((1, n + nq))])
    return Acl, Bw, Bn, Cz, Ue, Un


def test_without_targets_the_program_finds_the_h2_optimum_of_the_riccati_equations(cfg):
    # White process noise at the plant input (per sample, variance sw2) and the position sensor's
    # white noise: the LQG with the current estimate is the optimum over every linear controller of
    # E[z^2] + rho E[u^2] (the separation theorem). The program sees the white input as 4000
    # sinusoids, each with the power of its band (the midpoint rule of the H2 integral, the bands
    # log-spaced so that the loop's low-frequency gain is resolved).
    plant, maps = _maps(cfg)
    Ts, A, B, C = plant.Ts, plant.A, plant.B, plant.C
    sw2, rho = 1e-4, 1e-10
    N, f_n = 4000, 0.5 / Ts
    edges = np.r_[0.0, np.geomspace(1e-4, f_n, N)]
    f = np.sqrt(edges[:-1] * edges[1:])
    f[0] = 0.5 * edges[1]
    power = sw2 * np.diff(edges) / f_n
    comps = Components(np.exp(2j * np.pi * f * Ts), np.tile(B[:, 0], (N, 1)).astype(complex), power)
    B0 = basis(2, Ts, [], BASIS_BANDWIDTH / Ts)
    big = int(20 / Ts)  # a record long after the transient: the program's record is then the stationary value
    sol = solve(
        maps,
        B0,
        [comps],
        np.geomspace(1.0, 0.49 / Ts, 50),
        settle_k=big,
        end_k=2 * big,
        peak_db=math.inf,
        delay_samples=0.0,
        u_bound=math.inf,
        rho_u=rho,
        refine=False,
    )
    # The second method: Riccati for the gains, a Lyapunov equation for the closed loop's variance.
    V, W = np.diag(plant.noise_var), sw2 * (B @ B.T)
    X = sla.solve_discrete_are(A, B, plant.Cz.T @ plant.Cz, np.array([[rho]]))
    K = np.linalg.solve(rho + B.T @ X @ B, B.T @ X @ A)
    P = sla.solve_discrete_are(A.T, C.T, W, V)
    M = P @ C.T @ np.linalg.inv(C @ P @ C.T + V)  # the current estimate's gain
    # States (x, xp) with xp the predicted estimate; u = -K (xp + M (C x + v - C xp)).
    I = np.eye(A.shape[0])
    Ux, Up, Uv = -K @ M @ C, -K @ (I - M @ C), -K @ M
    Acl = np.block([[A + B @ Ux, B @ Up], [A @ M @ C + B @ Ux, A @ (I - M @ C) + B @ Up]])
    Bv = np.vstack([B @ Uv, A @ M + B @ Uv])
    Bw = np.vstack([B, np.zeros_like(B)])
    Sig = sla.solve_discrete_lyapunov(Acl, Bw @ Bw.T * sw2 + Bv @ V @ Bv.T)
    Cz = np.hstack([plant.Cz, np.zeros_like(plant.Cz)])
    Cu = np.hstack([Ux, Up])
    h2 = (Cz @ Sig @ Cz.T).item() + rho * (Cu @ Sig @ Cu.T + Uv @ V @ Uv.T).item()
    # sol.value holds E[z^2] + rho E[u^2] (the objective): no controller may beat the theorem.
    assert sol.value == pytest.approx(h2, rel=0.01)
    assert sol.value >= h2 * (1 - 2e-3)


def test_the_record_form_is_the_mean_square_of_the_loop_simulated_from_rest(cfg):
    # A line and a floor component, the loop at rest at k = 0, a random Q of the level-1 basis: the
    # quadratic form against the sampled loop stepped sample by sample, averaged over two phases in
    # quadrature (exact for the phase average of one sinusoid).
    plant, maps = _maps(cfg)
    Ts = plant.Ts
    B1 = basis(1, Ts, [50.0], BASIS_BANDWIDTH / Ts)
    rng = np.random.default_rng(3)
    q = 0.02 * rng.standard_normal(plant.ny * B1.size)
    f = np.array([50.0, 3.3])
    bvec = plant.continuous(f, np.r_[1.0, np.zeros(plant.axis.Dw.shape[1])])  # d at the plant input
    power = np.array([1e-4, 4e-5])
    k0, k1 = 400, 3000
    G = record_gram(maps, B1, np.exp(2j * np.pi * f * Ts), bvec, power, k0, k1)
    x = np.r_[1.0, q]
    form = float(x @ G @ x)
    ctrl = realize(maps, B1, q, name="check", u_max=math.inf)
    Acl, Bw, _, Cz, _, _ = _loop_matrices(plant, ctrl)
    ms = 0.0
    for c in range(f.size):
        for phase in (0.0, math.pi / 2):
            X = np.zeros(Acl.shape[0])
            zs = []
            for k in range(k1):
                zs.append((Cz @ X).item())
                drive = math.sqrt(2 * power[c]) * np.imag(bvec[c] * np.exp(1j * (2 * np.pi * f[c] * Ts * k + phase)))
                X = Acl @ X + Bw @ drive
            ms += 0.5 * float(np.mean(np.square(zs[k0:k1])))
    assert form == pytest.approx(ms, rel=1e-6)


def test_the_stationary_forms_are_the_prediction_of_every_row(cfg):
    # The settled residual (lines, floor and sensor noise) and the control's variance of a realised Q
    # against predict_jitter on the same controller, the analysis' own closed loop.
    plant, maps = _maps(cfg)
    Ts, sc = plant.Ts, cfg.scenario
    from lqrdob_casadi.limits.limit import _components
    from lqrdob_casadi.model.scenario.spectrum import spectral_lines

    lines = spectral_lines(sc)
    B1 = basis(1, Ts, lines, BASIS_BANDWIDTH / Ts)
    comps = _components(plant, sc, 1.0)
    rng = np.random.default_rng(5)
    q = 1e-3 * rng.standard_normal(plant.ny * B1.size)
    x = np.r_[1.0, q]
    R = stationary_rows(maps, B1, comps.zeta, comps.b, comps.power, 0)
    Ru = stationary_rows(maps, B1, comps.zeta, comps.b, comps.power, 1)
    z2 = float(x @ (R.T @ R + noise_gram(maps, B1, 0)) @ x)
    u2 = float(x @ (Ru.T @ Ru + noise_gram(maps, B1, 1)) @ x)
    ctrl = realize(maps, B1, q, name="check", u_max=cfg.loop.u_max)
    pred = predict_jitter(shared_input_loop(cfg.axis, ctrl), sc)
    assert math.sqrt(z2) == pytest.approx(pred.residual_rms, rel=1e-3)
    assert math.sqrt(u2) == pytest.approx(pred.u_rms, rel=1e-3)


@pytest.fixture(scope="module")
def short(cfg):
    sc = dataclasses.replace(cfg.scenario, duration=4.0)
    return dataclasses.replace(cfg, scenario=sc)


@pytest.fixture(scope="module")
def lim(short):
    return convex_limit(short, short.scenario, settle=1.0, max_level=2)


def test_the_bracket_holds_and_the_controller_meets_the_targets_on_the_loop_as_run(short, lim):
    s = lim.summary()
    t = Targets()
    assert s.lower_bound <= s.achieved
    assert s.residual_rms == s.achieved
    assert list(s.levels) == sorted(s.levels, reverse=True)  # each basis holds the last
    # The margins by the analysis of the sampled loop, not by the program's own constraints.
    assert s.meets_targets
    assert s.peak_sensitivity_db <= t.peak_sensitivity_db + 1e-6
    assert s.delay_margin_samples >= t.delay_margin_samples
    assert t.u_peak_sigmas * s.u_rms <= short.loop.u_max
    # The record the program charged against the project's simulator on the protocol (noise and
    # phases one realization: within the scatter of a 3 s record, measured 2 % between seeds).
    _, z, _ = _simulate(short, lim.controller, short.scenario, 1.0)
    assert float(np.sqrt(np.mean(z**2))) == pytest.approx(s.achieved, rel=0.08)


@pytest.mark.slow  # the drifted program charges every drift point: the largest convex program here
def test_a_drift_is_charged_over_the_whole_range_and_checked_by_the_prediction(short, lim):
    drifted_limit = convex_limit(short, short.scenario, settle=1.0, drift=0.05, max_level=0)
    s = drifted_limit.summary()
    assert s.drift == 0.05 and len(s.drift_residuals) == len(s.drift_points) >= 5
    assert s.achieved == pytest.approx(max(*s.drift_residuals, s.drift_worst_checked))
    assert s.lower_bound <= s.achieved
    # The analysis' own prediction of the achieved controller with the lines moved anywhere in the
    # range (a grid the program never saw): never above what the limit says it achieves.
    loop = shared_input_loop(short.axis, drifted_limit.controller)
    worst = max(predict_jitter(loop, drifted(short.scenario, f)).residual_rms for f in np.linspace(-0.05, 0.05, 33))
    assert worst <= s.achieved * 1.01
    assert s.achieved > lim.achieved  # a line that may move cannot be rejected as well as one that does not


@pytest.mark.parametrize("bad", [-0.01, 0.5, float("nan")])
def test_a_drift_outside_its_range_is_refused_by_name(short, bad):
    with pytest.raises(ScenarioError, match="line_drift"):
        convex_limit(short, short.scenario, drift=bad)


def test_line_drift_is_read_from_the_scenario_and_refused_out_of_range():
    base = {"d": {"kind": "psd", "lines": [[50.0, 1e-3]]}, "noise": {"std": [1e-6, 1e-4]}}
    assert parse_scenario({**base, "line_drift": 0.05}, nx=2, nw=1).line_drift == 0.05
    assert parse_scenario(base, nx=2, nw=1).line_drift == 0.0
    with pytest.raises(ScenarioError, match="line_drift"):
        parse_scenario({**base, "line_drift": 0.7}, nx=2, nw=1)


def test_what_binds_is_what_the_analysis_of_the_loop_finds_on_its_bound(short, lim):
    # The loose targets of paper-jitter: the sensor noise sets the limit, and no target it does not
    # list is within 0.99 of its bound by the analysis' own grid (0.087 dB below the peak target).
    s = lim.summary()
    if "peak_sensitivity" not in s.binds:
        assert s.peak_sensitivity_db < Targets().peak_sensitivity_db + 20 * math.log10(0.99) + 0.01
    # A peak target the loose optimum breaks must bind, and the analysis finds the peak on it.
    tight = Targets(peak_sensitivity_db=s.peak_sensitivity_db - 2.0)
    t = convex_limit(short, short.scenario, tight, settle=1.0, max_level=0).summary()
    assert "peak_sensitivity" in t.binds
    assert t.peak_sensitivity_db == pytest.approx(tight.peak_sensitivity_db, abs=0.05)
    assert t.achieved > s.achieved  # a tighter target cannot leave less
