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
    # CasADi writes if_else(c, a, b) as if_else_zero(c, a) + if_else_zero(!c, b): an undecided selection
    # is the hull of its branch and 0, and the sum the sum of the intervals. Inner limit: [-0.5, 0] +
    # [-3, 3] = [-3.5, 3]; outer: [0, 0.5] + [-3.5, 3] = [-3.5, 3.5].
    u = ca.SX.sym("u")
    f = ca.Function("sat", [u], [ca.if_else(u > 0.5, 0.5, ca.if_else(u < -0.5, -0.5, u))])
    assert magnitude_bound(f, [3.0]) == 3.5
    assert max(abs(float(f(v))) for v in (-3.0, 3.0)) <= 3.5
    # Decided where the box settles the conditions: within +-0.4 the limits never act, so the branches'
    # 0.5 drop out of the sum and the largest number left is a decided comparison's 1.
    assert magnitude_bound(f, [0.4]) == 1.0


def test_a_guarded_division_is_bounded_where_its_guard_is_decided():
    # c / (D > 0 ? D : 1), as the tracking step divides by a power: from rest (D = 0) the guard is false,
    # the divisor 1, the quotient |c|; with D free in [-1, 1] the divisor's interval holds 0: unbounded.
    c, D = ca.SX.sym("c"), ca.SX.sym("D")
    f = ca.Function("q", [c, D], [c / ca.if_else(D > 0, D, 1.0)])
    assert magnitude_bound(f, [2.0, 0.0]) == 2.0
    assert magnitude_bound(f, [2.0, 1.0]) == np.inf
    # C's fmin/fmax clip whatever comes in, an unbounded quotient included, and fabs folds the sign.
    g = ca.Function("clip", [c, D], [ca.fmin(ca.fmax(c / D, -0.05), 0.05) + ca.fabs(c)])
    out = [g.instruction_output(k)[0] for k in range(g.n_instructions()) if g.instruction_id(k) == ca.OP_OUTPUT]
    assert out  # the clipped sum is 0.05 + 2 at most, but the quotient itself is an intermediate:
    assert magnitude_bound(g, [2.0, 1.0]) == np.inf
    h = ca.Function("clip", [c], [ca.fmin(ca.fmax(c * 1e3, -0.05), 0.05) + ca.fabs(c)])
    assert magnitude_bound(h, [2.0]) == 2e3  # the product; the result itself at most 2.05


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
