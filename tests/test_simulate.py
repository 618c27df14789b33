"""The sampled-data simulator against second methods: DOP853, the step itself, an expm loop, closed forms."""

import dataclasses
import warnings

import numpy as np
import pytest
import scipy.linalg as sla

from lqrdob_casadi._build import compile_function
from lqrdob_casadi.analysis.performance import performance
from lqrdob_casadi.analysis.reference import simulate_reference
from lqrdob_casadi.analysis.simulate import simulate
from lqrdob_casadi.errors import ScenarioError
from lqrdob_casadi.model.scenario import Step, Zero, parse_scenario
from lqrdob_casadi.symbolic import controller_step
from lqrdob_casadi.synthesis.pipeline import design

from conftest import requires_cc, with_loop


@pytest.fixture
def paper(paper_weights_design):
    return paper_weights_design  # the paper's weights as written (R = 0.1): the simulator's tests


@pytest.fixture
def printed(printed_design):
    return printed_design


def short(des, duration, **changes):
    """The design's (the paper's) scenario, shortened and changed."""
    return dataclasses.replace(des.config.scenario, duration=duration, **changes)


def test_rk4_default_substeps_stay_within_1e_9_of_dop853(paper):
    # The paper's scenario (d = sin t, w = exp(-5t), F = sin t) for 1 s; docs/simulation.md has 40 s.
    sc = short(paper, 1.0)
    rk4 = simulate(paper.axis, paper.controller, sc, compiled=False)
    ref = simulate_reference(paper.axis, paper.controller, sc)
    assert rk4.substeps == 2
    assert np.abs(rk4.x - ref.x).max() <= 1e-9
    assert np.abs(rk4.u - ref.u).max() <= 1e-9


def test_simulated_controller_outputs_equal_controller_step_on_the_recorded_inputs(paper):
    # Noise, a sample of delay and an active saturation: every branch of the step is exercised.
    ctrl = design(with_loop(paper.config, u_max=1.2)).controller
    noise = {"std": [1e-5, 1e-3], "seed": 3}
    sc = dataclasses.replace(short(paper, 0.2), noise_std=tuple(noise["std"]), noise_seed=noise["seed"], delay=1)
    res = simulate(paper.axis, ctrl, sc, compiled=False)
    step = controller_step(ctrl)  # the constant-folded step, not the parametric one the run used
    s = res.s
    for k in range(res.t.size - 1):
        u, s_next, d_hat, u_raw = (np.asarray(v).ravel() for v in step(res.x_meas[k], res.r[k], s[k]))
        np.testing.assert_allclose(
            [u[0], u_raw[0], d_hat[0]], [res.u[k], res.u_raw[k], res.d_hat[k]], rtol=1e-12, atol=1e-12
        )
        np.testing.assert_allclose(s_next, s[k + 1], rtol=1e-12, atol=1e-15)
    assert np.any(np.abs(res.u_raw) > 1.2) and np.abs(res.u).max() == 1.2
    np.testing.assert_array_equal(res.u_applied[1:], res.u[:-1])


def _expm_loop(d, n, r):
    """The sampled loop written out with numpy: exact ZOH of the nominal plant, d = w = F = 0."""
    c, ax, ref = d.controller, d.axis, d.ref
    Ts, nx = c.Ts, ax.nx

    def zoh(A, B):
        M = np.zeros((nx + 1, nx + 1))
        M[:nx, :nx], M[:nx, nx:] = A, B
        E = sla.expm(M * Ts)
        return E[:nx, :nx], E[:nx, nx:]

    Phi, Gam = zoh(ax.A1, ax.B1)
    Phi_r, Gam_r = zoh(ref.Ar, ref.Br)
    x, xr, sigma = np.zeros(nx), np.zeros(nx), 0.0
    K1, K2, K, L = c.K1[0], c.K2[0, 0], c.K[0], c.L[0]
    xs, us = [], []
    for _ in range(n):
        d_hat = sigma + L @ x
        u = K1 @ xr + K2 * r + K @ (x - xr) - d_hat
        xs.append(x)
        us.append(u)
        sigma = sigma - L @ (Phi - np.eye(nx)) @ x - (L @ Gam)[0] * (u + d_hat)
        x, xr = Phi @ x + Gam[:, 0] * u, Phi_r @ xr + Gam_r[:, 0] * r
    return np.array(xs), np.array(us)


@pytest.mark.parametrize("name", ["paper", "printed"])
def test_linear_closed_loop_matches_an_expm_zoh_loop_to_1e_10(name, request):
    d = request.getfixturevalue(name)
    sc = short(d, 1.0, d=Zero(), w=(Zero(),), F=Zero(), r=Step(1.0))
    res = simulate(d.axis, d.controller, sc, compiled=False)
    x, u = _expm_loop(d, res.t.size, 1.0)
    assert np.abs(res.x - x).max() < 1e-10
    assert np.abs(res.u - u).max() < 1e-10


@pytest.mark.parametrize("name, duration", [("paper", 0.05), ("printed", 0.5)])
def test_observer_error_decays_with_the_discrete_pole_one_minus_L_Gamma(name, duration, request):
    d = request.getfixturevalue(name)
    sc = short(d, duration, d=Step(0.5), w=(Zero(),), F=Zero())
    res = simulate(d.axis, d.controller, sc, compiled=False)
    # e_d+ = (1 - L Gamma) e_d, exactly for the ZOH plant
    pole = 1.0 - float((d.controller.L @ d.controller.Gamma)[0, 0])
    k = np.arange(res.t.size)
    e_d = res.d - res.d_hat
    np.testing.assert_allclose(e_d, 0.5 * pole**k, rtol=1e-9, atol=1e-12)
    settled = k >= np.log(1e-7 / 0.5) / np.log(pole)
    assert settled.any() and np.abs(e_d[settled]).max() < 1e-6


def test_saturation_caps_u_at_u_max_and_worsens_tracking_without_observer_windup(paper):
    sc = short(paper, 6.0)
    free = simulate(paper.axis, paper.controller, sc, compiled=False)
    u_max = 2.0
    assert np.abs(free.u).max() > u_max  # the unsaturated run needs more: the limit is active
    # [loop] u_max of the config reaches the simulated loop through design() and its controller.
    limited = design(with_loop(paper.config, u_max=u_max))
    sat = simulate(paper.axis, limited.controller, sc, compiled=False)
    assert np.abs(sat.u_applied).max() == pytest.approx(u_max, abs=1e-15)
    p_free, p_sat = performance(free, z_final=0.25), performance(sat, z_final=0.25)
    assert p_sat.tracking_rms > 10 * p_free.tracking_rms
    # The observer is fed the applied u, so the limit does not corrupt its estimate.
    assert p_sat.dob_error_rms == pytest.approx(p_free.dob_error_rms, rel=1e-3)


def _delayed_loop_radius(d) -> float:
    """Spectral radius of the nominal loop with u applied one sample late: state (x, xr, sigma, u_prev)."""
    c, nx = d.controller, d.axis.nx
    Phi = np.eye(nx) + c.Phi_minus_I
    Z, I = np.zeros, np.eye(nx)
    Uz = np.hstack([c.K - c.L, c.K1 - c.K, -np.ones((1, 1)), Z((1, 1))])
    Dz = np.hstack([c.L, Z((1, nx)), np.ones((1, 1)), Z((1, 1))])
    Xz = np.hstack([I, Z((nx, nx + 2))])
    rows = [
        np.hstack([Phi, Z((nx, nx + 1)), c.Gamma]),
        np.hstack([Z((nx, nx)), I + c.Phi_r_minus_I, Z((nx, 2))]),
        np.hstack([Z((1, 2 * nx)), np.ones((1, 1)), Z((1, 1))]) - c.L @ c.Phi_minus_I @ Xz - c.L @ c.Gamma @ (Uz + Dz),
        Uz,
    ]
    return float(np.abs(np.linalg.eigvals(np.vstack(rows))).max())


def test_one_sample_of_delay_destabilises_the_paper_design_at_its_delayed_loop_rate(paper):
    rho = _delayed_loop_radius(paper)
    assert rho > 1.1  # the near-deadbeat speed loop (pole z = -0.25) has no margin for a sample of delay
    sc = short(paper, 0.2, delay=1)
    res = simulate(paper.axis, paper.controller, sc, compiled=False)
    growth = (np.abs(res.u[900]) / np.abs(res.u[700])) ** (1 / 200)
    assert growth == pytest.approx(rho, rel=0.02)
    assert simulate(paper.axis, paper.controller, short(paper, 0.2), compiled=False).diverged_at is None


def test_one_sample_of_delay_shifts_a_feedforward_loop_by_one_sample(printed):
    # K = 0, L = 0 leaves the model-matching feedforward only: the plant sees the same input
    # sequence one sample later, so its response is the on-time one shifted by exactly one sample.
    c = printed.controller
    ff = c.with_gains(K=0 * c.K, L=0 * c.L)
    sc = short(printed, 3.0, d=Zero(), w=(Zero(),), F=Zero())
    on_time = simulate(printed.axis, ff, sc, compiled=False)
    late = simulate(printed.axis, ff, dataclasses.replace(sc, delay=1), compiled=False)
    np.testing.assert_allclose(late.x[1:], on_time.x[:-1], rtol=0, atol=1e-15)
    e_on, e_late = (np.sqrt(np.mean((r.z - r.z_r) ** 2)) for r in (on_time, late))
    lag = c.Ts * np.sqrt(np.mean(on_time.xr[:, 1] ** 2))  # a lag of Ts costs about Ts * v_r
    assert e_late > e_on and e_late - e_on == pytest.approx(lag, rel=0.2)


def test_the_printed_observer_absorbs_most_of_a_sample_of_delay(printed):
    # The observer takes the late input for an input disturbance and cancels it: tracking is worse
    # with the delay, but by far less than the one-sample lag of the feedforward loop.
    assert _delayed_loop_radius(printed) < 1
    sc = short(printed, 3.0, d=Zero(), w=(Zero(),), F=Zero())
    on_time = simulate(printed.axis, printed.controller, sc, compiled=False)
    late = simulate(printed.axis, printed.controller, dataclasses.replace(sc, delay=1), compiled=False)
    e_on, e_late = (np.sqrt(np.mean((r.z - r.z_r) ** 2)) for r in (on_time, late))
    lag = printed.controller.Ts * np.sqrt(np.mean(on_time.xr[:, 1] ** 2))
    assert e_on < e_late < e_on + 0.1 * lag


def test_noise_is_added_to_the_measurement_only_and_repeats_with_its_seed(paper):
    sc = dataclasses.replace(short(paper, 1.0), noise_std=(1e-5, 1e-3), noise_seed=11)
    a = simulate(paper.axis, paper.controller, sc, compiled=False)
    b = simulate(paper.axis, paper.controller, sc, compiled=False)
    c = simulate(paper.axis, paper.controller, dataclasses.replace(sc, noise_seed=12), compiled=False)
    np.testing.assert_array_equal(a.x_meas, b.x_meas)
    assert not np.array_equal(a.x_meas, c.x_meas)
    n = a.x_meas - a.x
    np.testing.assert_allclose(n.std(axis=0), [1e-5, 1e-3], rtol=0.05)


def test_a_step_given_as_a_function_runs_the_same_loop(paper):
    sc = short(paper, 0.5)
    default = simulate(paper.axis, paper.controller, sc, compiled=False)
    folded = simulate(paper.axis, paper.controller, sc, compiled=False, step=controller_step(paper.controller))
    np.testing.assert_allclose(folded.x, default.x, rtol=0, atol=1e-13)
    np.testing.assert_allclose(folded.u, default.u, rtol=0, atol=1e-12)


@requires_cc
def test_a_compiled_external_step_drops_in_for_software_in_the_loop(paper, tmp_path):
    # What ccode.sil will hand over: a casadi.Function loaded from a shared library.
    ext = compile_function(controller_step(paper.controller), cache_dir=tmp_path).function
    sc = short(paper, 0.2)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sil = simulate(paper.axis, paper.controller, sc, step=ext, cache_dir=tmp_path)
    assert not sil.compiled and any("runs in the VM" in str(w.message) for w in caught)
    ref = simulate(paper.axis, paper.controller, sc, compiled=False)
    np.testing.assert_allclose(sil.u, ref.u, rtol=0, atol=1e-12)


@requires_cc
def test_compiled_run_equals_the_vm_run_and_is_cached(paper, printed, tmp_path):
    sc = short(paper, 0.5)
    vm = simulate(paper.axis, paper.controller, sc, compiled=False)
    c1 = simulate(paper.axis, paper.controller, sc, compiled=True, cache_dir=tmp_path)
    assert c1.compiled and vm.substeps == c1.substeps
    np.testing.assert_allclose(c1.x, vm.x, rtol=0, atol=1e-13)
    np.testing.assert_allclose(c1.d_hat, vm.d_hat, rtol=0, atol=1e-12)
    assert len(list(tmp_path.glob("lqrdob_sim-*/liblqrdob_sim.so"))) == 1
    # Another design of the same axis reuses the compiled loop: its gains are data.
    c2 = simulate(printed.axis, printed.controller, sc, compiled=True, cache_dir=tmp_path)
    assert c2.compile_s == 0.0 and len(list(tmp_path.glob("lqrdob_sim-*/liblqrdob_sim.so"))) == 1


@requires_cc
def test_the_40_s_paper_run_compiled_covers_its_grid_and_stays_bounded(paper, tmp_path):
    # Its speed is measured by the benchmarks (python -m benchmarks), not asserted here.
    res = simulate(paper.axis, paper.controller, paper.config.scenario, cache_dir=tmp_path)
    assert res.compiled and res.t.size == 200_001 and res.t[-1] == pytest.approx(40.0)
    assert res.diverged_at is None


def test_initial_state_and_duration_shape_the_grid(paper):
    sc = parse_scenario({"duration": 0.01, "x0": [0.1, 0.0], "r": {"kind": "step", "amplitude": 0.0}}, nx=2)
    res = simulate(paper.axis, paper.controller, sc, compiled=False)
    assert res.t.size == 51 and res.t[-1] == pytest.approx(0.01)
    assert res.x[0, 0] == 0.1 and res.z[0] == 0.1 and res.z_r[0] == 0.0


def test_a_run_shorter_than_one_sample_is_refused_naming_the_key(paper):
    with pytest.raises(ScenarioError, match=r"\[scenario\] duration must be at least one sample period Ts = 0.0002 s"):
        simulate(paper.axis, paper.controller, short(paper, 1e-4), compiled=False)
