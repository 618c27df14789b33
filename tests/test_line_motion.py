"""Lines that move during the run (``[scenario] line_motion``): the law, phase-continuous, and bad input.

The instantaneous frequency is read back from the simulated disturbance's analytic signal (scipy's
Hilbert transform, unwrapped phase differentiated), not from the module's own phase, and compared
with the configured law written out here.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.signal as ss

import lqrdob_casadi as lq
from lqrdob_casadi.analysis.simulate import simulate
from lqrdob_casadi.errors import ScenarioError
from lqrdob_casadi.model.scenario import parse_scenario
from lqrdob_casadi.synthesis.pipeline import design

FS = 5000.0
F0 = 29.0


def _scenario(motion: dict, duration: float = 6.0, lines=((F0, 0.02),)):
    return parse_scenario(
        {
            "duration": duration,
            "r": {"kind": "step", "amplitude": 0.0},
            "d": {"kind": "psd", "lines": [list(ln) for ln in lines], "seed": 3},
            "line_motion": motion,
        },
        nx=2,
    )


def _instantaneous_hz(x: np.ndarray, f0: float = F0, fs: float = FS) -> np.ndarray:
    """The analytic signal by complex demodulation at ``f0`` (its image at ``2 f0`` filtered off,
    zero phase), its unwrapped phase differentiated: ``f0`` plus the deviation."""
    t = np.arange(x.size) / fs
    b, a = ss.butter(4, 0.4 * f0 / (fs / 2))
    z = ss.filtfilt(b, a, x * np.exp(-2j * np.pi * f0 * t))
    return f0 + np.gradient(np.unwrap(np.angle(z))) * fs / (2 * np.pi)


def _inner(t: np.ndarray) -> slice:
    trim = int(0.5 * FS)  # the Hilbert transform's edge effects
    return slice(trim, t.size - trim)


@pytest.mark.parametrize(
    ("motion", "law"),
    [
        ({"kind": "offset", "offset": 3.0}, lambda t: F0 * 1.03 + 0 * t),
        ({"kind": "ramp", "rate": 1.0, "start": -2.0}, lambda t: F0 * (1 - 0.02 + 0.01 * t)),
    ],
)
def test_instantaneous_frequency_is_the_law(motion, law):
    sc = _scenario(motion)
    t = np.arange(0, sc.duration, 1 / FS)
    f = _instantaneous_hz(sc.d(t))
    k = _inner(t)
    assert np.max(np.abs(f[k] - law(t[k]))) < 2e-3 * F0


def test_walk_is_bounded_and_its_frequency_follows_its_path():
    sc = _scenario({"kind": "walk", "sigma": 4.0, "bound": 2.0, "step": 0.01, "seed": 5}, duration=20.0)
    m = sc.d.motion
    t = np.arange(0, sc.duration, 1 / FS)
    path = m.offset_at(t)
    assert np.max(np.abs(path)) <= 0.02 + 1e-15
    assert np.ptp(path) > 0.02  # it moves, over most of its range
    # Increments of the path (the reflection aside) have the configured intensity: sigma sqrt(step).
    inc = np.diff(m.offset_at(np.arange(0, 20.0, 0.01)))
    assert np.std(inc) == pytest.approx(0.04 * np.sqrt(0.01), rel=0.1)
    f = _instantaneous_hz(sc.d(t))
    k = _inner(t)
    # The demodulation's low-pass smooths the frequency as it smooths the phase: compare like with like.
    b, a = ss.butter(4, 0.4 * F0 / (FS / 2))
    assert np.max(np.abs(f[k] - F0 * (1 + ss.filtfilt(b, a, path)[k]))) < 2e-3 * F0


def test_phase_is_continuous_where_a_naive_f_of_t_would_not_be():
    """A ramp's samples step by at most the largest phase advance of one sample: no jump."""
    sc = _scenario({"kind": "ramp", "rate": 5.0}, duration=4.0)
    t = np.arange(0, 4.0, 1 / FS)
    d = sc.d(t)
    amp = 0.02 * np.sqrt(2)
    fmax = F0 * 1.2
    assert np.max(np.abs(np.diff(d))) <= amp * 2 * np.pi * fmax / FS * 1.001


def test_the_simulator_runs_the_moving_lines():
    cfg = lq.load_preset("paper-jitter")
    sc = parse_scenario(
        {
            "duration": 3.0,
            "r": {"kind": "step", "amplitude": 0.0},
            "d": {"kind": "psd", "lines": [[52.0, 0.01]], "seed": 1},
            "noise": {"std": [1e-6, 7.07e-3], "speed": "differenced", "seed": 2},
            "line_motion": {"kind": "ramp", "rate": 1.0},
        },
        nx=2,
    )
    res = simulate(cfg.axis, design(cfg).controller, sc, compiled=False)
    f = _instantaneous_hz(res.d, 52.0, 1 / (res.t[1] - res.t[0]))
    k = _inner(res.t)
    assert np.max(np.abs(f[k] - 52.0 * (1 + 0.01 * res.t[k]))) < 2e-3 * 52.0


def test_prediction_sees_the_frozen_offset_and_the_design_the_nominal_lines():
    sc = _scenario({"kind": "offset", "offset": -4.0})
    assert sc.d.frequencies[0] == pytest.approx(F0 * 0.96)
    assert sc.d.lines[0][0] == F0


def test_without_motion_the_signal_is_unchanged():
    sc = _scenario({"kind": "offset", "offset": 0.0})
    still = dataclasses.replace(sc.d, motion=None)
    t = np.linspace(0, 2, 1001)
    assert np.array_equal(still(t), dataclasses.replace(sc.d, motion=None)(t))
    assert np.allclose(sc.d(t), still(t), rtol=0, atol=1e-15)


@pytest.mark.parametrize(
    ("motion", "words"),
    [
        ("ramp", "must be a table"),
        ({"kind": "jump"}, "line_motion.kind must be one of"),
        ({"kind": "ramp"}, "needs ['rate']"),
        ({"kind": "ramp", "rate": "1"}, "line_motion.rate must be a finite number"),
        ({"kind": "offset", "offset": float("nan")}, "line_motion.offset must be a finite number"),
        ({"kind": "ramp", "rate": 1.0, "speed": 2}, "unknown key(s) ['speed']"),
        ({"kind": "walk", "sigma": 1.0, "bound": -1.0}, "line_motion.bound must be a positive number"),
        ({"kind": "walk", "sigma": 1.0, "bound": 1.0, "step": 0}, "line_motion.step must be a time step"),
        ({"kind": "ramp", "rate": 10.0}, "must stay under 50 %"),
    ],
)
def test_bad_motion_is_refused_naming_the_key(motion, words):
    with pytest.raises(ScenarioError) as e:
        _scenario(motion)
    assert words in str(e.value)


def test_motion_without_lines_is_refused():
    with pytest.raises(ScenarioError, match="line_motion moves the vibration lines"):
        parse_scenario({"line_motion": {"kind": "offset", "offset": 1.0}}, nx=2)
