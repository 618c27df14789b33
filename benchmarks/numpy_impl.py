"""The controller step and the sampled loop in plain numpy: the per-sample Python baselines.

:class:`NumpyStep` is the step of :func:`lqrdob_casadi.symbolic.controller_step` written again with
numpy, from the same :class:`~lqrdob_casadi.controllers.doblqr.DobLqr` numbers (the test
suite checks that the two agree to 1e-12). :func:`rk4` is :func:`lqrdob_casadi.analysis.simulate.rk4_function`
in numpy, on the same signal values at the RK4 stage times. Together they are the loop a user would
write without the toolkit.
"""

from __future__ import annotations

import math

import numpy as np


class NumpyStep:
    """``step(x, r, s) -> (u, s_next, d_hat, u_raw)`` with ``s = (e_r, sigma, r_prev[, u_prev])``.

    With ``s`` holding ``e_r``, the reference model's deviation from its equilibrium, ``xr = e_r +
    M_r r_prev``; a design for one sample of delay acts on the predicted state and feeds the
    observer ``u_prev`` (see :mod:`lqrdob_casadi.controllers.doblqr`).
    """

    def __init__(self, ctrl):
        self.nx = nx = ctrl.nx
        self.delay = int(ctrl.delay)
        self.ns = int(ctrl.ns)
        f = lambda name: np.asarray(getattr(ctrl, name), float)  # noqa: E731
        self.K1, self.K, self.L = f("K1").reshape(nx), f("K").reshape(nx), f("L").reshape(nx)
        self.K2 = float(f("K2").reshape(()))
        self.PmI, self.Gamma = f("Phi_minus_I"), f("Gamma").reshape(nx)
        self.LPmI = (f("L") @ f("Phi_minus_I")).reshape(nx)
        self.LG = float((f("L") @ f("Gamma")).reshape(()))
        self.PrmI, self.Mr, self.PrMr = f("Phi_r_minus_I"), f("M_r").reshape(nx), f("Phi_r_M_r").reshape(nx)
        self.u_max = float(ctrl.u_max)
        self.saturate = math.isfinite(self.u_max)

    def __call__(self, x, r, s):
        nx = self.nx
        e_r, sigma, r_prev = s[:nx], s[nx], s[nx + 1]
        xr = e_r + self.Mr * r_prev
        d_hat = sigma + self.L @ x
        d_er = self.PrmI @ e_r + self.PrMr * (r_prev - r)
        if self.delay:
            u_now = s[nx + 2]
            x_act = x + self.PmI @ x + self.Gamma * (u_now + d_hat)
            xr_act = e_r + d_er + self.Mr * r
        else:
            x_act, xr_act = x, xr
        u_raw = self.K1 @ xr_act + self.K2 * r + self.K @ (x_act - xr_act) - d_hat
        u = min(max(u_raw, -self.u_max), self.u_max) if self.saturate else u_raw
        u_applied = u_now if self.delay else u
        d_sigma = self.LPmI @ x + self.LG * (u_applied + d_hat)
        s_next = np.empty(self.ns)
        s_next[:nx] = e_r + d_er
        s_next[nx] = sigma - d_sigma
        s_next[nx + 1] = r
        if self.delay:
            s_next[nx + 2] = u
        return u, s_next, d_hat, u_raw


class NumpyPlant:
    """``x' = A1 x + D2 F (E1 x) + B1 (u + d) + Dw w`` and RK4 over one sample with ``u`` held."""

    def __init__(self, axis, Ts: float, substeps: int):
        self.A1 = np.asarray(axis.A1, float)
        self.B1 = np.asarray(axis.B1, float)[:, 0]
        self.D2 = np.asarray(axis.D2, float)[:, 0]
        self.E1 = np.asarray(axis.E1, float)[0]
        self.Dw = np.asarray(axis.Dw, float)
        self.nw = self.Dw.shape[1]
        self.h = Ts / substeps
        self.substeps = substeps

    def f(self, x, u, d, w, F):
        return self.A1 @ x + self.D2 * (F * (self.E1 @ x)) + self.B1 * (u + d) + self.Dw @ w

    def rk4(self, x, u, d, W, F):
        """One sample: ``d``, ``F`` hold the ``2 substeps + 1`` stage values, ``W`` is ``(stages, nw)``."""
        h, f = self.h, self.f
        for j in range(self.substeps):
            a, m, b = 2 * j, 2 * j + 1, 2 * j + 2
            k1 = f(x, u, d[a], W[a], F[a])
            k2 = f(x + h / 2 * k1, u, d[m], W[m], F[m])
            k3 = f(x + h / 2 * k2, u, d[m], W[m], F[m])
            k4 = f(x + h * k3, u, d[b], W[b], F[b])
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x


def stage_signals(scenario, t: np.ndarray, Ts: float, substeps: int):
    """``d, W, F`` at the stage times ``t_k + i Ts / (2 substeps)``, as the simulator takes them.

    Returns ``d (n, S)``, ``W (n, S, nw)``, ``F (n, S)``.
    """
    S = 2 * substeps + 1
    stages = t[:, None] + (Ts / substeps / 2) * np.arange(S)[None, :]
    W = np.stack([sig(stages) for sig in scenario.w], axis=-1)
    return scenario.d(stages), W, scenario.F(stages)


def loop_inputs(scenario, Ts: float, substeps: int, n: int) -> dict:
    """Everything the per-sample loops read, precomputed: ``t, r`` and the stage values ``d, W, F``.

    As in :func:`lqrdob_casadi.analysis.simulate.simulate`, computing them is not part of the loop's wall time.
    """
    t = np.arange(n) * Ts
    d, W, F = stage_signals(scenario, t, Ts, substeps)
    return {"t": t, "r": scenario.r(t), "d": d, "W": W, "F": F}


def numpy_loop(axis, ctrl, scenario, inputs: dict, *, substeps: int) -> np.ndarray:
    """The sampled loop as a per-sample Python loop; the plant state at the samples of ``inputs``.

    The paper scenario has no noise and no delay; those are refused rather than half-supported.
    """
    if scenario.has_noise or scenario.delay:
        raise ValueError("the numpy baseline loop covers scenarios without noise and delay")
    r, d, W, F = inputs["r"], inputs["d"], inputs["W"], inputs["F"]
    n = r.size
    step, plant = NumpyStep(ctrl), NumpyPlant(axis, ctrl.Ts, substeps)
    x = np.asarray(scenario.x0, float)
    s = np.zeros(step.ns)
    X = np.empty((n, axis.nx))
    for k in range(n):
        X[k] = x
        u, s, _, _ = step(x, r[k], s)
        x = plant.rk4(x, u, d[k], W[k], F[k])
    return X
