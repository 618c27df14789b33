"""The competitors against independent implementations of their textbook equations.

Each controller's state space is derived (by CasADi Jacobians) from the step the simulator runs; here
it is compared with the same law built another way: python-control's discretizations for the PID,
python-control's ``dlqe`` for LQG's Kalman filter, a ZOH ESO written here from Gao's equations with
python-control, and the frequency module's hand-derived DOB-LQR state space.

With ``[loop] delay = 1`` and ``u_max`` from a config, every family built by
``design.competitors.build`` is checked in simulation (the control of sample k reaches the plant at
k + 1, saturated at ``u_max``) and against the textbook form of its delayed law: ``z^-1`` times the
undelayed PID, ADRC as a feedback around its ESO fed the control applied now, LQG's predicted current
estimator written here in numpy, and the separation principle for the two predicting families.
"""

import dataclasses
import math
import tomllib
from pathlib import Path

import control
import numpy as np
import pytest
import scipy.linalg as sla

from lqrdob_casadi.analysis.simulate import simulate
from lqrdob_casadi.controllers.adrc import Adrc
from lqrdob_casadi.controllers.lqg import Lqg, augmented_model
from lqrdob_casadi.controllers.pid import Pid
from lqrdob_casadi.errors import ConfigError, ModelError
from lqrdob_casadi.loop.frequency import sampled_loop
from lqrdob_casadi.model.config import parse
from lqrdob_casadi.modes import Family
from lqrdob_casadi.synthesis.bandwidth import bandwidth_gain
from lqrdob_casadi.synthesis.lqr import riccati_gain
from lqrdob_casadi.tuning.registry import FAMILIES, build

from conftest import PAPER, TS


def _tf_of(ss4, z):
    """``C (z I - A)^-1 B + D`` of ``(A, B, C, D)`` at the complex points ``z``."""
    A, B, C, D = ss4
    n = A.shape[0]
    return np.array([(C @ np.linalg.solve(zi * np.eye(n) - A, B) + D) for zi in z])


def _z(freqs_hz):
    return np.exp(2j * np.pi * np.asarray(freqs_hz) * TS)


FREQS = [0.3, 3.0, 29.0, 300.0, 2000.0]


def _plant_tf():
    return control.tf([PAPER["K"]], [1.0, PAPER["a"], PAPER["b"]])


def test_pid_matches_python_control_discretization(paper_axis):
    pid = Pid.tuned(paper_axis, TS, 200.0)
    # Backward Euler integral, Tustin derivative filter: python-control's own discretizations.
    I = control.sample_system(control.tf([pid.Ki], [1.0, 0.0]), TS, method="backward_diff")
    D = control.sample_system(control.tf([pid.Kd, 0.0], [pid.Tf, 1.0]), TS, method="tustin")
    C_ref = pid.Kp + I + D
    z = _z(FREQS)
    ours = _tf_of(pid.state_space(), z)[:, 0, 0]  # u per unit measured position; e = -position
    np.testing.assert_allclose(ours, -np.array([C_ref(zi) for zi in z]), rtol=1e-9)


def test_pid_knob_is_the_sampled_loop_crossover(paper_axis):
    fc = 150.0
    pid = Pid.tuned(paper_axis, TS, fc)
    P = control.sample_system(_plant_tf(), TS, method="zoh")
    I = control.sample_system(control.tf([pid.Ki], [1.0, 0.0]), TS, method="backward_diff")
    D = control.sample_system(control.tf([pid.Kd, 0.0], [pid.Tf, 1.0]), TS, method="tustin")
    L = (pid.Kp + I + D) * P
    assert abs(L(_z(fc))) == pytest.approx(1.0, rel=1e-9)


def test_pid_anti_windup_holds_the_integral_at_the_back_calculation_fixed_point(paper_axis):
    pid = Pid.tuned(paper_axis, TS, 100.0, u_max=0.5)
    step = pid.step_function()
    x, s = np.array([-1e-2, 0.0]), np.zeros(3)  # e = +1e-2 rad: Kp e alone is far beyond u_max
    for _ in range(20000):
        u, s, _, _ = step(x, 0.0, s)
    e = 1e-2
    # Back-calculation at rest: Ki Ts e + (Ts / Tt) (u_max - u_raw) = 0, u_raw = Kp e + I + Ki Ts e.
    I_fixed = pid.u_max + pid.Tt * pid.Ki * e - pid.Kp * e - pid.Ki * TS * e
    assert float(u) == pytest.approx(0.5)
    assert float(s[0]) == pytest.approx(I_fixed, rel=1e-6)


def test_lqg_filter_is_python_controls_dlqe(paper_axis):
    K = np.array([[-90.0, -30.0]])
    std = np.array([1e-6, 7e-3])
    q = 1e-8
    lqg = Lqg.tuned(paper_axis, TS, K, q, std)
    Aa, _, Ca, G = augmented_model(paper_axis, TS)
    L_pred, _, _ = control.dlqe(Aa, G, Ca, [[q]], np.diag(std**2))
    # python-control's gain is the predictor's, x_{k+1|k} = A x_{k|k-1} + ... + L (y - C x): L = Aa M.
    np.testing.assert_allclose(Aa @ lqg.M, L_pred, rtol=1e-7, atol=1e-12)


def test_lqg_compensator_is_the_current_estimator_of_the_textbook(paper_axis):
    K = np.array([[-90.0, -30.0]])
    std = np.array([1e-6, 7e-3])
    q = 1e-8
    lqg = Lqg.tuned(paper_axis, TS, K, q, std)
    Aa, Ba, Ca, G = augmented_model(paper_axis, TS)
    _, P, _ = control.dlqe(Aa, G, Ca, [[q]], np.diag(std**2))
    M = P @ Ca.T @ np.linalg.inv(Ca @ P @ Ca.T + np.diag(std**2))
    Kaug = np.hstack([K, [[-1.0]]])
    # Franklin, Powell and Workman (8.2): xf = xp + M (y - C xp), u = Kaug xf, xp+ = Aa xf + Ba u.
    I = np.eye(3)
    ref = ((Aa + Ba @ Kaug) @ (I - M @ Ca), (Aa + Ba @ Kaug) @ M, Kaug @ (I - M @ Ca), Kaug @ M)
    z = _z(FREQS)
    np.testing.assert_allclose(_tf_of(lqg.state_space(), z), _tf_of(ref, z), rtol=1e-8)


def test_lqg_needs_sensor_noise(paper_axis):
    with pytest.raises(ConfigError, match=r"noise\.std"):
        Lqg.tuned(paper_axis, TS, np.array([[-1.0, -1.0]]), 1e-8, [0.0, 0.0])


def test_adrc_eso_poles_are_exp_of_minus_wo_ts(paper_axis):
    adrc = Adrc.tuned(paper_axis, TS, 300.0)
    lam = np.linalg.eigvals(adrc.Phi_o)
    # A triple pole at -wo: the ZOH maps it to exp(-wo Ts), to the accuracy of a triple root (eps^(1/3)).
    np.testing.assert_allclose(lam.real, math.exp(-adrc.wo * TS), rtol=1e-4)
    assert adrc.b0 == pytest.approx(PAPER["K"])


def _independent_eso(wc, k, b0):
    """``(Phi, Gu, Gy, Kz)``: Gao's ESO by python-control's ZOH, and the law ``u = Kz z`` at ``r = 0``."""
    wo = k * wc
    # Gao (2003): z' = A z + B (b0 u) + Lo (y - z1), Lo = (3 wo, 3 wo^2, wo^3), written here from scratch.
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    Lo = np.array([[3 * wo], [3 * wo**2], [wo**3]])
    C = np.array([[1.0, 0.0, 0.0]])
    eso = control.ss(A - Lo @ C, np.hstack([[[0.0], [b0], [0.0]], Lo]), np.eye(3), np.zeros((3, 2)))
    d = control.sample_system(eso, TS, method="zoh")
    Kz = -np.array([[wc**2, 2 * wc, 1.0]]) / b0  # u = (kp (0 - z1) - kd z2 - z3) / b0
    return d.A, d.B[:, :1], d.B[:, 1:], Kz


def test_adrc_matches_an_independent_discrete_eso(paper_axis):
    wc, k = 300.0, 5.0
    adrc = Adrc.tuned(paper_axis, TS, wc, observer_ratio=k)
    Phi, Gu, Gy, Kz = _independent_eso(wc, k, PAPER["K"])
    ref = (Phi + Gu @ Kz, Gy @ np.array([[1.0, 0.0]]), Kz, np.zeros((1, 2)))
    z = _z(FREQS)
    np.testing.assert_allclose(_tf_of(adrc.state_space(), z), _tf_of(ref, z), rtol=1e-8)


def test_adrc_rejects_an_axis_of_relative_degree_one():
    from lqrdob_casadi.model.axis import from_state_space

    ax = from_state_space([[-1.0, 0.0], [0.0, -2.0]], [[1.0], [1.0]], [[1.0, 0.0]])
    with pytest.raises(ModelError, match="relative degree 2"):
        Adrc.tuned(ax, TS, 100.0)


def _hand_derived_state_space(ctrl):
    """DOB-LQR from ``x`` to the applied ``u`` at ``r = 0``, derived by hand (docs: loop/frequency.py).

    ``c = (sigma,)``: ``sigma+ = sigma - (L (Phi - I) + L Gamma K) x``, ``u = -sigma + (K - L) x``;
    with ``delay = 1``, ``c = (sigma, u_prev)`` and ``x_pred = Phi x + Gamma (u_prev + d_hat)``.
    """
    K, L, PmI, Gam = ctrl.K, ctrl.L, ctrl.Phi_minus_I, ctrl.Gamma
    LG = float((L @ Gam)[0, 0])
    if not ctrl.delay:
        return np.ones((1, 1)), -(L @ PmI + LG * K), -np.ones((1, 1)), K - L
    KG = float((K @ Gam)[0, 0])
    Ac = np.array([[1.0 - LG, -LG], [KG - 1.0, KG]])
    Bc = np.vstack([-(L @ PmI) - LG * L, K @ (np.eye(ctrl.nx) + PmI) + KG * L - L])
    return Ac, Bc, np.array([[0.0, 1.0]]), np.zeros((1, ctrl.nx))


@pytest.mark.parametrize("delay", [0, 1])
def test_dob_lqr_state_space_from_its_step_is_the_hand_derived_one(paper_design, delay):
    # One protocol: DOB-LQR's state space is its step's Jacobian, as every family's; here against
    # the equations derived by hand, entry by entry (the reference model and r_prev, which only r
    # drives, are left out; with reference=True they are kept, in the step's order).
    ctrl = dataclasses.replace(paper_design.controller, delay=delay)
    for ours, hand in zip(ctrl.state_space(), _hand_derived_state_space(ctrl)):
        np.testing.assert_allclose(ours, hand, rtol=1e-12, atol=1e-14)
    Ac, Bc, Cc, Dc = ctrl.state_space(reference=True)
    assert Ac.shape == (ctrl.ns, ctrl.ns) and Bc.shape == (ctrl.ns, ctrl.nx)
    np.testing.assert_array_equal(Bc[: ctrl.nx], 0.0)  # e_r is not driven by x
    z = _z(FREQS)
    np.testing.assert_allclose(_tf_of((Ac, Bc, Cc, Dc), z), _tf_of(_hand_derived_state_space(ctrl), z), rtol=1e-8)
    # Without the observer (L = 0) sigma is driven by nothing, not by r either: it stays, with its
    # pole at 1 (sigma+ = sigma), the marginal mode the L = 0 ablation reports.
    Ac0 = ctrl.with_gains(L=0 * ctrl.L).state_space()[0]
    assert Ac0.shape == (1 + delay, 1 + delay) and np.isclose(np.max(np.abs(np.linalg.eigvals(Ac0))), 1.0)


def test_every_competitor_runs_in_the_sampled_loop_analysis(paper_axis):
    for c in (Pid.tuned(paper_axis, TS, 100.0), Adrc.tuned(paper_axis, TS, 200.0)):
        loop = sampled_loop(paper_axis, c)
        assert np.max(np.abs(np.linalg.eigvals(loop.A_cl))) < 1


@pytest.mark.parametrize("delay", [0, 1])
@pytest.mark.parametrize("family", ["PID", "ADRC", "LQG"])
def test_competitor_step_compiles_to_c_that_matches_casadi(paper_axis, family, delay, tmp_path):
    from lqrdob_casadi._build import c_compiler, compile_function

    if c_compiler() is None:
        pytest.skip("no C compiler")
    K = np.array([[-60.0, -20.0]])
    make = {
        "PID": lambda: Pid.tuned(paper_axis, TS, 300.0, u_max=0.5, delay=delay),
        "ADRC": lambda: Adrc.tuned(paper_axis, TS, 300.0, u_max=0.5, delay=delay),
        "LQG": lambda: Lqg.tuned(paper_axis, TS, K, 1e-8, [1e-6, 7e-3], u_max=0.5, delay=delay),
    }
    step = make[family]().step_function()
    built = compile_function(step, cache_dir=tmp_path).function
    rng = np.random.default_rng(0)
    for _ in range(20):  # some inside and some beyond the +-0.5 V limit
        args = (rng.normal(0, [1e-2, 1.0]), rng.normal(0, 1e-2), rng.normal(0, 0.3, step.size1_in(2)))
        for a, b in zip(step(*args), built(*args)):
            np.testing.assert_allclose(np.array(b), np.array(a), rtol=1e-12, atol=1e-15)


def test_one_sample_of_delay_makes_the_pid_z_to_the_minus_one_times_itself(paper_axis):
    # A PID has no model to predict with, and in the linear loop nothing inside it sees u: the
    # delayed one is the undelayed one times z^-1. (ADRC's ESO is fed the control applied now, so its
    # inner loop changes with the delay and no such identity holds.)
    z = _z(FREQS)
    d0, d1 = (Pid.tuned(paper_axis, TS, 200.0, delay=d).state_space() for d in (0, 1))
    np.testing.assert_allclose(_tf_of(d1, z), _tf_of(d0, z) / z[:, None, None], rtol=1e-8)


# --- [loop] delay = 1 and u_max from a config, through design.competitors.build ---------------------

DELAY1 = Path(__file__).resolve().parents[1] / "docs" / "examples" / "jitter-delay1.toml"
U_MAX = 0.25  # V: not the example's 5 V, so that the value seen in the controller is the one written here
NOISE_STD = (1e-6, 7.07e-3)  # the example's sensor noise, for LQG's filter
R_SCALE = 300.0  # near the example's designed R scale (docs/jitter.md); LQG shares this K
KNOBS = {Family.PID: 160.0, Family.PID_RESONANT: 160.0, Family.ADRC: 300.0, Family.LQG: 1e-8, Family.DOB_LQR: R_SCALE}


def _config(delay=1):
    """docs/examples/jitter-delay1.toml with ``u_max = U_MAX``, ``delay`` and a short start from an offset."""
    data = tomllib.loads(DELAY1.read_text(encoding="utf-8"))
    data["loop"].update(u_max=U_MAX, delay=delay)
    # 2 cm-rad off and r = 0: every family asks for more than U_MAX at the start (checked below).
    data["scenario"] = {"duration": 0.1, "r": {"kind": "step", "amplitude": 0.0}, "x0": [2e-2, 0.0]}
    return parse(data)


def _gains(cfg):
    """``(K, L)``: the sampled Riccati gain at ``R_SCALE`` and the bandwidth observer (no LMI: cheap)."""
    ax = cfg.axis
    K, _ = riccati_gain(ax.A1, ax.B1, cfg.lqr.Q, np.atleast_2d(cfg.lqr.R) * R_SCALE, Ts=cfg.loop.Ts)
    return K, bandwidth_gain(ax, cfg.observer.bandwidth)


def _build(family, cfg):
    K, L = _gains(cfg)
    return build(family, cfg, KNOBS[Family(family)], K=K, L=L, noise_std=NOISE_STD)


def _scipy_zoh(ax):
    """``(Phi, Gamma)`` of the axis by one ``expm`` of the augmented matrix (Van Loan)."""
    n = ax.nx
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n:] = ax.A1, ax.B1
    E = sla.expm(M * TS)
    return E[:n, :n], E[:n, n:]


@pytest.mark.parametrize("family", list(FAMILIES))
def test_config_delay_and_u_max_reach_every_family_and_its_simulation(family):
    cfg = _config()
    c = _build(family, cfg)
    assert (c.delay, c.u_max, c.ns) == (1, U_MAX, c.nc + 1)
    assert c.step_function().size1_in(2) == c.ns
    c0 = _build(family, _config(delay=0))
    assert (c0.delay, c0.ns) == (0, c0.nc)
    # As the comparison simulates them: each by its own step (DOB-LQR's with its numbers as data).
    res = simulate(cfg.axis, c, cfg.scenario, compiled=False)
    x, u = res.x, res.u
    # The step carries the u it computed at sample k, as the last entry of its state at k + 1.
    np.testing.assert_array_equal(res.s[1:, -1], u[:-1])
    # The plant got it a sample late: x_k+1 = Phi x_k + Gamma u_k-1 (exact for a held input; RK4's error
    # at h |lambda| = 3e-3 is ~1e-14), and not u_k, which misses by more than 0.1 % of the state's range.
    Phi, Gam = _scipy_zoh(cfg.axis)
    u_late = np.concatenate([[0.0], u[:-2]])
    scale = np.max(np.abs(x), axis=0)
    late = (x[:-1] @ Phi.T + u_late[:, None] * Gam.T - x[1:]) / scale
    now = (x[:-1] @ Phi.T + u[:-1, None] * Gam.T - x[1:]) / scale
    assert np.max(np.abs(late)) < 1e-9
    assert np.max(np.abs(now)) > 1e-3
    # Saturation at the config's u_max: the step asked for more, the plant got the clipped value.
    assert np.max(np.abs(res.u_raw)) > 1.2 * U_MAX
    np.testing.assert_array_equal(u, np.clip(res.u_raw, -U_MAX, U_MAX))


def test_config_delay_makes_the_pid_loop_z_to_the_minus_one_times_the_undelayed_one():
    # The loop gain at the plant input, as the margins and the jitter prediction see it: a PID has
    # no model to predict with, so the delayed loop is the undelayed one times z^-1 (|L| unchanged, so
    # is the Kp that puts |L| = 1 at the crossover).
    loops = [sampled_loop(cfg.axis, _build("PID", cfg)) for cfg in (_config(delay=0), _config(delay=1))]
    L0, L1 = (lp.loop_gain(np.array(FREQS)) for lp in loops)
    np.testing.assert_allclose(L1, L0 / _z(FREQS), rtol=1e-8)


def test_delayed_adrc_is_a_feedback_around_its_eso_fed_the_control_applied_now():
    cfg = _config()
    adrc = _build("ADRC", cfg)
    wc = KNOBS[Family.ADRC]
    Phi, Gu, Gy, Kz = _independent_eso(wc, 5.0, PAPER["K"])
    # u = Kz z, z+ = Phi z + Gu u_applied + Gy y with u_applied = z^-1 u: u = Hu z^-1 u + Hy y, so the
    # applied control is z^-1 (1 - z^-1 Hu)^-1 Hy y, with Hu, Hy = Kz (z I - Phi)^-1 (Gu, Gy).
    z = _z(FREQS)
    Hu = np.array([(Kz @ np.linalg.solve(zi * np.eye(3) - Phi, Gu))[0, 0] for zi in z])
    Hy = np.array([(Kz @ np.linalg.solve(zi * np.eye(3) - Phi, Gy))[0, 0] for zi in z])
    ours = _tf_of(adrc.state_space(), z)[:, 0, :]  # u per unit measured (position, speed)
    np.testing.assert_allclose(ours[:, 0], Hy / (1 - Hu / z) / z, rtol=1e-9)
    assert np.all(ours[:, 1] == 0)  # the ESO reads position only
    # ... which is not z^-1 times the undelayed ADRC: its ESO's inner loop changes with the delay.
    undelayed = Hy / (1 - Hu)
    assert np.max(np.abs(ours[:, 0] - undelayed / z) / np.abs(ours[:, 0])) > 0.05


def _predicted_current_estimator(Aa, Ba, Ca, M, Kaug, u_max, ys):
    """LQG with one sample of computation delay, from Franklin, Powell and Workman (sec. 8.2).

    At sample k: the measurement update ``xf = xp + M (y - Ca xp)``; the prediction to the sample where
    the control will act, ``xn = Aa xf + Ba u_prev`` (``u_prev``: the control applied over this
    sample); ``u = sat(Kaug xn)``, applied over the next sample; and ``xp, u_prev <- xn, u``.
    """
    xp, u_prev, us = np.zeros(Aa.shape[0]), 0.0, []
    for y in ys:
        xf = xp + M @ (y - Ca @ xp)
        xn = Aa @ xf + Ba[:, 0] * u_prev
        u = float(np.clip(Kaug @ xn, -u_max, u_max)[0])
        us.append(u)
        xp, u_prev = xn, u
    return np.array(us)


def test_delayed_lqg_step_is_the_predicted_current_estimator_in_numpy():
    cfg = _config()
    lqg = _build("LQG", cfg)
    K, _ = _gains(cfg)
    Aa, Ba, Ca, G = augmented_model(cfg.axis, TS)
    V = np.diag(np.asarray(NOISE_STD) ** 2)
    _, P, _ = control.dlqe(Aa, G, Ca, [[KNOBS[Family.LQG]]], V)
    M = P @ Ca.T @ np.linalg.inv(Ca @ P @ Ca.T + V)
    Kaug = np.hstack([K, [[-1.0]]])  # u = K x_hat - d_hat
    # Measurements of 1 mrad and 0.3 rad/s: the control swings past +-U_MAX, so both branches are run.
    ys = np.random.default_rng(4).normal(0.0, [1e-3, 0.3], (400, 2))
    expected = _predicted_current_estimator(Aa, Ba, Ca, M, Kaug, U_MAX, ys)
    assert np.mean(np.abs(expected) == U_MAX) > 0.05
    step, s, us = lqg.step_function(), np.zeros(lqg.ns), []
    for y in ys:
        u, s, _, _ = step(y, 0.0, s)
        us.append(float(u))
    # python-control's dlqe and the LQG's Newton-refined Riccati solution give Kalman gains 2e-10 apart
    # (the random-walk pole on the unit circle conditions the equation): the same law, to that.
    np.testing.assert_allclose(us, expected, rtol=0, atol=1e-8 * U_MAX)


@pytest.mark.parametrize("family", ["LQG", "DOB-LQR"])
def test_delayed_predicting_loop_has_the_undelayed_poles_and_one_at_zero(family):
    # Separation with a one-step predictor (the estimate is carried to the sample where u acts): the
    # closed-loop poles are the regulator's eig(Phi + Gamma K), the estimator's, and the delay's 0.
    cfg = _config()
    K, L = _gains(cfg)
    Phi, Gam = _scipy_zoh(cfg.axis)
    if family == "LQG":
        Aa, _, Ca, G = augmented_model(cfg.axis, TS)
        V = np.diag(np.asarray(NOISE_STD) ** 2)
        _, P, _ = control.dlqe(Aa, G, Ca, [[KNOBS[Family.LQG]]], V)
        M = P @ Ca.T @ np.linalg.inv(Ca @ P @ Ca.T + V)
        estimator = np.linalg.eigvals(Aa @ (np.eye(3) - M @ Ca))
    else:
        estimator = np.array([1.0 - (L @ Gam)[0, 0]])  # the DOB's d_hat+ = (1 - L Gamma) d_hat
    expected = np.concatenate([np.linalg.eigvals(Phi + Gam @ K), estimator, [0.0]])
    got = np.linalg.eigvals(sampled_loop(cfg.axis, _build(family, cfg)).A_cl)
    assert got.size == expected.size
    np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(expected), atol=1e-7)
