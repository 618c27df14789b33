"""The sampled loop with the plant integrated by ``solve_ivp`` (DOP853) between samples: the simulator's
second method.

:func:`lqrdob_casadi.analysis.simulate.simulate` integrates the plant with fixed-step RK4 inside one
compiled CasADi evaluation; this integrates the same plant, written again from the axis matrices with
numpy, with an adaptive high-order method in a Python loop over the samples, and feeds it the same
controller step. The tests and benchmarks compare the two (``tests/test_simulate.py``,
``benchmarks/loops.py``).
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from ..controllers.doblqr import DobLqr
from ..model.axis import Axis
from ..model.sampling import split_delay
from ..model.scenario import Scenario
from .simulate import SimResult, _noise, result, step_and_parameters, time_grid

__all__ = ["simulate_reference"]


def simulate_reference(
    axis: Axis,
    controller: DobLqr,
    scenario: Scenario,
    *,
    step: ca.Function | None = None,
    rtol: float = 1e-12,
    atol: float = 1e-14,
) -> SimResult:
    """The same loop with the plant integrated by ``solve_ivp`` (DOP853) between samples.

    A second method for tests: a Python loop over the samples (about a millisecond each), the plant
    written from the axis matrices with numpy, the signals evaluated wherever DOP853 asks. A
    fractional ``scenario.delay = n + f`` is two integrations per sample, the switch at ``t_k + f Ts``.
    """
    from scipy.integrate import solve_ivp

    Ts, nx = controller.Ts, axis.nx
    step, p = step_and_parameters(controller, step)
    extra = [p] if p.size else []
    t = time_grid(scenario, Ts)
    noise = _noise(scenario, t.size, axis, Ts) if scenario.has_noise else None
    B1, Dw = axis.B1[:, 0], axis.Dw
    DE = axis.D2 @ axis.E1
    r = scenario.r(t)

    def rhs(tau, x, u):
        w = np.array([sig(tau) for sig in scenario.w]).reshape(-1)
        return (axis.A1 + float(scenario.F(tau)) * DE) @ x + B1 * (u + float(scenario.d(tau))) + Dw @ w

    t1 = time.perf_counter()
    x = np.asarray(scenario.x0, dtype=float)
    s = np.zeros(step.size1_in(2))
    past = [0.0, 0.0]  # the controls of one and two samples ago
    whole, fraction = split_delay(scenario.delay)
    y = np.empty((t.size, nx + s.size + 3))
    for k in range(t.size):
        x_meas = x + noise[k] if noise is not None else x
        u_k, s_k, d_hat_k, u_raw_k = step(x_meas, r[k], s, *extra)
        u, s_next, d_hat, u_raw = float(u_k), np.asarray(s_k).ravel(), float(d_hat_k), float(u_raw_k)
        y[k] = np.concatenate([x, s, [u, u_raw, d_hat]])
        held = [u, *past][whole : whole + 2]  # the control of `whole` samples ago, and the one before
        pieces = [(t[k], t[k] + Ts, held[0])]
        if fraction > 0.0:
            pieces = [(t[k], t[k] + fraction * Ts, held[1]), (t[k] + fraction * Ts, t[k] + Ts, held[0])]
        for a, b, u_applied in pieces:
            if b > a:
                x = solve_ivp(rhs, (a, b), x, method="DOP853", rtol=rtol, atol=atol, args=(u_applied,)).y[:, -1]
        s, past = s_next, [u, past[0]]
    wall_s = time.perf_counter() - t1
    return result(
        axis, controller, scenario, t, y, noise, wall_s=wall_s, compile_s=0.0, build_s=0.0, compiled=False, substeps=0
    )
