"""Fault paths in closed loop for every family's generated C (issue 32, item 2).

The shipped C step of each family runs against the exactly sampled plant (``tests/c_loop.py``, one
harness for all) under the README's ISR recipe (re-arm when the fault is latched and the sensor is
back), with a constant 0.2 V input disturbance (on each drive) and r = 0, through:

(a) a start at rest away from the reference, up to 0.95 of the position bound (the lockout of issue 32);
    on the two-axis step (`lqrdob codegen --preset tip-tilt`, and docs/examples/tip-tilt-spectrum.toml)
    +p on tip and -p on tilt, up to 0.95 of the nearer axis's bound;
(b) a sensor outage (NaN) of 40 samples (rides through) and of 1 s (latches, then re-arm);
(c) a latch while the mirror moves (a 60-sample outage 0.1 s after a 0.2 rad start), then re-arm;
(d) a burst of 30 implausible readings (1e7 rad) and then 1 s of 5 % random NaN samples.

Each must end with the mirror at rest at the reference, no latch in the last 5 s and every re-arm
accepted; (b)-(d) also end where the same family's fault-free run from the same start ends (within
1e-6 rad: a family's own steady state under the constant disturbance, such as the spectrum step's
1.9e-5 rad, is not the fault path's doing). Expected values are physical: at rest means |x1 - r| <=
1e-4 rad and |x2| <= 1e-3 rad/s over the last 0.5 s, on every axis.
"""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest
from c_loop import Run, isr_loop, nan_between, positions, settled
from codegen_support import fresh_sil_cache  # noqa: F401  (an autouse fixture, by import)

from lqrdob_casadi.ccode import CodegenOptions, sil
from lqrdob_casadi.ccode.plausible import x_bounds
from lqrdob_casadi.ccode.target import as_target

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is needed to build the generated C")

TS = 2e-4
DIST = 0.2  # V, constant input disturbance
SETTLE = round(2.0 / TS)  # faults strike 2 s in, when the loop has settled
LENGTH = round(14.0 / TS)
KNOBS = {"pid": 300.0, "pid-resonant": 300.0, "adrc": 300.0, "lqg": 1e-6}  # as test_codegen_competitors
FAMILIES = ["dob-lqr", "spectrum", "pid", "pid-resonant", "adrc", "lqg", "tip-tilt", "tip-tilt-spectrum"]
TWO_AXIS = {"tip-tilt": None, "tip-tilt-spectrum": "docs/examples/tip-tilt-spectrum.toml"}  # preset, or a config
PATHS = ["start-0.02", "start-2", "start-bound", "outage-40", "outage-1s", "rearm-moving", "burst"]


@pytest.fixture(scope="module")
def families():
    """Each family's target: the paper-jitter preset (5 V) for all but the spectrum DOB-LQR, which is
    what `lqrdob codegen docs/examples/jitter-spectrum.toml` writes (the same axis and 5 V)."""
    from lqrdob_casadi.model.config import load, load_preset
    from lqrdob_casadi.synthesis.pipeline import design
    from lqrdob_casadi.tuning.select import choose

    cfg = load_preset("paper-jitter")
    d = design(cfg)
    out = {"dob-lqr": as_target(choose(cfg, "dob-lqr", design=d))}
    for name, knob in KNOBS.items():
        out[name] = as_target(choose(cfg, name, knob=knob, design=d))
    spec = load("docs/examples/jitter-spectrum.toml")
    out["spectrum"] = as_target(choose(spec, "dob-lqr", design=design(spec)))
    for name, path in TWO_AXIS.items():
        out[name] = two_axis_target(path)
    return out


def two_axis_target(path: str | None):
    """What `lqrdob codegen --preset tip-tilt` (or `lqrdob codegen PATH`) generates: both axes in one step."""
    from lqrdob_casadi.ccode.target import target_of_tip_tilt
    from lqrdob_casadi.model.tiptilt_config import load_any, load_preset_any
    from lqrdob_casadi.tuning.runs import designed

    cfg = load_preset_any("tip-tilt") if path is None else load_any(path)
    return target_of_tip_tilt(cfg, designed(cfg, paper=False).controller)


DROPPED = np.random.default_rng(3).random(LENGTH) < 0.05  # the random 5 % of (d), seeded


def _burst(k, x):
    if SETTLE <= k < SETTLE + 30:
        return np.r_[1e7, np.zeros(x.size - 1)], False
    if SETTLE + 30 <= k < SETTLE + 5030 and DROPPED[k]:
        return np.full(x.size, math.nan), False
    return None


def _start(target, p: float) -> np.ndarray:
    """At rest, ``p`` rad from the reference: on one axis; on a mirror's two, ``+p`` on tip and ``-p`` on tilt."""
    x0 = np.zeros(target.axis.nx)
    x0[positions(target.axis)] = [p, -p][: target.nu]
    return x0


def _case(target, path):
    """``(x0, sensor)`` of a fault path."""
    if path.startswith("start-"):
        if path == "start-bound":  # the nearer of the axes' position bounds
            p = 0.95 * min(float(x_bounds(target, CodegenOptions())[i]) for i in positions(target.axis))
        else:
            p = float(path[6:])
        return _start(target, p), None
    return {
        "outage-40": (_start(target, 0.0), nan_between(SETTLE, SETTLE + 40)),
        "outage-1s": (_start(target, 0.0), nan_between(SETTLE, SETTLE + 5000)),
        "rearm-moving": (_start(target, 0.2), nan_between(500, 560)),
        "burst": (_start(target, 0.0), _burst),
    }[path]


def _run(target, x0, sensor) -> tuple[Run, dict]:
    c = sil.CController(sil.build(target))
    return isr_loop(c, target.axis, TS, x0, LENGTH, sensor=sensor, dist=DIST), c.state()


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("family", FAMILIES)
def test_the_c_loop_ends_at_rest_at_the_reference_without_a_lasting_latch(families, family, path):
    target = families[family]
    x0, sensor = _case(target, path)
    run, state = _run(target, x0, sensor)
    pos, speed = settled(run, TS, axis=target.axis)
    tail = run.latched()[-round(5.0 / TS) :]
    print(f"{family} {path}: |x1| {pos:.3g} rad, |x2| {speed:.3g} rad/s, rearms {run.rearms}")
    assert not state["faulted"] and not tail.any()
    assert all(code == 0 for _, code in run.rearms), run.rearms
    assert pos <= 1e-4 and speed <= 1e-3, (pos, speed)
    if sensor is None:  # (a): the start is controlled, never rejected (issue 32's lockout)
        assert state["n_rejected"] == 0 and not run.latched().any()
    else:  # (b)-(d): where the fault-free run from the same start ends
        ref, _ = _run(target, x0, None)
        assert np.max(np.abs(run.x[-1] - ref.x[-1])) <= 1e-6, (run.x[-1], ref.x[-1])
        if path in ("outage-40", "burst"):  # shorter than the latch: ridden through
            assert not run.latched().any()
        else:
            assert run.latched().any() and len(run.rearms) == 1
