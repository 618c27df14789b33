"""The frequency analysis of one design (1,000 frequencies, every margin, the poles) against
python-control doing the same on the same loop: its frequency response on the same grid,
``stability_margins``, ``disk_margins`` and the closed-loop poles."""

from __future__ import annotations

import time

import numpy as np

from .stats import log, median


def _time(fn, repeats: int) -> list[float]:
    fn()  # warm up
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def run(d, *, smoke: bool) -> dict:
    import control

    from lqrdob_casadi.loop.frequency import default_frequencies, sampled_loop
    from lqrdob_casadi.loop.margins import loop_margins

    repeats = 3 if smoke else 30
    f = default_frequencies(d.controller.Ts, 1000)
    log(f"frequency analysis: ours and python-control, {repeats} repetitions each")

    def ours():
        return loop_margins(d.axis, d.controller, frequencies=f)

    loop = sampled_loop(d.axis, d.controller)
    w = 2 * np.pi * f

    def theirs():
        L = control.ss(loop.A_ol, loop.B_ol, -loop.C_ol, 0, dt=loop.Ts)
        control.frequency_response(L, w)
        control.stability_margins(L)
        control.disk_margins(L, w, skew=0.0)
        control.feedback(L, 1).poles()

    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # python-control warns about evaluating at the Nyquist frequency
        t_ours, t_theirs = _time(ours, repeats), _time(theirs, repeats)
    a = ours()
    return {
        "frequencies": int(f.size),
        "repeats": repeats,
        "ours_ms": 1e3 * median(t_ours),
        "ours_min_ms": 1e3 * min(t_ours),
        "python_control_ms": 1e3 * median(t_theirs),
        "python_control_min_ms": 1e3 * min(t_theirs),
        "ratio": median(t_theirs) / median(t_ours),
        "what_ours_computes": "L, S, T, d/w -> error, noise -> u on the grid; GM, PM, delay (phase and whole samples), "
        "disk margin, peaks, bandwidth, poles",
        "what_python_control_computes": "frequency_response of L, stability_margins, disk_margins, closed-loop poles",
        "phase_margin_deg": a.phase_margin_deg,
    }
