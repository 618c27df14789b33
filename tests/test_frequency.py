"""The frequency analysis against independent references: the issue's measured table, python-control
on a loop built here from the CasADi step and scipy's ZOH, the time-domain simulator, and closing
the loop with each margin applied."""

from __future__ import annotations

import dataclasses
import math
import types

import casadi as ca
import control
import numpy as np
import pytest
import scipy.linalg as sla
from scipy.optimize import brentq

from lqrdob_casadi.loop.margins import loop_margins
from lqrdob_casadi.model.config import load_preset
from lqrdob_casadi.model.scenario import parse_scenario
from lqrdob_casadi.symbolic import controller_step
from lqrdob_casadi.synthesis.pipeline import design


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

# How far the designed K may sit from the K that issue 11 measured its table with. The sampled LQR
# LMI's K is not reproducible beyond the solver's path: d01's K moved by 4.6e-4 relative between
# OpenBLAS' Prescott and Haswell kernels ([-90.270, -30.194] against [-90.312, -30.208], issue 19),
# and so did its crossover (1126.5 against 1127.0 Hz). 1e-3 is twice that. L is not solved for
# (the bandwidth observer is a closed form), and every figure is checked at the K it was designed with.
GAIN_SPREAD = 1e-3

# The issue's figures as it printed them, each with half a unit of its last digit: it rounded
# (alpha 0.426 is printed 0.43, which truncation would have made 0.42).
ISSUE_R01 = {
    "crossover_hz": (1126, 0.5),
    "phase_margin_deg": (45.5, 0.05),
    "delay_margin_samples": (0.56, 0.005),
    "delay_margin_s": (112e-6, 0.5e-6),
    "peak_sensitivity_db": (9.1, 0.05),
    "alpha": (0.43, 0.005),
    "s10_db": (-61.8, 0.05),
}
ISSUE_R100 = {
    "crossover_hz": (362, 0.5),
    "phase_margin_deg": (65.7, 0.05),
    "delay_margin_samples": (2.5, 0.05),
    "peak_sensitivity_db": (2.2, 0.05),
    "alpha": (1.28, 0.005),
    "s10_db": (-50.5, 0.05),
}


def issue_figures(a) -> dict:
    return {
        "crossover_hz": a.crossover_hz,
        "phase_margin_deg": a.phase_margin_deg,
        "delay_margin_samples": a.delay_margin_samples,
        "delay_margin_s": a.delay_margin_s,
        "peak_sensitivity_db": a.peak_sensitivity_db,
        "alpha": a.disk.alpha,
        "s10_db": a.lines([10.0])[0]["sensitivity_db"],
    }


def assert_reproduces(d, table):
    """Each figure of ``d``'s loop within the issue's printed half unit plus the most it moves when each
    entry of K moves by ``GAIN_SPREAD`` relative (the corners of that box, each analysed)."""
    at = issue_figures(loop_margins(d.axis, d.controller))
    K = d.controller.K
    moved = {k: 0.0 for k in table}
    for signs in np.ndindex(*(2,) * K.size):
        Kc = K * (1 + GAIN_SPREAD * (2 * np.reshape(signs, K.shape) - 1))
        corner = issue_figures(loop_margins(d.axis, d.controller.with_gains(K=Kc)))
        for k in table:
            moved[k] = max(moved[k], abs(corner[k] - at[k]))
    for k, (printed, half_unit) in table.items():
        assert abs(at[k] - printed) <= half_unit + moved[k], (k, at[k], printed, half_unit, moved[k])


def test_reproduces_the_issue_table_for_the_paper_weights(d01):
    assert_reproduces(d01, ISSUE_R01)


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
    assert_reproduces(d100, ISSUE_R100)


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


def L_at(Lsys, f_hz) -> complex:
    """python-control's ``L(exp(j 2 pi f Ts))`` at one frequency (Hz)."""
    return complex(Lsys(np.exp(2j * np.pi * f_hz * Lsys.dt)))


def grid_roots(Lsys, value, scalar, f_lo, f_hi, n=200_001):
    """Roots in Hz of ``value(L)`` (vectorised over python-control's ``L`` on a dense log grid) where it
    changes sign, each refined by scipy's brentq on ``scalar(L_at(f))``: written here, independent of
    margins.py's grid and refinement."""
    f = np.geomspace(f_lo, f_hi, n)
    g = value(control.frequency_response(Lsys, 2 * np.pi * f).complex.ravel())
    idx = np.flatnonzero(np.sign(g[:-1]) * np.sign(g[1:]) < 0)
    return [brentq(lambda x: scalar(L_at(Lsys, x)), f[i], f[i + 1], xtol=1e-12) for i in idx]


def independent_gain_margin(Lsys, f_nyq):
    """``(gm_db, f_hz)`` closest to 0 dB over every crossing of the negative real axis, z = -1 included."""
    w180 = [x for x in grid_roots(Lsys, np.imag, lambda v: v.imag, 1e-4, f_nyq * (1 - 1e-9)) if L_at(Lsys, x).real < 0]
    L_nyq = complex(Lsys(-1.0))  # z = -1, where a real-coefficient L is real
    if L_nyq.real < 0:
        w180.append(f_nyq)
    gms = [-20 * np.log10(abs(L_at(Lsys, x))) for x in w180]
    k = int(np.argmin(np.abs(gms)))
    return gms[k], w180[k]


@pytest.mark.parametrize("which", ["d01", "d100", "d_delay"])
def test_margins_match_python_control(which, request):
    d = request.getfixturevalue(which)
    P, C = independent_loop(d)
    Lsys = -(C * P)
    _, pm, _, wgc = control.margin(Lsys)
    a = loop_margins(d.axis, d.controller)
    assert a.phase_margin_deg == pytest.approx(pm, abs=1e-6)
    assert 2 * np.pi * a.crossover_hz == pytest.approx(wgc, rel=1e-8)
    # The gain margin is not compared with margin()'s: its phase crossings are the roots of a
    # polynomial on the unit circle, and L has a pole at z = 1 (the observer's integrator), where
    # Im L = 0 is degenerate. Whether margin() reports that root (|L| ~ 1e7 there: a gain margin of
    # -152 dB for d01 with OpenBLAS' Haswell kernel, -120 dB for d100 with Prescott) or drops it turns
    # on the last bits of the designed gains; and it never counts z = -1. So the reference is the
    # definition evaluated here: every sign change of Im L with Re L < 0 on a dense grid of
    # python-control's frequency response, refined by brentq, plus z = -1, the one nearest 0 dB.
    f_nyq = 0.5 / d.controller.Ts
    gm_db, f_pc = independent_gain_margin(Lsys, f_nyq)
    assert a.gain_margin_db == pytest.approx(gm_db, abs=1e-6)
    assert a.phase_crossover_hz == pytest.approx(f_pc, rel=1e-8)
    f = np.geomspace(0.1, 2500, 40)
    Lref = control.frequency_response(Lsys, 2 * np.pi * f).complex.ravel()
    fr = a.at(f)
    assert np.allclose(fr.L, Lref, rtol=1e-9, atol=0)
    Sref = control.frequency_response(control.feedback(1, Lsys), 2 * np.pi * f).complex.ravel()
    assert np.allclose(fr.S, Sref, rtol=1e-8, atol=1e-14)
    # Sensor noise to u: u = C (x + n) and x = P u, so u = (1 - C P)^-1 C n = S C n.
    Cf = control.frequency_response(C, 2 * np.pi * f).complex[0, :, :].T
    assert np.allclose(fr.noise_to_u, Sref[:, None] * Cf, rtol=1e-8, atol=1e-14)


# --- every crossover: a loop that crosses 0 dB three times, and a preset ---


def stiff_mirror():
    """A made-up stiff, lightly damped mirror loop that crosses 0 dB three times (issue 19, item 6).

    An 800 Hz axis with damping 0.05 and 5 mrad/V at 5 kHz; ``K`` is scipy's discrete Riccati gain
    for ``Q = diag(1e6, 1e6 / w0^2)``, ``R = 0.01`` (rounded), ``L`` the bandwidth observer
    ``2 pi / (50 Ts) B1^+``: no LMI, so the loop is fixed whatever the design code does. The DOB's
    integral action crosses 0 dB at about 60 Hz, the resonance lifts ``|L|`` above 1 again from
    about 540 Hz to 1340 Hz. Returns ``(axis, controller)``; also the config ``stiff_mirror_toml``.
    """
    from lqrdob_casadi.controllers.doblqr import discretize
    from lqrdob_casadi.model.axis import ReferenceModel, from_transfer_function

    ax = from_transfer_function(**STIFF_AXIS)
    ref = ReferenceModel([[0.0, 1.0], [-9e4, -480.0]], [[0.0], [9e4]])
    ctrl = discretize(ax, ref, np.zeros((1, 2)), np.zeros((1, 1)), [STIFF_K], [STIFF_L], 2e-4)
    return ax, ctrl


W0 = 2 * np.pi * 800.0
STIFF_AXIS = dict(K=5e-3 * W0**2, a=2 * 0.05 * W0, b=W0**2)
STIFF_K, STIFF_L = [39.36, -0.04055], [0.0, 0.004974]


def stiff_mirror_toml() -> str:
    """The :func:`stiff_mirror` loop as a config: the same axis and the same gains, given."""
    ax = STIFF_AXIS
    return f"""name = "stiff"
[axis]
model = "transfer_function"
K = {ax["K"]!r}
a = {ax["a"]!r}
b = {ax["b"]!r}
[reference]
wn = 300.0
zeta = 0.8
[loop]
Ts = 2e-4
[lqr]
method = "given"
Q = [[1e6, 0.0], [0.0, 0.04]]
R = 0.01
K = {STIFF_K!r}
[observer]
method = "given"
L = {STIFF_L!r}
"""


def independent_crossings(Lsys):
    """python-control's every gain crossover (``stability_margins(returnall=True)``) in Hz, with its PM."""
    _, pm, _, _, wgc, _ = control.stability_margins(Lsys, returnall=True)
    order = np.argsort(wgc)
    return np.asarray(wgc)[order] / (2 * np.pi), np.asarray(pm)[order]


def independent_rejection_bandwidth(Lsys, f_nyq):
    """The lowest frequency where |S| rises through -3 dB: dense grid of python-control's L, brentq."""
    f = np.geomspace(1e-3, f_nyq, 200_001)
    sdb = -20 * np.log10(np.abs(1 + control.frequency_response(Lsys, 2 * np.pi * f).complex.ravel())) + 3
    i = np.flatnonzero((sdb[:-1] < 0) & (sdb[1:] >= 0))[0]
    return brentq(lambda x: -20 * np.log10(abs(1 + L_at(Lsys, x))) + 3, f[i], f[i + 1], xtol=1e-12)


def test_every_crossover_of_a_loop_that_crosses_three_times():
    ax, ctrl = stiff_mirror()
    P, C = independent_loop(types.SimpleNamespace(axis=ax, controller=ctrl))
    Lsys = -(C * P)
    fc, pm = independent_crossings(Lsys)
    # A second count, by a dense grid of |L| - 1 (python-control's response, scipy's brentq)
    dense = grid_roots(Lsys, lambda v: np.abs(v) - 1, lambda v: abs(v) - 1, 1e-3, 2500 * (1 - 1e-9))
    assert len(fc) == len(dense) == 3
    assert np.allclose(fc, dense, rtol=1e-9)
    a = loop_margins(ax, ctrl)
    assert a.stable
    assert np.allclose(a.crossovers_hz, fc, rtol=1e-8)
    assert np.allclose([c.phase_margin_deg for c in a.crossovers], pm, atol=1e-6)
    # the worst crossover is the one of the smallest |PM|, here the highest, not the first
    k = int(np.argmin(np.abs(pm)))
    assert k == 2 and a.crossover_hz == pytest.approx(fc[k], rel=1e-8)
    assert a.phase_margin_deg == pytest.approx(pm[k], abs=1e-6)
    # the delay margin at each crossover, and the smallest of them, from python-control's phase
    dm = [((np.angle(L_at(Lsys, x), deg=True) + 180) % 360) / 360 / x for x in fc]
    assert np.allclose([c.delay_margin_s for c in a.crossovers], dm, rtol=1e-8)
    assert a.delay_margin_hz == pytest.approx(fc[int(np.argmin(dm))], rel=1e-8)
    # the rejection bandwidth is where the rejection ends, below the first crossover, not near the worst
    bw = independent_rejection_bandwidth(Lsys, 2500.0)
    assert a.rejection_bandwidth_hz == pytest.approx(bw, rel=1e-9)
    assert bw < fc[0] < fc[2] / 10


def test_every_crossover_of_a_preset():
    d = design(load_preset("paper-printed"))
    P, C = independent_loop(d)
    Lsys = -(C * P)
    fc, pm = independent_crossings(Lsys)
    # python-control falls back to its 'frd' method on this loop (it warns): the dense grid is a second count
    dense = grid_roots(Lsys, lambda v: np.abs(v) - 1, lambda v: abs(v) - 1, 1e-3, 2500 * (1 - 1e-9))
    assert np.allclose(fc, dense, rtol=1e-9)
    a = loop_margins(d.axis, d.controller)
    assert len(a.crossovers_hz) == len(fc) >= 1
    assert np.allclose(a.crossovers_hz, fc, rtol=1e-8)
    assert np.allclose([c.phase_margin_deg for c in a.crossovers], pm, atol=1e-6)
    bw = independent_rejection_bandwidth(Lsys, 0.5 / d.controller.Ts)
    assert a.rejection_bandwidth_hz == pytest.approx(bw, rel=1e-9)


def test_rejection_bandwidth_needs_a_rise_from_below():
    # |S| above -3 dB at the grid's lowest frequency and never below it: no rejection, no bandwidth
    # (it used to be the grid's first frequency). K = 0 and L = 0 leave L(z) = 0 and |S| = 1.
    ax, ctrl = stiff_mirror()
    a = loop_margins(ax, ctrl.with_gains(K=np.zeros((1, 2)), L=np.zeros((1, 2))))
    assert np.allclose(np.abs(a.response.S), 1.0)
    assert a.rejection_bandwidth_hz is None and a.crossovers == ()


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
    from oracles import closed_loop_matrix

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
    from lqrdob_casadi.loop.frequency import sampled_loop

    loop = sampled_loop(d.axis, d.controller)
    G = loop.continuous_input([1e-9, 2500.0])
    assert np.allclose(G[0][:, :1], loop.Gamma, rtol=1e-6)
    assert np.linalg.norm(G[1][:, :1] - loop.Gamma) > 0.1 * np.linalg.norm(loop.Gamma)


def test_continuous_input_next_to_an_eigenvalue_on_the_axis_is_exact():
    # A double integrator (a defective A with eigenvalue 0), where the solve would divide by ~0: G
    # against its defining integral int_0^Ts expm(A (Ts - t)) B1 exp(j w t) dt by quadrature.
    from scipy.integrate import quad_vec

    from lqrdob_casadi.controllers.doblqr import discretize
    from lqrdob_casadi.loop.frequency import sampled_loop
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
