"""The controller as it runs at ``Ts``: its numbers, and its closed loop with the sampled plant.

One sample of the controller (the definition that :mod:`lqrdob_casadi.symbolic` turns into a CasADi
Function and, from there, into C) is, with the controller state ``s = (e_r, sigma, r_prev)``:

    xr      = e_r + M_r r_prev                             reference state (eq. 7, exact ZOH)
    d_hat   = sigma + L x                                  observer output (eq. 25)
    u       = sat(K1 xr + K2 r + K (x - xr) - d_hat)       eq. (13), (14), (18)
    sigma'  = sigma - (L (Phi - I) x + L Gamma (u + d_hat)) discrete observer on the ZOH plant
    e_r'    = e_r + ((Phi_r - I) e_r + Phi_r M_r (r_prev - r))
    r_prev' = r

With ``delay = 1`` (``u`` computed from ``x_k`` is applied over ``[t_k+1, t_k+2)``) the state also
holds ``u_prev``, the control being applied now, and the step acts on the state it predicts:

    x_pred  = x + (Phi - I) x + Gamma (u_prev + d_hat)      x at the next sample
    xr_next = e_r' + M_r r                                 xr at the next sample
    u       = sat(K1 xr_next + K2 r + K (x_pred - xr_next) - d_hat)
    sigma'  = sigma - (L (Phi - I) x + L Gamma (u_prev + d_hat))   fed the control applied now

so the nominal loop is the undelayed one shifted by a sample, the prediction error being
``Gamma e_d``. The same gains serve; without the prediction a near-deadbeat sampled gain loses its
margin to one sample of delay (docs/reproduction.md).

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

import dataclasses
from dataclasses import dataclass

import numpy as np

from .._digits import exact_affine, significant
from .._validate import as_matrix
from ..model.axis import Axis, ReferenceModel
from ..model.sampling import zoh

__all__ = ["DiscreteController", "discretize", "closed_loop_matrix"]


@dataclass(frozen=True, eq=False)
class DiscreteController:
    """Every number the controller step needs; built by :func:`discretize`, varied by :meth:`with_gains`.

    Every controller the project runs (the design, the baselines and ablations, the simulator's,
    the generated C's and the benchmarks') is one of these, so the loop settings ``Ts``, ``u_max``
    and ``delay`` travel with the gains and no path can drop one.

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
    delay : int
        Samples from reading ``x`` to applying ``u``: 0 or 1.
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
    delay: int = 0

    @property
    def nx(self) -> int:
        return self.K.shape[1]

    @property
    def ns(self) -> int:
        """Size of the controller's own state ``(e_r, sigma, r_prev[, u_prev])``."""
        return self.nx + 2 + self.delay

    def with_gains(self, *, K1=None, K2=None, K=None, L=None) -> DiscreteController:
        """The same controller (``Ts``, ``u_max``, ``delay``, sampled plant and reference model) with other gains.

        For the ablations and baselines: e.g. ``ctrl.with_gains(L=0 * ctrl.L)`` is the loop without
        its observer. None of the sampled matrices depends on a gain, so nothing is re-derived.

        Parameters
        ----------
        K1 : (1, nx) array_like, optional
        K2 : (1, 1) array_like, optional
        K : (1, nx) array_like, optional
        L : (1, nx) array_like, optional
            The gains to replace; a gain left None is kept.

        Raises
        ------
        ModelError
            When a gain has the wrong shape or is not finite; the message names it.

        See Also
        --------
        discretize : the constructor from the axis, the reference model and the gains.
        """

        def gain(name: str, new, old: np.ndarray) -> np.ndarray:
            return old if new is None else significant(as_matrix(name, new, old.shape))

        return dataclasses.replace(
            self, K1=gain("K1", K1, self.K1), K2=gain("K2", K2, self.K2), K=gain("K", K, self.K), L=gain("L", L, self.L)
        )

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


def discretize(
    axis: Axis, ref: ReferenceModel, K1, K2, K, L, Ts: float, *, u_max: float = np.inf, delay: int = 0
) -> DiscreteController:
    """Sample the plant and reference model exactly at ``Ts`` and collect the controller's numbers.

    Parameters
    ----------
    axis : Axis
        Its nominal ``A1, B1`` are sampled: the controller knows no uncertainty.
    ref : ReferenceModel
    K1, K2 : array_like
        Model-matching gains (1 x nx, 1 x 1).
    K, L : (1, nx) array_like
        LQR and observer gains.
    Ts : float
        Sample period, s.
    u_max : float
        Actuator limit (``inf``: none).
    delay : int
        0 or 1 sample from reading ``x`` to applying ``u``.

    See Also
    --------
    DiscreteController.with_gains : the same loop with other gains (ablations, baselines).
    lqrdob_casadi.design.pipeline.design : the pipeline that calls this with the config's ``[loop]``.
    """
    # Every number is given the digits of lqrdob_casadi._digits, so it is the same on every machine.
    PmI, Gam = (significant(M) for M in _expm_minus_identity(axis.A1, axis.B1, Ts))
    PrmI, Gamr = (significant(M) for M in _expm_minus_identity(ref.Ar, ref.Br, Ts))
    # (I - Phi_r) M_r = Gamma_r; equivalently M_r = -Ar^-1 Br, which is better conditioned to form.
    M_r = significant(-np.linalg.solve(ref.Ar, ref.Br))
    return DiscreteController(
        K1=significant(np.atleast_2d(K1)),
        K2=significant(np.atleast_2d(K2)),
        K=significant(np.atleast_2d(K)),
        L=significant(np.atleast_2d(L)),
        Ts=float(Ts),
        Phi_minus_I=PmI,
        Gamma=Gam,
        Phi_r_minus_I=PrmI,
        Gamma_r=Gamr,
        M_r=M_r,
        Phi_r_M_r=exact_affine(M_r, PrmI, M_r),
        u_max=float(u_max),
        delay=int(delay),
    )


def closed_loop_matrix(axis: Axis, ctrl: DiscreteController, F: float = 0.0) -> np.ndarray:
    """The sampled loop ``z+ = M z``, ``z = (x, e_r, sigma, r_prev[, u_prev])``, no saturation, ``r = d = w = 0``.

    The plant is the ZOH of ``A1 + D2 F E1``; the controller uses the nominal model, as it will.
    With ``delay = 1`` the plant is driven by ``u_prev``, the control computed a sample earlier.

    See Also
    --------
    lqrdob_casadi.design.certify.certify_sampled : its spectral radius at the uncertainty's vertices.
    """
    nx, nz = ctrl.nx, ctrl.nx + ctrl.ns
    Phi, Gam = zoh(axis.A(F), axis.B1, ctrl.Ts)
    K1, K, L, M_r = ctrl.K1, ctrl.K, ctrl.L, ctrl.M_r
    Phin = np.eye(nx) + ctrl.Phi_minus_I

    def pick(i, n=1):  # the rows of z that hold entries i .. i+n-1
        return np.eye(nz)[i : i + n]

    X, Er, S, Rp = pick(0, nx), pick(nx, nx), pick(2 * nx), pick(2 * nx + 1)
    Xr = Er + M_r @ Rp
    D = L @ X + S
    Er_next = Er + ctrl.Phi_r_minus_I @ Er + ctrl.Phi_r_M_r @ Rp  # r = 0
    if ctrl.delay:
        Up = pick(2 * nx + 2)
        U_in = Up  # the control applied over this sample
        X_pred = Phin @ X + ctrl.Gamma @ (Up + D)
        U = (K1 - K) @ Er_next + K @ X_pred - D  # xr_next = e_r' + M_r r, r = 0
    else:
        U = (K1 - K) @ Xr + K @ X - D
        U_in = U
    S_next = S - L @ ctrl.Phi_minus_I @ X - L @ ctrl.Gamma @ (U_in + D)
    rows = [Phi @ X + Gam @ U_in, Er_next, S_next, np.zeros((1, nz))]
    if ctrl.delay:
        rows.append(U)
    return np.vstack(rows)
