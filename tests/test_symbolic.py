"""The named CasADi Functions against the equations written out with numpy."""

import numpy as np
import pytest

from lqrdob_casadi.symbolic import controller_step, observer_function, plant_function, reference_function
from lqrdob_casadi.synthesis.pipeline import discretize

RNG = np.random.default_rng(11)


def test_plant_function_is_eq6(paper_axis):
    f = plant_function(paper_axis)
    assert f.name_in() == ["x", "u", "d", "w", "F"] and f.name_out() == ["xdot"]
    x, u, d, w, F = RNG.normal(size=2), 0.3, -0.2, np.array([0.7]), -0.6
    A1 = np.array([[0.0, 1.0], [-1151.2, -25.78]])
    want = (A1 + F * 0.01 * 0.01 * np.ones((2, 2))) @ x + np.array([0, 207.0]) * (u + d) + 0.01 * w[0]
    np.testing.assert_allclose(np.asarray(f(x, u, d, w, F)).ravel(), want, rtol=1e-14)


def test_reference_function_is_eq7(paper_ref):
    f = reference_function(paper_ref)
    xr, r = RNG.normal(size=2), 1.5
    want = np.array([xr[1], -4.0 * xr[0] - 2.828 * xr[1] + r])
    np.testing.assert_allclose(np.asarray(f(xr, r)).ravel(), want, rtol=1e-14)


def test_observer_function_is_eq25_and_the_discrete_step_is_its_sampled_twin(paper_axis, paper_ref):
    L = np.array([[0.0072, 0.2924]])
    f = observer_function(paper_axis, L)
    sigma, x, u = 0.4, RNG.normal(size=2), -0.8
    d_hat = sigma + L[0] @ x
    sigma_dot = -L[0] @ (paper_axis.A1 @ x + paper_axis.B1[:, 0] * (u + d_hat))  # eq. (25)
    got_dot, got_dhat = (float(v) for v in f(sigma, x, u))
    assert got_dhat == pytest.approx(d_hat, rel=1e-14)
    assert got_dot == pytest.approx(sigma_dot, rel=1e-12)
    # The controller step's observer update divided by Ts tends to eq. (25) as Ts -> 0, at first order.
    # With K1 = K = 0, K2 = 1 and xr = 0 the step applies u = r - d_hat: r = u + d_hat gives this u.
    zero = np.zeros((1, 2))
    s = np.array([0.0, 0.0, sigma, 0.0])
    errs = []
    for Ts in (1e-4, 1e-5):
        ctrl = discretize(paper_axis, paper_ref, zero, np.ones((1, 1)), zero, L, Ts)
        _, s_next, dh, _ = controller_step(ctrl)(x, u + d_hat, s)
        assert float(dh) == pytest.approx(d_hat, rel=1e-14)
        errs.append(abs((float(s_next[2]) - sigma) / Ts - sigma_dot))
    assert errs[1] < errs[0] / 5  # first order in Ts
    assert errs[1] < 1e-3 * abs(sigma_dot)
