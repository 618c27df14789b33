"""Small statistics and timing helpers shared by the benchmarks."""

from __future__ import annotations

import math
import sys
import time

import numpy as np


def median(values) -> float:
    return float(np.median(np.asarray(values, dtype=float)))


def percentile(values, q: float) -> float:
    return float(np.percentile(np.asarray(values, dtype=float), q))


def per_call_us(fn, *, repeats: int, number: int) -> list[float]:
    """Microseconds per call of ``fn()``: ``repeats`` timings of ``number`` back-to-back calls each."""
    out = []
    fn()  # warm up (first-call allocations, caches)
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        out.append(1e6 * (time.perf_counter() - t0) / number)
    return out


def finite_positive(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0


def log(msg: str) -> None:
    """Progress goes to stderr, so that ``--json`` keeps stdout for the results."""
    print(f"[bench] {msg}", file=sys.stderr, flush=True)
