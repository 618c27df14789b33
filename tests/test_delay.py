"""A controller designed for one sample of computational delay ([loop] delay = 1)."""

import dataclasses
import tomllib

import numpy as np
import pytest
from oracles import closed_loop_matrix

from lqrdob_casadi.analysis.simulate import simulate
from lqrdob_casadi.errors import ConfigError
from lqrdob_casadi.model.config import parse, preset_text
from lqrdob_casadi.symbolic import controller_step

from conftest import loop_matrix_via_casadi, requires_cc, with_loop


@pytest.fixture
def delayed(paper_weights_delayed_design):
    return paper_weights_delayed_design  # the paper's weights as written, delayed: the same gains


def test_config_delay_sets_the_design_and_the_default_scenario():
    d = tomllib.loads(preset_text("paper"))
    d["loop"]["delay"] = 1
    cfg = parse(d)
    assert cfg.loop.delay == 1 and cfg.scenario.delay == 1
    d["loop"]["delay"] = 2.5  # a fraction is a latency too (tests/test_fractional_delay.py); beyond 2 is not
    with pytest.raises(
        ConfigError, match=r"\[loop\] delay must be a latency in samples, a number in \[0, 2\].*got 2\.5"
    ):
        parse(d)


@pytest.mark.parametrize("F", [-1.0, 0.0, 1.0])
def test_delayed_loop_matrix_equals_the_casadi_step_jacobian_with_u_applied_late(delayed, F):
    # Second method: the plant driven by the step's own u_prev entry, Jacobians from CasADi.
    d = delayed
    M = loop_matrix_via_casadi(d.axis, d.controller, F)
    np.testing.assert_allclose(M, closed_loop_matrix(d.axis, d.controller, F), atol=1e-12)


def test_the_delay_design_survives_the_delay_that_breaks_the_undelayed_one(delayed, paper_weights_design):
    plain = paper_weights_design
    late = with_loop(plain.config, delay=1, duration=10.0).scenario
    assert simulate(plain.axis, plain.controller, late).diverged_at is not None  # docs/reproduction.md
    res = simulate(delayed.axis, delayed.controller, late)
    assert res.diverged_at is None
    # It tracks the reference model within 1e-4 rad after the reference has settled (docs/reproduction.md).
    err = (res.z - res.z_r)[res.t >= 2.98]
    assert np.sqrt(np.mean(err**2)) < 1e-4


def test_the_delay_design_predicts_the_state_one_sample_ahead(delayed, paper_weights_design):
    # Without disturbance the delayed loop is the undelayed one shifted by a sample: same poles plus zeros.
    plain = paper_weights_design
    lam_plain = np.sort_complex(np.linalg.eigvals(closed_loop_matrix(plain.axis, plain.controller)))
    lam_delay = np.linalg.eigvals(closed_loop_matrix(delayed.axis, delayed.controller))
    nonzero = np.sort_complex(lam_delay[np.abs(lam_delay) > 1e-9])
    np.testing.assert_allclose(
        np.sort(np.abs(nonzero)), np.sort(np.abs(lam_plain[np.abs(lam_plain) > 1e-9])), rtol=1e-6
    )


@requires_cc
def test_generated_c_of_the_delay_design_equals_its_casadi_step(delayed):
    from lqrdob_casadi.ccode import sil

    f, g = sil.compiled_step(delayed, real="double"), controller_step(delayed.controller)
    rng = np.random.default_rng(7)
    for _ in range(100):
        x, r, s = rng.normal(size=2), float(rng.normal()), rng.normal(size=delayed.controller.ns)
        for a, b in zip(f(x, r, s), g(x, r, s)):
            np.testing.assert_allclose(np.asarray(a).ravel(), np.asarray(b).ravel(), rtol=1e-13, atol=1e-13)


def test_with_gains_keeps_the_loop_settings_and_equals_a_fresh_discretization(delayed):
    from lqrdob_casadi.errors import ModelError
    from lqrdob_casadi.synthesis.pipeline import discretize

    c, d = delayed.controller, delayed
    L2 = 2 * c.L
    fresh = discretize(d.axis, d.ref, c.K1, c.K2, c.K, L2, c.Ts, u_max=1.5, delay=1)
    varied = dataclasses.replace(c, u_max=1.5).with_gains(L=L2.ravel())  # a flat row is read as (1, nx)
    assert (varied.delay, varied.u_max, varied.Ts) == (1, 1.5, c.Ts)
    np.testing.assert_array_equal(closed_loop_matrix(d.axis, varied), closed_loop_matrix(d.axis, fresh))
    with pytest.raises(ModelError, match=r"K must have shape 1x2"):
        c.with_gains(K=[1.0, 2.0, 3.0])
