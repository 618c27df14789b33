"""The competitors against independent implementations of their textbook equations.

Each controller's state space is derived (by CasADi Jacobians) from the step the simulator runs; here
it is compared with the same law built another way: python-control's discretizations for the PID,
python-control's ``dlqe`` for LQG's Kalman filter, a ZOH ESO written here from Gao's equations with
python-control, and the frequency module's hand-derived DOB-LQR state space.
"""

import math

import control
import numpy as np
import pytest

from lqrdob_casadi.analysis.frequency import controller_state_space, sampled_loop
from lqrdob_casadi.design.competitors import Adrc, DobLqr, Lqg, Pid
from lqrdob_casadi.design.competitors.lqg import augmented_model
from lqrdob_casadi.errors import ConfigError, ModelError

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


def test_adrc_matches_an_independent_discrete_eso(paper_axis):
    wc, k = 300.0, 5.0
    adrc = Adrc.tuned(paper_axis, TS, wc, observer_ratio=k)
    wo, b0 = k * wc, PAPER["K"]
    # Gao (2003): z' = A z + B (b0 u) + Lo (y - z1), Lo = (3 wo, 3 wo^2, wo^3), written here from scratch.
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    Lo = np.array([[3 * wo], [3 * wo**2], [wo**3]])
    C = np.array([[1.0, 0.0, 0.0]])
    eso = control.ss(A - Lo @ C, np.hstack([[[0.0], [b0], [0.0]], Lo]), np.eye(3), np.zeros((3, 2)))
    d = control.sample_system(eso, TS, method="zoh")
    Phi, Gu, Gy = d.A, d.B[:, :1], d.B[:, 1:]
    Kz = -np.array([[wc**2, 2 * wc, 1.0]]) / b0  # u = (kp (0 - z1) - kd z2 - z3) / b0
    ref = (Phi + Gu @ Kz, Gy @ np.array([[1.0, 0.0]]), Kz, np.zeros((1, 2)))
    z = _z(FREQS)
    np.testing.assert_allclose(_tf_of(adrc.state_space(), z), _tf_of(ref, z), rtol=1e-8)


def test_adrc_rejects_an_axis_of_relative_degree_one():
    from lqrdob_casadi.model.axis import from_state_space

    ax = from_state_space([[-1.0, 0.0], [0.0, -2.0]], [[1.0], [1.0]], [[1.0, 0.0]])
    with pytest.raises(ModelError, match="relative degree 2"):
        Adrc.tuned(ax, TS, 100.0)


def test_dob_lqr_jacobian_of_its_step_is_the_hand_derived_state_space(paper_design):
    import casadi as ca

    ctrl = paper_design.controller
    # The competitors' route (Jacobians of the step) on the project's own step, against the state
    # space analysis.frequency derives by hand: the two must be the same controller.
    step = DobLqr.wrap("DOB-LQR", ctrl, 1.0).step_function(saturated=False)
    x, s = ca.SX.sym("x", 2), ca.SX.sym("s", ctrl.ns)
    u, s_next, _, _ = step(x, 0.0, s)
    J = ca.Function(
        "linearized", [x, s], [ca.jacobian(s_next, s), ca.jacobian(s_next, x), ca.jacobian(u, s), ca.jacobian(u, x)]
    )
    ss = tuple(np.array(m, dtype=float) for m in J(np.zeros(2), np.zeros(ctrl.ns)))
    z = _z(FREQS)
    np.testing.assert_allclose(_tf_of(ss, z), _tf_of(controller_state_space(ctrl), z), rtol=1e-8)


def test_every_competitor_runs_in_the_sampled_loop_analysis(paper_axis):
    for c in (Pid.tuned(paper_axis, TS, 100.0), Adrc.tuned(paper_axis, TS, 200.0)):
        loop = sampled_loop(paper_axis, c)
        assert np.max(np.abs(np.linalg.eigvals(loop.A_cl))) < 1


@pytest.mark.parametrize("family", ["PID", "ADRC", "LQG"])
def test_competitor_step_compiles_to_c_that_matches_casadi(paper_axis, family, tmp_path):
    from lqrdob_casadi.ccode.build import c_compiler, compile_function

    if c_compiler() is None:
        pytest.skip("no C compiler")
    K = np.array([[-60.0, -20.0]])
    make = {
        "PID": lambda: Pid.tuned(paper_axis, TS, 300.0, u_max=0.5),
        "ADRC": lambda: Adrc.tuned(paper_axis, TS, 300.0, u_max=0.5),
        "LQG": lambda: Lqg.tuned(paper_axis, TS, K, 1e-8, [1e-6, 7e-3], u_max=0.5),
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
