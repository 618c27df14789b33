"""One closed-loop harness for the generated C of every family: the C step (``ccode.sil.CController``,
compiled from exactly the shipped sources, its state kept across calls) against the nominal plant
sampled exactly (ZOH, numpy), under the ISR recipe of codegen/README.md:

    if faulted and sensor_ok: rearm(x, u_applied)
    flags = step(x, r, &u); pwm_set(u); u_applied = u

Not a test module; ``tests/test_c_fault_paths.py`` drives it through the fault paths.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from lqrdob_casadi.model.sampling import zoh

FAULT = 16

# What the sensor reads at sample k of the true state x: (reading, sensor_ok). None: the true state.
Sensor = Callable[[int, np.ndarray], "tuple[np.ndarray, bool] | None"]


@dataclass
class Run:
    x: np.ndarray  # (n, nx) true plant state at each sample
    u: np.ndarray  # (n,) the output applied
    flags: np.ndarray  # (n,) what the step returned
    rearms: list  # (sample, return code) of each rearm the recipe made

    def latched(self) -> np.ndarray:
        return (self.flags & FAULT) != 0


def isr_loop(c, axis, Ts: float, x0, n: int, *, sensor: Sensor | None = None, dist: float = 0.0, r: float = 0.0):
    """``n`` samples of the README's ISR: the C step on the ZOH plant ``x+ = Phi x + Gamma (u + dist)``."""
    Phi, Gam = zoh(axis.A1, axis.B1, Ts)
    gam = Gam[:, 0]
    x = np.array(x0, float)
    xs, us, fl, rearms = np.empty((n, x.size)), np.empty(n), np.zeros(n, dtype=np.int64), []
    u_applied, faulted = 0.0, False
    for k in range(n):
        got = sensor(k, x) if sensor is not None else None
        read, ok = (x, True) if got is None else got
        if faulted and ok:  # the sensor is back: restart bumplessly from the mirror and the driver
            rearms.append((k, c.rearm(read, u_applied)))
        u, flags = c.step(read, r)
        faulted = bool(flags & FAULT)
        xs[k], us[k], fl[k] = x, u, flags
        x = Phi @ x + gam * (u + dist)
        u_applied = u
    return Run(xs, us, fl, rearms)


def nan_between(a: int, b: int) -> Sensor:
    """A sensor outage: NaN readings (sensor not ok) on samples a <= k < b."""

    def sensor(k, x):
        return (np.full(x.size, math.nan), False) if a <= k < b else None

    return sensor


def settled(run: Run, Ts: float, *, r: float = 0.0, tail_s: float = 0.5):
    """``(pos, speed)``: the largest ``|x1 - r|`` and ``|x2|`` over the run's last ``tail_s``."""
    tail = run.x[-round(tail_s / Ts) :]
    return float(np.max(np.abs(tail[:, 0] - r))), float(np.max(np.abs(tail[:, 1])))
