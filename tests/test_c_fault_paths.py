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
1e-4 rad and |x2| <= 1e-3 rad/s over the last 0.5 s, on every axis. The spectrum step runs twice: as
docs/examples/jitter-spectrum.toml writes it and with ``[loop] delay = 1`` (its output applied a sample
late by the harness), and its re-arm, with a safe output that is not 0, is bumpless in both: latched at
rest, its outputs after re-arm stay at the held one (the output that holds the plant there).

The tracking DOB-LQR (paper-jitter with ``line_tracking = true``, ``line_drift = 0.03``; its re-arm a
restart at rest) runs the same paths, and once more through the 1 s outage with the scenario's lines
moved by +2 % on top of DIST: its schedule ``s[LQRDOB_S_X_SCHED]`` stays a number within the range
after the re-arm and the lines' residual returns to the fault-free run's, and the schedule finds the
lines, fault-free and after the re-arm: under the constant drive offset too (its step removes each
line phasor's average, the part of it that does not turn, before the lag-one products).
"""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest
from c_loop import Run, isr_loop, nan_between, positions, settled
from codegen_support import fresh_sil_cache, tracking_config  # noqa: F401  (an autouse fixture, by import)

from lqrdob_casadi.ccode import CodegenOptions, sil
from lqrdob_casadi.ccode.plausible import x_bounds
from lqrdob_casadi.ccode.target import as_target
from lqrdob_casadi.model.sampling import zoh

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is needed to build the generated C")

TS = 2e-4
DIST = 0.2  # V, constant input disturbance
SETTLE = round(2.0 / TS)  # faults strike 2 s in, when the loop has settled
LENGTH = round(14.0 / TS)
KNOBS = {"pid": 300.0, "pid-resonant": 300.0, "adrc": 300.0, "lqg": 1e-6}  # as test_codegen_competitors
FAMILIES = [
    "dob-lqr",
    "spectrum",
    "spectrum-delay1",
    "pid",
    "pid-resonant",
    "adrc",
    "lqg",
    "tip-tilt",
    "tip-tilt-spectrum",
    "tracking",
]
TWO_AXIS = {"tip-tilt": None, "tip-tilt-spectrum": "docs/examples/tip-tilt-spectrum.toml"}  # preset, or a config
PATHS = ["start-0.02", "start-2", "start-bound", "outage-40", "outage-1s", "rearm-moving", "burst"]


class _Targets(dict):
    """Each family's target, designed when a test first asks for it (``-k`` on one family designs that one)."""

    def __init__(self, makers):
        super().__init__()
        self.makers = makers

    def __missing__(self, name):
        self[name] = target = self.makers[name]()
        return target


@pytest.fixture(scope="module")
def families():
    """Each family's target: the paper-jitter preset (5 V) for all but the spectrum DOB-LQR, which is
    what `lqrdob codegen docs/examples/jitter-spectrum.toml` writes (the same axis and 5 V), also with
    ``[loop] delay = 1``, the two-axis steps of the tip-tilt preset and tip-tilt-spectrum.toml, and the
    tracking DOB-LQR (paper-jitter, ``line_tracking = true``, ``line_drift = 0.03``)."""
    import functools

    from lqrdob_casadi.model.config import load, load_preset
    from lqrdob_casadi.selection.select import choose
    from lqrdob_casadi.synthesis.pipeline import design

    cfg = load_preset("paper-jitter")
    paper = functools.cache(lambda: design(cfg))  # one design for the five families of the preset

    def chosen(name, knob=None):
        return lambda: as_target(choose(cfg, name, knob=knob, design=paper()))

    def designed(config):
        def make():
            c = config()
            return as_target(choose(c, "dob-lqr", design=design(c)))

        return make

    makers = {"dob-lqr": chosen("dob-lqr"), **{name: chosen(name, knob) for name, knob in KNOBS.items()}}
    makers["spectrum"] = designed(lambda: load("docs/examples/jitter-spectrum.toml"))
    makers["spectrum-delay1"] = designed(spectrum_delay1)
    makers["tracking"] = designed(tracking_config)
    makers["tracking-delay1"] = designed(tracking_delay1)
    for name, path in TWO_AXIS.items():
        makers[name] = functools.partial(two_axis_target, path)
    return _Targets(makers)


def tracking_delay1():
    """The tracking DOB-LQR's config with ``[loop] delay = 1``, as a user writes it: its re-arm starts
    ``u_prev`` too."""
    import tomllib

    from codegen_support import _BANDWIDTH_OBSERVER

    from lqrdob_casadi.model.config import parse, preset_text

    tracking = 'method = "spectrum"\nline_tracking = true\nline_drift = 0.03'
    text = preset_text("paper-jitter").replace(_BANDWIDTH_OBSERVER, tracking)
    cfg = parse(tomllib.loads(text.replace("u_max = 5.0 ", "u_max = 5.0\ndelay = 1 ", 1)), name="tracking-delay1")
    assert cfg.loop.delay == 1 and cfg.observer.line_tracking
    return cfg


def spectrum_delay1():
    """docs/examples/jitter-spectrum.toml with ``[loop] delay = 1``: its step predicts the state its output meets."""
    import tomllib
    from pathlib import Path

    from lqrdob_casadi.model.config import parse

    text = Path("docs/examples/jitter-spectrum.toml").read_text()
    cfg = parse(tomllib.loads(text.replace("u_max = 5.0 ", "u_max = 5.0\ndelay = 1 ", 1)), name="spectrum-delay1")
    assert cfg.loop.delay == 1
    return cfg


def two_axis_target(path: str | None):
    """What `lqrdob codegen --preset tip-tilt` (or `lqrdob codegen PATH`) generates: both axes in one step."""
    from lqrdob_casadi.ccode.target import target_of_tip_tilt
    from lqrdob_casadi.model.tiptilt_config import load_any, load_preset_any
    from lqrdob_casadi.selection.runs import designed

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


def _run(target, x0, sensor, *, r=0.0, n=LENGTH, options=None) -> tuple[Run, dict]:
    """The harness on the family's C, its output applied a sample late where its design has ``[loop] delay = 1``."""
    c = sil.CController(sil.build(target, options=options))
    run = isr_loop(c, target.axis, TS, x0, n, sensor=sensor, dist=DIST, r=r, delay=int(target.controller.delay))
    return run, c.state()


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


SAFE = -0.1  # V: a safe output that is not 0, so the re-armed delay state must hold what the driver applies


@pytest.mark.parametrize("family", ["spectrum", "spectrum-delay1", "tracking", "tracking-delay1"])
def test_the_spectrum_step_rearms_bumplessly_its_applied_output_does_not_jump(families, family):
    """Latched at rest (1 s outage; u = the safe output, SAFE), with r where the mirror rests: the output
    that holds the plant there is the held SAFE, so a bumpless re-arm's outputs stay at it (with delay = 1
    the driver applies SAFE in the re-arm's sample and the first output in the next: the re-armed step
    must predict with u_prev = SAFE)."""
    target = families[family]
    Phi, Gam = zoh(target.axis.A1, target.axis.B1, TS)
    x_eq = -np.linalg.solve(Phi - np.eye(2), Gam[:, 0] * (DIST + SAFE))  # rest under SAFE: numpy, exact ZOH
    ref = target.config.ref
    r_x = float(x_eq[0] / -np.linalg.solve(ref.Ar, np.asarray(ref.Br, float).reshape(-1))[0])
    options = CodegenOptions(safe_output=SAFE)
    run, state = _run(target, x_eq, nan_between(SETTLE, SETTLE + 5000), r=r_x, n=SETTLE + 7500, options=options)
    assert [code for _, code in run.rearms] == [0] and not state["faulted"]
    k = run.rearms[0][0]
    assert run.u[k - 1] == SAFE and np.max(np.abs(run.x[k] - x_eq)) < 1e-6  # latched at rest, holding SAFE
    first, swing = abs(run.u[k] - SAFE), float(np.max(np.abs(run.u[k : k + 250] - SAFE)))
    # Restarted from rest instead (lqrdob_init), the same sample saturates.
    c0 = sil.CController(sil.build(target, options=options))
    u_init = c0.step(run.x[k], r_x)[0]
    print(f"{family}: first |u - held| {first:.3g} V, 50 ms max {swing:.3g} V; from rest u = {u_init:.3g} V")
    assert first < 1e-6 and swing < 1e-5, (first, swing)
    assert abs(u_init) == 5.0


OFFSET = 0.02  # every line of the scenario moved by +2 %, inside the tracking step's +-3 %


def _sched_index(target) -> int:
    """Where ``s[LQRDOB_S_X_SCHED]`` sits: from the header's state layout, not the controller's indexing."""
    i = 0
    for e in target.state:
        if e.macro == "X_SCHED":
            return i
        i += e.size
    raise AssertionError("no X_SCHED in the tracking step's state")


@pytest.fixture(scope="module")
def tracking_lines(families):
    """The tracking step's C with the scenario's lines moved by OFFSET on top of the constant DIST, fault-free
    and through the 1 s outage and re-arm, 6 s past the re-arm: ``(target, {name: Run})``, states recorded."""
    target = families["tracking"]
    lines = [(f * (1 + OFFSET), math.sqrt(2) * a, 1.0 + k) for k, (f, a) in enumerate(target.config.scenario.d.lines)]

    def dist(k):  # held over the sample, as the drive would see the lines
        return DIST + sum(a * math.sin(2 * math.pi * f * k * TS + ph) for f, a, ph in lines)

    n = SETTLE + 5000 + round(6.0 / TS)
    runs = {}
    for name, sensor in (("fault-free", None), ("outage-1s", nan_between(SETTLE, SETTLE + 5000))):
        c = sil.CController(sil.build(target))
        runs[name] = isr_loop(c, target.axis, TS, np.zeros(2), n, sensor=sensor, dist=dist, states=True)
    return target, runs


LATE = slice(-round(1.0 / TS), None)  # the last second, 5 s after the re-arm


def test_the_tracking_schedule_stays_in_its_range_after_a_1_s_outage_and_rearm_and_the_residual_returns(
    tracking_lines,
):
    """After the re-arm the schedule ``s[LQRDOB_S_X_SCHED]`` is a number within +-line_drift at every
    sample, and the lines' residual returns to the fault-free run's: the same lines, the same loop.

    The re-arm is bumpless (the schedule restarts at the nominal lines): the reference model starts
    where the mirror was left and brings it back to ``r`` at its own pace (about 3 s on paper-jitter),
    so the residual is the position's scatter about a quadratic through the last second (the slow
    return removed, the lines' 3 Hz and up kept), in both runs alike."""
    target, runs = tracking_lines
    run, at = runs["outage-1s"], _sched_index(target)
    assert [code for _, code in run.rearms] == [0] and not run.latched()[-round(2.0 / TS) :].any()
    sched = run.s[run.rearms[0][0] :, at]
    assert np.all(np.abs(sched) <= target.controller.drift), (sched.min(), sched.max())  # never NaN, in range

    def scatter(x):
        t = np.arange(x.size) * TS
        return float(np.std(x - np.polyval(np.polyfit(t, x, 2), t)))

    free, back = (scatter(runs[name].x[LATE, 0]) for name in ("fault-free", "outage-1s"))
    k = run.rearms[0][0]
    u_max = float(np.max(np.abs(run.u[k : k + round(1.0 / TS)])))
    print(f"tracking: residual {back:.3g} rad rms after the re-arm, {free:.3g} fault-free; |u| <= {u_max:.3g} V")
    assert u_max < 0.5 * float(target.controller.u_max)  # bumpless: no slam to the limit (a restart at rest: 5 V)
    assert back <= 1.1 * free, (back, free)


def test_the_tracking_schedule_is_on_the_moved_lines_fault_free_and_after_the_rearm(tracking_lines):
    """Where the lines are: the schedule's mean over the last second within 1e-3 of OFFSET (the estimate's
    own tolerance, tests/test_tracking_dob.py), in the fault-free run and 5 s after the re-arm."""
    target, runs = tracking_lines
    at = _sched_index(target)
    means = {name: float(np.mean(r.s[LATE, at])) for name, r in runs.items()}
    print(f"tracking: schedule {means} (lines at {OFFSET})")
    assert all(abs(m - OFFSET) < 1e-3 for m in means.values()), means
