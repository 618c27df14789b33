"""[loop] sensors = "differenced" (issue 31): the paper's DOB-LQR on the position and its backward difference.

Every expected value comes from a second method: the margins and the loop's poles from a loop built
by hand in numpy/scipy (the plant's ZOH from its transfer function, the controller's backward
difference and the paper's law at ``r = 0`` transcribed from the equations, not from the step); the
speed the simulated step sees from the simulated position samples, differenced in numpy.
"""

import dataclasses
import json
import tomllib

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.optimize import brentq, minimize_scalar

from lqrdob_casadi.analysis.simulate import simulate
from lqrdob_casadi.controllers.differenced import DifferencedDobLqr, with_differenced_speed
from lqrdob_casadi.controllers.doblqr import DobLqr
from lqrdob_casadi.errors import ConfigError
from lqrdob_casadi.loop.closed import closed_loop
from lqrdob_casadi.loop.margins import loop_margins
from lqrdob_casadi.model.config import parse, preset_text
from lqrdob_casadi.model.mirror import Mirror, config_text, mirror_config
from lqrdob_casadi.synthesis.pipeline import design

STIFF = Mirror(f0=300, zeta=0.05, dc_gain=5e-3, fs=10e3)
SENSORS = 'delay = 0\nsensors = "differenced"\n'


def _with_sensors(cfg, sensors):
    return dataclasses.replace(cfg, loop=dataclasses.replace(cfg.loop, sensors=sensors))


@pytest.fixture(scope="module")
def stiff():
    return mirror_config(STIFF)


@pytest.fixture(scope="module")
def state_design(stiff):
    return design(stiff)


@pytest.fixture(scope="module")
def diff_design(stiff):
    return design(_with_sensors(stiff, "differenced"))


# --- config --------------------------------------------------------------------------------------


def test_differenced_parses_and_a_lag_axis_is_refused_by_name():
    data = tomllib.loads(config_text(STIFF).replace("delay = 0\n", SENSORS, 1))
    assert parse(data).loop.sensors == "differenced"
    lag = tomllib.loads(config_text(dataclasses.replace(STIFF, T=1e-4)).replace("delay = 0\n", SENSORS, 1))
    with pytest.raises(ConfigError, match=r"\[loop\] sensors = 'differenced'.*3 states.*use 'position'"):
        parse(lag)


def test_the_constructor_refuses_a_lag_axis_too(stiff):
    lag = mirror_config(dataclasses.replace(STIFF, T=1e-4))
    ctrl = design(lag).controller
    with pytest.raises(ConfigError, match=r"\[loop\] sensors = 'differenced'.*use 'position'"):
        with_differenced_speed(ctrl, lag.axis)


def _noisy(speed: str | None, speed_std: float | None = None):
    text = config_text(STIFF).replace("delay = 0\n", SENSORS, 1)
    std = 1e-6
    s2 = np.sqrt(2) * std / STIFF.Ts if speed_std is None else speed_std
    key = "" if speed is None else f', speed = "{speed}"'
    return tomllib.loads(text + f"noise = {{ std = [{std}, {s2}]{key} }}\n")


def test_a_differenced_speed_with_a_speed_sensor_of_its_own_is_a_contradiction():
    assert parse(_noisy("differenced")).loop.sensors == "differenced"
    assert parse(_noisy(None)).loop.sensors == "differenced"  # the std is the difference's: guessed so
    with pytest.raises(ConfigError, match=r"\[loop\] sensors = 'differenced'.*noise.speed says 'independent'"):
        parse(_noisy("independent", 0.05))
    with pytest.raises(ConfigError, match=r"\[loop\] sensors = 'differenced'.*noise.speed is guessed"):
        parse(_noisy(None, 0.05))
    # The same scenario with the speed measured is no contradiction.
    data = _noisy("independent", 0.05)
    data["loop"]["sensors"] = "state"
    assert parse(data).loop.sensors == "state"


# --- the loop built by hand ----------------------------------------------------------------------


def _hand_plant(Ts):
    """The plant's ZOH from the mirror's transfer function K / (s^2 + a s + b)."""
    Kp, a, b = STIFF.tf
    A, B = np.array([[0.0, 1.0], [-b, -a]]), np.array([[0.0], [Kp]])
    E = sla.expm(np.block([[A, B], [np.zeros((1, 3))]]) * Ts)
    return E[:2, :2], E[:2, 2:], np.array([[1.0, 0.0]])


def _hand_controller(c):
    """``c+ = Ac c + Bc y``, ``u = Uc c + Uy y`` with ``c = (y_prev, sigma)``, from the law at ``r = 0``.

    x_hat = (y, (y - y_prev) / Ts);  d_hat = sigma + L x_hat;  u = K x_hat - d_hat (xr = 0);
    sigma+ = sigma - L (Phi - I) x_hat - L Gamma (u + d_hat) = sigma - L (Phi - I + Gamma K) x_hat.
    """
    Ts, K, L = c.Ts, c.K, c.L
    Pn, Gn = np.eye(2) + c.Phi_minus_I, c.Gamma
    Hy, Hp = np.array([[1.0], [1.0 / Ts]]), np.array([[0.0], [-1.0 / Ts]])
    W = L @ (Pn - np.eye(2) + Gn @ K)
    Ac = np.block([[np.zeros((1, 1)), np.zeros((1, 1))], [-W @ Hp, np.ones((1, 1))]])
    Bc = np.vstack([np.ones((1, 1)), -W @ Hy])
    Uc = np.hstack([(K - L) @ Hp, -np.ones((1, 1))])
    Uy = (K - L) @ Hy
    return Ac, Bc, Uc, Uy


def _hand_margins(c):
    """Gain, phase, delay margins, peak |S| and disk alpha of the loop broken at the plant input, by hand."""
    Phi, Gam, C = _hand_plant(c.Ts)
    Ac, Bc, Uc, Uy = _hand_controller(c)
    Ts = c.Ts

    def loop(f):
        z = np.exp(2j * np.pi * f * Ts)
        plant = (C @ np.linalg.solve(z * np.eye(2) - Phi, Gam))[0, 0]
        ctrl = (Uc @ np.linalg.solve(z * np.eye(2) - Ac, Bc) + Uy)[0, 0]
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


# --- design and certificate ----------------------------------------------------------------------


def test_the_differenced_design_is_certified_and_its_loop_has_the_hand_built_poles(stiff, diff_design):
    c = diff_design.controller
    assert isinstance(c, DifferencedDobLqr) and c.ny == 1 and diff_design.certified
    names = [chk.name for chk in diff_design.sampled.checks]
    assert "P(F=+0) > 0" in names and "M'PM - P (F=+0) < 0" in names
    Phi, Gam, C = _hand_plant(c.Ts)
    Ac, Bc, Uc, Uy = _hand_controller(c)
    # The feedback loop (x, y_prev, sigma), then the reference model's poles, r_prev's 0 and the flag's 0.
    feedback = np.block([[Phi + Gam @ Uy @ C, Gam @ Uc], [Bc @ C, Ac]])
    Phi_r = np.eye(2) + c.Phi_r_minus_I
    expected = np.concatenate([np.linalg.eigvals(feedback), np.linalg.eigvals(Phi_r), [0.0, 0.0]])
    got = np.linalg.eigvals(closed_loop(stiff.axis, c))
    assert got.size == expected.size
    for z in expected:
        assert np.min(np.abs(got - z)) < 1e-6
    assert diff_design.sampled.rho == pytest.approx(max(abs(expected)), rel=1e-9)


# --- frequency analysis --------------------------------------------------------------------------


@pytest.mark.parametrize("which", ["differenced design", "state gains, differenced speed"])
def test_the_differenced_margins_agree_with_a_loop_built_by_hand_to_1_percent(which, stiff, state_design, diff_design):
    c = (
        diff_design.controller
        if which == "differenced design"
        else with_differenced_speed(state_design.controller, stiff.axis)
    )
    hand, code = _hand_margins(c), _margins(loop_margins(stiff.axis, c))
    for key, v in hand.items():
        assert code[key] == pytest.approx(v, rel=1e-2), key


def test_the_same_gains_lose_margin_to_the_difference(stiff, state_design):
    """The half sample of lag costs phase: the hand loop of the state design's gains, speed measured vs differenced."""
    c = state_design.controller
    hand = _hand_margins(with_differenced_speed(c, stiff.axis))
    state = _margins(loop_margins(stiff.axis, c))
    assert hand["pm"] < state["pm"] - 15 and hand["dm"] < 0.7 < state["dm"]


def test_lqrdob_analyze_reports_the_differenced_loops_margins(tmp_path, capsys, diff_design):
    from lqrdob_casadi.cli import main

    path = tmp_path / "stiff.toml"
    path.write_text(config_text(STIFF).replace("delay = 0\n", SENSORS, 1))
    assert main(["analyze", str(path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    hand = _hand_margins(diff_design.controller)
    assert doc["delay_margin_samples"] == pytest.approx(hand["dm"], rel=1e-2)
    assert doc["gain_margin_db"] == pytest.approx(hand["gm"], rel=1e-2)
    assert doc["peak_sensitivity_db"] == pytest.approx(hand["peak_s_db"], rel=1e-2)


# --- the targets ---------------------------------------------------------------------------------


def test_the_targets_are_met_with_the_difference_in_the_loop(stiff, state_design, diff_design):
    """The search sees the differencing: the hand loop of its design meets both targets, which the
    state design's gains with the same difference do not."""
    hand = _hand_margins(diff_design.controller)
    assert hand["peak_s_db"] <= 6.0 * 1.01 and hand["dm"] >= 1.0 / 1.01
    same = _hand_margins(with_differenced_speed(state_design.controller, stiff.axis))
    assert same["peak_s_db"] > 6.0 and same["dm"] < 1.0
    assert float(diff_design.controller.K[0, 0]) != pytest.approx(float(state_design.controller.K[0, 0]), rel=1e-3)


# --- simulation ----------------------------------------------------------------------------------


def test_the_step_sees_the_backward_difference_of_the_noisy_position_sample_by_sample(stiff, diff_design):
    c = diff_design.controller
    std = 1e-6
    sc = dataclasses.replace(
        stiff.scenario,
        noise_std=np.array([std, np.sqrt(2) * std / c.Ts]),
        noise_speed="differenced",
        noise_seed=5,
        x0=(1e-3, 0.0),  # off zero: the first difference must still be 0
    )
    run = simulate(stiff.axis, c, sc)
    y = run.x_meas[:, 0]  # the position plus its noise
    assert np.max(np.abs(y - run.x[:, 0])) > 0
    speed = np.concatenate([[0.0], np.diff(y) / c.Ts])  # the backward difference, the first one 0
    # The paper's step on (y, speed) with the paper's part of the recorded state gives the run's u.
    paper = DobLqr(**{f.name: getattr(c, f.name) for f in dataclasses.fields(DobLqr)}).step_function()
    r = sc.r(run.t)
    n = 300
    u = np.array([float(paper(np.array([y[k], speed[k]]), r[k], run.s[k, 2:])[0]) for k in range(n)])
    np.testing.assert_allclose(u, run.u[:n], rtol=1e-12, atol=1e-12 * np.max(np.abs(run.u[:n])))
    # And the speed the step sees is not the plant's: the difference's lag and noise are in it.
    assert np.max(np.abs(speed[1:n] - run.x[1:n, 1])) > 1e-3


def test_the_step_reads_the_position_alone_so_speed_noise_changes_nothing(stiff, diff_design):
    def run(std):
        sc = dataclasses.replace(stiff.scenario, noise_std=np.asarray(std, float), noise_seed=3)
        return simulate(stiff.axis, diff_design.controller, sc).u

    u_pos = run([1e-6, 0.0])
    np.testing.assert_array_equal(u_pos, run([1e-6, 50.0]))
    assert np.max(np.abs(u_pos - run([0.0, 0.0]))) > 0


# --- robustness sweep ----------------------------------------------------------------------------


def test_the_robustness_sweeps_margins_of_the_nominal_plant_are_the_hand_loops(stiff, diff_design):
    from lqrdob_casadi.analysis.robust.margins import batch_margins

    c = diff_design.controller
    Phi, Gam, _ = _hand_plant(c.Ts)
    got = batch_margins(Phi[None], Gam[None], c, 0)
    hand = _hand_margins(c)
    assert got["peak_sensitivity_db"][0] == pytest.approx(hand["peak_s_db"], rel=1e-2)
    assert got["delay_margin_samples"][0] == pytest.approx(hand["dm"], rel=1e-2)


# --- C -------------------------------------------------------------------------------------------


def test_the_c_differences_the_position_and_replays_its_golden_vectors(diff_design, tmp_path):
    from codegen_support import generate_and_replay

    header, vectors = generate_and_replay(diff_design, tmp_path)
    assert "#define LQRDOB_NX 1" in header and '[loop] sensors = "differenced"' in header
    assert "differences it for the speed" in header and "LQRDOB_S_PRIMED" in header
    assert open(vectors).readline().strip() == "r,x1,u"


def test_the_retunable_c_refuses_the_differenced_speed_by_name(diff_design, tmp_path):
    from lqrdob_casadi.ccode.generate import generate
    from lqrdob_casadi.ccode.options import CodegenOptions

    with pytest.raises(ConfigError, match=r"\[loop\] sensors = 'differenced'"):
        generate(diff_design, tmp_path / "gen", options=CodegenOptions(params=True))


# --- refusals ------------------------------------------------------------------------------------


def test_the_paper_preset_differenced_still_parses():
    text = preset_text("paper").replace("Ts = 2e-4", 'Ts = 2e-4\nsensors = "differenced"', 1)
    assert parse(tomllib.loads(text)).loop.sensors == "differenced"
