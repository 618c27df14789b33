"""The scenario on a drawn plant: the simulator's loop with the plant as data.

:func:`lqrdob_casadi.analysis.simulate.simulate` makes the plant's matrices constants of the
generated C: a loop per plant, about a second each. The robustness sweep runs the same loop (the
same sample Function, :func:`~lqrdob_casadi.analysis.sample.sample_function`, in the same cache)
in its ``plant_as_data`` mode: the plant's matrices, the gain on ``F`` and the latency are data,
so one compiled loop serves every sample; ``tests/test_robust.py`` checks it against ``simulate``
on a drawn plant.
"""

from __future__ import annotations

import math

import numpy as np

from ..._cache import Cache
from ...errors import ConfigError
from ...model.axis import Axis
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


def _run(job, n: int, n_samples: int):
    """The compiled loop of ``job``'s controller on plants of ``n`` states (any matrices), its sub-steps and blocks."""
    ctrl, ax = job.controller, job.config.axis
    substeps = _substeps(job, n)
    n_blocks = -(-n_samples // sim.BLOCK)
    step, p = sim.step_and_parameters(ctrl, None)
    # With the plant as data only its shape is built into the loop: n states, ax.nw disturbance channels.
    z = np.zeros
    shape = Axis(z((n, n)), z((n, 1)), z((1, n)), z((n, 1)), z((1, n)), z((n, ax.nw)), ("",) * n)
    run, _, _ = sim.loop(shape, step, p.size, ctrl.Ts, substeps, 0, False, n_blocks, True, None, plant_as_data=True)
    return run, substeps, n_blocks, p


def simulate_plant(job, plant: Axis, *, F_gain: float, delay: int) -> sim.SimResult:
    """The config's scenario on ``plant`` with the controller unchanged, ``F(t)`` times ``F_gain``."""
    ctrl = job.controller
    sc = ctrl.follow(job.config.scenario)  # a competitor follows the reference model's output, as in simulate
    t = sim.time_grid(sc, ctrl.Ts)
    run, substeps, n_blocks, p = _run(job, plant.nx, t.size)
    t_run = np.arange(n_blocks * sim.BLOCK) * ctrl.Ts
    x0 = np.concatenate([sc.x0, np.zeros(plant.nx - ctrl.nx)])
    acc0 = np.concatenate([x0, np.zeros(ctrl.ns + 1), p, smp.plant_parameters(plant), [F_gain, float(delay)]])
    y = np.empty((n_blocks * sim.BLOCK, plant.nx + ctrl.ns + 3))
    sim.evaluate_run(run, acc0, _scenario_data(sc, t_run, ctrl.Ts, substeps), y)
    return sim.result(
        plant,
        ctrl,
        sc,
        t,
        y[: t.size],
        None,
        C1_ref=job.config.axis.C1,
        F_gain=F_gain,
        delay=delay,
        wall_s=0.0,
        compile_s=0.0,
        build_s=0.0,
        compiled=True,
        substeps=substeps,
    )


# The input columns of the scenario, once per worker: they do not depend on the plant.
_DATA: Cache[np.ndarray] = Cache("scenario data of the robustness runs", 2)


def _scenario_data(sc, t_run, Ts, substeps):
    try:
        key = (hash(sc), sc, t_run.size, Ts, substeps)  # frozen dataclasses: equal scenarios share the data
    except TypeError:
        key = (id(sc), None, t_run.size, Ts, substeps)
    return _DATA.get(key, lambda: np.ascontiguousarray(smp.sample_data(sc, t_run, Ts, substeps, None)))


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
    _run(job, n, sim.time_grid(job.config.scenario, job.controller.Ts).size)
