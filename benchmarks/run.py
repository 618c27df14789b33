"""Run every benchmark and collect one JSON-able result."""

from __future__ import annotations

import datetime
import subprocess
import time
from pathlib import Path

import numpy as np

from . import analysis, cstep, fit, limit, loops, mirror_grid, pystep, robust, startup
from .machine import machine_info
from .report import targets
from .stats import log

REPO = Path(__file__).resolve().parents[1]
DEFAULT_BUILD = Path(__file__).resolve().parent / "_build"
PRESET = "paper"


def _git() -> dict:
    def q(*args):
        try:
            p = subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True, timeout=20)
        except (OSError, subprocess.TimeoutExpired):
            return None
        return p.stdout.strip() if p.returncode == 0 else None

    commit = q("rev-parse", "--short=12", "HEAD")
    status = q("status", "--porcelain", "--untracked-files=no")
    return {
        "commit": commit,
        "branch": q("rev-parse", "--abbrev-ref", "HEAD"),
        "dirty": bool(status) if status is not None else None,
    }


def jsonable(v):
    """numpy scalars and arrays, Paths and tuples as plain JSON values."""
    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return jsonable(v.tolist())
    if isinstance(v, (np.floating,)):
        return float(v)
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.bool_,)):
        return bool(v)
    if isinstance(v, Path):
        return str(v)
    return v


def run_all(*, smoke: bool, build: Path = DEFAULT_BUILD, command: str = "python -m benchmarks") -> dict:
    from lqrdob_casadi.model.config import load_preset
    from lqrdob_casadi.symbolic import controller_step
    from lqrdob_casadi.synthesis.pipeline import design

    build = Path(build).resolve()
    build.mkdir(parents=True, exist_ok=True)
    cfg = load_preset(PRESET)
    log(f"designing the {PRESET!r} preset")
    d = design(cfg)
    res = {
        "schema": 1,
        "smoke": smoke,
        "command": command,
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "git": _git(),
        "machine": machine_info(),
        "design": {
            "preset": PRESET,
            "nx": d.controller.nx,
            "state_size": controller_step(d.controller).size1_in(2),
            "u_max": float(d.controller.u_max) if np.isfinite(d.controller.u_max) else None,
            "Ts": d.controller.Ts,
        },
    }
    stages = {
        "c_step": lambda: cstep.run(d, build / "c_step", smoke=smoke),
        "py_step": lambda: pystep.run(d, smoke=smoke),
        "loop": lambda: loops.run(d, cfg.scenario, build / "loop", smoke=smoke),
        "startup": lambda: startup.run(smoke=smoke, preset=PRESET),
        "fit": lambda: fit.run(smoke=smoke),
        "analysis": lambda: analysis.run(d, smoke=smoke),
        "robust": lambda: robust.run(d, cfg, build / "robust", smoke=smoke),
        "mirror_grid": lambda: mirror_grid.run(smoke=smoke),
        "limit": lambda: limit.run(smoke=smoke),
    }
    t0 = time.monotonic()
    for k, (key, stage) in enumerate(stages.items(), 1):
        res[key] = stage()
        # A line a stage: a log or a pipe shows how far a several-minute run is.
        log(f"{100 * k // len(stages)} % ({k} of {len(stages)} benchmarks, {key} done, {time.monotonic() - t0:.0f} s)")
    res["targets"] = targets(res) + fit.targets(res) + mirror_grid.targets(res) + limit.targets(res)
    return jsonable(res)
