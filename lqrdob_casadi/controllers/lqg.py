"""LQG: the same LQR gain on the estimate of a Kalman filter for the disturbance-augmented axis.

The ZOH axis with the input disturbance as a random walk (constant over each sample),

    [x; d]_k+1 = Aa [x; d]_k + Ba u_k + G eta_k,   Aa = [[Phi, Gamma], [0, 1]],  Ba = [Gamma; 0],
    y_k = x_k + v_k,                                G = [0; 1],  E eta^2 = q,  E v v' = V,

``V = diag(noise std^2)`` from the scenario's sensor noise and ``q`` (V^2 per sample) the knob: the
disturbance intensity, i.e. how fast the filter lets ``d_hat`` move. ``P`` solves the filter's
Riccati equation (``scipy.linalg.solve_discrete_are`` on the dual pair, refined by Newton),
``M = P Ca' (Ca P Ca' + V)^-1`` is the *current* (filtered) estimator's gain (Franklin, Powell and
Workman, "Digital Control of Dynamic Systems", 3rd ed., sec. 8.2)::

    xf    = xp + M (y - Ca xp)                 measurement update with the sample just read
    u     = sat(K (xf_x - r e1) - xf_d)          the LQR gain K, and the disturbance cancelled
    xp'   = Aa xf + Ba u                        time update with the control applied

With ``delay = 1`` the control is computed for the next sample from the predicted estimate
``Aa xf + Ba u_prev`` (the control applied now), as the DOB-LQR step predicts.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import ClassVar

import casadi as ca
import numpy as np
import scipy.linalg as sla

from .._digits import controller_digits, significant
from ..errors import ConfigError
from ..model.axis import Axis
from ..model.scenario.noise import SensorNoise
from ..modes import Family
from .base import CDoc, Controller, saturate
from .doblqr import _expm_minus_identity

__all__ = ["Lqg", "augmented_model", "kalman_gain"]

# A sensor channel the scenario calls noiseless gets this fraction of the noisiest one's variance
# (a zero variance makes the filter's Riccati equation singular); the others keep their own.
NOISE_FLOOR = 1e-6


def augmented_model(axis: Axis, Ts: float):
    """``(Aa, Ba, Ca, G)`` of the ZOH axis with the input disturbance appended as a random walk."""
    nx = axis.nx
    # The DOB-LQR's sampled plant, to its digits (controllers/doblqr.py): Phi - I and Gamma rounded
    # where they are made, so the ZOH's last bits (which follow the BLAS kernel) do not reach the C.
    PmI, Gam = (controller_digits(M) for M in _expm_minus_identity(axis.A1, axis.B1, Ts))
    Phi = np.eye(nx) + PmI
    Aa = np.block([[Phi, Gam], [np.zeros((1, nx)), np.ones((1, 1))]])
    Ba = np.vstack([Gam, [[0.0]]])
    Ca = np.hstack([np.eye(nx), np.zeros((nx, 1))])
    G = np.vstack([np.zeros((nx, 1)), [[1.0]]])
    return Aa, Ba, Ca, G


# Newton steps on the filter's Riccati equation after its Schur solution (Hewer's iteration on the
# dual, as :func:`lqrdob_casadi.synthesis.lqr.riccati_gain` refines the LQR's): quadratic convergence,
# so two reach rounding. The Schur solution alone was good to 4e-8 on paper-jitter (a random walk:
# a pole on the unit circle) and followed the BLAS kernel, and the generated C with it; refined, the
# gains of OPENBLAS_CORETYPE=Prescott and the default kernel agree to 1e-15.
NEWTON_STEPS = 2


def kalman_gain(Aa, Ca, G, q: float, V: np.ndarray):
    """``(M, P)``: the current estimator's gain and the a-priori error covariance (steady state).

    ``P`` from ``solve_discrete_are`` on the dual pair, then :data:`NEWTON_STEPS` of Hewer's
    iteration: the covariance of the predictor gain ``Lp = Aa P Ca' (Ca P Ca' + V)^-1`` by a
    Lyapunov equation, then the gain optimal against it.
    """
    W = q * (G @ G.T)

    def residual(P: np.ndarray) -> float:
        """The filter Riccati equation's residual at ``P``, relative to ``P``."""
        S = Ca @ P @ Ca.T + V
        R = Aa @ P @ Aa.T - Aa @ P @ Ca.T @ np.linalg.solve(S, Ca @ P @ Aa.T) + W - P
        return float(np.linalg.norm(R) / max(np.linalg.norm(P), np.finfo(float).tiny))

    P = sla.solve_discrete_are(Aa.T, Ca.T, W, V)
    for _ in range(NEWTON_STEPS):
        S = Ca @ P @ Ca.T + V
        Lp = np.linalg.solve(S.T, (Aa @ P @ Ca.T).T).T
        Acl = Aa - Lp @ Ca
        if np.max(np.abs(np.linalg.eigvals(Acl))) >= 1:
            break
        # With a random-walk disturbance and a small q the filter has a pole near 1, so the
        # Lyapunov operator I - Acl (x) Acl is nearly singular and scipy warns of it (rcond ~1e-16).
        # The step is a claim like any solver's: it is dropped where it leaves the equation worse off
        # (a fixed floor keeps the choice the same on every BLAS kernel when both are at rounding).
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", sla.LinAlgWarning)
            X = sla.solve_discrete_lyapunov(Acl, W + Lp @ V @ Lp.T)
        P_new = (X + X.T) / 2  # its symmetric part (controllers sit below design: no import of design._linalg)
        if not np.all(np.isfinite(P_new)) or residual(P_new) > max(2 * residual(P), 1e-9):
            break
        P = P_new
    M = P @ Ca.T @ np.linalg.inv(Ca @ P @ Ca.T + V)
    return M, P


@dataclass(frozen=True, eq=False)
class Lqg(Controller):
    """LQR gain ``K`` on a steady-state Kalman filter of the disturbance-augmented axis.

    Attributes
    ----------
    K : (1, nx) array
        The LQR gain, ``u = K x`` (the config's own design).
    M : (nx + 1, nx) array
        Current-estimator gain.
    Aa, Ba : arrays
        The augmented ZOH model.
    q : float
        Disturbance intensity, V^2 per sample.
    """

    family: ClassVar[Family] = Family.LQG

    K: np.ndarray
    M: np.ndarray
    Aa: np.ndarray
    Ba: np.ndarray
    q: float

    @property
    def nc(self) -> int:
        return self.nx + 1

    def _step(self, x, r, s, *, sat: bool):
        nx = self.nx
        Aa, Ba, M = ca.DM(self.Aa), ca.DM(self.Ba), ca.DM(self.M)
        xp = s[: nx + 1]
        xf = xp + ca.mtimes(M, x - xp[:nx])
        e1 = ca.DM.eye(nx)[:, 0]
        if self.delay:
            u_now = s[nx + 1]
            xn = ca.mtimes(Aa, xf) + Ba * u_now  # the estimate at the sample where u will act
            u_raw = ca.mtimes(ca.DM(self.K), xn[:nx] - r * e1) - xn[nx]
            u = saturate(u_raw, self.u_max, sat)
            return u, ca.vertcat(xn, u), xf[nx], u_raw
        u_raw = ca.mtimes(ca.DM(self.K), xf[:nx] - r * e1) - xf[nx]
        u = saturate(u_raw, self.u_max, sat)
        return u, ca.mtimes(Aa, xf) + Ba * u, xf[nx], u_raw

    def _c_doc(self) -> CDoc:
        nx = self.nx
        update = ("xf      = xp + M (x - xp[0..NX-1])            (measurement update with this sample)",)
        law: tuple[str, ...]
        if self.delay:
            law = (
                *update,
                "xn      = Aa xf + Ba u_prev                   (the estimate where u will act)",
                "u_raw   = K (xn[0..NX-1] - r e1) - xn[NX]",
                "{sat}",
                "xp'     = xn",
            )
        else:
            law = (
                *update,
                "u_raw   = K (xf[0..NX-1] - r e1) - xf[NX]     (the LQR gain; the disturbance cancelled)",
                "{sat}",
                "xp'     = Aa xf + Ba u                        (time update with the control applied)",
            )
        return CDoc(
            (
                ("X_HAT", nx, "predicted plant state", "x", "xp[0..NX-1]"),
                ("D_HAT", 1, "predicted input disturbance", "u", "xp[NX]"),
            ),
            (*law, "d_hat   = xf[NX]                              (the filtered disturbance estimate)"),
            (
                ("K", 1, nx, "LQR gain (the config's design)"),
                ("M", nx + 1, nx, f"steady-state current-estimator Kalman gain (disturbance intensity {self.q:.6g})"),
                ("Aa, Ba", nx + 1, nx + 2, "the ZOH axis with the disturbance as a random walk"),
            ),
        )

    @classmethod
    def tuned(cls, axis: Axis, Ts: float, K, q: float, noise_std, *, u_max: float = math.inf, delay: int = 0) -> Lqg:
        """The LQG with LQR gain ``K`` and disturbance intensity ``q`` (V^2/sample) for sensor noise ``noise_std``.

        ``noise_std`` is a :class:`~lqrdob_casadi.model.scenario.noise.SensorNoise` (a differenced speed:
        the filter reads the position alone, the speed carrying nothing more) or each state's std (every
        channel read, its noise white and independent).
        """
        model = noise_std if isinstance(noise_std, SensorNoise) else None
        std = np.asarray(noise_std.std if model is not None else noise_std, dtype=float).reshape(-1)
        if std.size != axis.nx or not np.all(np.isfinite(std)) or std.max(initial=0.0) <= 0:
            raise ConfigError(
                "LQG needs the sensor noise of every measured state "
                f"([scenario] noise.std, {axis.nx} numbers, one > 0); "
                f"got {std.tolist()}"
            )
        if not q > 0:
            raise ConfigError(f"LQG disturbance intensity q must be positive (V^2 per sample); got {q!r}")
        if model is None:
            select = np.eye(axis.nx)
            var = np.where(std > 0, std**2, NOISE_FLOOR * float(np.max(std**2)))  # only the noiseless channels
        else:
            select, var = model.measured(NOISE_FLOOR)
        Aa, Ba, Ca, G = augmented_model(axis, Ts)
        M, _ = kalman_gain(Aa, select @ Ca, G, q, np.diag(var))
        # To the controller's digits where it is made (significant digits: its rows are of different
        # units, rad, rad/s and V, so no share of the largest entry is round-off); an unread channel
        # gets no gain, exactly.
        M = significant(M @ select)
        return cls("LQG", Ts, u_max, delay, axis.nx, q, "q (V^2/sample)", np.atleast_2d(K), M, Aa, Ba, float(q))
