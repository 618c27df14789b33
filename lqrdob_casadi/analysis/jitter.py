"""Residual jitter predicted from the spectrum and the sampled loop (used by :mod:`lqrdob_casadi.tuning.rule`).

**Prediction.** With the disturbances of kind ``psd`` (:class:`~lqrdob_casadi.model.scenario.spectrum.Spectrum`,
a sum of sinusoids ``P_k`` at ``f_k``) and sensor noise ``N = diag(std^2)`` at the samples (white; a
differenced speed makes it a moving average, :mod:`~lqrdob_casadi.model.scenario.noise`, whose
``e_k-1`` joins the Lyapunov state), the stationary variance of the position ``C1 x`` at the samples is

    var = sum_k P_k |H_d(f_k)|^2  +  (the same for w)  +  trace(Cp Sigma Cp'),
    Sigma = A_cl Sigma A_cl' + Bn N Bn'      (discrete Lyapunov: the noise part, exact, no grid)

with ``H_d`` the transfer function from the continuous ``d`` to the sampled position
(:meth:`~lqrdob_casadi.loop.frequency.SampledLoop.continuous_input`, exact over the sample),
which is ``|S|``-shaped: ``H_d = S P_d``. For the floor this is the discrete form of
``int |S|^2 |P_d|^2 PSD df``, and it is exact for the process the simulator is fed (the spectrum's
module says why). The control's variance comes the same way.

**The record, from rest** (:func:`record_residual`, what the scenario's protocol measures: the loop
at rest when the disturbance starts, the rms over ``settle <= t <= duration``). A component ``P``
at ``zeta = e^(j w Ts)`` with per-sample input ``g`` drives the loop ``z+ = A z + g zeta^k`` from
``z_0 = 0``; over its random phase the mean square of ``y = c z`` is ``P |y_k|^2``. In the frame
that turns with the component the loop is time-invariant, so the record's sum of ``|y_k|^2`` is a
Gramian over the record's samples at the state the record starts from, taken by doubling: no
simulation, no truncation, and no split into a steady state and a transient, which for an
internal model a few ``1e-6`` from the unit circle are each ``1e5`` times the response and cancel.
The sensor noise enters stationary (its transient only lowers the record), as in the convex limit
(:mod:`lqrdob_casadi.limits.record`), which computes the same quantity in the Youla parameter: the
two agree on the limit's own controller (``tests/test_record_residual.py``).

"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from .._cache import Cache
from ..errors import ConfigError
from ..loop.frequency import SampledLoop, sampled_loop
from ..model.scenario import Scenario
from ..model.scenario.noise import SensorNoise
from ..model.scenario.spectrum import check_spectral, spectral_sources

__all__ = ["JitterPrediction", "predict_jitter", "record_residual", "shared_input_loop"]


@dataclass(frozen=True)
class JitterPrediction:
    """Predicted stationary rms of the position (rad) and the control (V), and the parts of the former.

    ``residual_parts`` maps ``"d"``, ``"w"`` and ``"noise"`` to their rms contributions (they add in
    squares). ``record_rms``, where asked for, is the residual over the protocol's record from rest
    (:func:`record_residual`): the stationary one charged for what has not converged by then.
    """

    residual_rms: float
    u_rms: float
    residual_parts: dict
    record_rms: float | None = None


INPUTS: Cache[np.ndarray] = Cache("disturbance inputs of the sampled plants", 16)


def _continuous_input(loop: SampledLoop, f: np.ndarray) -> np.ndarray:
    """``loop.continuous_input(f)``, kept by plant and frequencies: it does not depend on the controller.

    Near a lightly damped plant mode every frequency costs a block exponential, and a tuning
    search analyses dozens of controllers around the same plant on the same grid.
    """
    f = np.atleast_1d(np.asarray(f, dtype=float))
    key = (loop.A.tobytes(), loop.Bin.tobytes(), loop.Ts, f.tobytes())
    return INPUTS.get(key, lambda: SampledLoop.continuous_input(loop, f))


@dataclass(frozen=True, eq=False)
class _SharedInputLoop(SampledLoop):
    """A :class:`SampledLoop` whose plant-only ``continuous_input`` is computed once per plant and grid."""

    def continuous_input(self, f) -> np.ndarray:
        return _continuous_input(self, f)


def shared_input_loop(axis, controller) -> SampledLoop:
    """:func:`sampled_loop`, with the controller-independent input response shared between controllers."""
    loop = sampled_loop(axis, controller)
    return _SharedInputLoop(**{f.name: getattr(loop, f.name) for f in dataclasses.fields(loop)})


def _responses(loop: SampledLoop, f: np.ndarray):
    """``(position, control)`` per unit continuous input, ``(N, 1 + nw)`` each, at ``f`` (Hz)."""
    G = _continuous_input(loop, f)
    nc = loop.Ac.shape[0]
    rhs = np.concatenate([G, np.zeros((f.size, nc, G.shape[2]))], axis=1)
    X = loop._resolvent(loop.A_cl, f, rhs)
    pos = np.hstack([loop.C1, np.zeros((1, nc))])
    return (pos @ X)[:, 0, :], (loop.C_ol @ X)[:, 0, :]


def _spectral_variance(loop: SampledLoop, sources) -> tuple[float, float]:
    """Variance of position and control from ``sources``: ``(Spectrum, column weights over [d, w...])``."""
    vz = vu = 0.0
    for spec, weights in sources:
        if spec.frequencies.size == 0:
            continue
        Hz, Hu = _responses(loop, spec.frequencies)
        vz += float(np.sum(spec.power * np.abs(Hz @ weights) ** 2))
        vu += float(np.sum(spec.power * np.abs(Hu @ weights) ** 2))
    return vz, vu


def _stationary_covariance(A: np.ndarray, W: np.ndarray) -> np.ndarray:
    """``Sigma = A Sigma A' + W`` on the balanced ``A``: the loop's states differ by orders of magnitude in
    scale (rad, V, V s), which alone makes the Kronecker system look singular to LAPACK."""
    Ab, (sc, _perm) = sla.matrix_balance(A, permute=False, separate=True)
    Tinv = 1.0 / sc
    Sb = sla.solve_discrete_lyapunov(Ab, (Tinv[:, None] * W) * Tinv[None, :])
    return (sc[:, None] * Sb) * sc[None, :]


def noise_covariance(A_cl, Bn, Cp, C_ol, Dc, G0, G1) -> tuple[np.ndarray, np.ndarray]:
    """Covariances of the outputs ``Cp z`` and of the control from the noise ``n_k = G0 e_k + G1 e_k-1``.

    The loop ``z+ = A_cl z + Bn n``, ``u = C_ol z + Dc n`` (``e`` unit white): for one axis and for
    several (block-diagonal ``G0, G1``, :func:`lqrdob_casadi.analysis.tiptilt.predict_tip_tilt`).
    """
    if not np.any(G1):  # white: z+ = A_cl z + Bn n
        N = G0 @ G0.T
        Sigma = _stationary_covariance(A_cl, Bn @ N @ Bn.T)
        # z_k depends on the noise up to k-1 only, so the direct term adds without a cross term.
        return Cp @ Sigma @ Cp.T, C_ol @ Sigma @ C_ol.T + Dc @ N @ Dc.T
    # A moving average: the state (z_k, e_k-1), z+ = A_cl z + Bn G1 e_k-1 + Bn G0 e_k, e+ = e_k.
    n, ne = A_cl.shape[0], G0.shape[1]
    A = np.block([[A_cl, Bn @ G1], [np.zeros((ne, n + ne))]])
    B = np.vstack([Bn @ G0, np.eye(ne)])
    Sigma = _stationary_covariance(A, B @ B.T)
    Cz = np.hstack([Cp, np.zeros((Cp.shape[0], ne))])
    # u_k = C_ol z_k + Dc G1 e_k-1 + Dc G0 e_k, the last independent of the state.
    Cu = np.hstack([C_ol, Dc @ G1])
    Du = Dc @ G0
    return Cz @ Sigma @ Cz.T, Cu @ Sigma @ Cu.T + Du @ Du.T


def _noise_variance(loop: SampledLoop, noise: SensorNoise) -> tuple[float, float]:
    """Variance of position and control from the sensor noise ``n_k = G0 e_k + G1 e_k-1``."""
    G0, G1 = noise.moving_average()
    # u = Cc c + Dc (x + n): the noise reaches the plant through Gamma Dc and the controller through Bc.
    Bn = np.vstack([loop.Gamma @ loop.Dc, loop.Bc])
    Cp = np.hstack([loop.C1, np.zeros((1, loop.Ac.shape[0]))])
    Vz, Vu = noise_covariance(loop.A_cl, Bn, Cp, loop.C_ol, loop.Dc, G0, G1)
    return float(Vz[0, 0]), float(Vu[0, 0])


def _check_whole_latency(loop: SampledLoop) -> None:
    """The sensor-noise model reads the plant's own states: a fractional latency's ``u_old`` is not one yet."""
    if loop.fraction:
        raise ConfigError(
            "[loop] delay: the jitter prediction models a whole-sample latency (0 or 1); "
            f"got one with a fraction of {loop.fraction:g} sample: use 0 or 1 for jitter, or analyze/simulate"
        )


def predict_jitter(loop: SampledLoop, scenario: Scenario) -> JitterPrediction:
    """The stationary residual and control rms of ``loop`` under ``scenario``'s spectra and noise."""
    check_spectral(scenario)
    _check_whole_latency(loop)
    nw = loop.Bin.shape[1] - 1
    vz_d, vu_d = _spectral_variance(loop, spectral_sources(scenario, nw, "d"))
    vz_w, vu_w = _spectral_variance(loop, spectral_sources(scenario, nw, "w"))
    vz_n = vu_n = 0.0
    # A closed-loop pole within 1e-9 of the unit circle makes the Lyapunov solve meaningless: call it unbounded.
    if scenario.has_noise and np.max(np.abs(np.linalg.eigvals(loop.A_cl))) < 1 - 1e-9:
        vz_n, vu_n = _noise_variance(loop, scenario.sensor_noise(loop.Ts, loop.A, loop.Bin[:, :1], loop.C1))
    elif scenario.has_noise:
        vz_n = vu_n = math.inf
    parts = {"d": math.sqrt(vz_d), "w": math.sqrt(vz_w), "noise": math.sqrt(vz_n)}
    return JitterPrediction(math.sqrt(vz_d + vz_w + vz_n), math.sqrt(vu_d + vu_w + vu_n), parts)


BLOCK = 128  # samples the record's recursion advances at once (:func:`_record_mean_squares`)


def _record_mean_squares(A, g, zeta, c, k0: int, k1: int) -> np.ndarray:
    """Each component's mean of ``|y_k|^2`` over ``k0 <= k < k1``, ``y = c z`` from rest (module docstring).

    In the frame that turns with the component, ``w_k = conj(zeta)^k z_k``, the loop is the
    time-invariant ``x+ = M x``, ``x = (w, 1)``, ``M = [[conj(zeta) A, conj(zeta) g], [0, 1]]``, and
    ``|y_k| = |c w_k|``. The recursion advances :data:`BLOCK` samples at a time (``M^BLOCK``) and
    reads the block's outputs from the rows ``(c, 0) M^j``, ``j < BLOCK``: a forward recursion, so
    every term is the loop's actual response. Closed forms (a steady state and a transient, or a
    Gramian by repeated squaring) cancel terms ``1 / |zeta - p|`` times the response for an
    internal-model pole ``p`` a few ``1e-6`` from the line and lose the answer to rounding.
    """
    N, n = g.shape
    rot = np.conj(zeta)[:, None, None]
    M = np.zeros((N, n + 1, n + 1), dtype=complex)
    M[:, :n, :n] = rot * A
    M[:, :n, n] = rot[:, :, 0] * g
    M[:, n, n] = 1.0
    rows = np.empty((N, BLOCK, n + 1), dtype=complex)  # (c, 0) M^j
    rows[:, 0] = np.concatenate([c, [0.0]])
    for j in range(1, BLOCK):
        rows[:, j] = np.einsum("ni,nij->nj", rows[:, j - 1], M)
    step = np.linalg.matrix_power(M, BLOCK)
    x = np.zeros((N, n + 1, 1), dtype=complex)
    x[:, n, 0] = 1.0
    total = np.zeros(N)
    for start in range(0, k1, BLOCK):
        lo, hi = max(k0 - start, 0), min(k1 - start, BLOCK)
        if lo < hi:
            y = (rows[:, lo:hi] @ x)[:, :, 0]
            total += np.sum(y.real**2 + y.imag**2, axis=1)
        x = step @ x
    return total / (k1 - k0)


def record_residual(loop: SampledLoop, scenario: Scenario, settle: float) -> float:
    """The position's rms over the protocol's record (``settle`` s to the end, from rest), rad.

    The mean over the spectral components' random phases, exact (the module docstring), plus the
    sensor noise's stationary variance. ``inf`` for a loop that is not stable.
    """
    check_spectral(scenario)
    _check_whole_latency(loop)
    if np.max(np.abs(np.linalg.eigvals(loop.A_cl))) >= 1 - 1e-9:
        return math.inf
    Ts = loop.Ts
    k0 = math.ceil(settle / Ts - 1e-9)
    k1 = math.floor(scenario.duration / Ts + 1e-9) + 1
    nw, nc = loop.Bin.shape[1] - 1, loop.Ac.shape[0]
    c = np.concatenate([loop.C1[0], np.zeros(nc)])
    var = 0.0
    for which in ("d", "w"):
        for spec, weights in spectral_sources(scenario, nw, which):
            if spec.frequencies.size == 0:
                continue
            f = spec.frequencies
            G = _continuous_input(loop, f) @ weights  # (N, nx): the plant's per-sample input
            g = np.concatenate([G, np.zeros((f.size, nc))], axis=1)
            zeta = np.exp(2j * np.pi * f * Ts)
            var += float(np.sum(spec.power * _record_mean_squares(loop.A_cl, g, zeta, c, k0, k1)))
    if scenario.has_noise:
        var += _noise_variance(loop, scenario.sensor_noise(Ts, loop.A, loop.Bin[:, :1], loop.C1))[0]
    return math.sqrt(var)
