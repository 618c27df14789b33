"""The controller as it runs at ``Ts``: its numbers, and its closed loop with the sampled plant.

One sample of the controller (the definition that :mod:`lqrdob_casadi.symbolic` turns into a CasADi
Function and, from there, into C) is, with the controller state ``s = (e_r, sigma, r_prev)``:

    xr      = e_r + M_r r_prev                             reference state (eq. 7, exact ZOH)
    d_hat   = sigma + L x                                  observer output (eq. 25)
    u       = sat(K1 xr + K2 r + K (x - xr) - d_hat)       eq. (13), (14), (18)
    sigma'  = sigma - (L (Phi - I) x + L Gamma (u + d_hat)) discrete observer on the ZOH plant
    e_r'    = e_r + ((Phi_r - I) e_r + Phi_r M_r (r_prev - r))
    r_prev' = r

The observer is eq. (25) written for the ZOH plant ``x+ = Phi x + Gamma (u + d)``: its error obeys
``e_d+ = (1 - L Gamma) e_d + (d+ - d)`` exactly, the discrete twin of ``e_d' = -L B1 e_d + d'``, and
it is fed the control actually applied (after saturation), so it cannot wind up.

The reference model ``xr+ = Phi_r xr + Gamma_r r`` is kept as its deviation ``e_r = xr - M_r r_prev``
from the equilibrium ``M_r r`` (``M_r = (I - Phi_r)^-1 Gamma_r``), which is algebraically the same
recursion. The deviation decays to zero, so single precision keeps its small per-sample changes;
``xr`` itself sits near ``M_r r`` where half an ulp of float is larger than the last steps of its
approach, and stalls there (a 1e-5 dead band on the paper's axis). Updates are formed as increments
(``Phi - I``) before they are added, for the same reason.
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
    M_r : (nx, 1) array
        Equilibrium of the sampled reference model per unit ``r``: ``(I - Phi_r)^-1 Gamma_r``.
    Phi_r_M_r : (nx, 1) array
        ``Phi_r M_r``.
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
    M_r: np.ndarray
    Phi_r_M_r: np.ndarray
    u_max: float

    @property
    def nx(self) -> int:
        return self.K.shape[1]

    @property
    def ns(self) -> int:
        """Size of the controller's own state ``(e_r, sigma, r_prev)``."""
        return self.nx + 2

    def split_state(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(xr, sigma)`` from controller states ``s`` (shape ``(..., ns)``)."""
        s = np.asarray(s, dtype=float)
        nx = self.nx
        return s[..., :nx] + s[..., nx + 1 : nx + 2] * self.M_r[:, 0], s[..., nx]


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
    # (I - Phi_r) M_r = Gamma_r; equivalently M_r = -Ar^-1 Br, which is better conditioned to form.
    M_r = -np.linalg.solve(ref.Ar, ref.Br)
    return DiscreteController(
        K1=np.atleast_2d(K1), K2=np.atleast_2d(K2), K=np.atleast_2d(K), L=np.atleast_2d(L), Ts=float(Ts),
        Phi_minus_I=PmI, Gamma=Gam, Phi_r_minus_I=PrmI, Gamma_r=Gamr, M_r=M_r, Phi_r_M_r=M_r + PrmI @ M_r,
        u_max=float(u_max),
    )


def closed_loop_matrix(axis: Axis, ctrl: DiscreteController, F: float = 0.0) -> np.ndarray:
    """The sampled loop ``z+ = M z`` with ``z = (x, e_r, sigma, r_prev)``, no saturation, ``r = d = w = 0``.

    The plant is the ZOH of ``A1 + D2 F E1``; the controller uses the nominal model, as it will.
    """
    nx = ctrl.nx
    Phi, Gam = zoh(axis.A(F), axis.B1, ctrl.Ts)
    I, Z = np.eye(nx), np.zeros
    K1, K, L, M_r = ctrl.K1, ctrl.K, ctrl.L, ctrl.M_r
    one = np.ones((1, 1))
    # Rows of z for each quantity: x, xr = e_r + M_r r_prev, d_hat = L x + sigma, u = K1 xr + K (x - xr) - d_hat
    Xz = np.hstack([I, Z((nx, nx + 2))])
    XRz = np.hstack([Z((nx, nx)), I, Z((nx, 1)), M_r])
    Dz = np.hstack([L, Z((1, nx)), one, Z((1, 1))])
    Uz = (K1 - K) @ XRz + K @ Xz - Dz
    Sz = np.hstack([Z((1, 2 * nx)), one, Z((1, 1))])
    x_next = Phi @ Xz + Gam @ Uz
    er_next = np.hstack([Z((nx, nx)), I + ctrl.Phi_r_minus_I, Z((nx, 1)), ctrl.Phi_r_M_r])
    s_next = Sz - L @ ctrl.Phi_minus_I @ Xz - L @ ctrl.Gamma @ (Uz + Dz)
    return np.vstack([x_next, er_next, s_next, Z((1, 2 * nx + 2))])
