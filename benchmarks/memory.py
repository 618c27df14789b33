"""``python -m benchmarks.memory``: peak memory of ``lqrdob simulate`` at and beyond the run-length budget.

Issue 9, defect 4: a run of 10^8 samples must be refused before it starts or complete under 2 GB.
Each case runs the installed ``lqrdob`` in its own process; its peak resident set size comes from
``os.wait4`` (the kernel's ``ru_maxrss`` of that child alone).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from lqrdob_casadi.analysis.simulate import MEMORY_BUDGET, run_bytes
from lqrdob_casadi.model.config import load_preset, preset_text

LIMIT = 2e9  # bytes: the bound


def _run(lqrdob, path, env) -> dict:
    # A tiny parent that waits for lqrdob with wait4, so ru_maxrss is that child's alone.
    code = (
        "import os,subprocess,sys,json;"
        "p=subprocess.Popen(sys.argv[1:],stdout=subprocess.DEVNULL,stderr=subprocess.PIPE);"
        "e=p.stderr.read();_,s,u=os.wait4(p.pid,0);"
        "print(json.dumps({'exit':os.waitstatus_to_exitcode(s),'maxrss_kB':u.ru_maxrss,'stderr':e.decode()[-300:]}))"
    )
    t0 = time.perf_counter()
    res = subprocess.run(
        [sys.executable, "-c", code, lqrdob, "simulate", str(path), "--no-compare"],
        capture_output=True,
        text=True,
        env=env,
        check=True,
    )
    out = json.loads(res.stdout)
    out["wall_s"] = round(time.perf_counter() - t0, 2)
    out["peak_rss_GB"] = round(out.pop("maxrss_kB") * 1024 / 1e9, 3)
    return out


def main() -> int:
    lqrdob = shutil.which("lqrdob", path=str(Path(sys.executable).parent)) or shutil.which("lqrdob")
    if lqrdob is None:
        print("the lqrdob script is not installed", file=sys.stderr)
        return 2
    cfg = load_preset("paper")
    Ts = cfg.loop.Ts
    per_sample = run_bytes(cfg.axis, ns=cfg.axis.nx + 2, substeps=2, noise=False)
    fits = 0.95 * MEMORY_BUDGET / per_sample  # samples: the longest run the budget admits, less 5 %
    cases = {"1e8 samples (refused up front)": 1e8 * Ts, f"{fits:.3g} samples (at the budget)": fits * Ts}
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, LQRDOB_CACHE_DIR=str(Path(tmp) / "cache"))
        for name, duration in cases.items():
            path = Path(tmp) / "run.toml"
            path.write_text(preset_text("paper").replace("duration = 40.0", f"duration = {duration!r}"))
            r = _run(lqrdob, path, env)
            r["duration_s"], r["samples"] = duration, round(duration / Ts) + 1
            r["under_2GB"] = r["peak_rss_GB"] * 1e9 < LIMIT
            results[name] = r
    print(
        json.dumps(
            {"budget_GB": MEMORY_BUDGET / 1e9, "bytes_per_sample_estimate": per_sample, "cases": results}, indent=2
        )
    )
    return 0 if all(r["under_2GB"] for r in results.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
