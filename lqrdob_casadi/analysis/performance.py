"""How well a simulated run tracks: the measures of the paper's Tables 1-2 and two error norms.

Numpy only, on a :class:`~lqrdob_casadi.analysis.simulate.SimResult`; every step measure comes from
:func:`lqrdob_casadi.analysis.metrics.step_info` (2 % band, 10-90 % rise). The definitions, also in
``docs/simulation.md``:

- **position**: ``step_info`` of ``z = C1 x`` against the final value the reference model commands,
  ``z_final = -C1 Ar^-1 Br r_final``: a method that settles elsewhere does not settle.
- **speed**: the speed of a step response rises and returns to 0, so it is measured against the
  peak ``V`` of the reference speed ``v_r`` (the reference state named "speed", ``xr2`` of eq. 40):
  ``rise_time`` from first reaching 10 % to first reaching 90 % of ``V``; ``overshoot`` by how many
  percent of ``V`` the speed's peak exceeds ``V``; ``settling_time`` when ``|v|`` last enters the
  band of 2 % of ``V`` around its final value 0.
- **tracking_rms**: RMS of ``z - z_r`` (the reference model's output) over ``t >= T_ref``, the
  reference model's own 2 % settling time, when the reference has finished moving (all ``t`` for a
  reference that is not a step).
- **dob_error_rms**: RMS of ``d - d_hat`` over ``t >= 0.1 s``: the observer's start from
  ``d_hat = 0`` is left out. ``d_hat_k`` is compared with ``d(t_k)`` as the step outputs it.

RMS values are over samples (the samples are evenly spaced, so this is the time RMS).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._json import to_jsonable
from ..model.scenario import Step
from .metrics import control_effort, step_info, step_info_rows, tracking_error

__all__ = [
    "StepMeasures",
    "Performance",
    "performance",
    "performance_rows",
    "speed_index",
    "commanded_final_position",
    "DOB_T_START",
]

# s: the observer's transient from d_hat(0) = 0 is over by then for any bandwidth above some 50 rad/s
# (five time constants); the default bandwidth at 5 kHz is an order of magnitude faster.
DOB_T_START = 0.1


@dataclass(frozen=True)
class StepMeasures:
    """Settling time and rise time (s) and overshoot (percent) of one signal."""

    settling_time: float
    rise_time: float
    overshoot: float

    def as_dict(self) -> dict:
        """JSON-able values (nan: None), by :func:`lqrdob_casadi._json.to_jsonable`."""
        return to_jsonable(self)


@dataclass(frozen=True)
class Performance:
    """The measures of one run; step measures are None when the reference is not a step.

    Attributes
    ----------
    position, speed : StepMeasures or None
    reference_position, reference_speed : StepMeasures or None
        The same measures of the reference model's own response (its speed overshoot is 0).
    tracking_rms, tracking_max : float
        RMS and largest ``|z - z_r|`` over ``t >= tracking_t_start`` (rad).
    tracking_t_start : float
        The reference model's 2 % settling time (s), or 0.
    dob_error_rms : float
        RMS of ``d - d_hat`` over ``t >= 0.1 s`` (V).
    u_peak, u_rms : float
        Of the applied control (V).
    diverged_at : float or None
        When the run's state stopped being finite (then every measure is nan), or None.
    """

    position: StepMeasures | None
    speed: StepMeasures | None
    reference_position: StepMeasures | None
    reference_speed: StepMeasures | None
    tracking_rms: float
    tracking_max: float
    tracking_t_start: float
    dob_error_rms: float
    u_peak: float
    u_rms: float
    diverged_at: float | None = None

    def as_dict(self) -> dict:
        """The run's measures as JSON-able values (nan: None); the reference model's are left out.

        They are the same for every controller on one scenario, so a report gives them once
        (:meth:`lqrdob_casadi.analysis.compare.Comparison.as_dict`).
        """
        return to_jsonable(self, exclude=("reference_position", "reference_speed"))


def speed_index(state_names) -> int:
    """The column of the speed among an axis' states: the one named "speed", else the second."""
    return list(state_names).index("speed") if "speed" in state_names else 1


def _position(t, z, z_final) -> StepMeasures:
    s = step_info(t, z, y_final=z_final)
    return StepMeasures(s.settling_time, s.rise_time, s.overshoot)


def _speed(t, v, V) -> StepMeasures:
    rise = step_info(t, v, y_final=V)  # 10-90 % of the reference speed's peak, and the peak's excess
    # The return to 0 as a step from V to 0: the 2 % band is then 2 % of V around 0.
    back = step_info(t, v, y_final=0.0, y_initial=V)
    return StepMeasures(back.settling_time, rise.rise_time, rise.overshoot)


def performance(result, *, z_final: float | None, state_names=("position", "speed")) -> Performance:
    """Measure a run.

    Parameters
    ----------
    result : SimResult
    z_final : float or None
        Final position the reference model commands (``-C1 Ar^-1 Br`` times the step's amplitude);
        None when the reference is not a step: then no step measures are taken.
    state_names : sequence of str
        The axis' state names, to find the speed.

    Returns
    -------
    Performance

    See Also
    --------
    commanded_final_position : the ``z_final`` of a config's scenario.
    lqrdob_casadi.analysis.metrics.step_info : the step measures underneath.
    """
    t = result.t
    if result.diverged_at is not None:
        nan = math.nan
        return Performance(None, None, None, None, nan, nan, nan, nan, nan, nan, diverged_at=result.diverged_at)
    iv = speed_index(state_names)
    position = speed = ref_position = ref_speed = None
    t_start = 0.0
    if z_final is not None:
        ref_position = _position(t, result.z_r, z_final)
        position = _position(t, result.z, z_final)
        v_r = result.xr[:, iv]
        V = float(v_r[np.argmax(np.abs(v_r))])
        ref_speed = _speed(t, v_r, V)
        speed = _speed(t, result.x[:, iv], V)
        t_start = ref_position.settling_time if math.isfinite(ref_position.settling_time) else 0.0
    track = tracking_error(t, result.z, result.z_r, t_start=t_start)
    # The estimate is judged after its own transient, from DOB_T_START on (the paper's 0.1 s); a run
    # that ends before then (a stiff mirror's few-millisecond step) has no such window: undefined.
    dob_rms = tracking_error(t, result.d, result.d_hat, t_start=DOB_T_START).rms if t[-1] >= DOB_T_START else math.nan
    effort = control_effort(t, result.u_applied)
    return Performance(
        position=position,
        speed=speed,
        reference_position=ref_position,
        reference_speed=ref_speed,
        tracking_rms=track.rms,
        tracking_max=track.max_abs,
        tracking_t_start=t_start,
        dob_error_rms=dob_rms,
        u_peak=effort.peak,
        u_rms=effort.rms,
    )


def _rms_rows(E: np.ndarray) -> np.ndarray:
    # metrics.rms of each row. numpy sums a contiguous last axis pairwise, as it sums a 1-D array; a
    # boolean column mask returns Fortran order, whose rows it would sum one by one (other last bits).
    return np.sqrt(np.mean(np.ascontiguousarray(E) ** 2, axis=1))


def performance_rows(t, z, z_r, v, v_r, d, d_hat, u_applied, *, z_final: float | None) -> dict[str, np.ndarray]:
    """The measures of :func:`performance` for many runs on one time grid, one run a row.

    Every value equals, bit for bit, the one :func:`performance` gives the run alone (a test runs
    both): the same arithmetic on ``(N, n)`` arrays. The reference model's own measures (its settling
    time starts the tracking window, its peak speed scales the speed's) are computed once for all rows
    whose ``z_r`` and ``v_r`` equal the first row's (a reference model no plant enters: every row).

    Parameters
    ----------
    t : (n,) array
    z, z_r, v, v_r, d, d_hat, u_applied : (N, n) arrays
        Position, reference position, speed, reference speed, disturbance, its estimate and the
        applied control of each run; finite (a run that diverged goes through :func:`performance`).
    z_final : float or None
        As in :func:`performance`.

    Returns
    -------
    dict of (N,) arrays
        ``settling_time, rise_time, overshoot`` (position), ``speed_settling_time, speed_rise_time,
        speed_overshoot``, ``tracking_rms, tracking_max, dob_error_rms, u_peak, u_rms``.
    """
    t = np.asarray(t, dtype=float)
    N = z.shape[0]
    nan = np.full(N, math.nan)
    out = {k: nan for k in ("settling_time", "rise_time", "overshoot")}
    out |= {f"speed_{k}": nan for k in ("settling_time", "rise_time", "overshoot")}
    t_start = np.zeros(N)
    if z_final is not None:
        V, ref = np.empty(N), {}
        for i in range(N):
            j = 0 if np.array_equal(z_r[i], z_r[0]) and np.array_equal(v_r[i], v_r[0]) else i
            if j not in ref:
                p = _position(t, z_r[j], z_final)
                ref[j] = (p.settling_time if math.isfinite(p.settling_time) else 0.0, v_r[j][np.argmax(np.abs(v_r[j]))])
            t_start[i], V[i] = ref[j]
        pos = step_info_rows(t, z, y_final=z_final)
        # The speed's rise to its peak and its settling back: each only what it gives.
        rise = step_info_rows(t, v, y_final=V, measures=("rise_time", "overshoot"))
        back = step_info_rows(t, v, y_final=0.0, y_initial=V, measures=("settling_time",))
        out |= {k: pos[k] for k in ("settling_time", "rise_time", "overshoot")}
        out |= {"speed_settling_time": back["settling_time"], "speed_rise_time": rise["rise_time"]}
        out["speed_overshoot"] = rise["overshoot"]
    out["tracking_rms"], out["tracking_max"] = np.empty(N), np.empty(N)
    for ts in np.unique(t_start):  # one window for every row whose reference settles alike
        rows, kept = t_start == ts, t >= ts
        E = (z[rows] - z_r[rows])[:, kept]
        out["tracking_rms"][rows], out["tracking_max"][rows] = _rms_rows(E), np.max(np.abs(E), axis=1)
    out["dob_error_rms"] = _rms_rows((d - d_hat)[:, t >= DOB_T_START]) if t[-1] >= DOB_T_START else nan
    out["u_peak"], out["u_rms"] = np.max(np.abs(u_applied), axis=1), _rms_rows(u_applied)
    return out


def commanded_final_position(axis, ref, scenario) -> float | None:
    """``-C1 Ar^-1 Br`` times the amplitude of a step reference; None for other references.

    A step of zero amplitude (the axis held still, as in a jitter scenario) has no step response to
    measure: None too.
    """
    if not isinstance(scenario.r, Step) or scenario.r.amplitude == 0:
        return None
    gain = float(-(axis.C1 @ np.linalg.solve(ref.Ar, ref.Br))[0, 0])
    return gain * scenario.r.amplitude
