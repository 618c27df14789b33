"""The spectrum-aware DOB-LQR: the paper's control law on an observer that models the disturbance it faces.

The paper's structure is kept (eq. 13, 14, 18)::

    u = K1 xr + K2 r + K (x_hat - xr) - d_hat

with two changes, both in what the observer supplies:

- ``x_hat`` is the observer's *filtered* plant state, not the raw measurement: a speed differenced
  from the position sensor has ``sqrt(2) std / Ts`` of noise (7 mrad/s on ``paper-jitter``), and
  ``K x`` with the raw ``x`` feeds it straight into ``u``;
- ``d_hat`` comes from a current estimator on the *augmented* model ``xa = (x, eta)`` of
  :func:`lqrdob_casadi.model.augmented.augmented_model`: the ZOH axis, a resonator per
  spectral line and the broadband floor's shaping filter, the sensors weighed by their noise.

**The disturbance through ``B1^+``, sampled.** Over one sample the filter states move the plant by
``G eta`` (``G = Phi_a[:nx, nx:]``, the block of the exact ZOH model): that is the disturbance's whole
effect on ``x_k+1``, whatever the shape of ``d`` inside the sample. The control acts over the same
sample through ``Gamma``, so the input-equivalent disturbance is

    d_hat = Gamma^+ G eta,   Gamma^+ = (Gamma' Gamma)^-1 Gamma'

the sampled twin of the paper's ``B1^+ B1 d``: for a ``d`` constant over the sample ``G eta =
Gamma d`` and ``d_hat = d`` exactly, and the part of ``G eta`` outside the range of ``Gamma`` (a
``d`` that changes within the sample) is the part no input can cancel in one step. ``eta`` is the
estimate of the sample over which ``u`` acts: the filtered ``eta_k`` without delay; with
``delay = 1`` (``u`` computed from ``x_k`` acts over ``[t_k+1, t_k+2)``) the predicted
``eta_k+1 = Ad eta_k``, as ``x_hat`` is then the predicted ``x_k+1``. The LQR's optimal feedforward on
the same states is ``Kd = -(rho + Gamma' P Gamma)^-1 Gamma' (P G + P12 Ad)``
(:func:`~lqrdob_casadi.model.augmented.regulator_gain`): ``-Gamma^+ G`` differs from it by the
metric of the projection (the identity instead of the Riccati ``P``) and by the future's term
``P12 Ad``; :attr:`lqrdob_casadi.spectral.design.SpectrumDesign.feedforward_gap` measures how far apart
they are (under 1 % on the paper's axis at the weights the search chooses).

The step, with the state ``s = (xp, xr[, u_prev])``, ``xp`` the predicted augmented estimate::

    xf    = xp + M (S x - Cm xp)                     measurement update (S: the channels measured)
    u     = sat(K1 xr + K2 r + K (xf_x - xr) - Gamma^+ G xf_eta)
    xp'   = Phi_a xf + Gamma_a u                      time update with the control applied
    xr'   = Phi_r xr + Gamma_r r

and with ``delay = 1``::

    xn    = Phi_a xf + Gamma_a u_prev                the estimate at the sample where u acts
    xr_n  = Phi_r xr + Gamma_r r
    u     = sat(K1 xr_n + K2 r + K (xn_x - xr_n) - Gamma^+ G xn_eta)
    xp'   = xn,  xr' = xr_n,  u_prev' = u

The observer is fed the control actually applied (after saturation), as the paper's DOB is, so it
cannot wind up. With no line and no floor and ``d`` a random walk (``eta = d``, ``G = Gamma``) this is
the LQG of :mod:`~lqrdob_casadi.controllers.lqg`: the paper's slow-``d`` observer with its
noise model (``tests/test_spectrum_dob.py``).

**Two inputs** (both axes of a tip-tilt mirror, :mod:`lqrdob_casadi.spectral.tiptilt`): the
same step with ``u``, ``r``, ``d_hat`` of two entries, ``Gamma`` of two columns (the coupled ZOH
plant's), ``Gamma^+ G`` of two rows, and each input saturated on its own.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import casadi as ca
import numpy as np

from ..modes import Family
from .base import CDoc, Controller, saturate

__all__ = ["SpectrumDobLqr", "cancellation_row", "current_estimate"]


def current_estimate(c, x, xp, M=None):
    """The current estimator's measurement update ``xf = xp + M (S x - Cm xp)`` of a controller ``c``
    on the augmented model (its ``M``, ``Cm`` and ``select`` S): the sample just read is used.
    ``M``: the gain as an expression (a parametric step's), default ``c.M``."""
    y = ca.mtimes(ca.DM(c.select), x)
    return xp + ca.mtimes(ca.DM(c.M) if M is None else M, y - ca.mtimes(ca.DM(c.Cm), xp))


def cancellation_row(Phi_a: np.ndarray, Gamma_a: np.ndarray, nx: int) -> np.ndarray:
    """``Gamma^+ G``: the input-equivalent of the filter states' effect on ``x`` over one sample, ``(nu, nf)``."""
    Gam, G = Gamma_a[:nx], Phi_a[:nx, nx:]
    # Least squares in x's own coordinates, as the paper's B1^+ = (B1' B1)^-1 B1'.
    return np.linalg.lstsq(Gam, G, rcond=None)[0].reshape(Gam.shape[1], -1)


def _times(G, v):
    """``G v``: a product by a vector, or (one input) the scaling it has always been, so the one-axis
    step's expressions (and its generated C) are unchanged."""
    return G * v if v.shape[0] == 1 else ca.mtimes(G, v)


@dataclass(frozen=True, eq=False)
class SpectrumDobLqr(Controller):
    """DOB-LQR on the spectrum's augmented observer (see the module).

    Attributes
    ----------
    K1 : (nu, nx) array
    K2 : (nu, nu) array
        Model-matching gains (eq. 13, 14).
    K : (nu, nx) array
        The LQR gain on the tracking error, the plant block of the sampled LQR on the augmented model.
    M : (na, ny) array
        The current estimator's gain.
    Phi, Gamma : (na, na), (na, nu) arrays
        The augmented ZOH model.
    Cm : (ny, na) array
        What is measured of ``xa``.
    select : (ny, nx) array
        The measured channels of ``x`` (the position alone for a differenced speed).
    Dplus : (nu, na - nx) array
        ``Gamma^+ G`` (:func:`cancellation_row`).
    Phi_r, Gamma_r : arrays
        The reference model sampled at ``Ts``.
    rho, scale : float
        The weights: the LQR's control weight (rad^2/V^2) and the noise scale the observer assumes.
    """

    family: ClassVar[Family] = Family.DOB_LQR

    K1: np.ndarray
    K2: np.ndarray
    K: np.ndarray
    M: np.ndarray
    Phi: np.ndarray
    Gamma: np.ndarray
    Cm: np.ndarray
    select: np.ndarray
    Dplus: np.ndarray
    Phi_r: np.ndarray
    Gamma_r: np.ndarray
    rho: float
    scale: float

    @property
    def nu(self) -> int:
        """Inputs: a row of ``K`` each (2 for both axes of a tip-tilt mirror, each saturated on its own)."""
        return int(self.K.shape[0])

    @property
    def na(self) -> int:
        return self.Phi.shape[0]

    @property
    def nc(self) -> int:
        return self.na + self.nx

    def _step(self, x, r, s, *, sat: bool, numbers: dict | None = None):
        """The step; ``numbers``: ``K1, K2, K, M, Dplus, u_max`` as expressions (the ``--params`` C's
        parameter vector, :func:`lqrdob_casadi.ccode.spectrum.parametric_step`), default these numbers."""
        nx, na, nu = self.nx, self.na, self.nu
        Phi, Gam = ca.DM(self.Phi), ca.DM(self.Gamma)
        n = numbers or {k: ca.DM(getattr(self, k)) for k in ("K1", "K2", "K", "M", "Dplus")}
        K1, K2, K, Dp = n["K1"], n["K2"], n["K"], n["Dplus"]
        Phi_r, Gam_r = ca.DM(self.Phi_r), ca.DM(self.Gamma_r)
        xp, xr = s[:na], s[na : na + nx]
        xf = current_estimate(self, x, xp, n["M"])
        if self.delay:
            xa = ca.mtimes(Phi, xf) + _times(Gam, s[na + nx : na + nx + nu])  # the estimate where u will act
            xr_a = ca.mtimes(Phi_r, xr) + _times(Gam_r, r)
        else:
            xa, xr_a = xf, xr
        d_hat = ca.mtimes(Dp, xa[nx:]) if na > nx else ca.DM.zeros(nu, 1)
        u_raw = ca.mtimes(K1, xr_a) + ca.mtimes(K2, r) + ca.mtimes(K, xa[:nx] - xr_a) - d_hat
        u = saturate(u_raw, n.get("u_max", self.u_max), sat)
        if self.delay:
            return u, ca.vertcat(xa, xr_a, u), d_hat, u_raw
        s_next = ca.vertcat(ca.mtimes(Phi, xf) + _times(Gam, u), ca.mtimes(Phi_r, xr) + _times(Gam_r, r))
        return u, s_next, d_hat, u_raw

    def split_state(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(xr, d_hat)``: the reference state and the disturbance estimate of the predicted filter states
        (``d_hat`` with a last axis of ``nu`` entries for more than one input)."""
        s = np.asarray(s, dtype=float)
        nx, na = self.nx, self.na
        D = self.Dplus[0] if self.nu == 1 else self.Dplus.T
        return s[..., na : na + nx], s[..., nx:na] @ D

    def _c_doc(self) -> CDoc:
        nx, na, nu = self.nx, self.na, self.nu
        ny = self.Cm.shape[0]
        update = ("xf      = xp + M (S x - Cm xp)               (measurement update with this sample)",)
        law: tuple[str, ...]
        if self.delay:
            law = (
                *update,
                "xn      = Phi_a xf + Gamma_a u_prev           (the estimate where u will act)",
                "xr_n    = Phi_r xr + Gamma_r r",
                "d_hat   = Dplus xn[NX..NA-1]                  (the disturbance over that sample, through Gamma^+)",
                "u_raw   = K1 xr_n + K2 r + K (xn[0..NX-1] - xr_n) - d_hat",
                "{sat}",
                "xp'     = xn",
                "xr'     = xr_n",
            )
        else:
            law = (
                *update,
                "d_hat   = Dplus xf[NX..NA-1]                  (the disturbance over this sample, through Gamma^+)",
                "u_raw   = K1 xr + K2 r + K (xf[0..NX-1] - xr) - d_hat",
                "{sat}",
                "xp'     = Phi_a xf + Gamma_a u                (time update with the control applied)",
                "xr'     = Phi_r xr + Gamma_r r",
            )
        return CDoc(
            (
                ("X_HAT", na, "predicted augmented estimate: plant state, then the filter states", "x", "xp"),
                ("X_REF", nx, "reference model state", "x", "xr"),
            ),
            law,
            (
                ("K1", nu, nx, "model-matching gain on xr"),
                ("K2", nu, nu, "model-matching gain on r"),
                ("K", nu, nx, f"LQR gain on the filtered tracking error (rho = {self.rho:.6g} rad^2/V^2)"),
                ("M", na, ny, f"steady-state current-estimator gain (noise scale {self.scale:.6g})"),
                ("S, Cm", ny, nx + na, "the measured channels of x, and of the augmented state"),
                ("Phi_a, Gamma_a", na, na + nu, "the ZOH axis with the lines' resonators and the floor's filter"),
                ("Dplus", nu, na - nx, "Gamma^+ G: the filter states' input-equivalent over one sample"),
                ("Phi_r, Gamma_r", nx, nx + nu, "the reference model sampled at Ts"),
            ),
        )
