"""A fractional computational latency, ``[loop] delay = n + f`` (issue 31, item 3).

Each path is checked against a second method that treats the latency on its own (the controller, its
step or its step's Jacobian, is what runs in both):

- the plant with the latency against ``scipy.signal.cont2discrete`` and a quadrature of ``expm``;
- the certified loop against a hand-built one (the step's CasADi Jacobian around that plant);
- the margins against the loop gain of the continuous plant sampled by the aliasing (Poisson) sum,
  ``P(e^jwT) = 1/T sum_k G(s_k) e^(-s_k d T) (1 - e^(-s_k T)) / s_k``, the held, delayed input as
  the engineer writes it (no state space of the delay, no modified-z formula);
- the simulator against ``solve_ivp`` with the input switched at ``t_k + d Ts``.
"""

import dataclasses
import math
import tomllib

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import quad_vec, solve_ivp
from scipy.optimize import brentq, minimize_scalar
from scipy.signal import cont2discrete

from lqrdob_casadi import api
from lqrdob_casadi.analysis.simulate import simulate
from lqrdob_casadi.errors import ConfigError
from lqrdob_casadi.loop.closed import closed_loop
from lqrdob_casadi.model.config import parse, preset_text
from lqrdob_casadi.model.sampling import split_delay, zoh_late

from conftest import requires_cc

DELAYS = (0.3, 1.5)


def config_with(delay, **scenario):
    data = tomllib.loads(preset_text("paper"))
    data["loop"]["delay"] = delay
    data["scenario"] |= scenario
    return parse(data, name=f"paper-d{delay}")


@pytest.fixture(scope="module")
def designs():
    return {d: api.design(config_with(d)) for d in DELAYS}


# (a) The plant with the latency ---------------------------------------------------------------


@pytest.mark.parametrize("f", [0.3, 0.5])
@pytest.mark.parametrize("F", [-1.0, 0.6])
def test_the_late_plant_is_the_hold_switched_within_the_sample(paper_axis, f, F):
    A, B, Ts = paper_axis.A(F), paper_axis.B(F), 2e-4
    n = A.shape[0]
    Phi_a, Gam_a = zoh_late(A, B, Ts, f)
    C, D = np.eye(n), np.zeros((n, 1))
    Phi = cont2discrete((A, B, C, D), Ts, method="zoh")[0]
    Gamma_0 = cont2discrete((A, B, C, D), (1 - f) * Ts, method="zoh")[1]  # u_in held over the last (1-f) Ts
    # u_old held over [0, f Ts): its effect at Ts is int_{(1-f) Ts}^{Ts} expm(A s) ds B.
    Gamma_1 = quad_vec(lambda s: sla.expm(A * s) @ B, (1 - f) * Ts, Ts, epsabs=1e-16, epsrel=1e-13)[0]
    np.testing.assert_allclose(Phi_a[:n, :n], Phi, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(Phi_a[:n, n:], Gamma_1, rtol=1e-9, atol=1e-16)
    np.testing.assert_allclose(Gam_a[:n], Gamma_0, rtol=1e-10, atol=1e-16)
    np.testing.assert_array_equal(Phi_a[n:], 0.0)  # u_old+ = u_in
    np.testing.assert_array_equal(Gam_a[n:], 1.0)
    assert np.abs(Gamma_1).max() > 0.1 * np.abs(Gamma_0).max()  # the fraction is not a rounding


@pytest.mark.parametrize("f", [0.3, 0.5])
def test_one_sample_of_the_late_plant_is_the_integrated_one(paper_axis, f):
    A, B, Ts = paper_axis.A1, paper_axis.B1[:, 0], 2e-4
    x0, u_old, u_in = np.array([1e-3, -0.2]), 0.7, -1.3
    Phi_a, Gam_a = zoh_late(paper_axis.A1, paper_axis.B1, Ts, f)
    x = x0
    for a, b, u in ((0.0, f * Ts, u_old), (f * Ts, Ts, u_in)):
        x = solve_ivp(lambda t, x, u=u: A @ x + B * u, (a, b), x, method="DOP853", rtol=1e-13, atol=1e-16).y[:, -1]
    z = Phi_a @ np.r_[x0, u_old] + Gam_a[:, 0] * u_in
    np.testing.assert_allclose(z[:2], x, rtol=1e-10, atol=1e-15)
    assert z[2] == u_in


def hand_loop(axis, ctrl, F):
    """``z = (x, u_old, s)``: the step's CasADi Jacobian around the late plant of the quadrature."""
    import casadi as ca

    nx, ns, f = axis.nx, ctrl.ns, ctrl.fraction
    A, B, Ts = axis.A(F), axis.B(F), ctrl.Ts
    x, s = ca.SX.sym("x", nx), ca.SX.sym("s", ns)
    out = ctrl.step_function(saturated=False)(x=x, r=0, s=s)
    J = np.array(ca.Function("J", [x, s], [ca.jacobian(ca.vertcat(out["u"], out["s_next"]), ca.vertcat(x, s))])(0, 0))
    Phi = sla.expm(A * Ts)
    G0 = quad_vec(lambda t: sla.expm(A * t) @ B, 0.0, (1 - f) * Ts, epsabs=1e-16, epsrel=1e-13)[0]
    G1 = quad_vec(lambda t: sla.expm(A * t) @ B, (1 - f) * Ts, Ts, epsabs=1e-16, epsrel=1e-13)[0]
    # The plant's input: u itself, or the step's u_prev (the last entry of s) with a whole sample held.
    u_in = J[:1] if ctrl.delay == 0 else np.eye(1, nx + ns, nx + ns - 1)
    u_in = np.insert(u_in, nx, 0.0, axis=1)  # in z, u_old sits after x
    Js = np.insert(J[1:], nx, 0.0, axis=1)
    x_rows = np.hstack([Phi, G1, np.zeros((nx, ns))]) + G0 @ u_in
    return np.vstack([x_rows, u_in, Js])


@pytest.mark.parametrize("delay", DELAYS)
@pytest.mark.parametrize("F", [-1.0, 0.0, 1.0])
def test_the_certified_loop_is_the_step_around_the_late_plant(designs, delay, F):
    d = designs[delay].design
    assert (d.controller.delay, d.controller.fraction) == split_delay(delay)
    M = closed_loop(d.axis, d.controller, F)
    np.testing.assert_allclose(M, hand_loop(d.axis, d.controller, F), rtol=1e-9, atol=1e-12)
    # The certificate is of that loop.
    assert d.sampled.spectral_radius[F] == pytest.approx(np.abs(np.linalg.eigvals(M)).max(), rel=1e-12)


# (b) The margins ------------------------------------------------------------------------------


def aliased_loop_gain(axis, ctrl, delay, f_hz, terms=20000):
    """``L = -z^n C(z) P_d(z)``: the controller's own transfer function (its step's Jacobian, its whole
    sample of delay taken back out by ``z^n``) on the continuous plant sampled by the aliasing sum."""
    Ac, Bc, Cc, Dc = ctrl.state_space()
    Ts = ctrl.Ts
    lam, V = np.linalg.eig(axis.A1)
    VB = np.linalg.solve(V, axis.B1)[:, 0]
    k = np.arange(-terms, terms + 1)
    out = []
    for fq in np.atleast_1d(f_hz):
        s = 2j * np.pi * (fq + k / Ts)
        h = np.exp(-s * delay * Ts) * (1 - np.exp(-s * Ts)) / s  # the delayed zero-order hold
        P = V @ (VB * np.array([np.sum(h / (s - li)) for li in lam])) / Ts  # (sI - A)^-1 B, aliased
        z = np.exp(2j * np.pi * fq * Ts)
        C = Cc @ np.linalg.solve(z * np.eye(Ac.shape[0]) - Ac, Bc) + Dc
        out.append(-(z ** int(ctrl.delay)) * (C @ P[: Bc.shape[1]])[0])  # the states the step reads
    return np.array(out)


def margins_of(Lf, Ts):
    """Crossover, phase margin, delay margin (samples) and peak |S| (dB) of the loop gain ``Lf(f)``."""
    f = np.logspace(1, np.log10(0.5 / Ts), 400)
    g = np.log(np.abs(Lf(f)))
    i = np.flatnonzero(np.sign(g[:-1]) != np.sign(g[1:]))
    fc = [brentq(lambda x: math.log(abs(Lf(x)[0])), f[j], f[j + 1], xtol=1e-9) for j in i]
    pm = [(math.degrees(np.angle(Lf(x)[0])) % 360.0) - 180.0 for x in fc]
    dm = [math.radians(p) / (2 * math.pi * x) / Ts for p, x in zip(pm, fc)]
    s = 1 / np.abs(1 + Lf(f))
    j = min(max(int(np.argmax(s)), 1), f.size - 2)
    pk = minimize_scalar(lambda x: -1 / abs(1 + Lf(x)[0]), bounds=(f[j - 1], f[j + 1]), method="bounded")
    return fc, pm, dm, 20 * math.log10(max(-pk.fun, s.max()))


@pytest.mark.parametrize("delay", DELAYS)
def test_the_margins_are_those_of_the_aliased_continuous_plant_with_the_latency(designs, delay):
    r = designs[delay]
    ctrl, axis = r.design.controller, r.config.axis
    fc, pm, dm, peak = margins_of(lambda f: aliased_loop_gain(axis, ctrl, delay, f), ctrl.Ts)
    a = api.analyze(r)
    k = int(np.argmin(np.abs(pm)))
    # The brief asks 1 %; they agree to about 1e-10 (the aliased sum is truncated at 20,000 terms).
    assert a.crossover_hz == pytest.approx(fc[k], rel=1e-6)
    assert a.phase_margin_deg == pytest.approx(pm[k], rel=1e-6)
    assert a.delay_margin_samples == pytest.approx(min(dm), rel=1e-6)
    assert a.peak_sensitivity_db == pytest.approx(peak, rel=1e-6)
    # The targets (peak |S| <= 6 dB, delay margin >= 1 sample) held on the loop with the latency.
    assert peak <= 6.0 + 1e-3 and min(dm) >= 1.0 - 1e-3
    # Not the margins of the loop without the fraction: the check can fail.
    whole = dataclasses.replace(ctrl, fraction=0.0)
    _, pm0, _, _ = margins_of(lambda f: aliased_loop_gain(axis, whole, split_delay(delay)[0], f), ctrl.Ts)
    assert abs(min(pm0, key=abs) - pm[k]) > 5.0


# (c) The simulator ----------------------------------------------------------------------------


def integrated_run(axis, ctrl, sc):
    """The loop with the plant integrated by DOP853, the held input switched at ``t_k + d Ts``."""
    Ts, whole, f = ctrl.Ts, *split_delay(sc.delay)
    step = ctrl.step_function()
    n = round(sc.duration / Ts) + 1
    A, B, Dw, DE = axis.A1, axis.B1[:, 0], axis.Dw, axis.D2 @ axis.E1

    def rhs(t, x, u):
        w = np.array([sig(t) for sig in sc.w]).reshape(-1)
        return (A + float(sc.F(t)) * DE) @ x + B * (u + float(sc.d(t))) + Dw @ w

    x, s, past = np.asarray(sc.x0, float), np.zeros(ctrl.ns), [0.0, 0.0, 0.0]
    xs = np.empty((n, axis.nx))
    for k in range(n):
        xs[k] = x
        u, s_next, _, _ = step(x[: ctrl.ny], float(sc.r(k * Ts)), s)  # what it measures
        past = [float(u), *past[:2]]  # the controls of 0, 1, 2 samples ago
        t0 = k * Ts
        for a, b, ua in ((t0, t0 + f * Ts, past[whole + 1]), (t0 + f * Ts, t0 + Ts, past[whole])):
            if b > a:
                x = solve_ivp(rhs, (a, b), x, method="DOP853", rtol=1e-12, atol=1e-16, args=(ua,)).y[:, -1]
        s = np.asarray(s_next).ravel()
    return xs


@pytest.mark.parametrize("delay", DELAYS)
def test_the_simulator_switches_the_input_inside_the_sample(designs, delay):
    r = designs[delay]
    ctrl, axis = r.design.controller, r.config.axis
    sc = dataclasses.replace(r.config.scenario, duration=0.1)
    assert sc.delay == delay  # the scenario takes [loop] delay
    res = simulate(axis, ctrl, sc)
    ref = integrated_run(axis, ctrl, sc)
    scale = np.abs(ref).max(axis=0)
    assert np.abs(res.x - ref).max(axis=0) / scale == pytest.approx(0, abs=1e-9)  # measured: 5e-13
    # The project's own second method (analysis/reference.py) switches at the same instant.
    from lqrdob_casadi.analysis.reference import simulate_reference

    np.testing.assert_allclose(simulate_reference(axis, ctrl, sc).x, ref, rtol=0, atol=1e-9 * scale.max())
    # Rounding the latency to a whole sample would be seen: the check can fail.
    rounded = simulate(axis, ctrl, dataclasses.replace(sc, delay=round(delay)))
    assert np.abs(rounded.x - ref).max(axis=0).max() / scale.max() > 1e-4


# (d) Bad input --------------------------------------------------------------------------------


@pytest.mark.parametrize("bad", [2.5, -0.1, "x", True])
def test_a_latency_outside_0_to_2_samples_is_refused_naming_the_key(bad):
    with pytest.raises(ConfigError, match=r"\[loop\] delay must be a latency in samples, a number in \[0, 2\]"):
        config_with(bad)


def test_the_cli_refuses_a_bad_latency_without_a_traceback(cli, tmp_path):
    text = preset_text("paper").replace("[loop]\n", "[loop]\ndelay = 2.5\n", 1)
    path = tmp_path / "late.toml"
    path.write_text(text)
    code, _out, err = cli("design", str(path))
    assert code != 0 and "[loop] delay must be a latency in samples" in err and "Traceback" not in err


# Every path through the one constructor ---------------------------------------------------------


def test_a_competitor_built_from_the_config_carries_the_fraction(designs):
    from lqrdob_casadi.loop.frequency import sampled_loop
    from lqrdob_casadi.tuning.registry import build

    cfg = designs[0.3].config
    pid = build("pid", cfg, 200.0)
    assert pid.fraction == pytest.approx(0.3) and pid.delay == 0
    f = np.array([50.0, 200.0, 1000.0, 2400.0])
    late = sampled_loop(cfg.axis, pid).loop_gain(f)
    np.testing.assert_allclose(late, aliased_loop_gain(cfg.axis, pid, 0.3, f), rtol=1e-8)
    now = sampled_loop(cfg.axis, dataclasses.replace(pid, fraction=0.0)).loop_gain(f)
    assert np.abs(late / now - 1).min() > 1e-3  # the fraction is seen


def test_the_robust_sweep_draws_fractional_latencies_and_runs_them_as_simulated(designs):
    from lqrdob_casadi.analysis.robust.engine import loop_measures, perturbed_axis
    from lqrdob_casadi.analysis.robust.sim import simulate_plant
    from lqrdob_casadi.analysis.robust.study import make_job

    r = designs[0.3]
    data = tomllib.loads(preset_text("paper"))
    data["loop"]["delay"] = 0.3
    data["scenario"]["duration"] = 0.1
    data["robustness"] = {"delay": [0.3, 1.3], "K": {"rel": 0.1}}
    cfg = parse(data)
    assert cfg.robustness.delay == (0.3, 1.3)
    job = make_job(cfg, r.design.controller)
    nominal = {"K": 0.0, "a": 0.0, "b": 0.0, "delay": 0.3, "F": 0.0}
    late = {"K": -0.1, "a": 0.0, "b": 0.0, "delay": 1.3, "F": 0.0}
    m = loop_measures(job, [nominal, late], 1.0)
    a = api.analyze(r)
    assert m["delay_margin_samples"][0] == pytest.approx(a.delay_margin_samples, rel=1e-3)
    assert m["peak_sensitivity_db"][0] == pytest.approx(a.peak_sensitivity_db, abs=1e-2)
    assert m["rho"][0] == pytest.approx(np.abs(np.linalg.eigvals(closed_loop(cfg.axis, job.controller))).max())
    # A drawn plant one sample later still (K - 10 %: stable): its margin against the aliased loop gain, and the
    # compiled sweep against the integrated loop.
    plant = perturbed_axis(cfg, late)
    assert m["rho"][1] < 1.0
    dm_late = margins_of(lambda f: aliased_loop_gain(plant, job.controller, 1.3, f), cfg.loop.Ts)[2]
    assert m["delay_margin_samples"][1] == pytest.approx(min(dm_late), rel=1e-3)
    res = simulate_plant(job, plant, F_gain=1.0, delay=1.3)
    ref = integrated_run(plant, job.controller, dataclasses.replace(cfg.scenario, delay=1.3))
    assert np.abs(res.x - ref).max() / np.abs(ref).max() < 1e-9


def test_the_golden_vectors_are_the_late_loop_and_the_header_says_when_to_write_u(designs, tmp_path):
    from lqrdob_casadi.ccode.vectors import read_vectors

    r = designs[0.3]
    api.generate(r, tmp_path)
    header = (tmp_path / "lqrdob.h").read_text()
    assert "_OUTPUT_AT_S" in header and "[loop] delay = 0.3" in header
    at = float(header.split("#define LQRDOB_OUTPUT_AT_S ")[1].split()[0])
    assert at == pytest.approx(0.3 * 2e-4, rel=1e-12)
    _, x, _ = read_vectors(tmp_path / "vectors.csv")
    sc = dataclasses.replace(r.config.scenario, duration=0.05)
    ref = integrated_run(r.config.axis, r.design.controller, sc)
    np.testing.assert_allclose(x[: len(ref)], ref, rtol=0, atol=1e-9 * np.abs(ref).max())


@requires_cc
def test_the_generated_c_step_in_the_late_loop_is_the_integrated_loop(designs):
    from lqrdob_casadi.ccode import sil

    r = designs[1.5]
    sc = dataclasses.replace(r.config.scenario, duration=0.05)
    ref = integrated_run(r.config.axis, r.design.controller, sc)
    c_run = simulate(r.config.axis, r.design.controller, sc, step=sil.compiled_step(r.design))
    np.testing.assert_allclose(c_run.x, ref, rtol=0, atol=1e-9 * np.abs(ref).max())


def test_a_whole_latency_writes_no_output_time(tmp_path):
    api.generate(api.design(config_with(1)), tmp_path)
    assert "_OUTPUT_AT_S" not in (tmp_path / "lqrdob.h").read_text()


def test_a_position_sensed_design_runs_its_estimator_in_the_late_loop():
    from lqrdob_casadi.model.mirror import Mirror, config_text

    # The 300 Hz mirror of issue 31 at 10 kHz (the paper's LQR poles are repeated: no estimator there).
    data = tomllib.loads(config_text(Mirror(300.0, 0.05, 2e-3, 1e4, u_max=5.0, delay=0.3)))
    data["loop"]["sensors"] = "position"
    r = api.design(parse(data))
    ctrl, axis = r.design.controller, r.config.axis
    assert ctrl.ny == 1 and ctrl.fraction == pytest.approx(0.3)
    _, _, dm, peak = margins_of(lambda f: aliased_loop_gain(axis, ctrl, 0.3, f), ctrl.Ts)
    a = api.analyze(r)
    assert a.delay_margin_samples == pytest.approx(min(dm), rel=1e-6)
    assert a.peak_sensitivity_db == pytest.approx(peak, rel=1e-6)
    sc = dataclasses.replace(r.config.scenario, duration=0.05)
    ref = integrated_run(axis, ctrl, sc)
    # RK4 at h |lambda| = 0.02 on this stiff mirror: 2e-9 measured, the brief's 1e-6 asked.
    assert (np.abs(simulate(axis, ctrl, sc).x - ref).max(axis=0) / np.abs(ref).max(axis=0)).max() < 1e-6


def test_the_paths_that_hold_whole_samples_only_say_so():
    from lqrdob_casadi.selection.jitter import compare_jitter

    with pytest.raises(ConfigError, match=r"\[loop\] delay must be 0 or 1 \(whole samples\) for the jitter comparison"):
        compare_jitter(config_with(0.3))
    from lqrdob_casadi.model.tiptilt_config import parse_tip_tilt, tip_tilt_preset_text

    data = tomllib.loads(tip_tilt_preset_text("tip-tilt"))
    data["loop"]["delay"] = 0.3
    with pytest.raises(ConfigError, match=r"\[loop\] delay of a tip-tilt mirror must be 0 or 1"):
        parse_tip_tilt(data)


@pytest.mark.parametrize("substeps", [40, 80])  # segments of 12 and 28, 24 and 56: one folded, both folded
def test_the_switch_is_exact_with_folded_sub_steps_too(designs, substeps):
    r = designs[0.3]
    ctrl, axis = r.design.controller, r.config.axis
    sc = dataclasses.replace(r.config.scenario, duration=0.02)
    ref = integrated_run(axis, ctrl, sc)
    res = simulate(axis, ctrl, sc, substeps=substeps)
    assert (np.abs(res.x - ref).max(axis=0) / np.abs(ref).max(axis=0)).max() < 1e-9


def test_a_latency_of_two_samples_is_the_held_sample_and_a_whole_one_on_the_older_control(designs):
    r = designs[1.5]  # delay margin 1.87 beyond 1.5 samples: stable at 2
    ctrl, axis = r.design.controller, r.config.axis
    assert split_delay(2) == (1, 1.0)
    sc = dataclasses.replace(r.config.scenario, duration=0.05, delay=2)
    ref = integrated_run(axis, ctrl, sc)
    assert (np.abs(simulate(axis, ctrl, sc).x - ref).max(axis=0) / np.abs(ref).max(axis=0)).max() < 1e-9
    assert np.abs(np.linalg.eigvals(closed_loop(axis, ctrl, delay=2))).max() < 1.0
    assert np.abs(np.linalg.eigvals(closed_loop(axis, ctrl, delay=2 + 0.0))).max() == pytest.approx(
        np.abs(np.linalg.eigvals(closed_loop(axis, ctrl, delay=1.999999))).max(), abs=1e-5
    )


def test_the_targets_choice_of_another_latency_is_not_taken_from_the_cache():
    # The R the targets chose is cached by config; a latency's fraction is part of the loop, so a
    # design at 0.3 samples after one at 0 must choose as a fresh process does.
    from lqrdob_casadi._cache import clear_all

    clear_all()
    fresh = api.design(config_with(0.3)).R
    clear_all()
    api.design(config_with(0))
    after = api.design(config_with(0.3)).R
    assert after == fresh and after != api.design(config_with(0)).R
