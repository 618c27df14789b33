"""The scenario on a drawn plant: the simulator's loop with the plant as data.

:func:`lqrdob_casadi.analysis.simulate.simulate` makes the plant's matrices constants of the
generated C: a loop per plant, about a second each. The robustness sweep runs the same loop (the
same sample Function, :func:`~lqrdob_casadi.analysis.sample.sample_function`, in the same cache)
in its ``plant_as_data`` mode: the plant's matrices, the gain on ``F`` and the latency are data,
so one compiled loop serves every sample; ``tests/test_robust.py`` checks it against ``simulate``
on a drawn plant.

A chunk of samples is measured as a batch (:func:`batch_measures`): each plant's run is one call
of the compiled loop, and the measures of all the chunk's runs are computed together on ``(plants,
samples)`` arrays (:func:`~lqrdob_casadi.analysis.performance.performance_rows`), the reference
model's once. A run that is not finite everywhere (a diverging plant) is measured alone by
:func:`measures`, as every run is with ``Job.batched = False``: the rows are the same bytes.
"""

from __future__ import annotations

import math

import numpy as np

from ..._cache import Cache
from ...errors import ConfigError
from ...model.axis import Axis
from ...model.sampling import split_delay
from .. import sample as smp
from .. import simulate as sim
from ..performance import commanded_final_position, performance, performance_rows, speed_index

__all__ = ["METRICS", "batch_measures", "measures", "precompile", "simulate_plant"]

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


# The compiled loop and the step's parameters of a job, once per worker (building the step costs ms).
_RUNS: Cache[tuple] = Cache("robustness loops by job", 4)


def _run(job, n: int, n_samples: int, fraction: float = 0.0):
    """The compiled loop of ``job``'s controller on plants of ``n`` states (any matrices), its sub-steps
    and blocks; ``fraction``: the plants' fractional latency, their hold's switch (one loop per value)."""
    key = (job, n, n_samples, fraction)  # a Job hashes by identity
    return _RUNS.get(key, lambda: _build_run(job, n, n_samples, fraction))


def _build_run(job, n: int, n_samples: int, fraction: float = 0.0):
    ctrl, ax = job.controller, job.config.axis
    substeps = _substeps(job, n)
    n_blocks = -(-n_samples // sim.BLOCK)
    step, p = sim.step_and_parameters(ctrl, None)
    # With the plant as data only its shape is built into the loop: n states, ax.nw disturbance channels.
    z = np.zeros
    shape = Axis(z((n, n)), z((n, 1)), z((1, n)), z((n, 1)), z((1, n)), z((n, ax.nw)), ("",) * n)
    run, _, _ = sim.loop(
        shape, step, p.size, ctrl.Ts, substeps, fraction, False, n_blocks, True, None, plant_as_data=True
    )
    return run, substeps, n_blocks, p


def _run_plant(job, plant: Axis, F_gain: float, delay: float):
    """The compiled loop on ``plant``: the followed scenario, its sample times and the recorded rows."""
    ctrl = job.controller
    sc, t, _, _ = _plant_free(job)  # a competitor follows the reference model's output, as in simulate
    whole, fraction = split_delay(delay)
    run, substeps, n_blocks, p = _run(job, plant.nx, t.size, fraction)
    x0 = np.concatenate([sc.x0, np.zeros(plant.nx - ctrl.nx)])
    held = np.zeros(ctrl.ns + smp.held_controls(fraction, plant_as_data=True))
    acc0 = np.concatenate([x0, held, p, smp.plant_parameters(plant), [F_gain, float(whole)]])
    y = np.empty((n_blocks * sim.BLOCK, plant.nx + ctrl.ns + 3))
    sim.evaluate_run(run, acc0, _scenario_data(sc, n_blocks * sim.BLOCK, ctrl.Ts, substeps, fraction), y)
    return sc, t, y[: t.size], substeps


def simulate_plant(job, plant: Axis, *, F_gain: float, delay: float) -> sim.SimResult:
    """The config's scenario on ``plant`` with the controller unchanged, ``F(t)`` times ``F_gain``."""
    sc, t, y, substeps = _run_plant(job, plant, F_gain, delay)
    return _result(job, plant, sc, t, y, F_gain, delay, substeps)


def _result(job, plant, sc, t, y, F_gain, delay, substeps) -> sim.SimResult:
    return sim.result(
        plant,
        job.controller,
        sc,
        t,
        y,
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


def batch_measures(job, plants: list[Axis], draws: list[dict]) -> list[dict]:
    """:func:`measures` of each plant's run (``draws`` give its ``F`` gain and latency), as a batch.

    The signals :func:`measures` reads are taken from each run exactly as
    :func:`~lqrdob_casadi.analysis.simulate.result` takes them (the same expressions on the same
    arrays), stacked, and measured by :func:`~lqrdob_casadi.analysis.performance.performance_rows`;
    a run with a sample that is not finite goes through :func:`measures` alone. A reference no plant
    enters (:meth:`~lqrdob_casadi.controllers.base.Controller.reference_sees_no_plant`: DOB-LQR's
    reference model, a competitor's setpoint) is read from the first run alone: its bits are every run's.
    """
    ctrl, cfg = job.controller, job.config
    C1r, iv = cfg.axis.C1[0], speed_index(cfg.axis.state_names)
    sc, t, d, shared = _plant_free(job)
    out: list[dict | None] = [None] * len(plants)
    stack = _stack(len(plants), t.size)  # (plants, samples) arrays, filled run by run (no copy to stack them)
    ref: dict[str, np.ndarray] = {}  # z_r, v_r of the first run, when every run has the same
    kept: list[int] = []
    for i, (plant, dr) in enumerate(zip(plants, draws)):
        F_gain, delay = dr["F"], dr["delay"]
        _, _, y, substeps = _run_plant(job, plant, F_gain, delay)
        nx, ns = plant.nx, y.shape[1] - plant.nx - 3
        x = y[:, :nx]
        if not (shared and ref):
            xr, _ = sim.record_state(ctrl, y[:, nx : nx + ns], sc, t)
            ref = {"z_r": xr @ C1r, "v_r": xr[:, iv]}
            shared = shared and all(np.isfinite(a).all() for a in ref.values())
        u = y[:, nx + ns]
        sig = {
            "z": x @ plant.C1[0],
            "v": x[:, iv],
            "d_hat": y[:, nx + ns + 2],
            "u_applied": np.concatenate([[0.0], u[:-1]]) if split_delay(delay)[0] else u,
        } | ({} if shared else ref)
        for k, a in sig.items():
            stack[k][len(kept)] = a
        # A sum is finite only if every term is: one cheap pass a signal decides the usual case.
        if all(math.isfinite(stack[k][len(kept)].sum()) for k in sig):
            kept.append(i)
            continue
        finite = np.isfinite(x).all()
        if finite and all(np.isfinite(a).all() for a in sig.values()):  # a sum that overflowed
            kept.append(i)
        elif not finite:  # diverged: every measure undefined, as performance() has it; the batch unharmed
            bad = np.flatnonzero(~np.isfinite(x).all(axis=1))  # SimResult.diverged_at's own expression
            out[i] = {k: math.nan for k in METRICS} | {"diverged_at": float(t[bad[0]])}
        else:  # finite states, a signal overflowed: measured alone, as the per-plant path does
            out[i] = measures(job, _result(job, plant, sc, t, y, F_gain, delay, substeps))
    if kept:
        shape = (len(kept), t.size)
        # A reference no plant enters: one row, read by every run (its bits are each run's own).
        st = {k: np.broadcast_to(ref[k], shape) if shared and k in ref else a[: len(kept)] for k, a in stack.items()}
        z_final = commanded_final_position(cfg.axis, cfg.ref, cfg.scenario)
        m = performance_rows(t, d=np.broadcast_to(d, shape), **st, z_final=z_final)
        for j, i in enumerate(kept):
            out[i] = {k: float(m[k][j]) for k in METRICS if k != "diverged_at"} | {"diverged_at": math.nan}
    return [r for r in out if r is not None]


# The signals of a chunk's runs, one (plants, samples) array each, once per worker: memory written
# afresh for every chunk costs its page faults again (on the 40 s scenario as much as a third of the
# loop's own time).
_STACKS: Cache[dict[str, np.ndarray]] = Cache("signal stacks of the robustness runs", 1)
_SIGNALS = ("z", "z_r", "v", "v_r", "d_hat", "u_applied")


def _stack(n_plants: int, n: int) -> dict[str, np.ndarray]:
    rows = max(n_plants, 8)  # the study's chunk (CHUNK_SIMULATE) and its shorter last one share the arrays
    return _STACKS.get((rows, n), lambda: {k: np.empty((rows, n)) for k in _SIGNALS})


# The input columns of the scenario, once per worker: they do not depend on the plant.
_DATA: Cache[np.ndarray] = Cache("scenario data of the robustness runs", 2)


def _scenario_data(sc, n: int, Ts, substeps, fraction: float = 0.0):
    """The input columns of ``n`` samples of ``sc`` from t = 0."""
    try:
        key = (hash(sc), sc, n, Ts, substeps, fraction)  # frozen dataclasses: equal scenarios share it
    except TypeError:
        key = (id(sc), None, n, Ts, substeps, fraction)

    def make():
        return np.ascontiguousarray(smp.sample_data(sc, np.arange(n) * Ts, Ts, substeps, None, 1, fraction))

    return _DATA.get(key, make)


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


# What every run of a job shares, once per worker: the followed scenario, its sample times, its
# disturbance there, and whether the recorded reference is the same on every plant (a symbolic look
# at the step: Controller.reference_sees_no_plant).
_PLANT_FREE: Cache[tuple] = Cache("what the robustness runs of a job share", 4)


def _plant_free(job) -> tuple:
    def make():
        sc = job.controller.follow(job.config.scenario)
        t = sim.time_grid(sc, job.controller.Ts)
        return sc, t, sc.d(t), job.controller.reference_sees_no_plant()

    return _PLANT_FREE.get(job, make)  # a Job hashes by identity


def precompile(job) -> None:
    """Build (or load from the cache) the compiled loop of ``job``'s plants, and the scenario's input
    columns, in this process: forked workers then share both (the columns' pages are read, never written)."""
    n = job.config.axis.nx + (1 if job.spread.T is not None else 0)
    sc, t, _, _ = _plant_free(job)
    _, substeps, n_blocks, _ = _run(job, n, t.size)
    _scenario_data(sc, n_blocks * sim.BLOCK, job.controller.Ts, substeps)
