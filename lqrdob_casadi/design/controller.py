"""The controller as it runs at ``Ts``: its numbers, and its closed loop with the sampled plant.

One sample of the controller (the definition that :mod:`lqrdob_casadi.symbolic` turns into a CasADi
Function and, from there, into C) is, with ``s = (xr, sigma)``:

    d_hat  = sigma + L x                                   observer output (eq. 25)
    u      = sat(K1 xr + K2 r + K (x - xr) - d_hat)        eq. (13), (14), (18)
    sigma' = sigma - L (Phi - I) x - L Gamma (u + d_hat)    discrete observer on the ZOH plant
    xr'    = xr + (Phi_r - I) xr + Gamma_r r               reference model, exact ZOH

The observer is eq. (25) written for the ZOH plant ``x+ = Phi x + Gamma (u + d)``: its error obeys
``e_d+ = (1 - L Gamma) e_d + (d+ - d)`` exactly, the discrete twin of ``e_d' = -L B1 e_d + d'``, and
it is fed the control actually applied (after saturation), so it cannot wind up. Updates are in
increment form (``Phi - I``) so that single precision keeps their small per-sample changes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..axis import Axis, ReferenceModel
from ..sampling import zoh

__all__ = ["DiscreteController", "discretize", "closed_loop_matrix"]


@dataclass(frozen=True, eq=False)
class DiscreteController:
    """Every number the controller step needs.

    Attributes
    ----------
    K1 : (1, nx) array
    K2 : (1, 1) array
    K : (1, nx) array
    L : (1, nx) array
    Ts : float
        Sample period, s.
    Phi_minus_I, Gamma : arrays
        ZOH of the nominal plant, ``Phi - I`` and ``Gamma``.
    Phi_r_minus_I, Gamma_r : arrays
        ZOH of the reference model.
    u_max : float
        Actuator limit, ``|u| <= u_max``; ``inf`` for none.
    """

    K1: np.ndarray
    K2: np.ndarray
    K: np.ndarray
    L: np.ndarray
    Ts: float
    Phi_minus_I: np.ndarray
    Gamma: np.ndarray
    Phi_r_minus_I: np.ndarray
    Gamma_r: np.ndarray
    u_max: float

    @property
    def nx(self) -> int:
        return self.K.shape[1]

    @property
    def ns(self) -> int:
        """Size of the controller's own state ``(xr, sigma)``."""
        return self.nx + 1


def _expm_minus_identity(A: np.ndarray, B: np.ndarray, Ts: float):
    """``(expm(A Ts) - I, Gamma)`` without the cancellation of forming ``expm`` first."""
    # Phi - I = A int_0^Ts expm(A s) ds, and int_0^Ts expm(A s) ds comes from the same block exponential.
    n = A.shape[0]
    _, G_int = zoh(A, np.eye(n), Ts)
    return A @ G_int, G_int @ B


def discretize(axis: Axis, ref: ReferenceModel, K1, K2, K, L, Ts: float, u_max: float = np.inf) -> DiscreteController:
    """Sample the plant and reference model exactly at ``Ts`` and collect the controller's numbers."""
    PmI, Gam = _expm_minus_identity(axis.A1, axis.B1, Ts)
    PrmI, Gamr = _expm_minus_identity(ref.Ar, ref.Br, Ts)
    return DiscreteController(
        K1=np.atleast_2d(K1), K2=np.atleast_2d(K2), K=np.atleast_2d(K), L=np.atleast_2d(L), Ts=float(Ts),
        Phi_minus_I=PmI, Gamma=Gam, Phi_r_minus_I=PrmI, Gamma_r=Gamr, u_max=float(u_max),
    )


def closed_loop_matrix(axis: Axis, ctrl: DiscreteController, F: float = 0.0) -> np.ndarray:
    """The sampled loop ``z+ = M z`` with ``z = (x, xr, sigma)``, no saturation, ``r = d = w = 0``.

    The plant is the ZOH of ``A1 + D2 F E1``; the controller uses the nominal model, as it will.
    """
    nx = ctrl.nx
    Phi, Gam = zoh(axis.A(F), axis.B1, ctrl.Ts)
    I = np.eye(nx)
    K1, K, L = ctrl.K1, ctrl.K, ctrl.L
    # u = (K - L) x + (K1 - K) xr - sigma;  d_hat = L x + sigma
    Uz = np.hstack([K - L, K1 - K, -np.ones((1, 1))])
    Dz = np.hstack([L, np.zeros((1, nx)), np.ones((1, 1))])
    Xz = np.hstack([I, np.zeros((nx, nx + 1))])
    Sz = np.hstack([np.zeros((1, 2 * nx)), np.ones((1, 1))])
    x_next = np.hstack([Phi, np.zeros((nx, nx + 1))]) + Gam @ Uz
    xr_next = np.hstack([np.zeros((nx, nx)), I + ctrl.Phi_r_minus_I, np.zeros((nx, 1))])
    s_next = Sz - L @ ctrl.Phi_minus_I @ Xz - L @ ctrl.Gamma @ (Uz + Dz)
    return np.vstack([x_next, xr_next, s_next])
