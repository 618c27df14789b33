"""Tests of lqrdob_casadi.analysis.metrics, each against a source that does not use it.

Sources: the step-response reference cases (MATLAB's documentation and python-control's
test suite, copied into tests/data/stepinfo_reference_cases.json), closed-form responses of
first- and second-order systems, and integrals computed by hand.
"""

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy import optimize, signal

from lqrdob_casadi.analysis.metrics import control_effort, rms, step_info, step_info_rows, tracking_error
from lqrdob_casadi.errors import SignalError

CASES_FILE = Path("data") / "stepinfo_reference_cases.json"
FIELDS = {  # reference file key -> StepInfo field
    "RiseTime": "rise_time",
    "SettlingTime": "settling_time",
    "SettlingMin": "settling_min",
    "SettlingMax": "settling_max",
    "Overshoot": "overshoot",
    "Undershoot": "undershoot",
    "Peak": "peak",
    "PeakTime": "peak_time",
    "SteadyStateValue": "steady_state_value",
}
TIME_KEYS = ("RiseTime", "SettlingTime", "PeakTime", "TransientTime")
AMPLITUDE_KEYS = ("Overshoot", "Undershoot", "Peak", "SteadyStateValue")


# A copy of the step-response reference cases (MATLAB's stepinfo documentation and python-control's
# test suite), kept in the repository so the tests run, and never skip, in a bare clone.
CASES_PATH = Path(__file__).resolve().parent / CASES_FILE
REFERENCE = json.loads(CASES_PATH.read_text())


def _reference_params():
    """One parameter per case and output/input channel, with the case id (and channel) as test id."""
    params = []
    for case in REFERENCE["cases"]:
        if isinstance(case["expected"], dict):
            params.append(pytest.param(case, 0, 0, id=case["id"]))
        else:
            for i, row in enumerate(case["expected"]):
                params += [pytest.param(case, i, j, id=f"{case['id']}[{i},{j}]") for j in range(len(row))]
    return params


def _reference_case(case_id):
    return next(c for c in REFERENCE["cases"] if c["id"] == case_id)


def _value(v):
    return float(v)  # float() reads the file's 'NaN' and 'Inf' strings as the IEEE values


def _python_control_dt(den):
    # The source's tolerance for continuous systems is one step of python-control's automatic
    # grid (timeresp._ideal_tfinal_and_dt): 25 points per period of each mode, 50 per decay
    # time ln(1000)/|Re p|. For the systems here every nonzero pole counts.
    poles = np.roots(den)
    poles = poles[np.abs(poles) > 0]
    return float(min(min(math.log(1000) / (50 * abs(p.real)), 2 * math.pi / (25 * abs(p))) for p in poles))


# Data signals of the 'nonstep' cases, spelled as in the file (MATLAB-like expressions).
DATA_SIGNALS = {
    "ones(50)": lambda T: np.ones(50),
    "-ones(50)": lambda T: -np.ones(50),
    "-1 + 2*T/10": lambda T: -1 + 2 * T / 10,
}


def _response(case, i, j):
    """(t, y, y_final, time tolerance, discrete) for channel (i, j) of a case, simulated with scipy."""
    system, options = case["system"], case["options"]
    if system["type"] == "data":
        start, stop, num = system["T"]["linspace"]
        t = np.linspace(start, stop, num, endpoint=system["T"]["endpoint"])
        y = DATA_SIGNALS[system["y"]](t)
        return t, y, None, t[1] - t[0], False  # y_final: the last sample, as for data in the source
    if system["type"] == "ss":
        A, B, C, D = (np.array(system[k], dtype=float) for k in "ABCD")
        dt = system["dt"]
        t = np.arange(0.0, options["T"] + dt / 2, dt)
        _, y, _ = signal.dlsim((A, B[:, [j]], C[[i], :], D[[i], [j]], dt), np.ones(t.size), t=t)
        dc_gain = (C @ np.linalg.solve(np.eye(len(A)) - A, B) + D)[i, j]
        return t, y[:, 0], dc_gain, dt, True
    num, den = system["num"], system["den"]
    if isinstance(options.get("T"), dict):
        grid = options["T"]
        t = np.arange(grid["start"], grid["stop"], grid["step"])
        atol = grid["step"]  # the expected values are the closed form, rounded to 1e-3
    else:
        # 10 time constants of the slowest nonzero pole, on a 1 ms grid
        slowest = min(abs(p.real) for p in np.roots(den) if abs(p) > 0)
        t = np.arange(0.0, 10 / slowest, 1e-3)
        atol = _python_control_dt(den)
    _, y = signal.step((num, den), T=t)
    den0, num0 = np.polyval(den, 0.0), np.polyval(num, 0.0)
    dc_gain = num0 / den0 if den0 != 0 else math.copysign(math.inf, num0)
    return t, y, dc_gain, atol, False


# MATLAB's documentation values for this discrete system predate R2021b, when SettlingTime was
# measured against 2 % of the peak error; the file's verification note shows they are
# reproduced exactly by that rule and not by the |y_final| band, so compare them with band="peak".
PEAK_BAND_CASES = {"mimo_ss_step_matlab", "siso_ss_step_matlab"}


@pytest.mark.parametrize("case, i, j", _reference_params())
def test_step_info_reproduces_reference_case(case, i, j):
    t, y, y_final, atol, discrete = _response(case, i, j)
    expected = case["expected"] if isinstance(case["expected"], dict) else case["expected"][i][j]
    options = dict(
        y_final=y_final,
        settling_threshold=case["options"]["SettlingTimeThreshold"],
        rise_limits=tuple(case["options"]["RiseTimeLimits"]),
        interpolate=not discrete,  # the source measures discrete responses at the samples
    )
    info = step_info(t, y, band="peak" if case["id"] in PEAK_BAND_CASES else "final", **options)
    for key, ref in expected.items():
        ref = _value(ref)
        if key == "TransientTime":
            # MATLAB >= R2021b: the time |y - y_final| stays below 2 % of its peak, which is
            # our band="peak" settling time; python-control has no such field.
            got = step_info(t, y, band="peak", **options).settling_time
        else:
            got = getattr(info, FIELDS[key])
        if key in TIME_KEYS:
            np.testing.assert_allclose(got, ref, rtol=0, atol=atol, err_msg=key)
        elif key in AMPLITUDE_KEYS:
            np.testing.assert_allclose(got, ref, rtol=5e-3, err_msg=key)
        else:  # SettlingMin / SettlingMax
            # The source checks these only when they lie well above 90 % of |y_final|: near the
            # 90 % crossing they depend on where the grid puts the first sample. Data cases
            # have no grid to choose, so they are always checked.
            y_inf = abs(_value(expected["SteadyStateValue"]))
            rise = _value(expected["RiseTime"])
            margin = 0.8 * y_inf / rise * atol if rise > 0 else 0.0
            if case["system"]["type"] == "data" or abs(ref) - 0.9 * y_inf > margin:
                np.testing.assert_allclose(got, ref, rtol=1e-3, err_msg=key)


def test_final_band_reproduces_python_control_settling_times_of_the_matlab_mimo_example():
    # python-control 0.10.2 output quoted in the reference file's verification note; it uses
    # the |y_final| band, which differs from MATLAB's by one sample on channels [0,1] and [1,0].
    case = _reference_case("mimo_ss_step_matlab")
    python_control = [[3.0, 3.8], [3.0, 3.4]]
    for i in range(2):
        for j in range(2):
            t, y, y_final, _dt, _ = _response(case, i, j)
            info = step_info(t, y, y_final=y_final, interpolate=False)
            assert info.settling_time == pytest.approx(python_control[i][j], abs=1e-9)


def test_step_from_feedthrough_value_gives_matlab_rise_time_of_channel_1_1():
    # Channel [1,1] starts at D = -0.37, not 0; python-control measures its rise from 0 (0.0 s)
    # and MATLAB from the initial value (0.4 s, in the file's deviations_from_matlab).
    case = _reference_case("mimo_ss_step_matlab")
    matlab = next(d for d in case["deviations_from_matlab"] if d["field"] == "RiseTime")
    t, y, y_final, _dt, _ = _response(case, *matlab["channel"])
    info = step_info(t, y, y_final=y_final, y_initial=y[0], interpolate=False)
    assert info.rise_time == pytest.approx(matlab["matlab"], abs=1e-9)


def test_sample_picking_gives_python_control_times_and_interpolation_the_exact_ramp_crossings():
    t = np.linspace(0, 10, 50, endpoint=False)  # the source's 'nonstep_ramp' case
    y = -1 + 2 * t / 10  # y_final = 0.96, the last sample
    picked = step_info(t, y, interpolate=False)
    assert (picked.rise_time, picked.settling_time) == pytest.approx((3.8, 9.8), abs=1e-12)
    # The ramp reaches 0.096 at t = 5.48, 0.864 at 9.32 and the band edge 0.96 - 0.0192 at 9.704.
    exact = step_info(t, y)
    assert (exact.rise_time, exact.settling_time) == pytest.approx((9.32 - 5.48, 9.704), abs=1e-12)


# ----- closed-form responses -------------------------------------------------------------


def _second_order(zeta, wn, t):
    """Unit-step response of wn^2 / (s^2 + 2 zeta wn s + wn^2), 0 < zeta < 1."""
    root = math.sqrt(1 - zeta**2)
    return 1 - np.exp(-zeta * wn * t) / root * np.sin(wn * root * t + math.acos(zeta))


def _second_order_exact(zeta, wn, threshold=0.02):
    """Exact rise (10-90 %) and settling times, by root finding on the closed form.

    The error y - 1 has its extrema at t_k = k pi / wd with |e(t_k)| = exp(-k pi zeta / root)
    and is monotonic between them, so the response leaves the band for the last time between
    the last extremum outside it, t_K, and t_(K+1).
    """
    root = math.sqrt(1 - zeta**2)
    half_period = math.pi / (wn * root)
    y = lambda s: float(_second_order(zeta, wn, np.array(s)))  # noqa: E731
    rise = optimize.brentq(lambda s: y(s) - 0.9, 0, half_period, xtol=1e-14) - optimize.brentq(
        lambda s: y(s) - 0.1, 0, half_period, xtol=1e-14
    )
    k = math.floor(math.log(1 / threshold) * root / (math.pi * zeta))
    edge = threshold if k % 2 else -threshold  # e(t_k) > 0 at the peaks (odd k)
    settle = optimize.brentq(lambda s: y(s) - 1 - edge, k * half_period, (k + 1) * half_period, xtol=1e-14)
    last_extremum = math.exp(-k * math.pi * zeta / root)
    return rise, settle, last_extremum


def _second_order_grid(zeta, wn, n=20001):
    root = math.sqrt(1 - zeta**2)
    t_end = 1.2 * (math.log(50) / (zeta * wn) + math.pi / (wn * root))  # past the settling time
    return np.linspace(0, t_end, n)


def test_first_order_rise_and_settling_times_are_tau_ln9_and_tau_ln50():
    tau = 0.25
    t = np.linspace(0, 8 * tau, 8001)
    dt = t[1]
    info = step_info(t, -np.expm1(-t / tau), y_final=1.0)
    # A chord misses a crossing by at most dt^2 max|y''| / (8 y') = dt^2 / (8 tau) (times e^(dt/tau)).
    assert info.rise_time == pytest.approx(tau * math.log(9), abs=dt**2 / tau)
    assert info.settling_time == pytest.approx(tau * math.log(50), abs=dt**2 / tau)
    assert info.overshoot == 0.0 and info.undershoot == 0.0
    assert info.settling_max == 1.0  # never reached by the samples: clipped by y_final, as the source


def test_underdamped_second_order_overshoot_and_peak_time_match_closed_form():
    zeta, wn = 0.4, 3.0
    t = _second_order_grid(zeta, wn)
    info = step_info(t, _second_order(zeta, wn, t), y_final=1.0)
    root = math.sqrt(1 - zeta**2)
    assert info.overshoot == pytest.approx(100 * math.exp(-math.pi * zeta / root), rel=1e-4)
    assert info.peak_time == pytest.approx(math.pi / (wn * root), abs=t[1])
    assert info.peak == pytest.approx(1 + math.exp(-math.pi * zeta / root), rel=1e-6)


def test_paper_reference_model_settles_in_2_98_s():
    # Reference model of the paper, eq. (40): wn^2 = 4, 2 zeta wn = 2.828. Table 1 quotes 2.97 s.
    zeta, wn = 0.707, 2.0
    _, exact, _ = _second_order_exact(zeta, wn)
    assert round(exact, 2) == 2.98
    t = np.linspace(0, 10, 100001)
    info = step_info(t, _second_order(zeta, wn, t), y_final=1.0)
    assert info.settling_time == pytest.approx(exact, abs=t[1])


def test_step_from_y_initial_to_negative_y_final_has_the_unit_step_characteristics():
    zeta, wn, y0, y1 = 0.3, 5.0, 2.0, -1.0
    t = _second_order_grid(zeta, wn)
    s = _second_order(zeta, wn, t)
    unit = step_info(t, s, y_final=1.0)
    shifted = step_info(t, y0 + (y1 - y0) * s, y_final=y1, y_initial=y0)
    for field in ("rise_time", "settling_time", "overshoot", "undershoot", "peak_time"):
        assert getattr(shifted, field) == pytest.approx(getattr(unit, field), rel=1e-9, abs=1e-12), field
    # the step is downwards, so the response's maximum after rising is its shallowest overshoot
    assert shifted.settling_min == pytest.approx(y0 + (y1 - y0) * unit.settling_max)


def test_peak_band_is_relative_to_the_largest_error():
    # y = 1 - 2 exp(-t) starts with error 2 = 2 |y_final|: the final band (0.02) is left at
    # ln(100), the peak band (0.02 * 2) at ln(50).
    t = np.linspace(0, 8, 80001)
    y = 1 - 2 * np.exp(-t)
    assert step_info(t, y, y_final=1.0).settling_time == pytest.approx(math.log(100), abs=1e-7)
    assert step_info(t, y, y_final=1.0, band="peak").settling_time == pytest.approx(math.log(50), abs=1e-7)


def test_undefined_characteristics_are_nan():
    t = np.linspace(0, 1, 1001)  # 1 - exp(-t) reaches 90 % only at t = 2.3
    info = step_info(t, -np.expm1(-t), y_final=1.0)
    assert math.isnan(info.rise_time) and math.isnan(info.settling_time)
    assert math.isnan(info.settling_min) and math.isnan(info.settling_max)
    assert info.overshoot == 0.0 and info.peak_time == 1.0


@settings(max_examples=60, deadline=None)
@given(tau=st.floats(1e-3, 1e3))
def test_first_order_metrics_match_closed_form_within_one_sample(tau):
    t = np.linspace(0, 8 * tau, 20001)
    info = step_info(t, -np.expm1(-t / tau), y_final=1.0)
    assert info.rise_time == pytest.approx(tau * math.log(9), abs=t[1])
    assert info.settling_time == pytest.approx(tau * math.log(50), abs=t[1])
    assert info.overshoot == 0.0


@settings(max_examples=100, deadline=None)
@given(zeta=st.floats(0.1, 0.9), wn=st.floats(0.5, 50))
def test_second_order_metrics_match_closed_form_within_one_sample(zeta, wn):
    t = _second_order_grid(zeta, wn)
    dt = t[1]
    rise, settle, last_extremum = _second_order_exact(zeta, wn)
    # |y''| <= wn^2 / sqrt(1 - zeta^2), and the sample nearest an extremum is within dt/2 of it,
    # so sampled extrema are low by at most that bound times dt^2 / 8.
    sampled_low = wn**2 / math.sqrt(1 - zeta**2) * dt**2 / 8
    # An extremum this close to the band edge may be sampled inside it: the settling time then
    # jumps by half a period, correctly for the samples but not for the closed form.
    assume(last_extremum - 0.02 > sampled_low)
    info = step_info(t, _second_order(zeta, wn, t), y_final=1.0)
    overshoot = 100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    assert info.rise_time == pytest.approx(rise, abs=dt)
    assert info.settling_time == pytest.approx(settle, abs=dt)
    assert info.peak_time == pytest.approx(math.pi / (wn * math.sqrt(1 - zeta**2)), abs=dt)
    # Overshoot: the bound above in percent; on this grid it is below 1e-3 of the overshoot
    # even at zeta = 0.9 (0.15 %), which the first assertion checks.
    assert 100 * sampled_low < 1e-3 * overshoot
    assert info.overshoot == pytest.approx(overshoot, abs=100 * sampled_low + 1e-9)


# ----- bad input ---------------------------------------------------------------------------

T3, Y3 = [0.0, 1.0, 2.0], [0.0, 0.5, 1.0]


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(t=[0.0, 1.0, 1.0], y=Y3), "t must be strictly increasing"),
        (dict(t=[0.0, 2.0, 1.0], y=Y3), "t must be strictly increasing"),
        (dict(t=T3, y=[0.0, 1.0]), "y must have the same length as t"),
        (dict(t=[0.0], y=[1.0]), "t must have at least 2 samples"),
        (dict(t=[0.0, math.nan, 2.0], y=Y3), "t must be finite"),
        (dict(t=T3, y=[0.0, math.inf, 1.0]), "y must be finite"),
        (dict(t=T3, y=[[0.0, 0.5, 1.0]]), "y must be a 1-D array"),
        (dict(t=T3, y=[1.0, 0.5, 0.0]), "y_final .* must differ from y_initial"),
        (dict(t=T3, y=Y3, y_final=2.0, y_initial=2.0), "y_final .* must differ from y_initial"),
        (dict(t=T3, y=Y3, y_final=math.nan), "y_final must be a number"),
        (dict(t=T3, y=Y3, rise_limits=(0.9, 0.1)), "rise_limits must satisfy 0 <= lo < hi <= 1"),
        (dict(t=T3, y=Y3, rise_limits=(-0.1, 0.9)), "rise_limits must satisfy"),
        (dict(t=T3, y=Y3, rise_limits=(0.1, 1.5)), "rise_limits must satisfy"),
        (dict(t=T3, y=Y3, rise_limits=(0.1,)), "rise_limits must be a pair"),
        (dict(t=T3, y=Y3, settling_threshold=0.0), re.escape("settling_threshold must be in (0, 1)")),
        (dict(t=T3, y=Y3, settling_threshold=1.0), "settling_threshold"),
        (dict(t=T3, y=Y3, band="middle"), "band must be 'final' or 'peak'"),
    ],
    ids=[
        "t-repeated",
        "t-decreasing",
        "y-short",
        "one-sample",
        "t-nan",
        "y-inf",
        "y-2d",
        "zero-step-from-last-sample",
        "zero-step-given",
        "y_final-nan",
        "rise_limits-reversed",
        "rise_limits-negative",
        "rise_limits-above-1",
        "rise_limits-one-value",
        "settling_threshold-0",
        "settling_threshold-1",
        "band-unknown",
    ],
)
def test_step_info_rejects_bad_input_naming_the_parameter(kwargs, message):
    # A malformed array is the caller's, not the config's: the CLI must not blame the config for it.
    from lqrdob_casadi.errors import ConfigError

    with pytest.raises(SignalError, match=message) as info:
        step_info(**kwargs)
    assert not isinstance(info.value, ConfigError) and info.value.exit_code != ConfigError.exit_code


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: rms([]), "x must have at least 1 sample"),
        (lambda: rms([1.0, math.nan]), "x must be finite"),
        (lambda: tracking_error(T3, Y3, [1.0, 1.0]), "y_ref must have the same length as t"),
        (lambda: tracking_error(T3, Y3, 1.0, t_start=3.0), "t_start must not be after the last sample"),
        (lambda: control_effort(T3, [1.0]), "u must have the same length as t"),
        (lambda: control_effort([1.0, 0.0], [1.0, 1.0]), "t must be strictly increasing"),
    ],
    ids=["rms-empty", "rms-nan", "y_ref-short", "t_start-late", "u-short", "t-decreasing"],
)
def test_error_measures_reject_bad_input_naming_the_parameter(call, message):
    with pytest.raises(SignalError, match=message):
        call()


def test_step_info_rows_is_step_info_of_each_row_to_the_last_bit():
    # Rows that settle, overshoot, never reach the upper rise level, end outside the band, sit inside
    # it from the start, step down, and start from y_initial: each must be step_info of that row alone.
    t = np.arange(5001) * 1e-3
    rng = np.random.default_rng(11)
    Y, y_final, y_initial = [], [], []
    for k in range(24):
        zeta, wn = rng.uniform(0.1, 0.95), rng.uniform(1.0, 20.0)  # some settle within the 5 s, some not
        wd = wn * math.sqrt(1 - zeta**2)
        y = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
        y = y + (1e-3 * rng.normal(size=t.size) if k % 3 == 0 else 0.0)
        if k % 8 == 5:
            y = 0.5 * t / t[-1]  # never reaches 90 %, last sample outside the band
        if k % 8 == 6:
            y = np.ones(t.size)  # inside the band from the first sample
        yf, yi = (-1.0, 0.0) if k % 4 == 1 else (1.0, 0.25 if k % 5 == 0 else 0.0)
        Y.append(yi + (yf - yi) * y)
        y_final.append(yf)
        y_initial.append(yi)
    got = step_info_rows(t, np.array(Y), y_final=y_final, y_initial=y_initial)
    for i in range(len(Y)):
        want = step_info(t, Y[i], y_final=y_final[i], y_initial=y_initial[i])
        for key in ("rise_time", "settling_time", "overshoot"):
            assert repr(float(got[key][i])) == repr(float(getattr(want, key))), (i, key)
    assert np.isnan(got["rise_time"]).any() and (got["settling_time"] == 0.0).any()
    # Each measure asked alone is the same bits, and only it is computed.
    for key in ("rise_time", "settling_time", "overshoot"):
        alone = step_info_rows(t, np.array(Y), y_final=y_final, y_initial=y_initial, measures=(key,))
        assert list(alone) == [key] and np.array_equal(alone[key], got[key], equal_nan=True)


@pytest.mark.parametrize(
    "Y, y_final, message",
    [
        (np.ones((2, 3)), 0.0, "y_final and y_initial must be finite and differ"),
        (np.ones((2, 4)), 2.0, r"Y must have shape \(N, 3\)"),
        (np.array([[0.0, 1.0, np.inf]]), 2.0, "Y must be finite"),
    ],
    ids=["zero-step", "wrong-length", "inf"],
)
def test_step_info_rows_rejects_bad_input_naming_the_parameter(Y, y_final, message):
    with pytest.raises(SignalError, match=message):
        step_info_rows([0.0, 1.0, 2.0], Y, y_final=y_final)


def test_step_info_rows_names_an_unknown_measure():
    with pytest.raises(SignalError, match=r"measures must be among .*got \['peak_time'\]"):
        step_info_rows([0.0, 1.0, 2.0], np.ones((1, 3)), y_final=2.0, measures=("overshoot", "peak_time"))


# ----- error measures ----------------------------------------------------------------------


def test_rms_of_sine_over_whole_periods_is_amplitude_over_sqrt2():
    t = np.arange(300) / 100  # three periods of 1 s, end point left out
    assert rms(2.5 * np.sin(2 * np.pi * t)) == pytest.approx(2.5 / math.sqrt(2), rel=1e-12)


def test_tracking_error_ignores_samples_before_t_start():
    t = np.arange(400) / 100
    error = np.where(t < 1.0, 7.0, 0.3 * np.sin(2 * np.pi * t))  # a transient, then a 0.3 ripple
    result = tracking_error(t, 1.0 + error, 1.0, t_start=1.0)
    assert result.rms == pytest.approx(0.3 / math.sqrt(2), rel=1e-12)
    assert result.max_abs == pytest.approx(0.3, rel=1e-12)
    assert tracking_error(t, 1.0 + error, np.ones_like(t)).max_abs == pytest.approx(7.0)


def test_control_effort_of_a_ramp_is_the_trapezoidal_integral():
    h = 0.1
    t = np.arange(11) * h  # u = t on [0, 1]: trapezoid gives 1/3 + h^2/6 for the integral of t^2
    effort = control_effort(t, -t)
    assert effort.energy == pytest.approx(1 / 3 + h**2 / 6, rel=1e-12)
    assert effort.peak == 1.0
    assert effort.rms == pytest.approx(math.sqrt(np.mean(t**2)), rel=1e-12)


def test_control_effort_of_a_sine_has_energy_amplitude_squared_times_duration_over_2():
    t = np.linspace(0, 2, 201)  # two periods of 1 s, both ends included
    effort = control_effort(t, 4.0 * np.sin(2 * np.pi * t))
    assert effort.energy == pytest.approx(16.0 * 2 / 2, rel=1e-12)
    assert effort.peak == pytest.approx(4.0, rel=1e-12)
