"""The jitter scenario, its prediction and the comparison, against second methods.

- the spectrum's synthesis against numpy's FFT over one period and the closed-form variance;
- the predicted residual against one built here from python-control (PID loop, ZOH plant, the
  plant's own frequency response) and against the simulator, to a few percent, without and with
  one sample of delay (docs/examples/jitter-delay1.toml);
- the tuning rule's choice against its neighbours; the command's JSON and its bad-input errors.
"""

import math
import tomllib
from pathlib import Path

import control
import numpy as np
import pytest
import scipy.linalg as sla

from lqrdob_casadi.analysis.jitter import predict_jitter
from lqrdob_casadi.analysis.simulate import simulate
from lqrdob_casadi.cli import main
from lqrdob_casadi.controllers.pid import Pid
from lqrdob_casadi.errors import ScenarioError
from lqrdob_casadi.loop.frequency import sampled_loop
from lqrdob_casadi.loop.targets import Targets
from lqrdob_casadi.model.config import load_preset, parse
from lqrdob_casadi.model.scenario import parse_scenario
from lqrdob_casadi.model.scenario.spectrum import Spectrum
from lqrdob_casadi.synthesis.bandwidth import bandwidth_gain
from lqrdob_casadi.synthesis.lqr import riccati_gain
from lqrdob_casadi.tuning.registry import build
from lqrdob_casadi.tuning.rule import evaluate, tune

from conftest import PAPER, TS


@pytest.fixture(scope="module")
def jitter_config():
    return load_preset("paper-jitter")


def test_spectrum_puts_each_lines_rms_at_its_frequency():
    # Lines on the floor's grid of 0.1 Hz: over one period (10 s) the FFT bins are exactly the components.
    sp = Spectrum(
        lines=((3.0, 0.5), (29.0, 0.02)), floor=1e-4, slope=2.0, f_min=0.1, f_max=10.0, resolution=0.1, seed=3
    )
    fs, T = 1000.0, 20.0  # two periods of the floor's 0.05 Hz-offset midpoints
    t = np.arange(int(T * fs)) / fs
    X = np.fft.rfft(sp(t)) / t.size
    f = np.fft.rfftfreq(t.size, 1 / fs)
    for fl, rms in sp.lines:
        k = int(np.argmin(np.abs(f - fl)))
        assert math.sqrt(2) * abs(X[k]) == pytest.approx(rms, rel=1e-9)
    # The floor's variance is the midpoint rule of int floor f^-2 df on its grid.
    mid = 0.1 + (np.arange(99) + 0.5) * 0.1
    assert sp.variance == pytest.approx(0.5**2 + 0.02**2 + np.sum(1e-4 * mid**-2.0 * 0.1), rel=1e-12)
    assert np.mean(sp(t) ** 2) == pytest.approx(sp.variance, rel=1e-9)


def test_spectrum_is_reproducible_from_its_seed():
    t = np.linspace(0.0, 3.0, 1001)
    a, b, c = (Spectrum(lines=((29.0, 1.0),), floor=1e-3, seed=s)(t) for s in (7, 7, 8))
    np.testing.assert_array_equal(a, b)
    assert np.max(np.abs(a - c)) > 0.1


@pytest.mark.parametrize(
    "d, match",
    [
        ({"kind": "psd", "lines": [[29.0]]}, r"d.lines\[0\] must be a pair"),
        ({"kind": "psd", "lines": [[-1.0, 0.1]]}, r"d.lines\[0\]\[0\] must be a positive number"),
        ({"kind": "psd", "floor": -1.0}, "d.floor must be a PSD level"),
        ({"kind": "psd", "floor": 1e-8, "f_min": 5.0, "f_max": 1.0}, "d.f_max must be a frequency above f_min"),
        ({"kind": "psd", "seed": 1.5}, "d.seed must be an integer"),
        ({"kind": "psd", "colour": "pink"}, r"unknown key\(s\) \['colour'\] in d of kind 'psd'"),
    ],
)
def test_bad_psd_tables_name_the_key(d, match):
    with pytest.raises(ScenarioError, match=match):
        parse_scenario({"d": d}, nx=2)


def _independent_pid_prediction(pid, scenario, *, delay=0):
    """Residual rms from python-control: S and T of the PID on the ZOH plant (and z^-delay), G(jw) for d."""
    G = control.tf([PAPER["K"]], [1.0, PAPER["a"], PAPER["b"]])
    P = control.sample_system(G, TS, method="zoh")
    I = control.sample_system(control.tf([pid.Ki], [1.0, 0.0]), TS, method="backward_diff")
    D = control.sample_system(control.tf([pid.Kd, 0.0], [pid.Tf, 1.0]), TS, method="tustin")
    L = (pid.Kp + I + D) * P * control.tf([1.0], [1.0] + [0.0] * delay, TS)
    d = scenario.d
    z = np.exp(2j * np.pi * d.frequencies * TS)
    S = 1 / (1 + L(z))
    # A continuous sine d moves the sampled position by G(jw); the loop adds P(z) u: y = S(z) G(jw) d.
    v_d = np.sum(d.power * np.abs(S * G(2j * np.pi * d.frequencies)) ** 2)
    # Position noise: y = -T(z) n, white of variance s^2: s^2 times the mean of |T|^2 over (0, pi).
    th = np.linspace(0.0, np.pi, 200001)[1:]
    Lz = L(np.exp(1j * th))
    v_n = scenario.noise_std[0] ** 2 * np.mean(np.abs(Lz / (1 + Lz)) ** 2)
    return math.sqrt(v_d + v_n)


def test_predicted_residual_is_the_integral_of_s_squared_times_the_psd(jitter_config):
    sc = jitter_config.scenario
    pid = Pid.tuned(jitter_config.axis, TS, 200.0)
    ours = predict_jitter(sampled_loop(jitter_config.axis, pid), sc).residual_rms
    assert ours == pytest.approx(_independent_pid_prediction(pid, sc), rel=1e-4)


def test_simulated_residual_matches_the_prediction(jitter_config):
    sc = jitter_config.scenario
    pid = Pid.tuned(jitter_config.axis, TS, 200.0)
    res = simulate(jitter_config.axis, pid, sc, step=pid.step_function(), compiled=False)
    keep = res.t >= 2.0
    rms = float(np.sqrt(np.mean(res.z[keep] ** 2)))
    assert rms == pytest.approx(_independent_pid_prediction(pid, sc), rel=0.03)


def test_simulated_dob_lqr_residual_matches_the_prediction(paper_design):
    # The designed DOB-LQR with a quiet speed sensor: spectrum and noise both matter (docs/jitter.md).
    cfg = load_preset("paper-jitter")
    import dataclasses

    sc = dataclasses.replace(cfg.scenario, noise_std=(1e-6, 1e-4), noise_speed="independent")
    ctrl = paper_design.controller
    pred = predict_jitter(sampled_loop(cfg.axis, ctrl.named("DOB-LQR", 1.0)), sc)
    res = simulate(cfg.axis, ctrl, sc, compiled=False)
    keep = res.t >= 2.0
    assert float(np.sqrt(np.mean(res.z[keep] ** 2))) == pytest.approx(pred.residual_rms, rel=0.05)
    assert float(np.sqrt(np.mean(res.u[keep] ** 2))) == pytest.approx(pred.u_rms, rel=0.05)


DELAY1 = Path(__file__).resolve().parents[1] / "docs" / "examples" / "jitter-delay1.toml"


def _delay1(**scenario):
    """docs/examples/jitter-delay1.toml, with ``[scenario]`` keys replaced (``None`` drops a key)."""
    data = tomllib.loads(DELAY1.read_text(encoding="utf-8"))
    for k, v in scenario.items():
        if v is None:
            del data["scenario"][k]
        else:
            data["scenario"][k] = v
    cfg = parse(data)
    assert cfg.loop.delay == 1 and cfg.scenario.delay == 1
    return cfg


def _slowest_regulator_pole(ax, K):
    """The largest ``|eig(Phi + Gamma K)|``, the ZOH by one ``expm`` of the augmented matrix."""
    n = ax.nx
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n:] = ax.A1, ax.B1
    E = sla.expm(M * TS)
    return float(np.max(np.abs(np.linalg.eigvals(E[:n, :n] + E[:n, n:] @ K))))


def _residual(cfg, c, settle=2.0):
    """Simulated rms of position and control after ``settle`` s, as the comparison simulates ``c``."""
    res = simulate(cfg.axis, c, cfg.scenario, compiled=False)
    keep = res.t >= settle
    return float(np.sqrt(np.mean(res.z[keep] ** 2))), float(np.sqrt(np.mean(res.u[keep] ** 2)))


def test_delayed_pid_residual_matches_python_control_and_the_simulation():
    cfg = _delay1()
    sc = cfg.scenario
    pid = build("PID", cfg, 160.0)
    assert pid.delay == 1
    expected = _independent_pid_prediction(pid, sc, delay=1)
    assert predict_jitter(sampled_loop(cfg.axis, pid), sc).residual_rms == pytest.approx(expected, rel=1e-4)
    # The residual is the spectrum's (99.9 % of the variance predicted), whose amplitudes are exact in
    # every realization: only the sensor noise's share and the 10 s record's cross terms can differ.
    assert _residual(cfg, pid)[0] == pytest.approx(expected, rel=0.01)


@pytest.mark.parametrize("family", ["LQG", "DOB-LQR"])
def test_delayed_state_feedback_residual_matches_the_prediction_part_by_part(family):
    cfg = _delay1()
    ax, noise = cfg.axis, cfg.scenario.noise_std
    # The gain of the example's designed R scale (306.8, docs/jitter.md), from the sampled Riccati
    # equation (no LMI); LQG shares it and filters with the example's noise intensities.
    rho = 300.0
    K, _ = riccati_gain(ax.A1, ax.B1, cfg.lqr.Q, np.atleast_2d(cfg.lqr.R) * rho, Ts=TS)
    L = bandwidth_gain(ax, cfg.observer.bandwidth)
    c = build(family, cfg, {"LQG": 1e-8, "DOB-LQR": rho}[family], K=K, L=L, noise_std=noise)
    assert c.delay == 1
    # The loop is linear at these levels (4 u_rms well inside u_max), so each source is checked alone.
    # The spectrum's part is deterministic in amplitude: tight.
    cfg_d = _delay1(noise=None)
    pred = predict_jitter(sampled_loop(ax, c), cfg_d.scenario)
    assert 4 * predict_jitter(sampled_loop(ax, c), cfg.scenario).u_rms < cfg.loop.u_max
    z_rms, u_rms = _residual(cfg_d, c)
    assert z_rms == pytest.approx(pred.residual_rms, rel=0.01)
    assert u_rms == pytest.approx(pred.u_rms, rel=0.01)
    # The noise's part is not: it passes the regulator's slow mode, the largest |eig(Phi + Gamma K)|,
    # tau = 0.31 s here. A record of T seconds of a process with correlation exp(-|t| / tau) estimates
    # its rms with a relative scatter of sqrt(tau / (2 T)): 12 % for the example's 10 s (eight seeds
    # of it scattered by 11 %; the 2-9 % of docs/jitter.md are that scatter). 60 s and three times
    # the scatter make the test.
    T = 60.0
    cfg_n = _delay1(d=None, duration=2.0 + T)
    pred = predict_jitter(sampled_loop(ax, c), cfg_n.scenario)
    tau = -TS / math.log(_slowest_regulator_pole(ax, K))
    tol = 3 * math.sqrt(tau / (2 * T))
    assert 0.25 < tau < 0.4
    z_rms, u_rms = _residual(cfg_n, c)
    assert z_rms == pytest.approx(pred.residual_rms, rel=tol)
    # The control's noise is broadband (through L and K, no slow mode between): 300,000 samples pin it.
    assert u_rms == pytest.approx(pred.u_rms, rel=0.02)


def test_tuned_pid_meets_the_targets_and_its_neighbours_do_worse(jitter_config, paper_design):
    targets = Targets()
    t = tune("PID", jitter_config, K=paper_design.K, L=paper_design.L, targets=targets)
    assert t.feasible
    assert t.analysis.peak_sensitivity_db <= targets.peak_sensitivity_db
    assert t.analysis.delay_margin_samples >= targets.delay_margin_samples
    for factor in (0.8, 1.25):
        c = build("PID", jitter_config, t.controller.knob * factor, K=paper_design.K, L=paper_design.L)
        other = evaluate(jitter_config.axis, c, jitter_config.scenario, targets)
        assert (not other.feasible) or other.prediction.residual_rms >= t.prediction.residual_rms


def test_jitter_needs_a_spectral_scenario(capsys):
    assert main(["jitter", "--preset", "paper"]) == 2
    assert "d must be of kind 'psd'" in capsys.readouterr().err


def test_jitter_rejects_a_negative_duration(capsys):
    assert main(["jitter", "--duration", "-1"]) == 2
    assert "--duration must be a positive number" in capsys.readouterr().err
