"""The scenario on a drawn plant: one compiled loop for every plant of the same structure.

:func:`lqrdob_casadi.analysis.simulate.simulate` compiles a loop per plant (the plant's matrices are
constants of the generated C), about a second a plant. The loop here is the same composition (the
project's controller step, RK4 with the signals at the stage times, blocks of samples under
``mapaccum``, compiled through :mod:`lqrdob_casadi._build`) with the plant's matrices, the
gain on ``F`` and the latency as data, so one compiled loop serves every sample;
``tests/test_robust.py`` checks it against ``simulate`` on a drawn plant.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ...controllers.discrete import DiscreteController
from ...errors import ConfigError
from ...model.axis import Axis
from ...symbolic import controller_parameters, controller_step
from .. import sample as smp
from .. import simulate as sim
from ..performance import commanded_final_position, performance

__all__ = ["METRICS", "measures", "precompile", "simulate_plant"]

METRICS = (
    "settling_time",
    "rise_time",
    "overshoot",
    "speed_settling_time",
    "speed_rise_time",
    "speed_overshoot",
    "tracking_rms",
    "tracking_max",
    "dob_error_rms",
    "u_peak",
    "u_rms",
    "diverged_at",
)


def _rk4_parametric(n: int, nw: int, Ts: float, substeps: int) -> ca.Function:
    """RK4 over one sample (as :func:`simulate.rk4_function`) with the plant as data ``q``."""
    S = 2 * substeps + 1
    x, u = ca.SX.sym("x", n), ca.SX.sym("u")
    d, w, F = ca.SX.sym("d", S), ca.SX.sym("w", nw * S), ca.SX.sym("F", S)
    q = ca.SX.sym("q", 2 * n * n + n + n * nw)
    A1 = ca.reshape(q[: n * n], n, n)
    DE = ca.reshape(q[n * n : 2 * n * n], n, n)
    B1 = q[2 * n * n : 2 * n * n + n]
    Dw = ca.reshape(q[2 * n * n + n :], n, nw)
    W = ca.reshape(w, S, nw).T

    def f(xi, i):
        return ca.mtimes(A1, xi) + ca.mtimes(DE, F[i] * xi) + B1 * (u + d[i]) + ca.mtimes(Dw, W[:, i])

    h = Ts / substeps
    xi = x
    for j in range(substeps):
        a, m, b = 2 * j, 2 * j + 1, 2 * j + 2
        k1 = f(xi, a)
        k2 = f(xi + h / 2 * k1, m)
        k3 = f(xi + h / 2 * k2, m)
        k4 = f(xi + h * k3, b)
        xi = xi + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("rk4q", [x, u, d, w, F, q], [xi])


def _sample_parametric(n, nw, step, n_p, Ts, substeps, nx):
    """One sample: ``acc = (x, s, u_prev, p, q, F_gain, delay)``; the plant's latency is data."""
    ns = step.size1_in(2)
    lay = smp.layout(n, nw, substeps, False)
    rk4 = _rk4_parametric(n, nw, Ts, substeps)
    n_q = 2 * n * n + n + n * nw
    acc, data = ca.SX.sym("acc", n + ns + 1 + n_p + n_q + 2), ca.SX.sym("data", lay["size"])
    k = n + ns + 1
    x, s, u_prev, p, q = acc[:n], acc[n : n + ns], acc[n + ns], acc[k : k + n_p], acc[k + n_p : k + n_p + n_q]
    gain, late = acc[k + n_p + n_q], acc[k + n_p + n_q + 1]
    u, s_next, d_hat, u_raw = step(x[:nx], data[lay["r"]], s, p)
    u_applied = ca.if_else(late > 0.5, u_prev, u)
    x_next = rk4(x, u_applied, data[lay["d"]], data[lay["w"]], gain * data[lay["F"]], q)
    return ca.Function(
        "lqrdob_robust_sample",
        [acc, data],
        [ca.vertcat(x_next, s_next, u, acc[k:]), ca.vertcat(x, s, u, u_raw, d_hat)],
    )


_LOOPS: dict[tuple, tuple] = {}


def _substeps(job, n: int) -> int:
    """RK4 steps a sample for the fastest plant of the spread: its largest lag pole ``1/T_min``."""
    ax, Ts = job.config.axis, job.controller.Ts
    base = sim.default_substeps(ax, Ts)
    T = job.spread.T
    if T is not None:
        base = max(base, int(np.ceil(Ts / T.lo / smp.H_LAMBDA_MAX)))
    if base > smp.UNROLL_MAX:
        # The plant-as-data loop unrolls its sub-steps (the simulator folds them beyond this count).
        raise ConfigError(
            f"[robustness] T = [{T.lo:g}, ...] s needs {base} RK4 sub-steps a sample at Ts = {Ts:g} s; the sweep's "
            f"loop runs at most {smp.UNROLL_MAX}: give T a lower end of at least "
            f"{Ts / (smp.UNROLL_MAX * smp.H_LAMBDA_MAX):.3g} s"
        )
    return base


def _step_and_parameters(ctrl):
    """The step with the gains as data ``p``, and ``p``; a competitor's gains are folded in (``p`` empty)."""
    if isinstance(ctrl, DiscreteController):
        return controller_step(ctrl, parametric=True), controller_parameters(ctrl), None
    folded = ctrl.step_function()
    x, r, s, p = ca.SX.sym("x", ctrl.nx), ca.SX.sym("r"), ca.SX.sym("s", ctrl.ns), ca.SX.sym("p", 0)
    step = ca.Function("competitor_step", [x, r, s, p], folded(x, r, s), ["x", "r", "s", "p"], folded.name_out())
    return step, np.zeros(0), folded.serialize()  # its gains are constants of the loop: part of the key


def _compiled_loop(job, n: int, n_samples: int):
    ctrl, ax = job.controller, job.config.axis
    substeps = _substeps(job, n)
    n_blocks = -(-n_samples // sim.BLOCK)
    step, p, gains = _step_and_parameters(ctrl)
    key = (n, ax.nw, ctrl.nx, ctrl.ns, ctrl.Ts, substeps, n_blocks, gains)
    if key not in _LOOPS:
        from ..._build import c_compiler, compile_function

        sample = _sample_parametric(n, ax.nw, step, p.size, ctrl.Ts, substeps, ctrl.nx)
        run = smp.block_function(sample, sim.BLOCK).mapaccum("lqrdob_robust", n_blocks)
        if c_compiler() is not None:
            run = compile_function(run).function
        else:
            import warnings

            warnings.warn(
                "no C compiler found: the robustness runs go through CasADi's VM (slow)", RuntimeWarning, stacklevel=2
            )
        _LOOPS[key] = (run, substeps, n_blocks)
    return _LOOPS[key]


def simulate_plant(job, plant: Axis, *, F_gain: float, delay: int) -> sim.SimResult:
    """The config's scenario on ``plant`` with the controller unchanged, ``F(t)`` times ``F_gain``."""
    ctrl, sc = job.controller, job.config.scenario
    if not isinstance(ctrl, DiscreteController):
        sc = ctrl.follow(sc)  # a competitor follows the reference model's output, as in simulate
    n, nx = plant.nx, ctrl.nx
    t = sim.time_grid(sc, ctrl.Ts)
    run, substeps, n_blocks = _compiled_loop(job, n, t.size)
    t_run = np.arange(n_blocks * sim.BLOCK) * ctrl.Ts
    data = _scenario_data(sc, t_run, ctrl.Ts, substeps)
    p = _step_and_parameters(ctrl)[1]
    q = np.concatenate(
        [plant.A1.ravel("F"), (plant.D2 @ plant.E1).ravel("F"), plant.B1.ravel("F"), plant.Dw.ravel("F")]
    )
    x0 = np.concatenate([sc.x0, np.zeros(n - nx)])
    acc0 = np.concatenate([x0, np.zeros(ctrl.ns + 1), p, q, [F_gain, float(delay)]])
    y = np.empty((n_blocks * sim.BLOCK, n + ctrl.ns + 3))
    sim.evaluate_run(run, acc0, data, y)
    y = y[: t.size]
    x, s = y[:, :n], y[:, n : n + ctrl.ns]
    xr, sigma = sim.record_state(ctrl, s, sc, t)
    u, u_raw, d_hat = y[:, n + ctrl.ns], y[:, n + ctrl.ns + 1], y[:, n + ctrl.ns + 2]
    return sim.SimResult(
        t=t,
        x=x,
        x_meas=x,
        s=s,
        xr=xr,
        sigma=sigma,
        z=x @ plant.C1[0],
        z_r=xr @ job.config.axis.C1[0],
        r=sc.r(t),
        d=sc.d(t),
        w=np.column_stack([g(t) for g in sc.w]),
        F=F_gain * sc.F(t),
        d_hat=d_hat,
        u=u,
        u_raw=u_raw,
        u_applied=np.concatenate([[0.0], u[:-1]]) if delay else u.copy(),
        wall_s=0.0,
        compile_s=0.0,
        build_s=0.0,
        compiled=True,
        substeps=substeps,
        delay=delay,
    )


_DATA: dict[tuple, np.ndarray] = {}


def _scenario_data(sc, t_run, Ts, substeps):
    """The input columns of the scenario, once per worker (they do not depend on the plant)."""
    try:
        key = (hash(sc), sc, t_run.size, Ts, substeps)  # frozen dataclasses: equal scenarios share the data
    except TypeError:
        key = (id(sc), None, t_run.size, Ts, substeps)
    if key not in _DATA:
        _DATA.clear()
        _DATA[key] = np.ascontiguousarray(smp.sample_data(sc, t_run, Ts, substeps, None))
    return _DATA[key]


def measures(job, res) -> dict:
    """Every measure of :func:`~lqrdob_casadi.analysis.performance.performance`, flat, nan when undefined."""
    cfg = job.config
    perf = performance(
        res, z_final=commanded_final_position(cfg.axis, cfg.ref, cfg.scenario), state_names=cfg.axis.state_names
    )
    nan = math.nan
    pos, spd = perf.position, perf.speed
    return {
        "settling_time": pos.settling_time if pos else nan,
        "rise_time": pos.rise_time if pos else nan,
        "overshoot": pos.overshoot if pos else nan,
        "speed_settling_time": spd.settling_time if spd else nan,
        "speed_rise_time": spd.rise_time if spd else nan,
        "speed_overshoot": spd.overshoot if spd else nan,
        "tracking_rms": perf.tracking_rms,
        "tracking_max": perf.tracking_max,
        "dob_error_rms": perf.dob_error_rms,
        "u_peak": perf.u_peak,
        "u_rms": perf.u_rms,
        "diverged_at": nan if perf.diverged_at is None else perf.diverged_at,
    }


def precompile(job) -> None:
    """Build (or load from the cache) the compiled loop of ``job``'s plants in this process."""
    n = job.config.axis.nx + (1 if job.spread.T is not None else 0)
    _compiled_loop(job, n, sim.time_grid(job.config.scenario, job.controller.Ts).size)
