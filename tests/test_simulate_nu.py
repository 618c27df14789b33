"""One simulator for one axis or two: the tip-tilt mirror (``nu = 2``) through ``analysis.simulate``.

Second methods, written here apart from the package: the exact zero-order-hold recursion of the
coupled plant (``scipy.signal.cont2discrete`` of matrices assembled here from each axis's) driven by
the controller's own CasADi step; the algebra of a differenced speed's noise; and the API's
per-axis measures against the two-axis frequency-domain jitter prediction.
"""

from __future__ import annotations

import dataclasses
import tomllib

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.signal import cont2discrete

import lqrdob_casadi as lq
from lqrdob_casadi.analysis.simulate import UNROLL_MAX, simulate
from lqrdob_casadi.model.scenario import Constant, PerInput, Step, Zero
from lqrdob_casadi.model.tiptilt_config import parse_any, tip_tilt_preset_text
from lqrdob_casadi.synthesis.tiptilt import design_tip_tilt

PRESET = tip_tilt_preset_text("tip-tilt")


def _config(delay: int = 0, extra: str = ""):
    text = PRESET if not delay else PRESET.replace("u_max = 5.0 ", f"u_max = 5.0\ndelay = {delay} ", 1)
    cfg = parse_any(tomllib.loads(text + extra), name="tip-tilt")
    assert cfg.loop.delay == delay
    return cfg


def _zoh_run(cfg, controller, r, d, noise):
    """The loop sample by sample: the step in CasADi, the plant by the exact ZOH of its coupled matrices."""
    tip, tilt = cfg.plant.tip, cfg.plant.tilt
    A = sla.block_diag(tip.A1, tilt.A1)
    B = sla.block_diag(tip.B1, tilt.B1) @ np.asarray(cfg.plant.coupling)  # (M u)_i reaches axis i
    Phi, Gam, *_ = cont2discrete((A, B, np.eye(4), np.zeros((4, 2))), cfg.loop.Ts, method="zoh")
    step = controller.step_function()
    n = r.shape[0]
    x, s, u_prev = np.zeros(4), np.zeros(controller.ns), np.zeros(2)
    xs, us = np.empty((n, 4)), np.empty((n, 2))
    for k in range(n):
        u, s_next, _, _ = (np.asarray(v, float).ravel() for v in step(x + noise[k], r[k], s))
        xs[k], us[k] = x, u
        applied = u_prev if controller.delay else u
        x = Phi @ x + Gam @ (applied + d[k])
        s, u_prev = s_next, u
    return xs, us


@pytest.mark.parametrize("delay", [0, 1])
def test_the_mirror_run_is_the_exact_zoh_recursion_of_the_coupled_plant(delay):
    # A step on tip, a step back on tilt at a sample, a constant disturbance on each input (held over
    # every sample, so the ZOH is exact) and the scenario's sensor noise: the RK4 loop is the exact
    # discrete loop to 1e-9 of each signal's size.
    cfg = _config(delay)
    c = design_tip_tilt(cfg).controller
    Ts, n = cfg.loop.Ts, 3001
    t = np.arange(n) * Ts
    r = PerInput((Step(1.0), Step(-0.5, time=float(t[n // 3]))))
    d = PerInput((Constant(0.2), Constant(-0.1)))
    sc = dataclasses.replace(cfg.scenario, duration=(n - 1) * Ts, r=r, d=d)
    assert sc.has_noise
    # The VM, compiled C, and the folded sub-steps of a slow Ts (more than UNROLL_MAX, in the VM).
    for compiled, substeps in ((False, None), (True, None), (False, UNROLL_MAX + 1)):
        res = simulate(cfg.plant, c, sc, compiled=compiled, substeps=substeps)
        assert res.x.shape == (n, 4) and res.u.shape == res.z.shape == res.r.shape == res.d.shape == (n, 2)
        r_k = np.zeros((n, 2))
        r_k[:, 0], r_k[n // 3 :, 1] = 1.0, -0.5
        np.testing.assert_array_equal(res.r, r_k)
        x, u = _zoh_run(cfg, c, r_k, np.tile([0.2, -0.1], (n, 1)), res.x_meas - res.x)
        for got, want in ((res.x, x), (res.u, u)):
            assert np.max(np.abs(got - want)) <= 1e-9 * np.max(np.abs(want)), compiled
        np.testing.assert_allclose(res.z, x[:, [0, 2]], rtol=0, atol=1e-9 * np.max(np.abs(x[:, [0, 2]])))
        if delay:
            np.testing.assert_array_equal(res.u_applied[1:], res.u[:-1])
            np.testing.assert_array_equal(res.u_applied[0], [0.0, 0.0])


@pytest.mark.parametrize("speed", ["differenced", "independent"])
def test_a_mirror_run_draws_each_axis_sensor_noise_as_the_config_states(speed):
    # "differenced": the speed's noise is (n_pos,k - n_pos,k-1) / Ts of the position's, so its variance is
    # 2 s^2 / Ts^2 and its lag-1 autocorrelation -1/2, on each axis with its own std; "independent": white.
    Ts = 2e-4
    stds = (1e-6, 3e-6)
    extra = "".join(
        f'\n[scenario.{a}]\nnoise = {{ std = [{s:g}, {np.sqrt(2) * s / Ts:.12g}], speed = "{speed}", seed = 5 }}\n'
        for a, s in zip(("tip", "tilt"), stds)
    )
    cfg = _config(extra=extra)
    c = design_tip_tilt(cfg).controller
    n = 40001
    sc = dataclasses.replace(cfg.scenario, duration=(n - 1) * Ts, d=Zero())
    res = simulate(cfg.plant, c, sc, compiled=False)
    noise = res.x_meas - res.x
    for i, s in enumerate(stds):
        pos, vel = noise[:, 2 * i], noise[:, 2 * i + 1]
        assert np.var(pos) == pytest.approx(s**2, rel=0.05)
        assert np.var(vel) == pytest.approx(2 * s**2 / Ts**2, rel=0.05)
        lag1 = np.mean(vel[1:] * vel[:-1]) / np.mean(vel**2)
        if speed == "differenced":
            assert lag1 == pytest.approx(-0.5, abs=0.03)
            np.testing.assert_allclose(vel[1:], np.diff(pos) / Ts, rtol=1e-9, atol=1e-12 * s / Ts)
        else:
            assert abs(lag1) < 0.03
    assert abs(np.corrcoef(noise[:, 0], noise[:, 2])[0, 1]) < 0.03  # the axes' sensors are apart


def test_lq_simulate_runs_a_tip_tilt_config_and_leaves_the_predicted_jitter():
    # The API simulates the mirror (it refused it before); each axis's residual in the time domain is
    # the frequency-domain prediction of the same loop, spectrum and sensor noise (a second method),
    # within the spread of a 12 s realisation.
    cfg = lq.load_preset("tip-tilt")
    run = lq.simulate(cfg, compiled=False)
    assert isinstance(run, lq.TipTiltRun)
    res = run.result
    assert res.z.shape == (res.t.size, 2) and res.t[-1] == pytest.approx(cfg.scenario.duration)
    a = lq.analyze(cfg)
    predicted = a.analysis.jitter.per_axis_rad
    np.testing.assert_allclose(run.tracking_rms, predicted, rtol=0.1)
    assert run.line_of_sight_rms == pytest.approx(np.hypot(*run.tracking_rms))
    assert run.summary["axes"][1]["axis"] == "tilt"
    assert '"line_of_sight_rms"' in run.to_json()


def test_a_one_axis_controller_on_the_mirror_is_refused_naming_the_inputs():
    from lqrdob_casadi.synthesis.pipeline import design

    cfg = _config()
    with pytest.raises(lq.ConfigError, match="2 input"):
        simulate(cfg.plant, design(cfg.tip).controller, cfg.scenario, compiled=False)
