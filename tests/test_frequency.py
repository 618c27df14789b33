"""The frequency analysis against independent references: the issue's measured table, python-control
on a loop built here from the CasADi step and scipy's ZOH, the time-domain simulator, and closing
the loop with each margin applied."""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import control
import numpy as np
import pytest
import scipy.linalg as sla

from lqrdob_casadi.analysis.margins import loop_margins
from lqrdob_casadi.design import design
from lqrdob_casadi.model.config import load_preset
from lqrdob_casadi.model.scenario import parse_scenario
from lqrdob_casadi.symbolic import controller_step


def paper_with(R=0.1, delay=0):
    """The paper preset's axis and weights with ``R`` and no targets (the design the issue measured)."""
    c = load_preset("paper")
    c = dataclasses.replace(c, lqr=dataclasses.replace(c.lqr, R=np.array([[R]]), targets=None))
    return dataclasses.replace(c, loop=dataclasses.replace(c.loop, delay=delay))


@pytest.fixture(scope="module")
def d01():
    return design(paper_with(0.1))


@pytest.fixture(scope="module")
def d100():
    return design(paper_with(100.0))


@pytest.fixture(scope="module")
def d_delay():
    return design(paper_with(100.0, delay=1))


# --- the issue's table, measured independently (python-control on the generated header's equations) ---


def test_reproduces_the_issue_table_for_the_paper_weights(d01):
    a = loop_margins(d01.axis, d01.controller)
    assert a.crossover_hz == pytest.approx(1126, abs=1.0)  # the issue prints it to the Hz (1126.6)
    assert a.phase_margin_deg == pytest.approx(45.5, abs=0.05)
    assert a.delay_margin_samples == pytest.approx(0.56, abs=0.005)
    assert a.delay_margin_s == pytest.approx(112e-6, abs=0.5e-6)
    assert a.peak_sensitivity_db == pytest.approx(9.1, abs=0.05)
    assert a.disk.alpha == pytest.approx(0.43, abs=0.005)
    assert a.lines([10.0])[0]["sensitivity_db"] == pytest.approx(-61.8, abs=0.05)


def test_reproduces_the_issue_table_for_the_printed_gains():
    d = design(load_preset("paper-printed"))
    a = loop_margins(d.axis, d.controller)
    assert a.crossover_hz == pytest.approx(9.8, abs=0.05)
    assert a.phase_margin_deg == pytest.approx(89.1, abs=0.05)
    assert a.peak_sensitivity_db == pytest.approx(0.05, abs=0.005)
    assert a.disk.alpha == pytest.approx(1.97, abs=0.005)
    assert a.lines([10.0])[0]["sensitivity_db"] == pytest.approx(-2.8, abs=0.05)
    assert a.delay_margin_samples > 50  # "large"


def test_reproduces_the_issue_table_for_R_100(d100):
    a = loop_margins(d100.axis, d100.controller)
    assert a.crossover_hz == pytest.approx(362, abs=0.5)
    assert a.phase_margin_deg == pytest.approx(65.7, abs=0.05)
    assert a.delay_margin_samples == pytest.approx(2.5, abs=0.05)
    assert a.peak_sensitivity_db == pytest.approx(2.2, abs=0.05)
    assert a.disk.alpha == pytest.approx(1.28, abs=0.005)
    assert a.lines([10.0])[0]["sensitivity_db"] == pytest.approx(-50.5, abs=0.05)


# --- python-control on the loop built here: scipy ZOH plant, controller = Jacobians of the CasADi step ---


def independent_loop(d, F=0.0):
    """``(P, C)`` as python-control systems: the plant's ZOH (scipy expm of the block matrix) and the
    controller from the Jacobians of the CasADi step (every state kept, ``r = 0``)."""
    ax, ctrl = d.axis, d.controller
    nx, Ts = ax.nx, ctrl.Ts
    M = np.zeros((nx + 1, nx + 1))
    M[:nx, :nx], M[:nx, nx:] = ax.A1 + F * ax.D2 @ ax.E1, ax.B1
    E = sla.expm(M * Ts)
    P = control.ss(E[:nx, :nx], E[:nx, nx:], np.eye(nx), np.zeros((nx, 1)), dt=Ts)
    step = controller_step(ctrl)
    x, s = ca.SX.sym("x", nx), ca.SX.sym("s", ctrl.ns)
    u, s_next, _, _ = step(x, 0, s)
    J = ca.Function("J", [x, s], [ca.jacobian(s_next, s), ca.jacobian(s_next, x), ca.jacobian(u, s), ca.jacobian(u, x)])
    Ac, Bc, Cc, Dc = (np.array(m) for m in J(np.zeros(nx), np.zeros(ctrl.ns)))
    if ctrl.delay:  # the plant gets u_prev, the step's last state; the computed u waits a sample in it
        Cc, Dc = np.eye(1, ctrl.ns, ctrl.ns - 1), np.zeros((1, nx))
    # With r = 0, e_r and r_prev are neither fed by x nor by the other states: uncontrollable, so they
    # leave every transfer function. Dropping them keeps python-control's polynomial margin() off the
    # near-cancelling pole-zero pairs they would add at the reference model's poles.
    drop = np.r_[np.arange(nx), nx + 1]
    keep = np.setdiff1d(np.arange(ctrl.ns), drop)
    assert not Bc[drop].any() and not Ac[np.ix_(drop, keep)].any()
    C = control.ss(Ac[np.ix_(keep, keep)], Bc[keep], Cc[:, keep], Dc, dt=Ts)
    return P, C


@pytest.mark.parametrize("which", ["d01", "d100", "d_delay"])
def test_margins_match_python_control(which, request):
    d = request.getfixturevalue(which)
    P, C = independent_loop(d)
    Lsys = -(C * P)
    gm, pm, wpc, wgc = control.margin(Lsys)
    a = loop_margins(d.axis, d.controller)
    assert a.phase_margin_deg == pytest.approx(pm, abs=1e-6)
    assert 2 * np.pi * a.crossover_hz == pytest.approx(wgc, rel=1e-8)
    if np.isfinite(gm):
        assert a.gain_margin_db == pytest.approx(20 * np.log10(gm), abs=1e-6)
        assert 2 * np.pi * a.phase_crossover_hz == pytest.approx(wpc, rel=1e-8)
    else:
        # python-control's margin() does not count z = -1, where L is real: the crossing at Nyquist.
        L_nyq = complex(Lsys(-1.0))
        assert L_nyq.real < 0 and abs(L_nyq.imag) < 1e-9 * abs(L_nyq)
        assert a.gain_margin_db == pytest.approx(-20 * np.log10(abs(L_nyq)), abs=1e-9)
        assert a.phase_crossover_hz == pytest.approx(0.5 / d.controller.Ts)
    f = np.geomspace(0.1, 2500, 40)
    Lref = control.frequency_response(Lsys, 2 * np.pi * f).complex.ravel()
    fr = a.at(f)
    assert np.allclose(fr.L, Lref, rtol=1e-9, atol=0)
    Sref = control.frequency_response(control.feedback(1, Lsys), 2 * np.pi * f).complex.ravel()
    assert np.allclose(fr.S, Sref, rtol=1e-8, atol=1e-14)
    # Sensor noise to u: u = C (x + n) and x = P u, so u = (1 - C P)^-1 C n = S C n.
    Cf = control.frequency_response(C, 2 * np.pi * f).complex[0, :, :].T
    assert np.allclose(fr.noise_to_u, Sref[:, None] * Cf, rtol=1e-8, atol=1e-14)


@pytest.mark.parametrize("which", ["d01", "d100"])
def test_disk_margin_matches_python_control(which, request):
    d = request.getfixturevalue(which)
    P, C = independent_loop(d)
    w = 2 * np.pi * np.geomspace(1e-3, 2500, 200_001)  # dense: python-control takes the grid's worst point
    dm, dgm, dpm = control.disk_margins(-(C * P), w, skew=0.0)
    a = loop_margins(d.axis, d.controller)
    assert a.disk.alpha == pytest.approx(dm, rel=1e-6)
    assert a.disk.phase_margin_deg == pytest.approx(dpm, rel=1e-6)
    assert a.disk.gain_margin_db[1] == pytest.approx(dgm, rel=1e-6)  # python-control gives it in dB
    assert a.disk.gain_margin_db[0] == pytest.approx(-a.disk.gain_margin_db[1])


def test_loop_poles_are_eigenvalues_of_the_designs_closed_loop_matrix(d01, d_delay):
    from lqrdob_casadi.design import closed_loop_matrix

    for d in (d01, d_delay):
        a = loop_margins(d.axis, d.controller, F=1.0)
        ev = np.linalg.eigvals(closed_loop_matrix(d.axis, d.controller, F=1.0))
        for p in a.poles:
            assert np.min(np.abs(ev - p.z)) < 1e-9
        # what closed_loop_matrix has besides: the reference model's sampled poles and r_prev's 0
        extra = np.concatenate([np.linalg.eigvals(sla.expm(d.ref.Ar * d.controller.Ts)), [0.0]])
        assert len(ev) == sum(1 if abs(p.z.imag) < 1e-12 else 2 for p in a.poles) + extra.size


def test_pole_figures_are_those_of_log_z_over_Ts(d100):
    a = loop_margins(d100.axis, d100.controller)
    for p in a.poles:
        s = np.log(p.z) / d100.controller.Ts
        assert p.tau_s == pytest.approx(-1 / s.real)
        assert p.zeta == pytest.approx(-s.real / abs(s))
        assert p.freq_hz == pytest.approx(abs(s) / 2 / np.pi)


# --- closing the loop with the margin applied: the loop sits on the stability boundary ---


def rho(sys) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(control.ss(sys).A))))


@pytest.mark.parametrize("which", ["d01", "d100", "d_delay"])
def test_gain_margin_puts_the_loop_on_the_boundary(which, request):
    d = request.getfixturevalue(which)
    P, C = independent_loop(d)
    a = loop_margins(d.axis, d.controller)
    k = 10 ** (a.gain_margin_db / 20)
    Lsys = -(C * P)
    assert rho(control.feedback(k * Lsys, 1)) == pytest.approx(1.0, abs=1e-7)
    inside, outside = (k * 0.999, k * 1.001) if k > 1 else (k * 1.001, k * 0.999)
    assert rho(control.feedback(inside * Lsys, 1)) < 1 < rho(control.feedback(outside * Lsys, 1))


@pytest.mark.parametrize("which", ["d01", "d100", "d_delay"])
def test_delay_margin_in_samples_separates_stable_from_unstable(which, request):
    d = request.getfixturevalue(which)
    P, C = independent_loop(d)
    a = loop_margins(d.axis, d.controller)
    Ts = d.controller.Ts
    zinv = control.tf([1], [1, 0], dt=Ts)
    n = math.floor(a.delay_margin_samples)
    Lsys = -(C * P)
    stable = control.feedback(Lsys * zinv**n, 1) if n else control.feedback(Lsys, 1)
    assert rho(stable) < 1 < rho(control.feedback(Lsys * zinv ** (n + 1), 1))


def test_with_L_above_one_at_nyquist_whole_samples_are_checked_directly():
    # delay = 1 and R = 10.12: |L(-1)| = 3.8, and the phase-based margin (1.6 samples) is wrong: a
    # fraction of a sample opens the Nyquist curve at z = -1 and the encirclement changes there.
    d = design(paper_with(10.12, delay=1))
    P, C = independent_loop(d)
    Lsys = -(C * P)
    assert abs(complex(Lsys(-1.0))) > 1
    a = loop_margins(d.axis, d.controller)
    assert a.delay_margin_phase_samples > 1
    zinv = control.tf([1], [1, 0], dt=d.controller.Ts)
    assert rho(control.feedback(Lsys, 1)) < 1 < rho(control.feedback(Lsys * zinv, 1))
    assert a.delay_margin_whole_samples == 0 and a.delay_margin_samples == 0


# --- the time-domain simulator: a sine at d, its steady-state amplitude and phase at the samples ---


def sine_response(d, f_hz, duration, channel="d"):
    from lqrdob_casadi.analysis.simulate import simulate

    w = 2 * np.pi * f_hz
    sig = {"kind": "sine", "amplitude": 1.0, "omega": w}
    sc = parse_scenario(
        {"duration": duration, "r": {"kind": "step", "amplitude": 0.0}, channel: sig},
        nx=d.axis.nx,
        nw=d.axis.nw,
        default_delay=d.controller.delay,
    )
    # RK4 with 8 steps a sample: 2 (the default) err by 1e-3 on a sine of three samples' period.
    res = simulate(d.axis, d.controller, sc, substeps=8)
    keep = res.t > duration - 0.2
    t, z = res.t[keep], res.z[keep]
    # z = Re(G exp(j w t)) = Re G cos(w t) - Im G sin(w t): least squares on the last 0.2 s
    X = np.column_stack([np.cos(w * t), -np.sin(w * t)])
    (re, im), *_ = np.linalg.lstsq(X, z, rcond=None)
    return 1j * complex(re, im)  # the input is sin(w t) = Re(-j exp(j w t))


@pytest.mark.parametrize("which", ["d01", "d_delay"])
def test_sine_at_d_through_the_simulator_matches_the_analysis(which, request):
    d = request.getfixturevalue(which)
    a = loop_margins(d.axis, d.controller)
    slowest = a.poles[0].tau_s
    duration = 20 * slowest + 0.2  # transients below exp(-20) ~ 2e-9 of themselves
    for f in (1.0, 29.0, 300.0, 1700.0):
        sim = sine_response(d, f, duration)
        ana = complex(a.at([f]).d_to_error[0])
        assert abs(sim - ana) <= 1e-3 * abs(ana), (f, sim, ana)


def test_sine_at_w_through_the_simulator_matches_the_analysis(d01):
    a = loop_margins(d01.axis, d01.controller)
    duration = 20 * a.poles[0].tau_s + 0.2
    for f in (2.0, 500.0):
        sim = sine_response(d01, f, duration, channel="w")
        ana = complex(a.at([f]).w_to_error[0, 0])
        assert abs(sim - ana) <= 1e-3 * abs(ana), (f, sim, ana)


def test_a_held_input_is_not_the_continuous_one():
    # The continuous-input matrix G(w) is the ZOH Gamma at w = 0 and differs from it at Nyquist.
    d = design(paper_with(100.0))
    from lqrdob_casadi.analysis.frequency import sampled_loop

    loop = sampled_loop(d.axis, d.controller)
    G = loop.continuous_input([1e-9, 2500.0])
    assert np.allclose(G[0][:, :1], loop.Gamma, rtol=1e-6)
    assert np.linalg.norm(G[1][:, :1] - loop.Gamma) > 0.1 * np.linalg.norm(loop.Gamma)


def test_continuous_input_next_to_an_eigenvalue_on_the_axis_is_exact():
    # A double integrator (a defective A with eigenvalue 0), where the solve would divide by ~0: G
    # against its defining integral int_0^Ts expm(A (Ts - t)) B1 exp(j w t) dt by quadrature.
    from scipy.integrate import quad_vec

    from lqrdob_casadi.analysis.frequency import sampled_loop
    from lqrdob_casadi.design.controller import discretize
    from lqrdob_casadi.model.axis import ReferenceModel, from_state_space

    ax = from_state_space([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], Dw=[[0.0], [1.0]])
    ref = ReferenceModel([[0.0, 1.0], [-4.0, -2.8]], [[0.0], [4.0]])
    ctrl = discretize(
        ax, ref, np.zeros((1, 2)), np.zeros((1, 1)), np.array([[-100.0, -10.0]]), np.array([[0.0, 50.0]]), 1e-3
    )
    loop = sampled_loop(ax, ctrl)
    for f in (0.0, 1e-6, 1.0, 400.0):
        w = 2 * np.pi * f

        def integrand(t, w=w):
            return sla.expm(ax.A1 * (1e-3 - t)) @ ax.B1[:, 0] * np.exp(1j * w * t)

        ref_G, _ = quad_vec(integrand, 0, 1e-3, epsabs=1e-16, epsrel=1e-12)
        assert np.allclose(loop.continuous_input([f])[0][:, 0], ref_G, rtol=1e-9, atol=1e-15)
