"""What the generated step does with bad samples, bad parameters and long outages (issue 8, defects 2, 3, 7).

Expected values come from the CasADi step (``symbolic.controller_step``) evaluated from the same
state, from the exact ZOH of the plant (``model.sampling.zoh``, a second loop written here in numpy),
and from the header's documented constants.
"""

from __future__ import annotations

import math
import re
import shutil

import numpy as np
import pytest
from codegen_support import (  # noqa: F401  (fresh_sil_cache: an autouse fixture, by import)
    FAULT,
    REJECTED_INPUT,
    REJECTED_PARAMS,
    REJECTED_RESULT,
    U_MAX,
    design_of,
    fresh_sil_cache,
)

from lqrdob_casadi.ccode import CodegenOptions, render, sil
from lqrdob_casadi.model.sampling import zoh
from lqrdob_casadi.symbolic import controller_parameters, controller_step

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is needed to build the SIL library")
TS = 2e-4  # s, the paper's 5 kHz loop


def controller(design, **options):
    return sil.CController(sil.build(design, options=CodegenOptions(**options)))


def from_rest(design, x, r):
    """u of the CasADi step from rest: what the C step must give on an accepted sample from rest."""
    return float(controller_step(design.controller)(x, r, np.zeros(design.controller.ns))[0])


# ---- defect 2: no lock-up ---------------------------------------------------------------------------------


@pytest.mark.parametrize("real, r_huge", [("float", 1e36), ("double", 1e306)])
def test_float_lockup_reproducer_recovers_on_the_first_plausible_sample(real, r_huge):
    # Issue 8's reproducer: the paper design (no limit), no plausibility bound on the inputs, so
    # r = 1e36 (1e306 in double) is accepted until the step overflows; then a plausible sample must be
    # accepted at once (it was rejected for good: the held state overflowed the tested sum again).
    d = design_of(None, 0)
    c = controller(d, real=real, input_max=math.inf)
    for k in range(20_000):  # noqa: B007  (k is read after the loop: how long it ran)
        u, flags = c.step([0.0, 0.0], r_huge)
        if flags & REJECTED_RESULT:
            break
    assert flags & REJECTED_RESULT, "r = 1e36 never overflowed the float step"
    assert k > 10  # it ran a while on huge but finite numbers first
    u, flags = c.step([0.1, 0.1], 1.0)
    assert flags == 0 and math.isfinite(u)
    np.testing.assert_allclose(u, from_rest(d, [0.1, 0.1], 1.0), rtol=1e-5)  # restarted at rest
    for _ in range(1000):  # and it stays accepted
        assert c.step([0.1, 0.1], 1.0)[1] == 0


@pytest.mark.parametrize("real", ["double", "float"])
def test_an_input_beyond_the_plausibility_bound_is_rejected_and_the_next_one_accepted(real):
    d = design_of(None, 0)
    c = controller(d, real=real)
    assert CodegenOptions().input_max == 1e6  # the documented default bound, units of x and r
    for bad in ([0.0, 0.0], 1e36), ([2e6, 0.0], 1.0), ([0.0, -2e6], 1.0), ([0.0, 0.0], -1e30):
        u, flags = c.step(*bad)
        assert (u, flags) == (0.0, REJECTED_INPUT)
    u, flags = c.step([0.1, 0.1], 1.0)
    assert flags == 0
    np.testing.assert_allclose(u, from_rest(d, [0.1, 0.1], 1.0), rtol=1e-6 if real == "float" else 1e-15)


@pytest.mark.parametrize("real", ["double", "float"])
def test_a_result_that_overflows_restarts_the_controller_at_rest(real):
    d = design_of(None, 0)
    c = controller(d, real=real)
    huge = float(np.finfo(np.float32 if real == "float" else np.float64).max) / 2
    c.set_s([huge, huge, 0.0, 0.0])  # a state no plausible run reaches: K1 xr overflows
    u, flags = c.step([0.1, 0.1], 1.0)
    assert (u, flags) == (0.0, REJECTED_RESULT)
    assert np.all(c.state()["s"] == 0)
    u, flags = c.step([0.1, 0.1], 1.0)
    assert flags == 0
    np.testing.assert_allclose(u, from_rest(d, [0.1, 0.1], 1.0), rtol=1e-6 if real == "float" else 1e-15)


# ---- defect 3: parameters are validated ----------------------------------------------------------------------


@pytest.mark.parametrize("bad", [math.nan, -U_MAX, 0.0])
def test_params_with_a_bad_u_max_are_refused_by_the_setter_and_the_step(bad):
    d = design_of(U_MAX, 0)
    c = controller(d, params=True)
    p = controller_parameters(d.controller).copy()
    assert c.set_params(p) == 0
    p[-1] = bad  # u_max, the last entry of parameter_layout
    assert c.set_params(p) == -2  # <PREFIX>_PARAMS_BAD_U_MAX
    x, r = np.array([0.3, 0.0]), 1.0  # unlimited u would be 4.8 V here
    assert abs(float(controller_step(d.controller)(x, r, np.zeros(4))[3])) > U_MAX
    u, flags = c.step(x, r, p=p)
    assert (u, flags) == (0.0, REJECTED_PARAMS)


def test_without_a_design_limit_the_hard_limit_is_real_max_and_inf_is_still_refused():
    # Issue 32: params_set accepted u_max = +Inf. Without [loop] u_max the hard limit is DBL_MAX: the
    # default set (u_max = DBL_MAX) passes and runs unlimited (the CasADi step's u from rest), any
    # finite limit up to it is accepted, +Inf is refused by the setter and by the step.
    d = design_of(None, 0)
    h = render(d, CodegenOptions(params=True)).files["lqrdob.h"]
    assert "#define LQRDOB_U_MAX_HARD LQRDOB_REAL_MAX " in h
    c = controller(d, params=True)
    p = controller_parameters(d.controller).copy()
    dbl_max = float(np.finfo(float).max)
    x, r = np.array([0.3, 0.0]), 1.0
    for u_max in (dbl_max, 1e300, 0.5):
        p[-1] = u_max
        assert c.set_params(p) == 0, u_max
    p[-1] = dbl_max
    u, flags = c.step(x, r, p=p)
    assert flags == 0 and u == pytest.approx(from_rest(d, x, r), rel=1e-15)
    p[-1] = math.inf
    assert c.set_params(p) == -3  # LQRDOB_PARAMS_U_MAX_ABOVE_HARD
    c.reset()
    assert c.step(x, r, p=p) == (0.0, REJECTED_PARAMS)


def test_params_with_a_nonfinite_gain_are_refused_by_the_setter():
    d = design_of(U_MAX, 0)
    c = controller(d, params=True)
    p = controller_parameters(d.controller).copy()
    p[0] = math.inf
    assert c.set_params(p) == -1  # <PREFIX>_PARAMS_NOT_FINITE


# ---- defect 7: fail-safe -----------------------------------------------------------------------------------


def test_fault_after_defaults_to_10_ms_of_samples():
    h = render(design_of(U_MAX, 0)).files["lqrdob.h"]
    assert f"#define LQRDOB_FAULT_AFTER {round(0.010 / TS)}u" in h


@pytest.mark.parametrize("real", ["double", "float"])
def test_n_consecutive_rejections_latch_a_fault_with_zero_output_until_init(real):
    d = design_of(U_MAX, 0)
    n = 7
    c = controller(d, real=real, fault_after=n)
    x, r = [0.01, 0.0], 1.0
    u_ok, flags = c.step(x, r)
    assert flags == 0 and u_ok != 0
    for k in range(1, n):
        assert c.step([math.nan, 0.0], r) == (u_ok, REJECTED_INPUT), k
    assert c.step([math.nan, 0.0], r) == (0.0, REJECTED_INPUT | FAULT)
    for _ in range(3):  # plausible samples do not clear it
        assert c.step(x, r) == (0.0, FAULT)
    assert c.state()["flags"] == FAULT
    c.reset()
    u, flags = c.step(x, r)
    assert flags == 0
    np.testing.assert_allclose(u, from_rest(d, x, r), rtol=1e-6 if real == "float" else 1e-15)


def _bucket_latches_at(pattern, n, fault_after, up=8, down=1):
    """The documented leaky bucket (codegen/README.md), written out: the sample index that latches, or None."""
    level = 0
    for k in range(n):
        if pattern(k):
            level = min(level + up, up * fault_after)
            if level >= up * fault_after:
                return k
        else:
            level = max(level - down, 0)
    return None


def test_intermittent_faults_latch_49_bad_then_1_good_repeated():
    # Issue 21: 49 bad samples, 1 good, repeated, was 98 % rejected and never latched.
    d = design_of(U_MAX, 0)
    c = controller(d)
    h = render(d).files["lqrdob.h"]
    assert "#define LQRDOB_FAULT_UP 8u" in h and "#define LQRDOB_FAULT_DOWN 1u" in h and "LQRDOB_FAULT_LIMIT 400u" in h

    def bad(k):
        return k % 50 != 49

    want = _bucket_latches_at(bad, 10_000, 50)
    assert want == 51  # 49 x 8 - 1 = 391 after the first cycle; 399, then 407 >= 400 at its 2nd rejection
    for k in range(10_000):
        u, flags = c.step([math.nan, 0.0] if bad(k) else [0.01, 0.0], 1.0)
        if flags & FAULT:
            break
    assert k == want and (u, flags) == (0.0, REJECTED_INPUT | FAULT)
    assert c.state()["faulted"]
    assert c.step([0.01, 0.0], 1.0) == (0.0, FAULT)  # a good sample does not clear the latch


@pytest.mark.parametrize("every, latches", [(10, False), (8, True)])
def test_the_bucket_latches_when_more_than_1_in_9_samples_is_rejected(every, latches):
    # 1 in 10 rejected drains faster than it fills (8 up, 9 down per period); 1 in 8 fills (8 up, 7 down).
    c = controller(design_of(U_MAX, 0), fault_after=5)

    def bad(k):
        return k % every == 0

    want = _bucket_latches_at(bad, 5000, 5)
    assert (want is not None) == latches
    seen = None
    for k in range(5000):
        if c.step([math.nan, 0.0] if bad(k) else [0.01, 0.0], 1.0)[1] & FAULT:
            seen = k
            break
    assert seen == want


def test_the_latch_is_a_check_word_a_zeroed_or_overwritten_state_outputs_the_safe_value():
    import ctypes

    c = controller(design_of(U_MAX, 0), safe_output=0.25)
    x, r = [0.01, 0.0], 1.0
    assert c.step(x, r)[1] == 0
    # The flags word is informational: a latched fault is not cleared by writing 0 to it.
    for _ in range(50):
        c.step([math.nan, 0.0], r)
    assert c.state()["faulted"] and c.step(x, r) == (0.25, FAULT)
    real = 8  # double
    flags_at = real * (c.ns + 3) + 2 * 4  # s[NS], u, d_hat, u_raw, n_rejected, fault_level, then flags
    ctypes.memset(ctypes.addressof(c._state) + flags_at, 0, 4)
    assert c.state()["flags"] == 0 and c.step(x, r) == (0.25, FAULT)
    # A state that was zeroed (never initialised) is not armed: the safe output, not a step from garbage.
    ctypes.memset(ctypes.addressof(c._state), 0, ctypes.sizeof(c._state))
    assert c.step(x, r) == (0.25, FAULT)
    c.reset()
    assert c.step(x, r)[1] == 0


def test_the_safe_output_is_what_a_latched_fault_and_an_overflow_output():
    from lqrdob_casadi.errors import ConfigError

    c = controller(design_of(U_MAX, 0), safe_output=-0.5, fault_after=3)
    huge = float(np.finfo(np.float64).max) / 2
    c.set_s([huge, huge, 0.0, 0.0])
    assert c.step([0.1, 0.1], 1.0) == (-0.5, REJECTED_RESULT)
    for _ in range(2):
        u, flags = c.step([math.nan, 0.0], 1.0)
    assert (u, flags) == (-0.5, REJECTED_INPUT | FAULT)
    h = render(design_of(U_MAX, 0), CodegenOptions(safe_output=-0.5)).files["lqrdob.h"]
    assert "#define LQRDOB_SAFE_OUTPUT (-0.5)" in h
    with pytest.raises(
        ConfigError, match=r"safe_output \(--safe-output\) must lie within \[-u_max, u_max\] = \[-2, 2\]; got 3"
    ):
        render(design_of(U_MAX, 0), CodegenOptions(safe_output=3.0))


def test_codegen_safe_output_option_reaches_the_header_and_bad_values_exit_2(tmp_path, capsys):
    from codegen_support import CODEGEN

    from lqrdob_casadi.cli import main

    cfg = str(CODEGEN / "paper-2V.toml")
    assert main(["codegen", cfg, "-o", str(tmp_path), "--no-vectors", "--safe-output", "0.1"]) == 0
    assert "#define LQRDOB_SAFE_OUTPUT (0.1)" in (tmp_path / "lqrdob.h").read_text()
    capsys.readouterr()
    assert main(["codegen", cfg, "-o", str(tmp_path / "b"), "--no-vectors", "--safe-output", "5"]) == 2
    err = capsys.readouterr().err
    assert "safe_output" in err and "got 5" in err


@pytest.mark.parametrize("real", ["double", "float"])
def test_a_lowered_u_max_limits_the_held_output_at_once(real):
    d = design_of(U_MAX, 0)
    c = controller(d, real=real, params=True)
    p = controller_parameters(d.controller).copy()
    u, flags = c.step([0.3, 0.0], 1.0, p=p)
    assert (u, flags) == (-U_MAX, 1)  # saturated
    p[-1] = 0.5
    assert c.step([math.nan, 0.0], 1.0, p=p) == (-0.5, REJECTED_INPUT)  # held, within the new limit


def closed_loop(c, d, n, fault=lambda k: None):
    """The C step on the nominal ZOH plant with d = sin t, r = 1, from rest: position per sample.

    ``fault(k)`` may return ``(x_read, r_read)`` to feed instead of the true sample, or ``"init"``.
    """
    axis = d.axis
    Phi, Gam = zoh(axis.A1, axis.B1, TS)
    x = np.zeros(axis.nx)
    z = np.empty(n)
    for k in range(n):
        bad = fault(k)
        if bad == "init":
            c.reset()
            bad = None
        xs, rs = bad if bad is not None else (x, 1.0)
        u, _ = c.step(xs, rs)
        z[k] = x[0]
        x = Phi @ x + Gam[:, 0] * (u + math.sin(k * TS))  # d held over the sample, as vectors.py did
    return z


# The faults strike at t = 10 s, when the reference model has settled (its slowest mode exp(-1.41 t) is
# below 1e-6): a held reference model then costs nothing, and what is measured is the loop's recovery.
# The design is the paper preset (no limit), as in the audit of issue 8.
START, N_RUN = 50_000, 70_000


@pytest.fixture(scope="module")
def undisturbed():
    d = design_of(None, 0)
    return d, closed_loop(controller(d), d, N_RUN)


def _recovered_after(z, z_ref, start, tol=1e-6):
    """Seconds from ``start`` to the last sample at which |z - z_ref| exceeds tol."""
    bad = np.flatnonzero(np.abs(z - z_ref) > tol)
    bad = bad[bad >= start]
    return 0.0 if bad.size == 0 else (bad[-1] + 1 - start) * TS


def test_a_short_nan_burst_rides_through_and_recovers_within_2_s(undisturbed):
    d, z_ref = undisturbed
    start, burst = START, 40  # 8 ms of NaN, below the 10 ms of the fault counter
    z = closed_loop(controller(d), d, N_RUN, lambda k: ([math.nan, 0.0], 1.0) if start <= k < start + burst else None)
    assert np.max(np.abs(z - z_ref)) > 1e-6  # the burst did disturb the loop
    assert _recovered_after(z, z_ref, start + burst) < 2.0


def test_one_sample_of_r_1e30_is_rejected_as_implausible_and_barely_disturbs_the_loop(undisturbed):
    d, z_ref = undisturbed
    z = closed_loop(controller(d), d, N_RUN, lambda k: None if k != START else ([z_ref[k], 0.0], 1e30))
    assert _recovered_after(z, z_ref, START + 1) < 0.1


def test_a_1_s_outage_latches_the_fault_and_init_restarts_tracking(undisturbed):
    d, _z_ref = undisturbed
    start, end = START, START + 5000
    c = controller(d)

    def fault(k):
        if start <= k < end:
            return ([math.nan, math.nan], 1.0)
        return "init" if k == end + 100 else None  # the firmware sees FAULT and restarts the controller

    z = closed_loop(c, d, end + 100 + 50_000, fault)
    assert c.state()["flags"] == 0
    assert np.all(z[start + 60 : end + 100] != 0)  # the mirror drifted with u = 0 (d = sin t acts on it)
    # After init the loop is a fresh start from wherever the mirror was: it tracks again within 1e-4 rad
    # of the undisturbed run once the reference model's transient (exp(-1.41 t), 2.98 s settling) is over.
    z_long = closed_loop(controller(d), d, z.size)
    after = end + 100 + 8 * 5000
    assert np.max(np.abs(z[after:] - z_long[after:])) < 1e-4


def test_from_rest_every_sample_within_an_accepted_input_bound_is_computed_without_overflow():
    # The generator accepts input_max = 1e30 for float (its bound on every number the step computes
    # from rest is below FLT_MAX / 1e3): the C float step, from rest, must accept the box's corners
    # and agree with the CasADi step there.
    d = design_of(U_MAX, 0)
    c = controller(d, real="float", input_max=1e30, x_max=(1e30, 1e30))
    for x0 in (-1e30, 1e30):
        for x1 in (-1e30, 1e30):
            for r in (-1e30, 1e30):
                c.reset()
                _, flags = c.step([x0, x1], r)
                assert not flags & REJECTED_RESULT
                raw = float(controller_step(d.controller)([x0, x1], r, np.zeros(d.controller.ns))[3])
                assert c.state()["u_raw"] == pytest.approx(raw, rel=1e-5)


# ---- issue 21: re-arm after a latched fault, bumpless ------------------------------------------------------


def _run(c, d, xs0, n, *, r, dist, delay, feed=None, u_applied=0.0):
    """``n`` samples of the C step on the nominal ZOH plant from plant state ``xs0`` (constant d, r).

    ``feed(k, x)`` may return what the step reads instead of ``x``. With ``delay = 1`` the plant applies
    the previous sample's output. Returns the plant state, the output applied last, and every u.
    """
    axis = d.axis
    Phi, Gam = zoh(axis.A1, axis.B1, TS)
    x, applied, us = np.array(xs0, float), u_applied, []
    for k in range(n):
        read = feed(k, x) if feed is not None else x
        u, _ = c.step(read, r)
        us.append(u)
        now = applied if delay else u
        x = Phi @ x + Gam[:, 0] * (now + dist)
        applied = u
    return x, applied, np.array(us)


@pytest.mark.parametrize("delay, params", [(0, False), (1, False), (0, True), (1, True)])
def test_rearm_is_bumpless_its_first_sample_is_a_fault_free_controllers_at_the_same_point(delay, params):
    # params: lqrdob_rearm_params forms Gamma'(Phi - I) / Gamma'Gamma in C from the struct; baked: literals.
    d = design_of(U_MAX, delay)
    dist, r = 0.5, 0.1  # V of input disturbance, rad of reference: within the 2 V limit throughout
    Phi, Gam = zoh(d.axis.A1, d.axis.B1, TS)
    # Where the mirror comes to rest under the disturbance alone (u = 0, the safe output): numpy, exact ZOH.
    x_eq = -np.linalg.solve(Phi - np.eye(2), Gam[:, 0] * dist)
    # A fault-free controller that has held that position under d for 15 s (its reference model and
    # observer settled there), then r steps to 0.1: the first u it gives is the bumpless answer.
    ref = controller(d, params=params)
    ref_model = d.config.ref
    m_r = -np.linalg.solve(ref_model.Ar, np.asarray(ref_model.Br, float).reshape(-1))  # xr at rest per unit r
    x_a, applied_a, _ = _run(ref, d, x_eq, 75_000, r=float(x_eq[0] / m_r[0]), dist=dist, delay=delay)
    assert abs(applied_a) < 1e-6 and np.allclose(x_a, x_eq, rtol=0, atol=1e-9)  # holding it takes u = 0
    u_fault_free = ref.step(x_a, r)[0]
    # The same controller tracking r, then a 2 s sensor outage: latched, u = 0, the mirror drifts to x_eq
    # (its slowest mode, exp(-12.9 t), is down to 6e-12 after 2 s).
    c = controller(d, params=params)
    x, applied, _ = _run(c, d, np.zeros(2), 5000, r=r, dist=dist, delay=delay)
    x, applied, us = _run(
        c, d, x, 10_000, r=r, dist=dist, delay=delay, feed=lambda k, x: [math.nan, math.nan], u_applied=applied
    )
    assert c.state()["faulted"] and us[-1] == 0.0
    x, applied, _ = _run(c, d, x, 1, r=r, dist=dist, delay=delay, u_applied=applied)  # still latched: u = 0
    assert applied == 0.0 and np.allclose(x, x_eq, rtol=0, atol=1e-9)
    assert c.rearm(x, applied) == 0 and not c.state()["faulted"]
    assert c.state()["d_hat"] == pytest.approx(dist, rel=1e-6)  # the observer starts at the true d
    u_rearm = c.step(x, r)[0]
    # init instead: the reference model and observer from zero (issue 21: u = -2.79 V, d_hat = 2.13 V).
    c2 = controller(d, params=params)
    u_init = c2.step(x, r)[0]
    print(f"delay {delay}: first u after rearm {u_rearm:.9g} V, fault-free {u_fault_free:.9g} V, init {u_init:.9g} V")
    assert abs(u_rearm - u_fault_free) < 1e-6, (u_rearm, u_fault_free)
    assert abs(u_init - u_fault_free) > 0.1, (u_init, u_fault_free)


def test_rearm_refuses_an_implausible_measurement_and_stays_latched():
    c = controller(design_of(U_MAX, 0), fault_after=2)
    for _ in range(2):
        c.step([math.nan, 0.0], 1.0)
    assert c.state()["faulted"]
    for x, u in (([math.nan, 0.0], 0.0), ([2e6, 0.0], 0.0), ([0.0, 0.0], math.inf)):
        assert c.rearm(x, u) == -1  # LQRDOB_REARM_BAD_INPUT
        assert c.state()["faulted"] and c.step([0.0, 0.0], 1.0) == (0.0, FAULT)
    assert c.rearm([0.0, 0.0], 5.0) == 0  # an applied output beyond the limit is held at the limit
    assert c.state()["u"] == U_MAX


# ---- issue 21: the plausibility bound per state ----------------------------------------------------------


# The default bound itself (what the plant reaches, issue 32): tests/test_codegen_plausible.py.


@pytest.mark.parametrize("real", ["double", "float"])
def test_a_sensor_stuck_at_1e6_is_rejected_and_latches_instead_of_driving_u(real):
    # Issue 21: on an unbounded build a position stuck at 1e6 rad (the old bound) gave u up to 3.2e11 V.
    c = controller(design_of(None, 0), real=real, fault_after=5)
    assert c.step([0.01, 0.0], 1.0)[1] == 0
    for _ in range(5):
        u, flags = c.step([1e6, 0.0], 1.0)
        assert flags & REJECTED_INPUT and abs(u) < 10
    assert flags & FAULT and u == 0.0
    assert c.step([2.7, 0.0], 1.0) == (0.0, FAULT)


def test_config_x_max_sets_the_bounds_and_a_bad_one_is_refused_naming_the_key():
    from codegen_support import config_data

    from lqrdob_casadi.errors import ConfigError
    from lqrdob_casadi.model import config

    data = config_data()
    data["loop"]["x_max"] = [0.5, 100.0]
    d = design_of(U_MAX, 0)
    cfg = config.parse(data)
    import dataclasses

    d2 = dataclasses.replace(d, config=cfg)
    h = render(d2).files["lqrdob.h"]
    assert "#define LQRDOB_X_MAX_POSITION 0.5 " in h and "#define LQRDOB_X_MAX_SPEED 100.0 " in h
    c = controller(d2)
    assert c.step([0.6, 0.0], 1.0)[1] == REJECTED_INPUT and c.step([0.4, 50.0], 1.0)[1] & REJECTED_INPUT == 0
    for bad, words in (([1.0], "list of 2 positive numbers"), ([1.0, -1.0], "x_max[1] must be a positive number")):
        data["loop"]["x_max"] = bad
        with pytest.raises(ConfigError, match=re.escape(words)):
            config.parse(data)


# ---- issue 21: the limit belongs inside the step ------------------------------------------------------------


def test_a_clamp_outside_the_step_winds_the_observer_up_the_limit_inside_does_not():
    # The README's old recipe for an unbounded build (clamp u after the step) against the right one (the
    # limit in the step, whose observer is fed the applied u). A 2.5 V disturbance for 2 s is beyond the
    # 2 V limit, so the loop saturates; then it drops to 0.5 V.
    # Measured after the drop, where the wound-up d_hat acts: the largest deviation from the set point,
    # and the deviation 1 s later. (Under the old plausibility bound, 4.77 rad/s, the wound-up loop
    # was rejected and latched the fault, which then held it 0.0649 rad off: issue 32.)
    Phi, Gam = zoh(design_of(None, 0).axis.A1, design_of(None, 0).axis.B1, TS)
    results = {}
    for name, d, clamp in (("outside", design_of(None, 0), True), ("inside", design_of(U_MAX, 0), False)):
        c = controller(d)
        x, err = np.zeros(2), np.empty(25_000)
        for k in range(25_000):  # 5 s
            dist = 2.5 if k < 10_000 else 0.5
            u, flags = c.step(x, 0.1)
            assert not flags & (REJECTED_INPUT | FAULT), (name, k, flags)  # every state here is reachable
            if k == 9_999:
                d_hat_saturated = c.state()["d_hat"]
            applied = min(max(u, -U_MAX), U_MAX) if clamp else u
            x = Phi @ x + Gam[:, 0] * (applied + dist)
            err[k] = abs(x[0] - 0.025)  # r = 0.1 holds the mirror at 0.025 rad
        results[name] = (d_hat_saturated, err[10_000:].max(), err[15_000])
    (dh_out, peak_out, err_out), (dh_in, peak_in, err_in) = results["outside"], results["inside"]
    print(f"d_hat at the end of saturation: outside {dh_out:.4g} V, inside {dh_in:.4g} V (true 2.5)")
    print(f"after the drop: largest error outside {peak_out:.3g} rad, inside {peak_in:.3g} rad")
    print(f"position error 1 s after the drop: outside {err_out:.3g} rad, inside {err_in:.3g} rad")
    assert abs(dh_in - 2.5) < 0.05  # fed the applied u, the observer sees the true disturbance
    assert abs(dh_out - 2.5) > 10 * abs(dh_in - 2.5) and abs(dh_out - 2.5) > 0.5
    assert peak_out > 3 * peak_in and err_out > 5 * err_in
