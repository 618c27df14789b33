"""A controller designed for one sample of computational delay ([loop] delay = 1)."""

import dataclasses

import casadi as ca
import numpy as np
import pytest
from conftest import paper_weights
import scipy.linalg as sla

from lqrdob_casadi.model.config import load_preset, parse, preset_text
from lqrdob_casadi.design import closed_loop_matrix, design
from lqrdob_casadi.errors import ConfigError
from lqrdob_casadi.analysis.simulate import simulate
from lqrdob_casadi.symbolic import controller_step

import tomllib


def with_delay(name="paper", delay=1, duration=None):
    # the paper's weights as written: the same gains with and without the delay
    cfg = paper_weights() if name == "paper" else load_preset(name)
    cfg = dataclasses.replace(cfg, loop=dataclasses.replace(cfg.loop, delay=delay))
    sc = dataclasses.replace(cfg.scenario, delay=delay, **({"duration": duration} if duration else {}))
    return dataclasses.replace(cfg, scenario=sc)


@pytest.fixture(scope="module")
def delayed():
    return design(with_delay())


def test_config_delay_sets_the_design_and_the_default_scenario():
    d = tomllib.loads(preset_text("paper"))
    d["loop"]["delay"] = 1
    cfg = parse(d)
    assert cfg.loop.delay == 1 and cfg.scenario.delay == 1
    d["loop"]["delay"] = 2
    with pytest.raises(ConfigError, match=r"\[loop\] delay must be 0 or 1 .*got 2"):
        parse(d)


def test_delayed_loop_matrix_equals_the_casadi_step_jacobian_with_u_applied_late(delayed):
    # Second method: the plant driven by the step's own u_prev entry, Jacobians from CasADi.
    d = delayed
    nx, ns = d.axis.nx, d.controller.ns
    f = controller_step(d.controller)
    x, s = ca.SX.sym("x", nx), ca.SX.sym("s", ns)
    out = f(x=x, r=0, s=s)
    J = np.array(ca.Function("J", [x, s], [ca.jacobian(out["s_next"], ca.vertcat(x, s))])(np.zeros(nx), np.zeros(ns)))
    E = sla.expm(np.block([[d.axis.A1, d.axis.B1], [np.zeros((1, nx + 1))]]) * d.config.loop.Ts)
    plant = np.hstack([E[:nx, :nx], np.zeros((nx, ns - 1)), E[:nx, nx:]])  # x+ = Phi x + Gamma u_prev
    np.testing.assert_allclose(np.vstack([plant, J]), closed_loop_matrix(d.axis, d.controller), atol=1e-12)


def test_the_delay_design_survives_the_delay_that_breaks_the_undelayed_one(delayed):
    plain = design(paper_weights())
    late = with_delay(duration=10.0).scenario
    assert simulate(plain.axis, plain.controller, late).diverged_at is not None  # docs/reproduction.md
    res = simulate(delayed.axis, delayed.controller, late)
    assert delayed.certified and res.diverged_at is None
    # It tracks the reference model within 1e-4 rad after the reference has settled (measured 2.7e-5 rms).
    err = (res.z - res.z_r)[res.t >= 2.98]
    assert np.sqrt(np.mean(err**2)) < 1e-4


def test_the_delay_design_predicts_the_state_one_sample_ahead(delayed):
    # Without disturbance the delayed loop is the undelayed one shifted by a sample: same poles plus zeros.
    plain = design(paper_weights())
    lam_plain = np.sort_complex(np.linalg.eigvals(closed_loop_matrix(plain.axis, plain.controller)))
    lam_delay = np.linalg.eigvals(closed_loop_matrix(delayed.axis, delayed.controller))
    nonzero = np.sort_complex(lam_delay[np.abs(lam_delay) > 1e-9])
    np.testing.assert_allclose(np.sort(np.abs(nonzero)), np.sort(np.abs(lam_plain[np.abs(lam_plain) > 1e-9])), rtol=1e-6)


@pytest.mark.skipif(__import__("shutil").which("gcc") is None, reason="needs gcc to build the generated C")
def test_generated_c_of_the_delay_design_equals_its_casadi_step(delayed):
    from lqrdob_casadi.ccode import sil

    f, g = sil.compiled_step(delayed, real="double"), controller_step(delayed.controller)
    rng = np.random.default_rng(7)
    for _ in range(100):
        x, r, s = rng.normal(size=2), float(rng.normal()), rng.normal(size=delayed.controller.ns)
        for a, b in zip(f(x, r, s), g(x, r, s)):
            np.testing.assert_allclose(np.asarray(a).ravel(), np.asarray(b).ravel(), rtol=1e-13, atol=1e-13)
