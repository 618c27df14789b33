"""The jitter limit's solve time: :func:`~lqrdob_casadi.limits.convex_limit` on paper-jitter and the gyro config.

The convex program over every stabilising controller (issue 29: at most 30 s on the two cores), as
``lqrdob jitter`` runs it: the bases doubled until the optimum settles, the lower bound's
relaxation, the achieved controller analysed. One run each after a warm-up of the imports (a
solve is long against the machine's noise; the smoke run solves the smallest basis only).

``python -m benchmarks.limit [--smoke]`` runs this part alone.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from .stats import log

LIMIT_S = 30.0  # s, issue 29
CONFIGS = {"paper-jitter": None, "jitter-gyro": "docs/examples/jitter-gyro.toml"}


def _config(path: str | None):
    from lqrdob_casadi.model.config import load, load_preset

    return load_preset("paper-jitter") if path is None else load(Path(__file__).resolve().parents[1] / path)


def run(*, smoke: bool) -> dict:
    """Wall time, bracket and basis of each config's limit."""
    from lqrdob_casadi.limits import convex_limit

    out = {}
    for name, path in CONFIGS.items():
        log(f"limit: {name}")
        cfg = _config(path)
        t0 = time.perf_counter()
        lim = convex_limit(cfg, cfg.scenario, max_level=0 if smoke else 3)
        wall = time.perf_counter() - t0
        s = lim.summary()
        out[name] = {
            "wall_s": wall,
            "achieved": s.achieved,
            "lower_bound": s.lower_bound,
            "basis": s.basis,
            "levels": list(s.levels),
            "converged": s.converged,
            "limit_s": LIMIT_S,
        }
    return out


def targets(res: dict) -> list[dict]:
    """The solve-time target of issue 29, in report.py's format."""
    from .report import _get, _target

    return [
        _target(
            f"limit_{name.replace('-', '_')}_s",
            f"convex jitter limit of {name}, bracket and check",
            _get(res, "limit", name, "wall_s"),
            "<=",
            LIMIT_S,
            "s",
        )
        for name in CONFIGS
    ]


if __name__ == "__main__":
    res = {"limit": run(smoke="--smoke" in sys.argv)}
    res["targets"] = targets(res)
    print(json.dumps(res, indent=1))
