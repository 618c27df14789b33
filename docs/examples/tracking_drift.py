"""The tracking DOB-LQR on paper-jitter with its lines moved.

``python docs/examples/tracking_drift.py [SETTLING_S] [--any-rate]``.

For each offset of every line (-5 .. +5 %, constant through the run), the residual (urad rms, the
protocol's record after 2 s from rest, on the config's realization) simulated and predicted, of

- the tracking DOB-LQR (``[observer] line_tracking``, its line models decaying in SETTLING_S,
  default :data:`~lqrdob_casadi.spectral.tracking.TRACKING_SETTLING`; predicted frozen at the offset),
- the fixed spectrum DOB-LQR it extends (the same co-design at the nominal lines, not scheduled),
- the fixed spectrum DOB-LQR at the default 0.5 s width,
- and the convex limit at that offset (``convex_limit`` on the drifted scenario: the lines known exactly);

then the same three controllers with the lines on a ramp of 1 %/s (from -7 % at rest, so -5 % to
+5 % over the record), against the nominal limit. Prints a markdown table and the certificates; a
few minutes on two cores, most of it the seven limits. ``--any-rate`` lifts the schedule's slew
limit where the certificate holds only for a slow rate (narrow line models): what such a design
would leave, uncertified.
"""

from __future__ import annotations

import dataclasses
import sys
import time

import numpy as np

import lqrdob_casadi as lq
from lqrdob_casadi.analysis.jitter import predict_jitter, shared_input_loop
from lqrdob_casadi.limits.limit import convex_limit
from lqrdob_casadi.model.scenario.motion import LineMotion
from lqrdob_casadi.spectral.drift import drifted
from lqrdob_casadi.spectral.search import design_spectrum_dob
from lqrdob_casadi.spectral.tracking import TRACKING_SETTLING, design_tracking_dob
from lqrdob_casadi.tuning.protocol import jitter_scenario, simulate_record

OFFSETS = (-0.05, -0.03, -0.01, 0.0, 0.01, 0.03, 0.05)
SETTLE = 2.0


def record(cfg, c, sc) -> float:
    _, z, _ = simulate_record(cfg, c, sc, SETTLE)
    return float(np.sqrt(np.mean(z**2))) * 1e6


def predicted(cfg, c, sc) -> float:
    return predict_jitter(shared_input_loop(cfg.axis, c), sc).residual_rms * 1e6


def main(settling: float, any_rate: bool = False) -> None:
    t0 = time.perf_counter()
    cfg = lq.load_preset("paper-jitter")
    sc = jitter_scenario(cfg)
    track = design_tracking_dob(cfg, sc, drift=0.05, settling=settling, settle=SETTLE)
    c, fixed = track.controller, track.nominal.controller
    if any_rate:
        c = dataclasses.replace(c, max_rate=float("inf"))
    default = design_spectrum_dob(cfg, sc).controller
    g = track.summary()
    print(
        f"tracking DOB-LQR, line models {settling:g} s: certificate {'holds' if g.certificate_holds else 'FAILS'} "
        f"(sup ||A(x)||_P <= {g.schedule_bound:.9f}), targets at every grid point "
        f"{'met' if g.meets_targets else 'MISSED'} (worst peak |S| {g.worst_peak_sensitivity_db:.2f} dB, "
        f"worst delay margin {g.worst_delay_margin_samples:.2f} samples); the schedule slews at most "
        f"{g.max_rate_pct_per_s:.3g} %/s" + (" (lifted here: --any-rate, uncertified)" if any_rate else "")
    )
    print()
    print(
        "| lines moved by | limit (achieved / lower bound) | tracking, simulated (predicted) | ratio | "
        f"fixed {settling:g} s, simulated (predicted) | fixed 0.5 s, simulated (predicted) |"
    )
    print("|---|---|---|---|---|---|")
    limits = {}
    for x in OFFSETS:
        moved = drifted(sc, x)
        lim = convex_limit(cfg, moved, settle=SETTLE)
        limits[x] = lim.achieved * 1e6
        tr = record(cfg, c, moved)
        print(
            f"| {100 * x:+.0f} % | {lim.achieved * 1e6:.4f} / {lim.lower_bound * 1e6:.4f} | "
            f"{tr:.4f} ({predicted(cfg, c.frozen(x), moved):.4f}) | {tr / limits[x]:.2f} | "
            f"{record(cfg, fixed, moved):.4f} ({predicted(cfg, fixed, moved):.4f}) | "
            f"{record(cfg, default, moved):.4f} ({predicted(cfg, default, moved):.4f}) |",
            flush=True,
        )
    ramp = dataclasses.replace(sc, d=dataclasses.replace(sc.d, motion=LineMotion("ramp", offset=-0.07, rate=0.01)))
    tr = record(cfg, c, ramp)
    print()
    print(
        f"ramp 1 %/s (-5 % .. +5 % over the record): tracking {tr:.4f} urad ({tr / limits[0.0]:.2f}x the nominal "
        f"limit {limits[0.0]:.4f}), fixed {settling:g} s {record(cfg, fixed, ramp):.4f}, "
        f"fixed 0.5 s {record(cfg, default, ramp):.4f}"
    )
    print(f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if a != "--any-rate"]
    main(float(args[0]) if args else TRACKING_SETTLING, "--any-rate" in sys.argv[1:])
