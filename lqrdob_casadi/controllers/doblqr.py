"""DOB-LQR, the paper's controller, as it runs at ``Ts``: its numbers, its step, its loop with the sampled plant.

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
from typing import ClassVar

import casadi as ca
import numpy as np

from .._cache import Cache
from .._digits import controller_digits, exact_affine
from .._validate import as_matrix
from ..errors import CodegenError
from ..model.axis import ReferenceModel
from ..model.sampling import zoh
from ..model.tiptilt import Plant
from ..modes import Family
from ..symbolic import controller_parameters, controller_step, parameter_layout
from .base import CDoc, Controller, _jacobian_outputs

__all__ = ["DobLqr", "discretize"]


@dataclass(frozen=True, eq=False)
class DobLqr(Controller):
    """The paper's controller: every number its step needs; built by :func:`discretize`, varied by :meth:`with_gains`.

    The design's controller, the baselines and ablations, the jitter comparison's DOB-LQR rows, the
    simulator's, the generated C's and the benchmarks' are each one of these, so the loop settings
    ``Ts``, ``u_max`` and ``delay`` travel with the gains and no path can drop one. As every
    :class:`~lqrdob_casadi.controllers.base.Controller`, its state space is its step's Jacobian;
    unlike the other families its step can take its numbers as data (:meth:`parameters`), so one
    compiled simulation or one generated C serves every gain.

    Attributes
    ----------
    K1 : (1, nx) array
    K2 : (1, 1) array
    K : (1, nx) array
    L : (1, nx) array
    Phi_minus_I, Gamma : arrays
        ZOH of the nominal plant, ``Phi - I`` and ``Gamma``.
    Phi_r_minus_I, Gamma_r : arrays
        ZOH of the reference model.
    M_r : (nx, 1) array
        Equilibrium of the sampled reference model per unit ``r``: ``(I - Phi_r)^-1 Gamma_r``.
    Phi_r_M_r : (nx, 1) array
        ``Phi_r M_r``.

    The protocol's ``name``, ``Ts`` (s), ``u_max`` (``inf`` for none), ``delay`` (0 or 1 sample
    from reading ``x`` to applying ``u``), ``nx`` and ``knob`` (the scale on ``[lqr] R`` of a tuned
    row, None as designed) are the base class's.
    """

    K1: np.ndarray
    K2: np.ndarray
    K: np.ndarray
    L: np.ndarray
    Phi_minus_I: np.ndarray
    Gamma: np.ndarray
    Phi_r_minus_I: np.ndarray
    Gamma_r: np.ndarray
    M_r: np.ndarray
    Phi_r_M_r: np.ndarray
    family: ClassVar[Family] = Family.DOB_LQR

    @property
    def nu(self) -> int:
        """Inputs: a row of ``K`` each (2 for a tip-tilt mirror's two axes in one step)."""
        return int(self.K.shape[0])

    @property
    def nc(self) -> int:
        """``(e_r, sigma, r_prev)``: ``nx + 2 nu`` entries, before ``u_prev`` (:attr:`ns`)."""
        return self.nx + 2 * self.nu

    def named(self, name: str, knob: float | None = None) -> DobLqr:
        """The same controller under another ``name`` (a row of a table), at ``knob`` (its R scale)."""
        return dataclasses.replace(self, name=name, knob=knob)

    def step_function(self, *, saturated: bool = True, name: str | None = None, parametric: bool = False):
        """:func:`lqrdob_casadi.symbolic.controller_step` of these numbers (``parametric``: fed as ``p``)."""
        ctrl = self if saturated else dataclasses.replace(self, u_max=np.inf)
        return controller_step(ctrl, parametric=parametric, name=name or "lqrdob_step")

    def parameters(self) -> np.ndarray | None:
        """The numbers of the parametric step, :func:`~lqrdob_casadi.symbolic.controller_parameters`."""
        return controller_parameters(self)

    def bumpless_start(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(g, L)``, ``g = Gamma^+ (Phi - I)``: the observer's bumpless start.

        The least-squares disturbance that holds the plant at ``x`` under ``u_applied`` is
        ``d = -g x - u_applied`` (exact at rest), and the observer starts there, ``sigma = d - L x``.
        One input: ``g`` and ``L`` as vectors (``Gamma^+ = Gamma' / (Gamma' Gamma)``); ``nu`` inputs:
        ``(nu, nx)`` matrices.
        """
        # g is formed here, after discretize gave every other number its digits, and goes into the C
        # (<prefix>_rearm) as they do: rounded the same way, or its last bits follow the BLAS kernel
        # (the pseudo-inverse's SVD, the order of the dot product's sum).
        if self.nu > 1:
            Gam = np.asarray(self.Gamma, float)
            if np.linalg.matrix_rank(Gam) < self.nu:
                raise CodegenError("Gamma has rank below the number of inputs: the inputs do not act independently")
            g = np.linalg.pinv(Gam) @ np.asarray(self.Phi_minus_I, float)
            return controller_digits(g), np.asarray(self.L, float)
        gam = np.asarray(self.Gamma, float).reshape(-1)
        gg = float(gam @ gam)
        if not gg > 0:
            raise CodegenError("Gamma is zero: the plant has no input, and no controller can be generated for it")
        g = gam @ np.asarray(self.Phi_minus_I, float) / gg
        return controller_digits(g), np.asarray(self.L, float).reshape(-1)

    def _jacobians(self) -> tuple[np.ndarray, ...]:
        # The parametric step's Jacobians, built once per shape (JACOBIANS) and fed these numbers: a
        # design-for-targets search analyses dozens of gains, and building the step costs milliseconds.
        nx, nu, ns = self.nx, self.nu, self.ns
        jac = JACOBIANS.get(
            (nx, nu, self.delay), lambda: _parametric_jacobians(dataclasses.replace(self, u_max=np.inf))
        )
        p = controller_parameters(self)
        p[-1] = np.inf  # u_max: the linear loop, without the limit
        return tuple(np.array(m, dtype=float) for m in jac(np.zeros(nx), np.zeros(nu), np.zeros(ns), p))

    def _step(self, x, r, s, *, sat: bool):
        return tuple(self.step_function(saturated=sat)(x, r, s))

    def _c_doc(self) -> CDoc:
        nx, nu = self.nx, self.nu
        state = (
            ("E_R", nx, "e_r[0..NX-1]: reference model state minus its equilibrium, xr = e_r + M_r r_prev", "x"),
            ("SIGMA", nu, "observer state, d_hat = sigma + L x", "u"),
            ("R_PREV", nu, "the reference of the previous sample", "y"),
        )
        LG = np.asarray(self.L, float) @ self.Gamma
        l_gamma = f"{LG[0, 0]:.6g}" if nu == 1 else "diag(" + ", ".join(f"{v:.6g}" for v in np.diag(LG)) + ")"
        return CDoc(
            state,
            _DOB_LAW + (_DOB_LAW_DELAYED if self.delay else _DOB_LAW_NOW),
            tuple((n, r, c, PARAMETER_DOCS[n]) for n, (r, c) in parameter_layout(nx, nu)),
            (f"L (Phi - I) and L Gamma = {l_gamma} are formed once, before they meet x (they are of order Ts).",),
        )

    def with_gains(self, *, K1=None, K2=None, K=None, L=None) -> DobLqr:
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
            return old if new is None else controller_digits(as_matrix(name, new, old.shape))

        return dataclasses.replace(
            self, K1=gain("K1", K1, self.K1), K2=gain("K2", K2, self.K2), K=gain("K", K, self.K), L=gain("L", L, self.L)
        )

    def split_state(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(xr, sigma)`` from controller states ``s`` (shape ``(..., ns)``)."""
        s = np.asarray(s, dtype=float)
        nx, nu = self.nx, self.nu
        if nu > 1:  # (xr, sigma) with sigma of nu entries
            return s[..., :nx] + s[..., nx + nu : nx + 2 * nu] @ self.M_r.T, s[..., nx : nx + nu]
        return s[..., :nx] + s[..., nx + 1 : nx + 2] * self.M_r[:, 0], s[..., nx]


# What each entry of symbolic.parameter_layout is (the comments of <prefix>_params and of the core).
PARAMETER_DOCS = {
    "K1": "model-matching gain on the reference state xr (Assumption 2)",
    "K2": "model-matching gain on the reference r",
    "K": "LQR gain on the tracking error x - xr",
    "L": "observer gain, d_hat = sigma + L x (eq. 25)",
    "Phi_minus_I": "Phi - I: the plant's ZOH over Ts less the identity, the per-sample increment",
    "Gamma": "the plant's ZOH input matrix over Ts; L Gamma is the observer's gain per sample",
    "Phi_r_minus_I": "Phi_r - I: the reference model's ZOH over Ts less the identity",
    "M_r": "equilibrium of the sampled reference model per unit r, (I - Phi_r)^-1 Gamma_r = -Ar^-1 Br",
    "Phi_r_M_r": "Phi_r M_r, the reference model's response to a change of r",
    "u_max": "actuator limit, |u| <= u_max (units of u); REAL_MAX for none",
}

_DOB_LAW = (
    "xr      = e_r + M_r r_prev                     (reference state; e_r its deviation)",
    "d_hat   = sigma + L x                          (disturbance estimate, units of u)",
)
_DOB_LAW_NOW = (
    "u_raw   = K1 xr + K2 r + K (x - xr) - d_hat",
    "{sat}",
    "sigma'  = sigma - L (Phi - I) x - L Gamma (u + d_hat)   (the observer sees the applied u)",
    "e_r'    = e_r + (Phi_r - I) e_r + Phi_r M_r (r_prev - r)",
    "r_prev' = r",
)
_DOB_LAW_DELAYED = (
    "x_pred  = x + (Phi - I) x + Gamma (u_prev + d_hat)      (x at the next sample, when u acts)",
    "xr_next = e_r' + M_r r                                  (xr at the next sample)",
    "u_raw   = K1 xr_next + K2 r + K (x_pred - xr_next) - d_hat",
    "{sat}",
    "sigma'  = sigma - L (Phi - I) x - L Gamma (u_prev + d_hat)   (fed the control applied now)",
    "e_r'    = e_r + (Phi_r - I) e_r + Phi_r M_r (r_prev - r)",
    "r_prev' = r",
)


JACOBIANS: Cache[ca.Function] = Cache("DOB-LQR step Jacobians by shape", 8)


def _parametric_jacobians(ctrl: DobLqr) -> ca.Function:
    """The Jacobians of :meth:`Controller.state_space` of the parametric step: ``(x, r, s, p) -> ...``."""
    step = ctrl.step_function(parametric=True)
    x, r, s = ca.SX.sym("x", ctrl.nx), ca.SX.sym("r", ctrl.nu), ca.SX.sym("s", ctrl.ns)
    p = ca.SX.sym("p", step.size1_in(3))
    u, s_next, _, _ = step(x, r, s, p)
    return ca.Function("linearized", [x, r, s, p], _jacobian_outputs(x, r, s, u, s_next))


def _expm_minus_identity(A: np.ndarray, B: np.ndarray, Ts: float):
    """``(expm(A Ts) - I, Gamma)`` without the cancellation of forming ``expm`` first."""
    # Phi - I = A int_0^Ts expm(A s) ds, and int_0^Ts expm(A s) ds comes from the same block exponential.
    n = A.shape[0]
    _, G_int = zoh(A, np.eye(n), Ts)
    return A @ G_int, G_int @ B


def discretize(
    axis: Plant,
    ref: ReferenceModel,
    K1,
    K2,
    K,
    L,
    Ts: float,
    *,
    u_max: float = np.inf,
    delay: int = 0,
    fraction: float = 0.0,
) -> DobLqr:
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
        0 or 1 sample from reading ``x`` to applying ``u``, held in the step's state.
    fraction : float
        The rest of the latency, ``[0, 1]``: when into the sample the output is written (not part of
        the step; every loop and the simulator put it in the plant's hold).

    See Also
    --------
    DobLqr.with_gains : the same loop with other gains (ablations, baselines).
    lqrdob_casadi.controllers.position.from_loop : this with the config's ``[loop]``, its ``sensors`` too.
    """
    # Every number is given the digits of lqrdob_casadi._digits, so it is the same on every machine:
    # an entry that is round-off of its matrix's scale (an exact zero computed inexactly, such as the
    # speed of M_r) is made exactly 0 first, or its noise would be kept to twelve digits.
    PmI, Gam = (controller_digits(M) for M in _expm_minus_identity(axis.A1, axis.B1, Ts))
    PrmI, Gamr = (controller_digits(M) for M in _expm_minus_identity(ref.Ar, ref.Br, Ts))
    # (I - Phi_r) M_r = Gamma_r; equivalently M_r = -Ar^-1 Br, which is better conditioned to form.
    M_r = controller_digits(-np.linalg.solve(ref.Ar, ref.Br))
    K = controller_digits(np.atleast_2d(K))
    return DobLqr(
        name="DOB-LQR",
        Ts=float(Ts),
        u_max=float(u_max),
        delay=int(delay),
        fraction=float(fraction),
        nx=K.shape[1],
        knob=None,
        knob_name="R scale",
        K1=controller_digits(np.atleast_2d(K1)),
        K2=controller_digits(np.atleast_2d(K2)),
        K=K,
        L=controller_digits(np.atleast_2d(L)),
        Phi_minus_I=PmI,
        Gamma=Gam,
        Phi_r_minus_I=PrmI,
        Gamma_r=Gamr,
        M_r=M_r,
        # Not snapped: a sum of the rounded numbers, exactly rounded (fsum), so already the same everywhere.
        Phi_r_M_r=exact_affine(M_r, PrmI, M_r),
    )
