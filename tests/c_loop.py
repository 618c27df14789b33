"""One closed-loop harness for the generated C of every family: the C step (``ccode.sil.CController``,
compiled from exactly the shipped sources, its state kept across calls) against the nominal plant
sampled exactly (ZOH, numpy), under the ISR recipe of codegen/README.md:

    if faulted and sensor_ok: rearm(x, u_applied)
    flags = step(x, r, &u); pwm_set(u); u_applied = u

One axis or both axes of a tip-tilt mirror (a two-axis build: ``r`` and ``u`` of ``nu`` entries, the
plant's coupled ``B1``), and with ``delay = 1`` the output applied one sample late, as a
``[loop] delay = 1`` design expects (``u_applied`` is then also what the plant gets in the sample).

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
    u: np.ndarray  # (n,) the output the step returned, or (n, nu) for a two-axis build
    flags: np.ndarray  # (n,) what the step returned
    rearms: list  # (sample, return code) of each rearm the recipe made
    s: np.ndarray | None = None  # (n, ns) the step's state s after each sample, where asked for

    def latched(self) -> np.ndarray:
        return (self.flags & FAULT) != 0


def isr_loop(
    c, axis, Ts: float, x0, n: int, *, sensor: Sensor | None = None, dist=0.0, r=0.0, delay: int = 0, states=False
) -> Run:
    """``n`` samples of the README's ISR: the C step on the ZOH plant ``x+ = Phi x + Gamma (u + dist)``.

    ``dist`` and ``r``: numbers, or ``nu`` entries each for a two-axis build (a number: on every axis);
    ``dist`` also a function of the sample ``k`` returning either, held over the sample (a disturbance
    with lines in it). With ``delay = 1`` the plant gets the previous sample's output (0 before the first).
    With ``states``, the run also records the step's state ``s`` after each sample (``Run.s``)."""
    Phi, Gam = zoh(axis.A1, axis.B1, Ts)
    nu = Gam.shape[1]

    const = None if callable(dist) else np.broadcast_to(np.asarray(dist, float), (nu,))

    def dist_at(k: int) -> np.ndarray:
        return const if const is not None else np.broadcast_to(np.asarray(dist(k), float), (nu,))

    r_in = float(r) if nu == 1 else np.broadcast_to(np.asarray(r, float), (nu,)).copy()
    x = np.array(x0, float)
    xs, us, fl, rearms = np.empty((n, x.size)), np.empty((n, nu)), np.zeros(n, dtype=np.int64), []
    u_applied, faulted = np.zeros(nu), False  # what the driver outputs now
    ss = np.empty((n, c.ns)) if states else None
    for k in range(n):
        got = sensor(k, x) if sensor is not None else None
        read, ok = (x, True) if got is None else got
        if faulted and ok:  # the sensor is back: restart bumplessly from the mirror and the driver
            rearms.append((k, c.rearm(read, u_applied[0] if nu == 1 else u_applied)))
        u, flags = c.step(read, r_in)
        u = np.atleast_1d(np.asarray(u, float))
        faulted = bool(flags & FAULT)
        xs[k], us[k], fl[k] = x, u, flags
        if ss is not None:
            ss[k] = c.state()["s"]
        x = Phi @ x + Gam @ ((u_applied if delay else u) + dist_at(k))
        u_applied = u
    return Run(xs, us[:, 0] if nu == 1 else us, fl, rearms, ss)


def nan_between(a: int, b: int) -> Sensor:
    """A sensor outage: NaN readings (sensor not ok) on samples a <= k < b."""

    def sensor(k, x):
        return (np.full(x.size, math.nan), False) if a <= k < b else None

    return sensor


def positions(axis) -> list[int]:
    """Where each axis's position sits in ``x`` (its speed follows it): ``[0]``, or both axes' of a mirror."""
    return [sl.start for sl in getattr(axis, "slices", (slice(0, axis.nx),))]


def settled(run: Run, Ts: float, *, axis=None, r=0.0, tail_s: float = 0.5):
    """``(pos, speed)``: the largest ``|x_pos - r|`` and ``|x_speed|`` over the run's last ``tail_s``,
    over every axis (``axis``: the plant, for a two-axis run; default one axis, x = (position, speed))."""
    tail = run.x[-round(tail_s / Ts) :]
    at = positions(axis) if axis is not None else [0]
    r_v = np.broadcast_to(np.asarray(r, float), (len(at),))
    pos = max(float(np.max(np.abs(tail[:, i] - ri))) for i, ri in zip(at, r_v))
    return pos, max(float(np.max(np.abs(tail[:, i + 1]))) for i in at)
