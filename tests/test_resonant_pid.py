"""The resonant PID (controllers/resonant.py): its step, its notches, its tuning.

The expected values come from outside the module: the peak filters' coefficients from
``scipy.signal.bilinear`` of the continuous band-pass (prewarped by choosing the bilinear's rate),
the step from a hand-written numpy transcription of the difference equations in direct form I (the
module runs transposed direct form II), and the notch from what a unit-gain, zero-phase band-pass
at each line does to the loop gain there.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import bilinear

from lqrdob_casadi.analysis.jitter import shared_input_loop
from lqrdob_casadi.controllers.resonant import PidResonant
from lqrdob_casadi.loop.targets import Targets
from lqrdob_casadi.model.config import load_preset
from lqrdob_casadi.synthesis.pipeline import design
from lqrdob_casadi.tuning.registry import build, scenario_lines
from lqrdob_casadi.tuning.rule import tune

TAU = 0.5  # the preset's [observer] line_settling (default)


@pytest.fixture(scope="module")
def cfg():
    return load_preset("paper-jitter")


def _scipy_band_pass(f_hz, Ts, tau):
    """``(b, a)`` of ``2 zeta w s / (s^2 + 2 zeta w s + w^2)`` by Tustin prewarped at ``w`` (scipy's bilinear)."""
    w = 2 * math.pi * f_hz
    zeta = 1.0 / (w * tau)
    fs = w / (2 * math.tan(w * Ts / 2))  # s = 2 fs (z - 1)/(z + 1) maps j w onto exp(j w Ts) exactly
    return bilinear([2 * zeta * w, 0.0], [1.0, 2 * zeta * w, w**2], fs)


def _numpy_step(ctrl: PidResonant, e: np.ndarray) -> np.ndarray:
    """``u`` of the resonant PID for the error sequence ``e``: the difference equations, direct form I."""
    Ts = ctrl.Ts
    a = (2 * ctrl.Tf - Ts) / (2 * ctrl.Tf + Ts)
    b = 2 * ctrl.Kd / (2 * ctrl.Tf + Ts)
    filters = [_scipy_band_pass(f, Ts, TAU) for f in ctrl.lines_hz]
    ys = [np.zeros(e.size) for _ in filters]
    I = D = e_prev = 0.0
    u = np.zeros(e.size)
    for k in range(e.size):
        e_bar = e[k]
        for (bb, aa), y, g in zip(filters, ys, ctrl.gains):
            acc = bb[0] * e[k]
            for j in (1, 2):
                if k >= j:
                    acc += bb[j] * e[k - j] - aa[j] * y[k - j]
            y[k] = acc / aa[0]
            e_bar += g * y[k]
        I += ctrl.Ki * Ts * e_bar
        D = a * D + b * (e_bar - e_prev)
        u[k] = ctrl.Kp * e_bar + I + D
        e_prev = e_bar
    return u


def test_the_step_is_its_difference_equations(cfg):
    ctrl = build("pid-resonant", cfg, 300.0)
    assert isinstance(ctrl, PidResonant) and ctrl.lines_hz == (3.0, 29.0, 52.0)
    assert ctrl.delay == 0 and ctrl.ns == 3 + 2 * 3
    rng = np.random.default_rng(7)
    n = 400
    x = np.column_stack([1e-6 * rng.standard_normal(n), 1e-3 * rng.standard_normal(n)])
    f = ctrl.step_function()
    s = np.zeros(ctrl.ns)
    u = np.zeros(n)
    for k in range(n):
        uk, s, _, u_raw = f(x[k], 0.0, s)
        u[k] = float(uk)
        assert float(u_raw) == u[k]  # never limited here: the comparison is of the linear law
    expected = _numpy_step(ctrl, -x[:, 0])
    np.testing.assert_allclose(u, expected, rtol=1e-9, atol=1e-12 * np.max(np.abs(expected)))


def _numpy_saturated(ctrl: PidResonant, e: np.ndarray) -> np.ndarray:
    """``u`` of the resonant PID limited to ``u_max``, in direct form I: the PID's back-calculation
    (Astrom and Hagglund) on its integral, and each peak filter's history kept as the error of the
    applied output, ``e_aw = e + (u - u_raw) / Kp``, and what the filter makes of it."""
    Ts = ctrl.Ts
    a = (2 * ctrl.Tf - Ts) / (2 * ctrl.Tf + Ts)
    b = 2 * ctrl.Kd / (2 * ctrl.Tf + Ts)
    filters = [_scipy_band_pass(f, Ts, TAU) for f in ctrl.lines_hz]
    e_aw = np.zeros(e.size)
    y_aw = [np.zeros(e.size) for _ in filters]
    I = D = e_prev = 0.0
    u = np.zeros(e.size)
    for k in range(e.size):
        e_bar, heads = e[k], []
        for (bb, aa), yh, g in zip(filters, y_aw, ctrl.gains):
            past = sum(bb[j] * e_aw[k - j] - aa[j] * yh[k - j] for j in (1, 2) if k >= j)
            heads.append(past / aa[0])
            e_bar += g * (bb[0] * e[k] / aa[0] + heads[-1])
        I_new = I + ctrl.Ki * Ts * e_bar
        D = a * D + b * (e_bar - e_prev)
        u_raw = ctrl.Kp * e_bar + I_new + D
        u[k] = min(max(u_raw, -ctrl.u_max), ctrl.u_max)
        I = I_new + (Ts / ctrl.Tt) * (u[k] - u_raw)
        e_aw[k] = e[k] + (u[k] - u_raw) / ctrl.Kp
        for (bb, aa), yh, head in zip(filters, y_aw, heads):
            yh[k] = bb[0] * e_aw[k] / aa[0] + head
        e_prev = e_bar
    return u


def test_saturated_the_peak_filters_advance_on_the_error_of_the_applied_output(cfg):
    # 40 ms at 0.01 rad keeps the 5 V limit active (Kp ~ 5800 V/rad), then a 10 urad error at the
    # 29 Hz line: the limit stays active while the wound terms unwind (2300 samples, open loop), then the law is linear.
    ctrl = build("pid-resonant", cfg, 300.0)
    assert ctrl.u_max == 5.0
    n = 3000
    k = np.arange(n)
    e = np.where(k < 200, 0.01, 1e-5 * np.cos(2 * math.pi * 29.0 * ctrl.Ts * k))
    f = ctrl.step_function()
    s = np.zeros(ctrl.ns)
    u, limited = np.zeros(n), np.zeros(n, dtype=bool)
    for j in range(n):
        uk, s, _, u_raw = f([-e[j], 0.0], 0.0, s)
        u[j] = float(uk)
        limited[j] = float(u_raw) != u[j]
    assert limited[:200].all() and not limited[-500:].any()
    np.testing.assert_allclose(u, _numpy_saturated(ctrl, e), rtol=0, atol=1e-9)


def test_each_peak_filter_has_unit_gain_and_zero_phase_at_its_line(cfg):
    ctrl = build("pid-resonant", cfg, 300.0)
    for f, (b0, a1, a2) in zip(ctrl.lines_hz, ctrl.coeffs):
        bb, aa = _scipy_band_pass(f, ctrl.Ts, TAU)
        np.testing.assert_allclose([b0, 0.0, -b0], bb / aa[0], atol=1e-15)
        np.testing.assert_allclose([1.0, a1, a2], aa / aa[0], rtol=1e-12)
        z = np.exp(2j * math.pi * f * ctrl.Ts)
        assert np.polyval(bb, z) / np.polyval(aa, z) == pytest.approx(1.0, abs=1e-9)


def test_its_sensitivity_has_a_notch_at_each_line(cfg):
    # At a line the band-pass is 1 (above) and largest: the loop gain is the PID's times 1 + g_i
    # (plus the other filters' small skirts), so |S| / |S_pid| is about 1 / (1 + g_i) there, and its
    # minimum. (|S| itself rises as f^2 at 3 Hz, so its own minimum sits a little below the line.)
    res = build("pid-resonant", cfg, 300.0)
    pid = build("pid", cfg, 300.0)
    S_res, S_pid = (shared_input_loop(cfg.axis, c) for c in (res, pid))
    for f, g in zip(res.lines_hz, res.gains):
        width = 1 / (math.pi * TAU)  # the band-pass's half-power width, Hz
        band = np.linspace(f - 3 * width, f + 3 * width, 201)  # f itself is the middle point
        ratio = np.abs(S_res.response(band).S / S_pid.response(band).S)
        assert abs(int(np.argmin(ratio)) - 100) <= 1
        assert ratio[100] == pytest.approx(1 / (1 + g), rel=0.1)
        assert ratio[100] < 0.2  # g_i ~ 8 here: a notch of about 19 dB
        assert ratio[0] > 2 * ratio[100] and ratio[-1] > 2 * ratio[100]


def test_without_lines_it_is_the_pid(cfg):
    import dataclasses

    bare = dataclasses.replace(cfg, scenario=None)
    assert scenario_lines(bare) == ()
    res, pid = build("pid-resonant", bare, 300.0), build("pid", bare, 300.0)
    assert res.nc == 3 and (res.Kp, res.Ki, res.Kd, res.Tf) == (pid.Kp, pid.Ki, pid.Kd, pid.Tf)


def test_tuned_it_meets_the_targets_and_beats_the_plain_pid(cfg):
    d = design(cfg)
    res = tune("pid-resonant", cfg, K=d.K, L=d.L)
    pid = tune("pid", cfg, K=d.K, L=d.L)
    assert res.feasible and pid.feasible
    t = Targets()
    assert res.analysis.peak_sensitivity_db <= t.peak_sensitivity_db
    assert res.analysis.delay_margin_samples >= t.delay_margin_samples
    assert t.u_peak_sigmas * res.prediction.u_rms <= cfg.loop.u_max
    # The lines' share of the plain PID's residual (docs/jitter.md: d 1.01 of 1.33 urad) is what it removes.
    assert res.prediction.residual_rms < 0.7 * pid.prediction.residual_rms
    assert res.prediction.residual_parts["d"] < 0.5 * pid.prediction.residual_parts["d"]
