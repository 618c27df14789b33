"""Step-response characteristics and error measures of sampled signals (numpy only).

`step_info` follows MATLAB's and python-control's ``stepinfo``; where they differ
(the settling band) both definitions are offered.
"""

import math
from dataclasses import dataclass

import numpy as np

from lqrdob_casadi._validate import signal as _signal
from lqrdob_casadi._validate import time_vector as _time
from lqrdob_casadi.errors import SignalError

__all__ = [
    "StepInfo",
    "TrackingError",
    "ControlEffort",
    "step_info",
    "step_info_rows",
    "rms",
    "tracking_error",
    "control_effort",
]


@dataclass(frozen=True)
class StepInfo:
    """Step-response characteristics; see `step_info` for each definition."""

    rise_time: float
    settling_time: float
    settling_min: float
    settling_max: float
    overshoot: float  # percent of |y_final - y_initial|
    undershoot: float  # percent of |y_final - y_initial|
    peak: float
    peak_time: float
    steady_state_value: float


@dataclass(frozen=True)
class TrackingError:
    """RMS and largest absolute value of ``y - y_ref`` over the evaluated samples."""

    rms: float
    max_abs: float


@dataclass(frozen=True)
class ControlEffort:
    """RMS, peak ``max|u|`` and energy ``integral of u^2 dt`` of a control signal."""

    rms: float
    peak: float
    energy: float


def _reach_time(t, y, k, level, interpolate):
    # k is the first sample at or past `level`; y[k-1] lies strictly before it,
    # so the chord between them meets the level exactly once.
    if k == 0 or not interpolate:
        return float(t[k])
    return float(t[k - 1] + (level - y[k - 1]) / (y[k] - y[k - 1]) * (t[k] - t[k - 1]))


def step_info(
    t,
    y,
    *,
    y_final=None,
    settling_threshold=0.02,
    rise_limits=(0.1, 0.9),
    y_initial=0.0,
    band="final",
    interpolate=True,
) -> StepInfo:
    """Step-response characteristics of a sampled response, as MATLAB's ``stepinfo``.

    The step goes from `y_initial` to `y_final`; below, ``A = |y_final - y_initial|``
    and ``d = sign(y_final - y_initial)``, so negative steps are measured alike.

    Parameters
    ----------
    t, y : (n,) array_like
        Strictly increasing sample times (n >= 2) and the response at those times.
    y_final : float, optional
        Steady-state value; the last sample of `y` if not given. ``+-inf`` marks a
        response that grows without bound (infinite DC gain): then every field is
        nan except `peak` and `peak_time`, which are inf (python-control's convention).
    settling_threshold : float, optional
        Relative width of the settling band, in (0, 1).
    rise_limits : (float, float), optional
        Fractions ``(lo, hi)`` of the step for the rise time, ``0 <= lo < hi <= 1``.
    y_initial : float, optional
        Value the step starts from (0 for a classic step response).
    band : {"final", "peak"}, optional
        What the settling band is relative to (see Notes).
    interpolate : bool, optional
        Locate the rise and settling crossings by linear interpolation between the
        two samples around them (error O(dt**2) instead of up to one sample). Set
        False for discrete-time (zero-order-hold) signals, whose characteristics are
        sample times, as in MATLAB and python-control.

    Returns
    -------
    StepInfo
        ``rise_time``: from first reaching ``y_initial + lo*(y_final - y_initial)`` to
        first reaching ``y_initial + hi*(y_final - y_initial)`` (reaching a level
        means ``d*(y - level) >= 0``); nan if the upper level is never reached.
        ``settling_time``: when ``|y - y_final|`` last enters the band; ``t[0]`` if
        always inside, nan if the last sample is still outside.
        ``settling_min``, ``settling_max``: min and max of `y` from the first sample
        at the upper rise level on, each clipped by `y_final`; nan if never reached.
        ``overshoot``: ``100*max(d*(y - y_final))/A`` and ``undershoot``:
        ``100*max(d*(y_initial - y))/A``, in percent, 0 if negative.
        ``peak``: ``max|y|`` (not offset by `y_initial`, as MATLAB) and ``peak_time``
        its first sample time; always sample values. ``steady_state_value``: `y_final`.

    Raises
    ------
    SignalError
        If `t` or `y` is malformed (length, order, non-finite values), if
        ``y_final == y_initial`` or if an option is out of range.

    Notes
    -----
    ``band="final"`` (python-control; MATLAB since R2021b): the band is
    ``settling_threshold * A``, i.e. ``|y/y_final - 1| < settling_threshold`` for
    ``y_initial = 0``. ``band="peak"``: the band is ``settling_threshold *
    max_t |y - y_final|``, relative to the peak error: MATLAB's SettlingTime up to
    R2021a and its TransientTime since. They agree when the peak error is A, e.g.
    a response from `y_initial` without undershoot or 100 % overshoot. A sample is
    outside the band if its error is at least the band width and not zero.
    """
    t = _time(t)
    y = _signal("y", y, t.size)
    y_initial = float(y_initial)
    if not math.isfinite(y_initial):
        raise SignalError(f"y_initial must be finite; got {y_initial}")
    y_final = float(y[-1] if y_final is None else y_final)
    if math.isnan(y_final):
        raise SignalError("y_final must be a number or +-inf; got nan")
    if y_final == y_initial:
        raise SignalError(
            f"y_final (the last sample of y unless given) must differ from y_initial "
            f"(a step of zero size); got y_final = y_initial = {y_final}"
        )
    if not 0.0 < settling_threshold < 1.0:
        raise SignalError(f"settling_threshold must be in (0, 1); got {settling_threshold!r}")
    try:
        lo, hi = (float(v) for v in rise_limits)
    except (TypeError, ValueError) as exc:
        raise SignalError(f"rise_limits must be a pair (lo, hi) of numbers; got {rise_limits!r}") from exc
    if not 0.0 <= lo < hi <= 1.0:
        raise SignalError(f"rise_limits must satisfy 0 <= lo < hi <= 1; got {rise_limits!r}")
    if band not in ("final", "peak"):
        raise SignalError(f"band must be 'final' or 'peak'; got {band!r}")

    nan = math.nan
    if math.isinf(y_final):
        return StepInfo(nan, nan, nan, nan, nan, nan, math.inf, math.inf, nan)

    step = y_final - y_initial
    d, size = math.copysign(1.0, step), abs(step)

    reached = [np.flatnonzero(d * (y - (y_initial + f * step)) >= 0) for f in (lo, hi)]
    rise_time = settling_min = settling_max = nan
    if reached[1].size:  # reaching the upper level implies having reached the lower one
        t_lo, t_hi = (_reach_time(t, y, k[0], y_initial + f * step, interpolate) for k, f in zip(reached, (lo, hi)))
        rise_time = t_hi - t_lo
        after_rise = y[reached[1][0] :]
        settling_min = min(float(after_rise.min()), y_final)
        settling_max = max(float(after_rise.max()), y_final)

    error = np.abs(y - y_final)
    width = settling_threshold * (size if band == "final" else float(error.max()))
    outside = np.flatnonzero((error >= width) & (error > 0))
    if outside.size == 0:
        settling_time = float(t[0])
    elif outside[-1] == t.size - 1:
        settling_time = nan
    else:
        k = outside[-1]
        edge = y_final + math.copysign(width, y[k] - y_final)
        settling_time = _reach_time(t, y, k + 1, edge, interpolate)

    i_peak = int(np.argmax(np.abs(y)))
    return StepInfo(
        rise_time=rise_time,
        settling_time=settling_time,
        settling_min=settling_min,
        settling_max=settling_max,
        overshoot=100.0 * max(0.0, float(np.max(d * (y - y_final)))) / size,
        undershoot=100.0 * max(0.0, float(np.max(d * (y_initial - y)))) / size,
        peak=float(abs(y[i_peak])),
        peak_time=float(t[i_peak]),
        steady_state_value=y_final,
    )


STEP_MEASURES = ("rise_time", "settling_time", "overshoot")


def _reach_rows(t, Y, k, level):
    """:func:`_reach_time` of every row: ``k`` (N,) first samples at or past ``level`` (N,)."""
    rows = np.arange(Y.shape[0])
    km = np.maximum(k - 1, 0)
    y0, y1 = Y[rows, km], Y[rows, k]
    with np.errstate(divide="ignore", invalid="ignore"):  # k == 0 rows divide 0 by 0; np.where drops them
        chord = t[km] + (level - y0) / (y1 - y0) * (t[k] - t[km])
    return np.where(k == 0, t[k], chord)


def _at_or_past(Y, level, d):
    """``d (Y - level) >= 0`` row by row: for ``d = +-1`` the comparison itself (fl(y - c) has the sign
    of y - c), one pass over ``Y`` instead of three."""
    if (d > 0).all():
        return Y >= level[:, None]
    if (d < 0).all():
        return Y <= level[:, None]
    return d[:, None] * (Y - level[:, None]) >= 0


def step_info_rows(
    t, Y, *, y_final, y_initial=0.0, settling_threshold=0.02, rise_limits=(0.1, 0.9), measures=STEP_MEASURES
) -> dict:
    """``rise_time``, ``settling_time`` and ``overshoot`` of every row of ``Y``, at once.

    The same numbers, bit for bit, as ``step_info(t, Y[i], y_final=y_final[i], y_initial=y_initial[i],
    settling_threshold=settling_threshold, rise_limits=rise_limits)`` (``band="final"``,
    ``interpolate=True``), with the same arithmetic done elementwise on the rows: first crossings by
    ``argmax`` of a mask rather than ``flatnonzero`` index lists, and ``t`` validated once for the
    batch. For many responses on one time grid (the robustness sweep's plants).

    Parameters
    ----------
    t : (n,) array_like
        Strictly increasing sample times, n >= 2.
    Y : (N, n) array_like
        Finite responses, one a row.
    y_final, y_initial : float or (N,) array_like
        Each row's step, finite, ``y_final != y_initial``.
    settling_threshold, rise_limits
        As in :func:`step_info` (not validated again here: pass step_info's own values).
    measures : tuple of str
        Which of :data:`STEP_MEASURES` to compute (each is a few passes over ``Y``).

    Returns
    -------
    dict of (N,) arrays
        The ``measures``: ``rise_time``, ``settling_time``, ``overshoot``.

    Raises
    ------
    SignalError
        If ``t`` is malformed, ``Y`` is not finite or of the wrong shape, or a step is not finite
        or of zero size.
    """
    t = _time(t)
    Y = np.asarray(Y, dtype=float)
    if Y.ndim != 2 or Y.shape[1] != t.size:
        raise SignalError(f"Y must have shape (N, {t.size}), one response a row; got shape {Y.shape}")
    if not np.isfinite(Y).all():
        raise SignalError("Y must be finite; got a non-finite sample")
    N = Y.shape[0]
    yf = np.broadcast_to(np.asarray(y_final, dtype=float), (N,))
    yi = np.broadcast_to(np.asarray(y_initial, dtype=float), (N,))
    if not (np.isfinite(yf).all() and np.isfinite(yi).all()) or np.any(yf == yi):
        raise SignalError("y_final and y_initial must be finite and differ in every row (a step of nonzero size)")
    unknown = set(measures) - set(STEP_MEASURES)
    if unknown:
        raise SignalError(f"measures must be among {STEP_MEASURES}; got {sorted(unknown)}")
    step = yf - yi
    d, size = np.copysign(1.0, step), np.abs(step)
    rows = np.arange(N)
    out = {}
    if "rise_time" in measures:
        reach = []
        for f in (float(v) for v in rise_limits):
            level = yi + f * step
            mask = _at_or_past(Y, level, d)
            k = np.argmax(mask, axis=1)
            reach.append((k, mask[rows, k], level))
        (k_lo, _, level_lo), (k_hi, hit_hi, level_hi) = reach
        out["rise_time"] = np.where(
            hit_hi, _reach_rows(t, Y, k_hi, level_hi) - _reach_rows(t, Y, k_lo, level_lo), math.nan
        )
    if "settling_time" in measures:
        error = np.abs(Y - yf[:, None])
        width = settling_threshold * size
        outside = (error >= width[:, None]) & (error > 0)
        last = t.size - 1 - np.argmax(outside[:, ::-1], axis=1)
        any_out = outside[rows, last]
        k = np.minimum(last + 1, t.size - 1)
        edge = yf + np.copysign(width, Y[rows, last] - yf)
        inside = np.where(last == t.size - 1, math.nan, _reach_rows(t, Y, k, edge))
        out["settling_time"] = np.where(~any_out, t[0], inside)
    if "overshoot" in measures:
        # max(d (y - y_final)) without the (N, n) products: fl(y - c) is monotonic in y, so the largest
        # difference is the largest sample's, and for d = -1 the smallest sample's, negated.
        peak_error = np.where(d > 0, Y.max(axis=1) - yf, -(Y.min(axis=1) - yf))
        # step_info's max(0.0, m) keeps 0.0 unless m > 0 (np.maximum could return -0.0, another repr in a CSV).
        out["overshoot"] = 100.0 * np.where(peak_error > 0.0, peak_error, 0.0) / size
    return out


def rms(x) -> float:
    """Root mean square ``sqrt(mean(x**2))`` of the samples of `x`, not weighted by time.

    Parameters
    ----------
    x : (n,) array_like
        Finite samples, n >= 1.

    Returns
    -------
    float
    """
    x = _signal("x", x)
    if x.size == 0:
        raise SignalError("x must have at least 1 sample; got 0")
    return float(np.sqrt(np.mean(x**2)))


def tracking_error(t, y, y_ref, *, t_start=0.0) -> TrackingError:
    """RMS and largest absolute tracking error ``y - y_ref`` over the samples with ``t >= t_start``.

    Parameters
    ----------
    t, y : (n,) array_like
        Strictly increasing sample times and the measured output at those times.
    y_ref : (n,) array_like or float
        Reference; a number stands for a constant reference.
    t_start : float, optional
        Samples before this time (a transient to ignore) are left out.

    Returns
    -------
    TrackingError
    """
    t = _time(t)
    y = _signal("y", y, t.size)
    y_ref = _signal("y_ref", np.full(t.size, y_ref) if np.ndim(y_ref) == 0 else y_ref, t.size)
    kept = t >= t_start
    if not kept.any():
        raise SignalError(f"t_start must not be after the last sample t[-1] = {t[-1]}; got {t_start!r}")
    e = (y - y_ref)[kept]
    return TrackingError(rms=rms(e), max_abs=float(np.max(np.abs(e))))


def control_effort(t, u) -> ControlEffort:
    """RMS, peak and energy of a control signal.

    Parameters
    ----------
    t, u : (n,) array_like
        Strictly increasing sample times and the control signal at those times.

    Returns
    -------
    ControlEffort
        ``rms`` over the samples, ``peak = max|u|`` and
        ``energy``, the trapezoidal integral of ``u**2`` over `t`.
    """
    t = _time(t)
    u = _signal("u", u, t.size)
    u2 = u**2
    # written out because np.trapezoid needs numpy >= 2 and np.trapz is deprecated there
    energy = float(np.sum(np.diff(t) * (u2[1:] + u2[:-1])) / 2.0)
    return ControlEffort(rms=rms(u), peak=float(np.max(np.abs(u))), energy=energy)
