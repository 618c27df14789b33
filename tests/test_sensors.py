"""[loop] sensors = "position" (issue 31): the paper's DOB-LQR on a current estimator of the state from the position.

Every expected value comes from a second method: the loop's poles by separation, the margins from a
loop built by hand in numpy/scipy (the plant's ZOH from its transfer function, the controller's
equations transcribed from the law, not from the step), the step metrics from the continuous
reference model.
"""

import dataclasses
import tomllib

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.signal as sig
from scipy.optimize import brentq, minimize_scalar

from lqrdob_casadi.analysis.metrics import step_info
from lqrdob_casadi.analysis.simulate import simulate
from lqrdob_casadi.controllers.doblqr import DobLqr
from lqrdob_casadi.controllers.position import PositionDobLqr, with_position_estimator
from lqrdob_casadi.errors import ConfigError
from lqrdob_casadi.loop.closed import closed_loop
from lqrdob_casadi.loop.margins import loop_margins
from lqrdob_casadi.model.config import parse, preset_text
from lqrdob_casadi.model.mirror import Mirror, config_text, mirror_config
from lqrdob_casadi.synthesis.pipeline import design

STIFF = Mirror(f0=300, zeta=0.05, dc_gain=5e-3, fs=10e3)


def _with_sensors(cfg, sensors):
    return dataclasses.replace(cfg, loop=dataclasses.replace(cfg.loop, sensors=sensors))


@pytest.fixture(scope="module")
def stiff():
    return mirror_config(STIFF)


@pytest.fixture(scope="module")
def state_design(stiff):
    return design(stiff)


@pytest.fixture(scope="module")
def position_design(stiff):
    return design(_with_sensors(stiff, "position"))


# --- config --------------------------------------------------------------------------------------


def test_sensors_default_to_state_and_parse_position_and_refuse_anything_else():
    data = tomllib.loads(preset_text("paper"))
    assert parse(data).loop.sensors == "state"
    data["loop"]["sensors"] = "position"
    assert parse(data).loop.sensors == "position"
    data["loop"]["sensors"] = "speed"
    with pytest.raises(ConfigError, match=r"\[loop\] sensors must be one of \['state', 'position', 'differenced'\]"):
        parse(data)


def test_a_state_design_is_the_papers_controller_unchanged(state_design):
    assert type(state_design.controller) is DobLqr
    assert not state_design.sampled.lyapunov


# --- design and certificate ----------------------------------------------------------------------


def _hand_matrices(c):
    """The plant's ZOH from the mirror's transfer function, and the controller's matrices from its law."""
    Kp, a, b = STIFF.tf
    A, B = np.array([[0.0, 1.0], [-b, -a]]), np.array([[0.0], [Kp]])
    E = sla.expm(np.block([[A, B], [np.zeros((1, 3))]]) * STIFF.Ts)
    return E[:2, :2], E[:2, 2:], np.array([[1.0, 0.0]])


def test_the_position_design_estimates_the_state_and_its_loop_has_the_separation_poles(position_design):
    c = position_design.controller
    assert isinstance(c, PositionDobLqr) and c.ny == 1 and position_design.certified
    names = [chk.name for chk in position_design.sampled.checks]
    assert "P(F=+0) > 0" in names and "M'PM - P (F=+0) < 0" in names
    # Separation, by hand: the prediction error e and the observer's error e_d obey
    #   e+ = Phi (I - M C) e + Gamma e_d,  e_d+ = e_d - L M C e+,
    # so the loop's poles are the LQR's, these, the reference model's and r_prev's 0.
    Phi, Gam, C = _hand_matrices(c)
    Ae = Phi @ (np.eye(2) - c.M @ C)
    err = np.block([[Ae, Gam], [-c.L @ c.M @ C @ Ae, 1 - c.L @ c.M @ C @ Gam]])
    Phi_r = np.eye(2) + c.Phi_r_minus_I
    expected = np.concatenate(
        [np.linalg.eigvals(Phi + Gam @ c.K), np.linalg.eigvals(err), np.linalg.eigvals(Phi_r), [0.0]]
    )
    got = np.linalg.eigvals(closed_loop(mirror_config(STIFF).axis, c))
    assert got.size == expected.size
    for z in expected:  # each expected pole is a pole of the loop
        assert np.min(np.abs(got - z)) < 1e-6
    rho = max(abs(expected))
    assert position_design.sampled.rho == pytest.approx(rho, rel=1e-9)


def test_with_one_sample_of_delay_the_loop_has_the_separation_poles_and_one_more_at_zero():
    cfg = _with_sensors(mirror_config(dataclasses.replace(STIFF, delay=1)), "position")
    d = design(cfg)
    c = d.controller
    assert isinstance(c, PositionDobLqr) and c.delay == 1 and d.certified
    Phi, Gam, C = _hand_matrices(c)
    Ae = Phi @ (np.eye(2) - c.M @ C)
    err = np.block([[Ae, Gam], [-c.L @ c.M @ C @ Ae, 1 - c.L @ c.M @ C @ Gam]])
    Phi_r = np.eye(2) + c.Phi_r_minus_I
    # The predicted loop is the undelayed one a sample later: the LQR's poles and the delay's 0.
    expected = np.concatenate(
        [np.linalg.eigvals(Phi + Gam @ c.K), np.linalg.eigvals(err), np.linalg.eigvals(Phi_r), [0.0, 0.0]]
    )
    got = np.linalg.eigvals(closed_loop(cfg.axis, c))
    assert got.size == expected.size
    for z in expected:
        assert np.min(np.abs(got - z)) < 1e-6
    run = simulate(cfg.axis, c, cfg.scenario)
    amp = float(cfg.scenario.r(np.array([0.0]))[0])
    assert abs(run.z[-1] - amp) < 1e-6 * amp


def test_the_estimator_poles_are_the_lqrs_three_times_faster(position_design):
    c = position_design.controller
    Phi, Gam, C = _hand_matrices(c)
    est = np.sort_complex(np.linalg.eigvals(Phi @ (np.eye(2) - c.M @ C)))
    lqr = np.sort_complex(np.linalg.eigvals(Phi + Gam @ c.K).astype(complex) ** 3)
    np.testing.assert_allclose(est, lqr, atol=1e-6)


# --- frequency analysis against a loop built by hand ---------------------------------------------


def _hand_margins(c):
    """Gain, phase, delay margins, peak |S| and disk alpha of the loop broken at the plant input, by hand."""
    Phi, Gam, C = _hand_matrices(c)
    K, L, M, Ts = c.K, c.L, c.M, c.Ts
    Pn, Gn, I2 = np.eye(2) + c.Phi_minus_I, c.Gamma, np.eye(2)
    # r = 0; controller states (xp, sigma); x_hat = (I - M C) xp + M y, u = (K - L) x_hat - sigma,
    # sigma+ = sigma - L (Pn - I + Gn K) x_hat, xp+ = (Pn + Gn K) x_hat  (u + d_hat = K x_hat).
    Xc, Xy, Sg = np.hstack([I2 - M @ C, np.zeros((2, 1))]), M, np.array([[0.0, 0.0, 1.0]])
    Ac = np.vstack([(Pn + Gn @ K) @ Xc, Sg - L @ (Pn - I2 + Gn @ K) @ Xc])
    Bc = np.vstack([(Pn + Gn @ K) @ Xy, -L @ (Pn - I2 + Gn @ K) @ Xy])
    Uc, Uy = (K - L) @ Xc - Sg, (K - L) @ Xy

    def loop(f):
        z = np.exp(2j * np.pi * f * Ts)
        plant = (C @ np.linalg.solve(z * I2 - Phi, Gam))[0, 0]
        ctrl = (Uc @ np.linalg.solve(z * np.eye(3) - Ac, Bc) + Uy)[0, 0]
        return -ctrl * plant

    f = np.logspace(-1, np.log10(0.5 / Ts), 4000)[:-1]
    Lv = np.array([loop(x) for x in f])
    j = np.flatnonzero(np.diff(np.sign(np.log(np.abs(Lv)))))
    assert j.size == 1
    fc = brentq(lambda x: np.log(abs(loop(x))), f[j[0]], f[j[0] + 1], xtol=1e-12)
    pm = (np.degrees(np.angle(loop(fc))) + 180.0) % 360.0
    k = [i for i in np.flatnonzero(np.diff(np.sign(Lv.imag))) if Lv[i].real < 0]
    gm = min(-20 * np.log10(abs(loop(brentq(lambda x: loop(x).imag, f[i], f[i + 1], xtol=1e-12)))) for i in k)

    def peak(fun):
        i = int(np.argmax([fun(loop(x)) for x in f]))
        lo, hi = f[max(i - 1, 0)], f[min(i + 1, f.size - 1)]
        return -minimize_scalar(lambda x: -fun(loop(x)), bounds=(lo, hi), method="bounded").fun

    s_peak = peak(lambda v: 1 / abs(1 + v))
    st_peak = peak(lambda v: abs((1 - v) / (1 + v)))
    return dict(crossover=fc, pm=pm, dm=pm / 360 / fc / Ts, gm=gm, peak_s_db=20 * np.log10(s_peak), alpha=2 / st_peak)


def _margins(a):
    return dict(
        crossover=a.crossover_hz,
        pm=a.phase_margin_deg,
        dm=a.delay_margin_samples,
        gm=a.gain_margin_db,
        peak_s_db=a.peak_sensitivity_db,
        alpha=a.disk.alpha,
    )


@pytest.mark.parametrize("which", ["position design", "state gains, position sensing"])
def test_the_position_margins_agree_with_a_loop_built_by_hand_to_1_percent(which, stiff, state_design, position_design):
    c = (
        position_design.controller
        if which == "position design"
        else with_position_estimator(state_design.controller, stiff.axis.C1)
    )
    hand, code = _hand_margins(c), _margins(loop_margins(stiff.axis, c))
    for key, v in hand.items():
        assert code[key] == pytest.approx(v, rel=1e-2), key


def test_the_analysis_sees_the_estimator(stiff, state_design):
    state = _margins(loop_margins(stiff.axis, state_design.controller))
    same_gains = _margins(loop_margins(stiff.axis, with_position_estimator(state_design.controller, stiff.axis.C1)))
    # The stiff mirror's crossover with the speed measured, as python-control finds it on the loop built
    # apart (scipy's ZOH, the step's Jacobians), not a number of this code's.
    from test_frequency import independent_crossings, independent_loop

    P, C = independent_loop(state_design)
    (f_cross,), _ = independent_crossings(-(C * P))
    assert state["crossover"] == pytest.approx(f_cross, rel=1e-3)
    assert abs(same_gains["crossover"] / state["crossover"] - 1) > 0.2


# --- simulation ----------------------------------------------------------------------------------


def test_the_position_only_run_is_stable_and_meets_the_reference_models_step(stiff, position_design):
    run = simulate(stiff.axis, position_design.controller, stiff.scenario)
    amp = float(stiff.scenario.r(np.array([0.0]))[0])
    # The continuous reference model's step, independent of the sampled loop.
    ref = sig.StateSpace(stiff.ref.Ar, stiff.ref.Br * amp, np.eye(1, 2), np.zeros((1, 1)))
    t_ref, y_ref = sig.step(ref, T=np.linspace(0, stiff.scenario.duration, 20001))
    want, got = step_info(t_ref, y_ref, y_final=amp), step_info(run.t, run.z, y_final=amp)
    assert abs(run.z[-1] - amp) < 1e-6 * amp
    assert got.overshoot == pytest.approx(want.overshoot, abs=1.5)
    assert got.rise_time == pytest.approx(want.rise_time, rel=0.1)
    assert got.settling_time == pytest.approx(want.settling_time, rel=0.15)


def test_the_step_reads_the_position_alone_so_speed_noise_changes_nothing(stiff, position_design):
    def run(std):
        sc = dataclasses.replace(stiff.scenario, noise_std=np.asarray(std, float), noise_seed=3)
        return simulate(stiff.axis, position_design.controller, sc).u

    u_pos = run([1e-6, 0.0])
    np.testing.assert_array_equal(u_pos, run([1e-6, 50.0]))
    assert np.max(np.abs(u_pos - run([0.0, 0.0]))) > 0  # the position's noise does reach u


# --- robustness sweep ----------------------------------------------------------------------------


def test_the_robustness_sweeps_margins_of_the_nominal_plant_are_the_analysis(stiff, position_design):
    from lqrdob_casadi.analysis.robust.margins import batch_margins
    from lqrdob_casadi.model.sampling import zoh

    c = position_design.controller
    Phi, Gam = zoh(stiff.axis.A1, stiff.axis.B1, c.Ts)
    got = batch_margins(Phi[None], Gam[None], c, 0)
    hand = _hand_margins(c)
    assert got["peak_sensitivity_db"][0] == pytest.approx(hand["peak_s_db"], rel=1e-2)
    assert got["delay_margin_samples"][0] == pytest.approx(hand["dm"], rel=1e-2)


# --- C -------------------------------------------------------------------------------------------


def test_the_c_reads_the_position_and_replays_its_golden_vectors(position_design, tmp_path):
    from codegen_support import generate_and_replay

    header, vectors = generate_and_replay(position_design, tmp_path)
    assert "#define LQRDOB_NX 1" in header and '[loop] sensors = "position"' in header
    assert open(vectors).readline().strip() == "r,x1,u"


def test_the_retunable_c_refuses_position_sensing_by_name(position_design, tmp_path):
    from lqrdob_casadi.ccode.generate import generate
    from lqrdob_casadi.ccode.options import CodegenOptions

    with pytest.raises(ConfigError, match=r"\[loop\] sensors = 'position'"):
        generate(position_design, tmp_path / "gen", options=CodegenOptions(params=True))


# --- refusals ------------------------------------------------------------------------------------


@pytest.mark.parametrize("sensors", ["position", "differenced"])
def test_a_tip_tilt_mirror_refuses_a_measured_sensor_by_name(sensors):
    from lqrdob_casadi.model.tiptilt_config import parse_any, tip_tilt_preset_text

    data = tomllib.loads(tip_tilt_preset_text("tip-tilt"))
    data.setdefault("loop", {})["sensors"] = sensors
    with pytest.raises(ConfigError, match=rf"\[loop\] sensors = '{sensors}' is not supported for a tip-tilt"):
        parse_any(data)


def test_a_position_that_is_not_the_first_state_is_refused_by_name(state_design):
    ctrl = state_design.controller
    with pytest.raises(ConfigError, match=r"\[loop\] sensors = 'position' reads the first state"):
        with_position_estimator(ctrl, np.array([[0.0, 1.0]]))


# --- the command ---------------------------------------------------------------------------------


def test_lqrdob_analyze_reports_the_position_loops_margins(tmp_path, capsys, stiff, position_design):
    import json

    from lqrdob_casadi.cli import main

    path = tmp_path / "stiff.toml"
    path.write_text(config_text(STIFF).replace("delay = 0\n", 'delay = 0\nsensors = "position"\n', 1))
    assert main(["analyze", str(path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    hand = _hand_margins(position_design.controller)
    assert doc["delay_margin_samples"] == pytest.approx(hand["dm"], rel=1e-2)
    assert doc["gain_margin_db"] == pytest.approx(hand["gm"], rel=1e-2)
    assert doc["peak_sensitivity_db"] == pytest.approx(hand["peak_s_db"], rel=1e-2)
