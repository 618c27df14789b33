"""What a simulated run returns: the signals at the samples, and how the run was made."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["SimResult"]


@dataclass(frozen=True, eq=False)
class SimResult:
    """A simulated run, one row per sample ``t_k = k Ts``.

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
        The control held over ``[t_k, t_k+1)``: ``u`` itself, or ``u`` one sample late with a delay.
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
    delay : int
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
    delay: int

    @property
    def Ts(self) -> float:
        return float(self.t[1] - self.t[0])

    @property
    def diverged_at(self) -> float | None:
        """The first sample time at which the plant state is no longer finite, or None."""
        bad = np.flatnonzero(~np.isfinite(self.x).all(axis=1))
        return float(self.t[bad[0]]) if bad.size else None
