"""The sampled loop in the frequency domain, exact at the samples: no Padé, no continuous stand-in.

The loop is broken at the **plant input**, between the controller's output (after its one sample of
delay, if it has one) and the zero-order hold that drives the plant. With the controller a discrete
system ``u = C(z) x`` (measured state in, control out, ``r = 0``) and the plant its ZOH
``x = P(z) u``, ``P(z) = (z I - Phi)^-1 Gamma``, the loop gain is

    L(z) = -C(z) P(z)              (negative-feedback convention: u_in = -L(z) u_in around the loop)

so ``S = 1 / (1 + L)`` and ``T = L / (1 + L)`` are the sensitivity and complementary sensitivity at
the plant input, evaluated on the unit circle ``z = exp(j w Ts)``, ``0 < w <= pi / Ts``.

The loop is :mod:`.closed`'s, the controller's state-space form the Jacobian of its step
(:mod:`lqrdob_casadi.controllers.doblqr`) with ``r = 0``: the reference state ``e_r`` and ``r_prev``
are then autonomous (neither fed nor seen by ``x``) and drop out of every transfer function. What is
left is the observer state ``sigma`` (and ``u_prev`` with ``delay = 1``). For ``delay = 0``, since ``u + d_hat = K x``,

    sigma+ = sigma - (L (Phi - I) + L Gamma K) x,      u = -sigma + (K - L) x

(an integrator: the observer gives the loop integral action). For ``delay = 1``, with
``x_pred = Phi x + Gamma (u_prev + d_hat)`` and the applied control ``u_prev``,

    sigma+  = sigma - L (Phi - I) x - L Gamma (u_prev + sigma + L x)
    u_prev+ = K x_pred - sigma - L x,                   u_applied = u_prev.

The disturbances ``d`` (with ``u``) and ``w`` (through ``Dw``) are continuous signals: a sine
``exp(j w t)`` moves the sampled state by ``G(w) = (A - j w I)^-1 (Phi - exp(j w Ts) I) [B1, Dw]``
per sample (the exact integral of ``expm(A (Ts - t)) exp(j w t)`` over a sample), so their
transfer functions are those of the sampled states the simulator produces, not of a held input.
Sensor noise is a sampled sequence added to the measured ``x``.

With a fractional latency (``controller.fraction``) the plant is the one whose hold switches that
far into the sample (:func:`~lqrdob_casadi.loop.closed.sampled_plant`, the modified z-transform),
of state ``(x, u_old)``: ``P(z)`` and so ``L``, ``S``, ``T`` and every margin include it exactly,
and a continuous input moves ``x`` as before and ``u_old`` not at all.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg as sla

from ..model.axis import Axis
from .closed import loop_structure, sampled_plant

if TYPE_CHECKING:
    from ..controllers.base import Controller

__all__ = [
    "FrequencyResponse",
    "SampledLoop",
    "continuous_input",
    "default_frequencies",
    "sampled_loop",
]

# Below this |lambda(A) - j w| Ts the solve for G(w) divides a vanishing numerator (Phi - exp(j w Ts) I)
# by a vanishing A - j w I: the relative error grows as eps / (|lambda - j w| Ts), squared for a Jordan
# block (a double integrator), so 1e-4 keeps it below 1e-8. Those few frequencies use a block exponential.
_NEAR_EIGENVALUE = 1e-4


def default_frequencies(Ts: float, n: int = 1000, *, decades: float = 6.0) -> np.ndarray:
    """``n`` log-spaced frequencies (Hz) from ``decades`` below the Nyquist frequency up to it."""
    f_nyq = 0.5 / Ts
    return np.logspace(np.log10(f_nyq) - decades, np.log10(f_nyq), int(n))


def continuous_input(A: np.ndarray, Phi: np.ndarray, Bin: np.ndarray, Ts: float, f) -> np.ndarray:
    """The per-sample effect on ``x`` of a continuous input ``exp(j w t)`` entering through ``Bin``.

    Parameters
    ----------
    A : (n, n) array
        The continuous plant.
    Phi : (n, n) array
        ``expm(A Ts)``, its ZOH (passed in: the caller has it already).
    Bin : (n, m) array
        Where the continuous inputs enter.
    Ts : float
        Sample period, s.
    f : array_like
        Frequencies, Hz.

    Returns
    -------
    (N, n, m) complex array
        ``G(w) = exp(j w Ts) int_0^Ts expm((A - j w I) s) ds Bin``: the input ``exp(j w t)`` moves
        ``x_{k+1}`` by ``G(w) exp(j w k Ts)`` over sample ``k``.
    """
    f = np.atleast_1d(np.asarray(f, dtype=float))
    w = 2 * np.pi * f
    n = Phi.shape[0]
    ez = np.exp(1j * w * Ts)
    Aj = A[None, :, :] - 1j * w[:, None, None] * np.eye(n)
    lam = np.linalg.eigvals(A)
    near = np.min(np.abs(lam[None, :] - 1j * w[:, None]), axis=1) * Ts < _NEAR_EIGENVALUE
    G = np.empty((w.size, n, Bin.shape[1]), dtype=complex)
    ok = ~near
    if ok.any():
        num = (Phi[None, :, :] - ez[ok, None, None] * np.eye(n)) @ Bin
        G[ok] = np.linalg.solve(Aj[ok], num)
    for i in np.flatnonzero(near):  # at most a handful: w next to an eigenvalue of A on the j-axis
        m = Bin.shape[1]
        M = np.zeros((n + m, n + m), dtype=complex)
        M[:n, :n], M[:n, n:] = Aj[i], Bin
        G[i] = ez[i] * sla.expm(M * Ts)[:n, n:]
    return G


@dataclass(frozen=True, eq=False)
class FrequencyResponse:
    """Transfer functions of the sampled loop at the frequencies ``f`` (Hz).

    Attributes
    ----------
    f : (N,) array
        Frequencies, Hz (up to the Nyquist frequency ``1 / (2 Ts)``).
    L, S, T : (N,) complex arrays
        Loop gain at the plant input (``u_in = -L u_in``), ``1 / (1 + L)``, ``L / (1 + L)``.
    d_to_error : (N,) complex array
        Input disturbance ``d`` (continuous, entering with ``u``) to the position error ``C1 x`` at the samples.
    w_to_error : (N, nw) complex array
        Each channel of ``w`` (continuous, through ``Dw``) to the position error.
    noise_to_u : (N, nx) complex array
        Sensor noise on each measured state to the control at the plant input.
    """

    f: np.ndarray
    L: np.ndarray
    S: np.ndarray
    T: np.ndarray
    d_to_error: np.ndarray
    w_to_error: np.ndarray
    noise_to_u: np.ndarray


@dataclass(frozen=True, eq=False)
class SampledLoop:
    """The sampled loop's matrices: plant ZOH at ``F``, controller, and the loop broken at the plant input.

    Attributes
    ----------
    Ts : float
    delay : int
    A, Phi, Gamma : arrays
        The plant ``A1 + D2 F E1`` and its ZOH with ``B1``; with a fractional latency the ZOH is the
        plant's of state ``(x, u_old)`` (:func:`~lqrdob_casadi.loop.closed.sampled_plant`), ``A`` the
        continuous ``x``'s alone.
    Bin : (n, 1 + nw) array
        ``[B1, Dw]``: where the continuous ``d`` and ``w`` enter (zero rows for ``u_old``).
    C1 : (1, n) array
    Ac, Bc, Cc, Dc : arrays
        The controller (its step's Jacobian, :meth:`~lqrdob_casadi.controllers.base.Controller.state_space`).
    A_ol, B_ol, C_ol : arrays
        The open loop from the plant input to the controller output, state ``(x, c)``.
    A_cl : array
        The closed loop ``A_ol + B_ol C_ol``.
    fraction : float
        The controller's fractional latency (0: ``Phi`` is the plain ZOH).
    """

    Ts: float
    delay: int
    A: np.ndarray
    Phi: np.ndarray
    Gamma: np.ndarray
    Bin: np.ndarray
    C1: np.ndarray
    Ac: np.ndarray
    Bc: np.ndarray
    Cc: np.ndarray
    Dc: np.ndarray
    A_ol: np.ndarray
    B_ol: np.ndarray
    C_ol: np.ndarray
    A_cl: np.ndarray
    fraction: float = 0.0

    @property
    def nx(self) -> int:
        return self.Phi.shape[0]

    def _resolvent(self, M: np.ndarray, f: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """``(z I - M)^-1 rhs`` at ``z = exp(j 2 pi f Ts)``, batched over ``f``.

        ``rhs`` is ``(n, k)`` or ``(N, n, k)``.
        """
        z = np.exp(2j * np.pi * np.asarray(f, dtype=float) * self.Ts)
        n = M.shape[0]
        Z = z[:, None, None] * np.eye(n) - M
        if rhs.ndim == 2:
            rhs = np.broadcast_to(rhs, (z.size, *rhs.shape))
        return np.linalg.solve(Z, rhs)

    def loop_gain(self, f) -> np.ndarray:
        """``L(exp(j 2 pi f Ts))`` at the frequencies ``f`` (Hz): cheap, for root finding."""
        if np.ndim(f) == 0:  # one frequency (brentq's calls): a plain solve, without the batching
            z = np.exp(2j * np.pi * float(f) * self.Ts)
            n = self.A_ol.shape[0]
            return np.array([-(self.C_ol @ np.linalg.solve(z * np.eye(n) - self.A_ol, self.B_ol))[0, 0]])
        f = np.atleast_1d(np.asarray(f, dtype=float))
        X = self._resolvent(self.A_ol, f, self.B_ol.astype(complex))
        return -(self.C_ol @ X)[:, 0, 0]

    def position_controller(self, f) -> np.ndarray:
        """``K_eq = L / P1`` at the frequencies ``f`` (Hz): the controller as the position sees it.

        ``P1 = C1 (z I - Phi)^-1 Gamma`` is the sampled plant from ``u`` to the position; ``K_eq`` is
        the one-input controller ``u = -K_eq y`` that closes the same loop on the position alone (the
        controller's other measured states, its observer and its delay folded in): what a Bode plot of
        "the controller" beside the plant's shows, ``L = K_eq P1``.
        """
        f = np.atleast_1d(np.asarray(f, dtype=float))
        P1 = (self.C1 @ self._resolvent(self.Phi, f, self.Gamma.astype(complex)))[:, 0, 0]
        return self.loop_gain(f) / P1

    def continuous_input(self, f) -> np.ndarray:
        """``G(w) = exp(j w Ts) int_0^Ts expm((A - j w I) s) ds [B1, Dw]``, ``(N, nx, 1 + nw)``.

        The per-sample effect on ``x`` of a continuous input ``exp(j w t)`` through ``B1`` and ``Dw``.
        """
        n = self.A.shape[0]
        if n == self.nx:
            return continuous_input(self.A, self.Phi, self.Bin, self.Ts, f)
        G = continuous_input(self.A, self.Phi[:n, :n], self.Bin[:n], self.Ts, f)  # u_old: not moved
        return np.concatenate([G, np.zeros((G.shape[0], self.nx - n, G.shape[2]), dtype=complex)], axis=1)

    def loop_response(self, f) -> FrequencyResponse:
        """``L``, ``S`` and ``T`` at the frequencies ``f`` (Hz); the disturbance and noise entries are empty."""
        f = np.atleast_1d(np.asarray(f, dtype=float))
        Lg = self.loop_gain(f)
        S = 1.0 / (1.0 + Lg)
        empty = np.zeros((f.size, 0), dtype=complex)
        return FrequencyResponse(
            f=f, L=Lg, S=S, T=1.0 - S, d_to_error=np.zeros(f.size, dtype=complex), w_to_error=empty, noise_to_u=empty
        )

    def response(self, f) -> FrequencyResponse:
        """Every transfer function at the frequencies ``f`` (Hz), in two batched solves."""
        f = np.atleast_1d(np.asarray(f, dtype=float))
        Lg = self.loop_gain(f)
        S = 1.0 / (1.0 + Lg)
        nx, nc = self.nx, self.Ac.shape[0]
        G = self.continuous_input(f)
        # Closed-loop inputs: [B1, Dw] continuous at x, and the noise on the measured x.
        noise = np.vstack([self.Gamma @ self.Dc, self.Bc])
        rhs = np.concatenate(
            [
                np.concatenate([G, np.zeros((f.size, nc, G.shape[2]))], axis=1),
                np.broadcast_to(noise.astype(complex), (f.size, nx + nc, nx)),
            ],
            axis=2,
        )
        X = self._resolvent(self.A_cl, f, rhs)
        pos = np.hstack([self.C1, np.zeros((1, nc))])
        out_err = (pos @ X[:, :, : G.shape[2]])[:, 0, :]
        n_u = (self.C_ol @ X[:, :, G.shape[2] :])[:, 0, :] + self.Dc
        return FrequencyResponse(
            f=f,
            L=Lg,
            S=S,
            T=1.0 - S,
            d_to_error=out_err[:, 0],
            w_to_error=out_err[:, 1:],
            noise_to_u=n_u[:, : self.A.shape[0]],  # the measured states' (not u_old's, never measured)
        )


def sampled_loop(axis: Axis, controller: Controller, *, F: float = 0.0) -> SampledLoop:
    """The loop of ``controller`` around the ZOH of ``axis`` at uncertainty ``F``, broken at the plant input.

    The controller keeps its own (nominal) model; only the plant moves with ``F``: pass a perturbed
    :class:`~lqrdob_casadi.model.axis.Axis` to analyse another plant with the same controller.
    """
    A = axis.A(F)
    Phi, Gam = sampled_plant(A, axis.B1, controller)  # kept: a search analyses many controllers on a few plants
    # The one loop builder: the step's Jacobian (measured x -> u at the plant input) around the ZOH; the
    # states it does not read (a lag, a fractional latency's u_old) get zero columns in Bc, Dc, so
    # their sensor noise reaches nothing.
    n = Phi.shape[0]
    loop = loop_structure(controller, n)
    A_ol, B_ol, C_ol = loop.open_loop(Phi, Gam)
    Bin, C1 = np.hstack([axis.B1, axis.Dw]), axis.C1
    if n > axis.nx:  # u_old: no continuous input reaches it, the position does not read it
        Bin, C1 = np.vstack([Bin, np.zeros((n - axis.nx, Bin.shape[1]))]), np.hstack([C1, np.zeros((1, n - axis.nx))])
    return SampledLoop(
        Ts=controller.Ts,
        delay=controller.delay,
        A=A,
        Phi=Phi,
        Gamma=Gam,
        Bin=Bin,
        C1=C1,
        Ac=loop.Ac,
        Bc=loop.Bc,
        Cc=loop.Cc,
        Dc=loop.Dc,
        A_ol=A_ol,
        B_ol=B_ol,
        C_ol=C_ol,
        A_cl=loop.close(Phi, Gam),
        fraction=controller.fraction,
    )
