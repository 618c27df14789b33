"""What the generated step does with bad samples, bad parameters and long outages (issue 8, defects 2, 3, 7).

Expected values come from the CasADi step (``symbolic.controller_step``) evaluated from the same
state, from the exact ZOH of the plant (``model.sampling.zoh``, a second loop written here in numpy),
and from the header's documented constants.
"""

from __future__ import annotations

import math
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


def test_rejections_that_are_not_consecutive_do_not_latch_a_fault():
    c = controller(design_of(U_MAX, 0), fault_after=3)
    for _ in range(10):
        assert c.step([math.nan, 0.0], 1.0)[1] == REJECTED_INPUT
        assert c.step([math.nan, 0.0], 1.0)[1] == REJECTED_INPUT
        assert c.step([0.0, 0.0], 1.0)[1] & FAULT == 0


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
    c = controller(d, real="float", input_max=1e30)
    for x0 in (-1e30, 1e30):
        for x1 in (-1e30, 1e30):
            for r in (-1e30, 1e30):
                c.reset()
                _, flags = c.step([x0, x1], r)
                assert not flags & REJECTED_RESULT
                raw = float(controller_step(d.controller)([x0, x1], r, np.zeros(d.controller.ns))[3])
                assert c.state()["u_raw"] == pytest.approx(raw, rel=1e-5)
