"""``[scenario] noise.speed``: the sensor as the config says (issue 29, item 4).

Expected values come from the noise's own algebra, not from the code: the difference of white
samples of std ``s`` over ``Ts`` has variance ``2 s^2 / Ts^2``, lag-1 autocorrelation ``-1/2``, and a
correlation of ``1/sqrt(2)`` with the position noise it is differenced from. The prediction's noise
part is checked against the simulator (a second method: the CasADi integration, fed the drawn noise)
under both models; the limit's plant and the spectrum DOB-LQR read the declared model.
"""

import dataclasses
import math
import tomllib

import numpy as np
import pytest

from lqrdob_casadi.analysis.jitter import predict_jitter
from lqrdob_casadi.analysis.simulate import simulate
from lqrdob_casadi.controllers.lqg import Lqg
from lqrdob_casadi.errors import ConfigError
from lqrdob_casadi.loop.frequency import sampled_loop
from lqrdob_casadi.model.augmented import augmented_model, speed_sensor
from lqrdob_casadi.model.axis import from_transfer_function
from lqrdob_casadi.model.config import parse, preset_text
from lqrdob_casadi.model.scenario import Zero, parse_scenario
from lqrdob_casadi.spectral.design import spectrum_dob_lqr
from lqrdob_casadi.synthesis.lqr import riccati_gain

TS = 2e-4
S_POS = 1e-6


def _config(noise, **scenario):
    data = tomllib.loads(preset_text("paper-jitter"))
    data["scenario"]["noise"] = noise
    data["scenario"].update(scenario)
    return parse(data)


def _noise_of(res) -> np.ndarray:
    return res.x_meas - res.x


@pytest.fixture(scope="module")
def lqg():
    """An LQG that reads both channels (each state's std given as numbers): the speed noise reaches u."""
    cfg = _config({"std": [S_POS, math.sqrt(2) * S_POS / TS], "speed": "independent"})
    K, _ = riccati_gain(cfg.axis.A1, cfg.axis.B1, cfg.lqr.Q, np.atleast_2d(cfg.lqr.R) * 100.0, Ts=TS)
    return Lqg.tuned(cfg.axis, TS, K, 1e-6, (S_POS, math.sqrt(2) * S_POS / TS))


def _noise_only(speed: str, duration: float = 6.0):
    cfg = _config({"std": [S_POS, math.sqrt(2) * S_POS / TS], "speed": speed, "seed": 5}, duration=duration)
    return cfg, dataclasses.replace(cfg.scenario, d=Zero())


# (a) the simulator's differenced speed noise is the position noise differenced, sample by sample


def test_the_simulated_speed_noise_is_the_differenced_position_noise(lqg):
    cfg, sc = _noise_only("differenced", duration=4.0)
    n = _noise_of(simulate(cfg.axis, lqg, sc, compiled=False))
    np.testing.assert_allclose(n[1:, 1], np.diff(n[:, 0]) / TS, rtol=1e-9, atol=1e-12 * S_POS / TS)
    # Its statistics as the algebra of a difference of white samples has them.
    assert np.var(n[:, 1]) == pytest.approx(2 * S_POS**2 / TS**2, rel=0.03)
    assert np.corrcoef(n[1:, 1], n[:-1, 1])[0, 1] == pytest.approx(-0.5, abs=0.02)
    assert np.corrcoef(n[:, 0], n[:, 1])[0, 1] == pytest.approx(1 / math.sqrt(2), abs=0.02)


def test_the_independent_speed_noise_is_white_and_uncorrelated_with_the_position(lqg):
    cfg, sc = _noise_only("independent", duration=4.0)
    n = _noise_of(simulate(cfg.axis, lqg, sc, compiled=False))
    assert np.var(n[:, 1]) == pytest.approx(2 * S_POS**2 / TS**2, rel=0.03)
    assert abs(np.corrcoef(n[1:, 1], n[:-1, 1])[0, 1]) < 0.02
    assert abs(np.corrcoef(n[:, 0], n[:, 1])[0, 1]) < 0.02


def test_the_noise_models_covariances_are_the_difference_algebras():
    cfg = _config({"std": [S_POS, math.sqrt(2) * S_POS / TS], "speed": "differenced"})
    m = cfg.scenario.sensor_noise(TS, cfg.axis.A1, cfg.axis.B1, cfg.axis.C1)
    np.testing.assert_allclose(m.covariance(0), [[S_POS**2, S_POS**2 / TS], [S_POS**2 / TS, 2 * S_POS**2 / TS**2]])
    # E[n_k n_k-1']: the speed's -s^2/Ts^2 with itself, -s^2/Ts with the previous position.
    np.testing.assert_allclose(m.covariance(1), [[0.0, 0.0], [-(S_POS**2) / TS, -(S_POS**2) / TS**2]])
    np.testing.assert_allclose(m.covariance(2), np.zeros((2, 2)))


# (b) the prediction's noise part against the simulation, for both models


@pytest.mark.parametrize("speed", ["differenced", "independent"])
def test_the_predicted_noise_part_matches_the_simulation(lqg, speed):
    # Monte Carlo over seeds: a white speed noise moves the position slowly (one 4 s record scatters
    # by +-30 %), so the mean variance is held to the scatter of its own estimate.
    cfg, sc = _noise_only(speed)
    pred = predict_jitter(sampled_loop(cfg.axis, lqg), sc)
    vz, vu = [], []
    for seed in range(8):
        res = simulate(cfg.axis, lqg, dataclasses.replace(sc, noise_seed=seed), compiled=False)
        keep = res.t >= 2.0
        vz.append(np.mean(res.z[keep] ** 2))
        vu.append(np.mean(res.u[keep] ** 2))
    for v, expected in ((np.array(vz), pred.residual_rms**2), (np.array(vu), pred.u_rms**2)):
        spread = 3 * np.std(v, ddof=1) / math.sqrt(v.size) + 0.03 * expected
        assert abs(np.mean(v) - expected) < spread


def test_the_two_models_predict_different_jitter_for_a_loop_that_reads_the_speed(lqg):
    # Otherwise the test above could not tell the models apart: the differenced noise is high-pass,
    # so it moves the position far less than a white one of the same rms.
    (cfg, dif), (_, ind) = _noise_only("differenced"), _noise_only("independent")
    loop = sampled_loop(cfg.axis, lqg)
    assert predict_jitter(loop, dif).residual_rms < 0.5 * predict_jitter(loop, ind).residual_rms


# (c) the limit and the spectrum DOB-LQR in the world they assume


def test_the_limit_and_the_spectrum_model_read_the_declared_speed():
    from lqrdob_casadi.limits.plant import measured_plant

    for speed, reads in (("differenced", [[1.0, 0.0]]), ("independent", np.eye(2))):
        cfg = _config({"std": [S_POS, 7.07e-3], "speed": speed})
        sc = cfg.scenario
        plant = measured_plant(cfg.axis, TS, 0, sc.noise_std, speed=sc.noise_speed)
        assert plant.sensor == speed and np.array_equal(plant.select, reads)
        assert np.array_equal(augmented_model(cfg.axis, sc, TS).select, reads)


def test_the_spectrum_dob_lqr_reads_the_position_alone_so_its_rows_do_not_move_with_the_speed_model():
    # Designed for a differenced speed (the limit's world), it never reads the speed channel: its
    # predicted and simulated control and residual are the same whichever speed noise is drawn.
    cfg = _config({"std": [S_POS, 7.07e-3], "speed": "differenced", "seed": 2})  # 12 s: one period of the floor
    model = augmented_model(cfg.axis, cfg.scenario, TS)
    # The weights `lqrdob jitter` chose on paper-jitter (docs/jitter.md).
    ctrl = spectrum_dob_lqr(cfg, model, 2.6461783082034693e-17, 17.29036143794094)
    loop = sampled_loop(cfg.axis, ctrl)
    pred = predict_jitter(loop, cfg.scenario)
    ind = dataclasses.replace(cfg.scenario, noise_speed="independent")
    assert predict_jitter(loop, ind).u_rms == pytest.approx(pred.u_rms, rel=1e-9)
    for sc in (cfg.scenario, ind):
        res = simulate(cfg.axis, ctrl, sc, compiled=False)
        keep = res.t >= 2.0
        assert float(np.sqrt(np.mean(res.z[keep] ** 2))) == pytest.approx(pred.residual_rms, rel=0.05)
        assert float(np.sqrt(np.mean(res.u[keep] ** 2))) == pytest.approx(pred.u_rms, rel=0.05)


# (d) without speed, the std decides as before


@pytest.mark.parametrize(
    ("std", "expected"),
    [
        ([S_POS, math.sqrt(2) * S_POS / TS], "differenced"),
        ([S_POS, 7.07e-3], "differenced"),  # within 1 % of sqrt(2) 1e-6 / 2e-4 = 7.0711e-3
        ([S_POS, 1e-4], "independent"),  # a rate sensor
        ([S_POS, 7.2e-3], "independent"),  # 1.8 % off
        ([0.0, 7.07e-3], "independent"),  # no position noise to difference
    ],
)
def test_without_speed_the_std_guesses_as_before(std, expected):
    cfg = _config({"std": std})
    m = cfg.scenario.sensor_noise(TS, cfg.axis.A1, cfg.axis.B1, cfg.axis.C1)
    assert cfg.scenario.noise_speed is None and not m.declared
    assert m.speed == expected == speed_sensor(cfg.axis, std, TS)
    assert augmented_model(cfg.axis, cfg.scenario, TS).sensor == expected


def test_an_old_form_noise_table_still_reads(lqg):
    # std and seed alone (and a scalar std for every state) as before.
    cfg = _config({"std": 1e-6, "seed": 3})
    assert cfg.scenario.noise_std == (1e-6, 1e-6) and cfg.scenario.noise_speed is None
    n = _noise_of(simulate(cfg.axis, lqg, dataclasses.replace(cfg.scenario, duration=1.0, d=Zero()), compiled=False))
    assert abs(np.corrcoef(n[:, 0], n[:, 1])[0, 1]) < 0.05  # independent: the guess says so


# (e) bad input names [scenario] noise.speed, what was expected and what came


@pytest.mark.parametrize(
    ("noise", "match"),
    [
        (
            {"std": [1e-6, 7.07e-3], "speed": "foo"},
            r"noise\.speed must be one of \['differenced', 'independent'\].*'foo'",
        ),
        ({"std": [1e-6, 7.07e-3], "speed": 1}, r"noise\.speed must be one of .*got 1"),
        ({"std": [1e-6], "speed": "differenced"}, r"noise\.speed must be given with noise\.std a list of 2.*\[1e-06\]"),
        ({"std": 1e-6, "speed": "independent"}, r"noise\.speed must be given with noise\.std a list of 2"),
        ({"speed": "differenced"}, r"noise\.speed must be given with noise\.std"),
        (
            {"std": [1e-6, 1e-4], "speed": "differenced"},
            r"noise\.speed = \"differenced\".*0\.00707107.*got noise\.std\[1\] = 0\.0001",
        ),
        (
            {"std": [0.0, 7.07e-3], "speed": "differenced"},
            r"noise\.speed = \"differenced\" needs .*position std > 0.*\[0\.0, 0\.00707\]",
        ),
    ],
)
def test_bad_speed_is_a_config_error_naming_the_key(noise, match):
    with pytest.raises(ConfigError, match=r"\[scenario\] " + match):
        _config(noise)


def test_a_differenced_speed_needs_a_position_speed_axis():
    lagged = from_transfer_function(207.0, 25.78, 1151.2, T=1e-4)  # a driver lag: a third state
    noise = {"std": [1e-6, 7.07e-3, 0.0], "speed": "differenced"}
    with pytest.raises(ConfigError, match=r"\[scenario\] noise\.speed = \"differenced\" needs a position/speed axis"):
        parse_scenario({"noise": noise}, nx=3, axis=lagged, Ts=TS)
