"""The magnitude bound that makes the generated step's recovery provable (ccode.bound).

Expected values: the analytic maximum of a linear form over a box (attained at a corner), and a
brute-force evaluation of every step the generator ships at the corners of its input box from rest.
"""

import itertools

import casadi as ca
import numpy as np
import pytest

from lqrdob_casadi.ccode.bound import magnitude_bound
from lqrdob_casadi.controllers.adrc import Adrc
from lqrdob_casadi.controllers.lqg import Lqg
from lqrdob_casadi.controllers.pid import Pid
from lqrdob_casadi.errors import CodegenError
from lqrdob_casadi.symbolic import controller_step

from conftest import TS


def test_a_linear_form_is_bounded_by_the_sum_of_its_coefficients_times_the_box():
    x = ca.SX.sym("x", 2)
    f = ca.Function("f", [x], [3.0 * x[0] - 2.0 * x[1]])
    assert magnitude_bound(f, [[1.0, 1.0]]) == pytest.approx(5.0, rel=1e-15)  # attained at (1, -1)


def test_a_saturation_is_bounded_by_the_sum_of_its_branches():
    # CasADi writes if_else(c, a, b) as if_else_zero(c, a) + if_else_zero(!c, b): each selection is
    # bounded by its branch and the sum by the sum, so the two nested limits give 0.5 + (0.5 + 3).
    u = ca.SX.sym("u")
    f = ca.Function("sat", [u], [ca.if_else(u > 0.5, 0.5, ca.if_else(u < -0.5, -0.5, u))])
    assert magnitude_bound(f, [3.0]) == 4.0
    assert max(abs(float(f(v))) for v in (-3.0, 3.0)) <= 4.0


def test_a_division_by_a_variable_is_unbounded_and_libm_is_refused():
    x = ca.SX.sym("x", 2)
    assert magnitude_bound(ca.Function("d", [x], [x[0] / x[1]]), [[1.0, 1.0]]) == np.inf
    with pytest.raises(CodegenError, match="not covered"):
        magnitude_bound(ca.Function("s", [x], [ca.sin(x[0])]), [[1.0, 1.0]])


@pytest.mark.parametrize("which", ["DOB-LQR", "PID", "ADRC", "LQG"])
def test_every_shipped_step_from_rest_stays_within_its_bound_at_the_corners(paper_design, paper_axis, which):
    make = {
        "DOB-LQR": lambda: controller_step(paper_design.controller),
        "PID": lambda: Pid.tuned(paper_axis, TS, 400.0, u_max=5.0).step_function(),
        "ADRC": lambda: Adrc.tuned(paper_axis, TS, 300.0, u_max=5.0).step_function(),
        "LQG": lambda: Lqg.tuned(paper_axis, TS, paper_design.K, 1e-6, [1e-6, 7e-3], u_max=5.0).step_function(),
    }
    step = make[which]()
    box = 1e3
    bound = magnitude_bound(step, [box, box, 0.0])
    ns = step.size1_in(2)
    worst = 0.0
    for x0, x1, r in itertools.product((-box, box), repeat=3):
        out = step([x0, x1], r, np.zeros(ns))
        worst = max(worst, max(float(np.max(np.abs(np.array(o)))) for o in out))
    assert worst <= bound
    assert bound < 1e6 * worst  # a bound, not a wall: within a few orders of what is reached
