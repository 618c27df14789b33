"""Recovery of the shipped C step from sensor faults, in closed loop on the paper's axis (host tool).

    python codegen/faults.py [CONFIG]        # default: the paper preset (no actuator limit)

Runs the generated ``lqrdob_step`` (through ``ccode.sil.CController``, its state kept across calls)
on the nominal plant sampled exactly (ZOH), ``r = 1``, ``d = sin t``, and strikes at t = 10 s, when
the reference model has settled: a NaN burst shorter than the fault counter, one sample of
``r = 1e30``, and a 1 s outage that latches FAULT (the firmware then calls ``lqrdob_init``, or
``lqrdob_rearm`` with the measured state and the output it applies). Prints
how long after each fault the position stays within 1e-6 rad of the undisturbed run.
codegen/README.md quotes its output.
"""

from __future__ import annotations

import math
import sys

import numpy as np

from lqrdob_casadi.ccode import CodegenOptions, sil
from lqrdob_casadi.model import config
from lqrdob_casadi.model.sampling import zoh
from lqrdob_casadi.synthesis.pipeline import design

TOL = 1e-6  # rad


def run(c, d, n, fault):
    Phi, Gam = zoh(d.axis.A1, d.axis.B1, d.controller.Ts)
    x, z, flags, us = np.zeros(d.axis.nx), np.empty(n), np.zeros(n, dtype=int), np.empty(n)
    u = 0.0
    for k in range(n):
        bad = fault(k)
        if bad == "init":
            c.reset()
            bad = None
        elif bad == "rearm":  # bumpless: from where the mirror is and what the driver applies now
            if c.rearm(x, u) != 0:
                raise RuntimeError(f"lqrdob_rearm refused x = {x}, u = {u}")
            bad = None
        u, flags[k] = c.step(*(bad if bad is not None else (x, 1.0)))
        us[k] = u
        z[k] = x[0]
        x = Phi @ x + Gam[:, 0] * (u + math.sin(k * d.controller.Ts))
    return z, flags, us


def recovered_after(z, z_ref, start, Ts):
    bad = np.flatnonzero(np.abs(z - z_ref) > TOL)
    bad = bad[bad >= start]
    return 0.0 if bad.size == 0 else (bad[-1] + 1 - start) * Ts


def main(argv) -> int:
    cfg = config.load(argv[0]) if argv else config.load_preset("paper")
    d = design(cfg)
    Ts = d.controller.Ts
    opts = CodegenOptions()
    n_fault = opts.fault_samples(Ts)
    build = sil.build(d, options=opts)
    start, n = round(10.0 / Ts), round(25.0 / Ts)
    z_ref, _, _ = run(sil.CController(build), d, n, lambda k: None)
    burst = n_fault - 10
    cases = {
        f"NaN in x for {burst} samples ({burst * Ts * 1e3:g} ms, below the fault counter)": (
            lambda k: ([math.nan, 0.0], 1.0) if start <= k < start + burst else None,
            start + burst,
        ),
        "r = 1e30 for one sample (rejected as implausible)": (
            lambda k: ([z_ref[k], 0.0], 1e30) if k == start else None,
            start + 1,
        ),
        "NaN in x for 1 s (FAULT latched after the counter; lqrdob_init 20 ms after the sensor returns)": (
            lambda k: (
                ([math.nan, 0.0], 1.0)
                if start <= k < start + round(1 / Ts)
                else ("init" if k == start + round(1.02 / Ts) else None)
            ),
            start + round(1.02 / Ts),
        ),
        "NaN in x for 1 s (FAULT latched; lqrdob_rearm 20 ms after the sensor returns)": (
            lambda k: (
                ([math.nan, 0.0], 1.0)
                if start <= k < start + round(1 / Ts)
                else ("rearm" if k == start + round(1.02 / Ts) else None)
            ),
            start + round(1.02 / Ts),
        ),
    }
    print(
        f"{cfg.name}: faults at t = 10 s; fault counter {n_fault} samples ({n_fault * Ts * 1e3:g} ms); "
        f"recovered = |z - z_undisturbed| <= {TOL:g} rad from then to t = {n * Ts:g} s"
    )
    for what, (fault, end) in cases.items():
        z, flags, us = run(sil.CController(build), d, n, fault)
        t_rec = recovered_after(z, z_ref, end, Ts)
        fault_seen = bool((flags & 16).any())
        jump = f"; first |du| {abs(us[end] - us[end - 1]):.3g} V" if fault_seen else ""
        print(
            f"  {what}: recovered {t_rec:.2f} s after it; FAULT {'latched' if fault_seen else 'never set'}; "
            f"max |z - z_undisturbed| {np.max(np.abs(z - z_ref)):.2e} rad{jump}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
