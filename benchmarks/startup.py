"""Item 4: the design's cost and the package's start-up, each in fresh interpreters.

* ``design(config)`` (steps 1-4 and the certificates, no cross-check): the first call, which pays
  for the lazy imports (cvxpy) and the solver's first set-up, and the median of the calls after it;
* ``import lqrdob_casadi`` and ``import lqrdob_casadi.synthesis``: wall time of ``python -c "import
  ..."`` minus that of ``python -c pass`` (medians, interleaved);
* ``lqrdob design``: from starting the process to its first byte of output, and to its exit.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

from .stats import log, median

REPO = Path(__file__).resolve().parents[1]

# The design imports cvxpy lazily; it is imported here first, so "first" is the first design after
# every import (it includes compiling the LMIs once per shape), and each later run clears the cache of
# the targets' R search, so every run searches R as a new config would.
_DESIGN_SCRIPT = """
import json, time
t0 = time.perf_counter()
import cvxpy
from lqrdob_casadi.model.config import load_preset
from lqrdob_casadi.synthesis import targets
from lqrdob_casadi.synthesis.pipeline import design
t1 = time.perf_counter()
cfg = load_preset({preset!r})
t2 = time.perf_counter()
design(cfg)
t3 = time.perf_counter()
runs = []
for _ in range({n}):
    targets.CHOSEN.clear()
    a = time.perf_counter()
    design(cfg)
    runs.append(time.perf_counter() - a)
print(json.dumps({{"import_s": t1 - t0, "first_s": t3 - t2, "runs": runs}}))
"""


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), *filter(None, [env.get("PYTHONPATH")])])
    env.pop("PYTHONSTARTUP", None)
    return env


def _wall(cmd: list[str], env: dict) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=REPO)
    return time.perf_counter() - t0


def import_times(repeats: int) -> dict:
    env = _env()
    py = sys.executable
    cases = {
        "bare_interpreter": "pass",
        "lqrdob_casadi": "import lqrdob_casadi",
        "lqrdob_casadi.synthesis": "import lqrdob_casadi.synthesis",
        "cvxpy": "import cvxpy",
    }
    walls = {k: [] for k in cases}
    for _ in range(repeats):
        for k, code in cases.items():
            walls[k].append(_wall([py, "-c", code], env))
    bare = median(walls["bare_interpreter"])
    out = {"repeats": repeats, "bare_interpreter_s": bare}
    for k in cases:
        if k != "bare_interpreter":
            # The difference of two noisy medians can come out below 0 for an import this small.
            out[k] = {
                "import_s": max(median(walls[k]) - bare, 0.0),
                "process_s": median(walls[k]),
                "in_process_s": _in_process(cases[k], repeats, env),
            }
    return out


def _in_process(code: str, repeats: int, env: dict) -> float:
    """The import timed by perf_counter inside a fresh interpreter (median): no start-up noise."""
    script = f"import time\nt = time.perf_counter()\n{code}\nprint(time.perf_counter() - t)"
    runs = [
        float(
            subprocess.run(
                [sys.executable, "-c", script], env=env, check=True, capture_output=True, text=True, cwd=REPO
            ).stdout.split()[-1]
        )
        for _ in range(repeats)
    ]
    return median(runs)


def design_times(preset: str, repeats: int, *, processes: int = 1, blas_threads: int | None = None) -> dict:
    """``repeats`` calls after the first in each of ``processes`` fresh interpreters, pooled.

    Several processes, because on this shared 2-core VM one process can run at a third of the speed
    of the next (docs/benchmarks.md).
    """
    script = _DESIGN_SCRIPT.format(preset=preset, n=repeats)
    env = _env()
    if blas_threads is not None:
        env["OPENBLAS_NUM_THREADS"] = str(blas_threads)
    runs, firsts, imports = [], [], []
    for _ in range(processes):
        proc = subprocess.run(
            [sys.executable, "-c", script], env=env, check=True, capture_output=True, text=True, cwd=REPO
        )
        data = json.loads(proc.stdout.strip().splitlines()[-1])
        runs += data["runs"]
        firsts.append(data["first_s"])
        imports.append(data["import_s"])
    return {
        "repeats": repeats,
        "processes": processes,
        "design_s": median(runs),
        "design_s_runs": runs,
        "first_design_s": median(firsts),
        "import_s_in_process": median(imports),
        "OPENBLAS_NUM_THREADS": blas_threads,
    }


def first_output(repeats: int) -> dict:
    """``lqrdob design`` (the paper preset) with unbuffered output: time to its first byte and to its end."""
    env = _env()
    env["PYTHONUNBUFFERED"] = "1"
    firsts, totals = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        proc = subprocess.Popen(
            [sys.executable, "-m", "lqrdob_casadi.cli", "design"],
            env=env,
            cwd=REPO,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
        )
        first = proc.stdout.read(1)
        t1 = time.perf_counter()
        proc.stdout.read()
        rc = proc.wait()
        t2 = time.perf_counter()
        if rc != 0 or not first:
            raise RuntimeError(f"lqrdob design exited {rc} with {'no ' if not first else ''}output")
        firsts.append(t1 - t0)
        totals.append(t2 - t0)
    return {"repeats": repeats, "first_output_s": median(firsts), "total_s": median(totals)}


def run(*, smoke: bool, preset: str = "paper") -> dict:
    reps = 1 if smoke else 5
    log("start-up: design() in a fresh interpreter")
    procs = 1 if smoke else 3
    # One BLAS thread: a design is thousands of tiny matrix operations, which OpenBLAS's threads only
    # slow down (on this 2-core VM, under load, a 2 x 2 triangular solve took 29 ms with two threads).
    out = {"design": design_times(preset, 2 if smoke else 5, processes=procs, blas_threads=1)}
    log("start-up: import times")
    out["imports"] = import_times(reps)
    log("start-up: lqrdob design, time to first output")
    out["cli_design"] = first_output(reps)
    return out
