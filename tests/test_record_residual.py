"""The protocol's record residual predicted in closed form (``analysis.jitter.record_residual``, issue 29).

The record (the loop at rest when the disturbance starts, the rms from the settle time to the end)
is what the jitter protocol measures and what the convex limit minimises. Its prediction is checked
against three independent sources:

- a direct time-domain recursion of the loop driven from rest by ``zeta^k``, one sample at a time
  (the prediction advances a block of samples at once, in the frame that turns with the line), on
  a random loop and on the convex limit's controller, whose internal model sits 4e-6 from the unit
  circle: there an earlier closed form (steady state plus transient) was 1000x off on the 3 Hz line;
- the project's simulator on several realizations of the scenario (the prediction is the mean over
  the lines' random phases; each realization is one draw of them);
- the convex limit, which computes the same record in the Youla parameter by residues
  (``limits/record.py``): on its own controller the two agree to 1 %. Measured on paper-jitter's
  4 s protocol: this prediction 0.2282 urad, the limit's ``achieved`` 0.2273, and the simulator's
  mean over 200 realizations 0.2287 +- 0.3 % (one standard error): the limit's own figure is the
  one that is 0.5 % low, within the margin its bracket is read with.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from lqrdob_casadi.analysis.jitter import (
    _continuous_input,
    _record_mean_squares,
    record_residual,
    shared_input_loop,
)
from lqrdob_casadi.model.augmented import augmented_model
from lqrdob_casadi.model.config import load, load_preset
from lqrdob_casadi.model.scenario.spectrum import spectral_sources
from lqrdob_casadi.spectral.design import spectrum_dob_lqr
from lqrdob_casadi.tuning.protocol import jitter_scenario, simulate_record

ROOT = Path(__file__).resolve().parents[1]


def _recursion(A, g, zeta, c, k0, k1):
    out = []
    for gi, zi in zip(g, zeta, strict=True):
        z, ys = np.zeros(A.shape[0], complex), []
        for k in range(k1):
            ys.append(c @ z)
            z = A @ z + gi * zi**k
        out.append(np.mean(np.abs(np.array(ys[k0:k1])) ** 2))
    return np.array(out)


@pytest.mark.parametrize("radius", [0.97, 0.9995])  # a fast loop, and one with a slow, nearly undamped mode
def test_the_prediction_equals_the_recursion_sample_by_sample(radius):
    rng = np.random.default_rng(3)
    n = 6
    A = rng.normal(size=(n, n))
    A *= radius / max(abs(np.linalg.eigvals(A)))
    g = rng.normal(size=(4, n)) + 1j * rng.normal(size=(4, n))
    # The last component sits next to an eigenvalue of A: an internal model at its line.
    lam = np.linalg.eigvals(A)
    near = lam[np.argmax(np.abs(lam))]
    zeta = np.exp(1j * np.array([0.05, 0.7, 2.9, np.angle(near) + 1e-3]))
    c = rng.normal(size=n)
    k0, k1 = 137, 3001
    got = _record_mean_squares(A, g, zeta, c, k0, k1)
    assert got == pytest.approx(_recursion(A, g, zeta, c, k0, k1), rel=1e-9)


def _lines_b_design(settling: float):
    cfg = load(ROOT / "docs" / "examples" / "jitter-lines-b.toml")
    sc = jitter_scenario(cfg)
    model = augmented_model(cfg.axis, sc, cfg.loop.Ts, settling=settling)
    return cfg, sc, spectrum_dob_lqr(cfg, model, 1e-18, 2.0)


def test_the_prediction_is_the_mean_record_over_realizations():
    # A narrow line model still converging when the record starts: the record is far above the
    # stationary residual, and the prediction must say by how much. Six realizations of the
    # scenario (new line phases, floor and noise): their mean square is the prediction's to within
    # the scatter of six draws.
    cfg, sc, c = _lines_b_design(1e4)
    predicted = record_residual(shared_input_loop(cfg.axis, c), sc, 2.0)
    ms = []
    for seed in range(6):
        _, z, _ = simulate_record(cfg, c, jitter_scenario(cfg, seed=100 + seed), 2.0)
        ms.append(float(np.mean(z**2)))
    ms = np.array(ms)
    scatter = 3 * ms.std(ddof=1) / math.sqrt(ms.size)
    assert abs(ms.mean() - predicted**2) <= scatter, (ms.mean(), predicted**2, scatter)


def test_an_unstable_loop_has_no_record():
    cfg, sc, c = _lines_b_design(1e4)
    loop = shared_input_loop(cfg.axis, c)
    bad = type(loop)(**{**loop.__dict__, "A_cl": 1.01 * np.eye(loop.A_cl.shape[0])})
    assert record_residual(bad, sc, 2.0) == math.inf


@pytest.mark.slow  # the convex limit on a 4 s protocol: a solve of about a minute
def test_the_limits_own_controller_leaves_the_record_the_limit_computed():
    from lqrdob_casadi.limits.limit import convex_limit
    from lqrdob_casadi.loop.targets import Targets

    cfg = load_preset("paper-jitter")
    sc = jitter_scenario(cfg, duration=4.0)
    lim = convex_limit(cfg, sc, Targets(), settle=2.0)
    loop = shared_input_loop(cfg.axis, lim.controller)
    assert record_residual(loop, sc, 2.0) == pytest.approx(lim.achieved, rel=1e-2)
    # The lines one at a time against the sample-by-sample recursion, where the cancellation was.
    Ts, nc = loop.Ts, loop.Ac.shape[0]
    (spec, weights), *_ = spectral_sources(sc, loop.Bin.shape[1] - 1, "d")
    g = np.concatenate([_continuous_input(loop, spec.frequencies) @ weights, np.zeros((spec.frequencies.size, nc))], 1)
    zeta = np.exp(2j * np.pi * spec.frequencies * Ts)
    c = np.concatenate([loop.C1[0], np.zeros(nc)])
    k0, k1 = round(2.0 / Ts), round(4.0 / Ts) + 1
    lines = np.isin(spec.frequencies, [3.0, 29.0, 52.0])
    got = _record_mean_squares(loop.A_cl, g[lines], zeta[lines], c, k0, k1)
    assert got == pytest.approx(_recursion(loop.A_cl, g[lines], zeta[lines], c, k0, k1), rel=1e-2)
