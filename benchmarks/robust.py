"""The robustness study's speed: 1,000 plants of the 40 s scenario, worker scaling, margins-only, Dask.

Measured with :func:`lqrdob_casadi.analysis.robust.study.run_robust` as ``lqrdob robust`` runs it (rows to
a CSV), so the figures include drawing, the loop matrices, the margins, the compiled simulation,
the metrics and the writing. Also: one compiled loop called plant after plant against a CasADi
``map`` over the same plants (serial and threaded), the other batching the issue names; and the
bound a hand-written C loop sets (``benchmarks/c/hand_loop.c``, one plant's run timed in the same
run, times the plants, over the two cores).

Alone: ``python -m benchmarks.robust [--smoke]`` prints this section's JSON.
"""

from __future__ import annotations

import copy
import time
import tomllib
from pathlib import Path

import numpy as np

from .stats import log


def _job(cfg, d, *, simulate: bool, duration: float | None = None):
    from lqrdob_casadi.analysis.robust.study import make_job
    from lqrdob_casadi.model.config import parse, preset_text

    data = tomllib.loads(preset_text(cfg.name))
    data["robustness"] = {"delay": [0, 1]}  # K, a, b +-20 % (the defaults), latency 0 or 1
    if duration is not None:
        data["scenario"]["duration"] = duration
    return make_job(parse(copy.deepcopy(data), name=cfg.name), d.controller, simulate=simulate)


def _load() -> float | None:
    """The 1-minute load average: above the core count, other jobs share the cores and walls stretch."""
    import os

    return os.getloadavg()[0] if hasattr(os, "getloadavg") else None


def _burn(n: int) -> int:
    s = 0
    for i in range(n):
        s += i * i
    return s


def parallelism_available(n: int = 10_000_000) -> float:
    """Speed-up of two processes of plain Python arithmetic over one: what two cores give right now.

    On a machine shared with other jobs this is below 2 whatever the code; the workers' speed-up of
    the study is to be read against it.
    """
    import multiprocessing as mp

    t0 = time.perf_counter()
    _burn(n)
    _burn(n)
    serial = time.perf_counter() - t0
    with mp.get_context("fork").Pool(2) as pool:
        t0 = time.perf_counter()
        pool.map(_burn, [n, n])
        parallel = time.perf_counter() - t0
    return serial / parallel


def _cpu_s() -> float:
    """User + system seconds of this process and of its reaped children (the pool's workers)."""
    import resource

    self_, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return self_.ru_utime + self_.ru_stime + kids.ru_utime + kids.ru_stime


def _timed(job, out: Path, **kw) -> dict:
    """Wall and CPU seconds of a study. The CPU figure does not grow when other jobs share the cores;
    ``cpu_s / cores`` is what the run would take on an idle machine (Dask's workers are not counted)."""
    from lqrdob_casadi.analysis.robust.study import run_robust

    c0, t0 = _cpu_s(), time.perf_counter()
    rep, _ = run_robust(job, out=out, **kw)
    wall, cpu = time.perf_counter() - t0, _cpu_s() - c0
    return {
        "samples": rep.samples,
        "wall_s": wall,
        "per_sample_ms": 1e3 * wall / rep.samples,
        "cpu_s": cpu,
        "cpu_per_sample_ms": 1e3 * cpu / rep.samples,
        "load_average_1min": _load(),
        "stable_fraction": rep.stable_fraction,
        **{k: v for k, v in kw.items() if k != "scheduler"},
    }


def _map_vs_loop(job, n_plants: int) -> dict:
    """One compiled loop called per plant vs ``run.map(n)`` (serial, and threads on 2 cores).

    All on numpy buffers (no DM conversion), the scenario's input columns shared by the map's
    plants (``reduce_in``) as the calls share them, so only the map itself differs.
    """
    from lqrdob_casadi.analysis import sample as smp
    from lqrdob_casadi.analysis import simulate as sim
    from lqrdob_casadi.analysis.robust import engine
    from lqrdob_casadi.analysis.robust import sim as robust_sim

    ctrl, sc = job.controller, job.config.scenario
    t = sim.time_grid(sc, ctrl.Ts)
    run, substeps, n_blocks, p = robust_sim._run(job, job.config.axis.nx, t.size)
    data = robust_sim._scenario_data(sc, n_blocks * sim.BLOCK, ctrl.Ts, substeps)
    accs = []
    for i in range(n_plants):
        plant = engine.perturbed_axis(job.config, job.spread.draw(i))
        accs.append(np.concatenate([sc.x0, np.zeros(ctrl.ns + 1), p, smp.plant_parameters(plant), [1.0, 0.0]]))
    ny = run.size1_out(1) // sim.BLOCK
    out = {"plants": n_plants}

    def calls():
        for a in accs:
            sim.evaluate_run(run, a, data, np.empty((n_blocks * sim.BLOCK, ny)))

    out["loop_s"] = _best(calls)
    A = np.ascontiguousarray(np.array(accs))  # (plants, acc): CasADi's (acc, plants), column-major
    for label, f in (
        ("map_serial_s", run.map("m", "serial", n_plants, [1], [])),
        ("map_thread2_s", run.map("m", "thread", n_plants, [1], [])),
    ):
        acc_out = np.empty((n_plants, n_blocks, run.size1_out(0)))
        y = np.empty((n_plants, n_blocks * sim.BLOCK, ny))
        buf, evaluate = f.buffer()
        for i, a in enumerate((A, data)):
            buf.set_arg(i, memoryview(a))  # type: ignore[call-arg, arg-type]
        buf.set_res(0, memoryview(acc_out))  # type: ignore[call-arg, arg-type]
        buf.set_res(1, memoryview(y))  # type: ignore[call-arg, arg-type]
        out[label] = _best(evaluate)
    return out


def _best(f, repeats: int = 2) -> float:
    """The shortest of ``repeats`` walls of ``f()``: the first also pays for touching fresh memory."""
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        walls.append(time.perf_counter() - t0)
    return min(walls)


def _dask(job_sim, job_fast, build: Path, *, n_sim: int, n_fast: int, chunk_fast: int) -> dict:
    try:
        from dask.distributed import LocalCluster
    except ImportError as exc:
        return {"skipped": f"dask.distributed is not installed ({exc})"}
    out = {}
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        addr = cluster.scheduler_address
        for key, job, n, chunk in (("simulate", job_sim, n_sim, None), ("no_simulate", job_fast, n_fast, chunk_fast)):
            pool = _timed(job, build / f"pool_{key}.csv", samples=n, workers=2, chunk=chunk)
            dask = _timed(job, build / f"dask_{key}.csv", samples=n, scheduler=addr, chunk=chunk)
            same = (build / f"pool_{key}.csv").read_bytes() == (build / f"dask_{key}.csv").read_bytes()
            out[key] = {
                "pool_s": pool["wall_s"],
                "dask_s": dask["wall_s"],
                "samples": n,
                "overhead_per_sample_ms": 1e3 * (dask["wall_s"] - pool["wall_s"]) / n,
                "rows_identical": same,
            }
    return out


def hand_c_bound(d, n_samples: int, plants: int, build: Path, *, workers: int = 2, repeats: int = 5) -> dict:
    """What the hand-written C loop would take for ``plants`` runs of ``n_samples`` on ``workers`` cores.

    Its median wall for one run (the signal table before its clock, as the toolkit's input data is
    built once per worker) times ``plants / workers``: the loop alone, no measures, perfect scaling.
    """
    from lqrdob_casadi.analysis.simulate import default_substeps

    from .loops import hand_loop
    from .stats import median

    _, once = hand_loop(d, n_samples, build / "hand_loop", substeps=default_substeps(d.axis, d.controller.Ts))
    per_plant = median([once() for _ in range(repeats)])
    return {"per_plant_s": per_plant, "plants": plants, "workers": workers, "bound_s": per_plant * plants / workers}


def run(d, cfg, build: Path, *, smoke: bool) -> dict:
    build = Path(build)
    build.mkdir(parents=True, exist_ok=True)
    duration = 2.0 if smoke else None
    sim_job = _job(cfg, d, simulate=True, duration=duration)
    fast_job = _job(cfg, d, simulate=False)
    n_big, n_ratio, n_fast = (16, 8, 4000) if smoke else (1000, 200, 100_000)
    res = {"spread": "K, a, b +-20 % uniform, delay 0 or 1", "duration_s": sim_job.config.scenario.duration}
    burn = 2_000_000 if smoke else 10_000_000
    log(f"robust: {n_ratio} simulated samples on 1 and 2 workers")
    res["parallelism_before"] = parallelism_available(burn)
    one = _timed(sim_job, build / "w1.csv", samples=n_ratio, workers=1)
    two = _timed(sim_job, build / "w2.csv", samples=n_ratio, workers=2)
    res["workers_1"], res["workers_2"] = one, two
    res["speedup_2_workers"] = one["wall_s"] / two["wall_s"]
    res["parallelism_after"] = parallelism_available(burn)
    log(f"robust: {n_big} simulated samples on 2 workers")
    res["simulate_big"] = _timed(sim_job, build / "big.csv", samples=n_big, workers=2)
    n_samples = round(sim_job.config.scenario.duration / d.controller.Ts) + 1
    res["simulate_big"]["controller_steps"] = n_big * n_samples
    log(f"robust: the hand-written C loop's bound for {n_big} plants on 2 cores")
    res["hand_c"] = hand_c_bound(d, n_samples, n_big, build)
    res["simulate_big_over_hand_c"] = res["simulate_big"]["wall_s"] / res["hand_c"]["bound_s"]
    log(f"robust: {n_fast} samples, margins only, 2 workers")
    res["no_simulate"] = _timed(fast_job, build / "fast.csv", samples=n_fast, workers=2)
    log("robust: CasADi map over plants vs one call a plant")
    res["map_vs_loop"] = _map_vs_loop(sim_job, 4 if smoke else 8)
    log("robust: Dask LocalCluster vs the local pool")
    res["dask"] = _dask(sim_job, fast_job, build, n_sim=8 if smoke else 40, n_fast=n_fast // 5, chunk_fast=500)
    return res


def main(argv=None) -> None:
    """``python -m benchmarks.robust [--smoke] [--build DIR]``: this section alone, its JSON on stdout."""
    import argparse
    import json

    from lqrdob_casadi.model.config import load_preset
    from lqrdob_casadi.synthesis.pipeline import design

    from .run import DEFAULT_BUILD, PRESET, jsonable

    p = argparse.ArgumentParser(prog="python -m benchmarks.robust", description=main.__doc__)
    p.add_argument("--smoke", action="store_true", help="seconds, not minutes: a 2 s scenario, few plants")
    p.add_argument("--build", type=Path, default=DEFAULT_BUILD, help="scratch folder (default: benchmarks/_build)")
    args = p.parse_args(argv)
    cfg = load_preset(PRESET)
    res = run(design(cfg), cfg, Path(args.build).resolve() / "robust", smoke=args.smoke)
    print(json.dumps(jsonable(res), indent=1))


if __name__ == "__main__":
    main()
