"""What a simulated run returns: the signals at the samples, and how the run was made."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["SimResult", "TipTiltRun"]


@dataclass(frozen=True, eq=False)
class SimResult:
    """A simulated run, one row per sample ``t_k = k Ts``.

    A plant of ``nu > 1`` inputs (both axes of a tip-tilt mirror) has a column per input in each
    per-input signal below (``sigma``, ``z``, ``z_r``, ``r``, ``d``, ``d_hat``, ``u``, ``u_raw``,
    ``u_applied``: ``(N, nu)`` instead of ``(N,)``); :meth:`axis` takes one of them apart.

    Attributes
    ----------
    t : (N,) array
        Sample times, s.
    x, x_meas : (N, nx) arrays
        Plant state at the samples, and the state the controller read (``x`` plus noise).
    s : (N, ns) array
        The controller's own state fed to the step at each sample, ``(e_r, sigma, r_prev)``.
    xr : (N, nx) array
        Reference state (from ``s``, :meth:`DobLqr.split_state`).
    sigma : (N,) array
        Observer state (``s[nx]``).
    z, z_r : (N,) arrays
        Position ``C1 x`` and reference position ``C1 xr``.
    r, d, F : (N,) arrays
        Reference, input disturbance and uncertainty at the samples.
    w : (N, nw) array
        Exogenous disturbance at the samples.
    d_hat : (N,) array
        Disturbance estimate of the step.
    u, u_raw : (N,) arrays
        The step's output (after saturation) and its value before saturation.
    u_applied : (N,) array
        The control held over ``[t_k, t_k+1)``: ``u`` itself, or ``u`` one sample late with a delay
        (with a fractional one, the control held from ``t_k + f Ts``, after the switch).
    wall_s : float
        Seconds of the evaluation of the run (data in and out included; compile and build excluded).
    compile_s : float
        Seconds spent generating and compiling C in this call (0 when the cache had it).
    build_s : float
        Seconds spent building the CasADi Functions and the input data.
    compiled : bool
        Whether the run went through compiled C (False: CasADi's VM, or the reference integrator).
    substeps : int
        RK4 steps per sample (0 for the reference integrator).
    delay : int or float
    """

    t: np.ndarray
    x: np.ndarray
    x_meas: np.ndarray
    s: np.ndarray
    xr: np.ndarray
    sigma: np.ndarray
    z: np.ndarray
    z_r: np.ndarray
    r: np.ndarray
    d: np.ndarray
    w: np.ndarray
    F: np.ndarray
    d_hat: np.ndarray
    u: np.ndarray
    u_raw: np.ndarray
    u_applied: np.ndarray
    wall_s: float
    compile_s: float
    build_s: float
    compiled: bool
    substeps: int
    delay: int | float

    @property
    def Ts(self) -> float:
        return float(self.t[1] - self.t[0])

    def axis(self, i: int, states: slice) -> SimResult:
        """Input ``i`` of a run of several (tip 0, tilt 1) as a one-input run, its plant states ``states``
        (``TipTilt.slices[i]``): what the one-axis measures (:mod:`.performance`) read.

        ``s`` stays the whole controller's state and ``w`` every channel.
        """
        if self.u.ndim != 2:
            raise ValueError("axis(): a one-input run is already one axis")
        cols = {k: getattr(self, k)[:, i] for k in ("z", "z_r", "r", "d", "d_hat", "u", "u_raw", "u_applied")}
        sigma = self.sigma[:, i] if self.sigma.ndim == 2 else self.sigma
        x = {k: getattr(self, k)[:, states] for k in ("x", "x_meas", "xr")}
        return dataclasses.replace(self, sigma=sigma, **cols, **x)

    @property
    def diverged_at(self) -> float | None:
        """The first sample time at which the plant state is no longer finite, or None."""
        bad = np.flatnonzero(~np.isfinite(self.x).all(axis=1))
        return float(self.t[bad[0]]) if bad.size else None


@dataclass(frozen=True, eq=False, repr=False)
class TipTiltRun:
    """Both axes of a tip-tilt mirror through its config's scenario (``lq.simulate`` on a tip-tilt config).

    Attributes
    ----------
    name, controller : str
    tracking_rms, u_peak : tuple of float
        Each axis's RMS of ``z - z_r`` (rad) and largest ``|u|`` (V), measured as for one axis
        (:func:`lqrdob_casadi.analysis.performance.performance` of :meth:`SimResult.axis`).
    line_of_sight_rms : float
        Their vector sum, ``sqrt(rms_tip^2 + rms_tilt^2)`` (rad).
    summary : dict
        ``name``, ``controller``, ``axes`` (each ``{axis, performance}``), ``line_of_sight_rms``,
        ``diverged_at``, ``wall_s``, ``compiled``: what :meth:`to_json` writes.
    result : SimResult
        Every signal, ``(N, 2)`` for the per-input ones.
    performance : tuple of Performance
        Each axis's.
    """

    name: str
    controller: str
    tracking_rms: tuple[float, ...]
    u_peak: tuple[float, ...]
    line_of_sight_rms: float
    summary: dict = field(repr=False)
    result: Any = field(repr=False)
    performance: Any = field(repr=False)

    def __repr__(self) -> str:
        rms, peak = (", ".join(f"{v:.4g}" for v in vals) for vals in (self.tracking_rms, self.u_peak))
        return (
            f"TipTiltRun(name={self.name!r}, controller={self.controller!r}, tracking_rms=[{rms}], "
            f"line_of_sight_rms={self.line_of_sight_rms:.4g}, u_peak=[{peak}], samples={self.result.t.size})"
        )

    def to_json(self) -> str:
        """The :attr:`summary` as JSON."""
        from .._json import to_jsonable

        return json.dumps(to_jsonable(self.summary), indent=2, allow_nan=False)
