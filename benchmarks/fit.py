"""Identification speed: ``fit(data)`` (``model="auto"``: both structures fitted, the better kept, as
``lqrdob fit`` runs it) on a 200-point frequency response and on a 20,000-sample chirp record.

Both data sets are generated here from the paper's axis (eq. 38) with 1 % noise: the response with
multiplicative noise on 0.3-300 Hz, the chirp (0.5-100 Hz, 4 s at the 5 kHz loop's rate) through the
exact ZOH of scipy's ``cont2discrete``. Wall time is the median of several fits in this process after
one warm-up fit; reading the CSV (``read_csv``) is timed apart, on a file written once.

``python -m benchmarks.fit [--smoke]`` runs this part alone.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from .stats import log, median

K, A, B = 207.0, 25.78, 1151.2  # the paper's axis, eq. (38)
TS = 2e-4  # s
N_FREQ, N_TIME = 200, 20_000
LIMITS = {"frequency": 0.5, "time": 2.0}  # s, issue 13


def frequency_data(seed: int = 0):
    from lqrdob_casadi.model.fit.measured import MeasuredResponse

    rng = np.random.default_rng(seed)
    f = np.logspace(np.log10(0.3), np.log10(300.0), N_FREQ)
    s = 2j * np.pi * f
    H = K / (s * s + A * s + B) * np.exp(0.01 * (rng.standard_normal(N_FREQ) + 1j * rng.standard_normal(N_FREQ)))
    return MeasuredResponse(f, H, "bench-frequency")


def chirp_data(seed: int = 0):
    from scipy import signal

    from lqrdob_casadi.model.fit.measured import TimeRecord

    t = np.arange(N_TIME) * TS
    u = signal.chirp(t, 0.5, t[-1], 100.0, method="logarithmic")
    num, den, _ = signal.cont2discrete(([K], [1.0, A, B]), TS, method="zoh")
    y = signal.lfilter(num.ravel(), den, u)
    y = y + 0.01 * np.std(y) * np.random.default_rng(seed).standard_normal(N_TIME)
    return TimeRecord(t, u, y, TS, "bench-chirp")


def _time_fit(data, repeats: int) -> dict:
    from lqrdob_casadi.model.fit.core import fit

    r = fit(data)  # warm-up: first-call imports and allocations
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        r = fit(data)
        walls.append(time.perf_counter() - t0)
    return {
        "n_points": data.n_points,
        "model": r.best.model,
        "params": r.best.params,
        "repeats": repeats,
        "wall_s": median(walls),
        "wall_s_runs": walls,
    }


def _time_read(data, kind: str, repeats: int) -> float:
    from lqrdob_casadi.model.fit.measured import read_csv

    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / f"{kind}.csv"
        if kind == "frequency":
            rows = [f"{x:.9g},{h.real:.9g},{h.imag:.9g}" for x, h in zip(data.frequency_hz, data.H)]
            p.write_text("frequency_hz,real,imag\n" + "\n".join(rows) + "\n")
        else:
            rows = [f"{a:.10g},{b:.10g},{c:.10g}" for a, b, c in zip(data.t, data.u, data.y)]
            p.write_text("t,u,y\n" + "\n".join(rows) + "\n")
        walls = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            read_csv(p)
            walls.append(time.perf_counter() - t0)
    return median(walls)


def run(*, smoke: bool) -> dict:
    """Fit and read times of both data sets."""
    repeats = 1 if smoke else 7
    out = {}
    for kind, make in (("frequency", frequency_data), ("time", chirp_data)):
        log(f"fit: {kind} data")
        data = make()
        out[kind] = _time_fit(data, repeats)
        out[kind]["read_csv_s"] = _time_read(data, kind, repeats)
        out[kind]["limit_s"] = LIMITS[kind]
    return out


def targets(res: dict) -> list[dict]:
    """The two speed targets of issue 13, in report.py's format."""
    from .report import _get, _target

    return [
        _target(
            "fit_frequency_s",
            f"fit(auto) of a {N_FREQ}-point frequency response, median",
            _get(res, "fit", "frequency", "wall_s"),
            "<=",
            LIMITS["frequency"],
            "s",
        ),
        _target(
            "fit_time_s",
            f"fit(auto) of a {N_TIME:,}-sample chirp record, median",
            _get(res, "fit", "time", "wall_s"),
            "<=",
            LIMITS["time"],
            "s",
        ),
    ]


if __name__ == "__main__":
    res = {"fit": run(smoke="--smoke" in sys.argv)}
    res["targets"] = targets(res)
    print(json.dumps(res, indent=1))
