"""Exact zero-order-hold sampling of a plant and of a quadratic cost (numpy/scipy only).

A design, its certificates, its margins and its comparisons sample the same plant at the same
``Ts`` many times; :func:`zoh` computes each ``(A, B, Ts)`` once and keeps it (:data:`SAMPLED`), and
returns read-only arrays, so no caller can change what the next one gets.

A latency of ``d = n + f`` samples (``[loop] delay``, ``n`` whole, ``0 <= f < 1``) is split by
:func:`split_delay`: the controller holds the whole part in its state (``u_prev``), and the fraction
is the plant's: the held input switches ``f Ts`` into each sample, from the previous ``u_in`` to the
new one. :func:`zoh_late` samples that plant exactly (the modified z-transform, Franklin, Powell and
Workman, *Digital Control of Dynamic Systems*, 3rd ed.; Astrom and Wittenmark, *Computer-Controlled
Systems*, 3rd ed., ch. 2, sampling a system with a time delay): over ``[t_k, t_k + f Ts)`` the plant sees
``u_old`` and over the rest ``u_in``, so with the state ``(x, u_old)``

    x+     = Phi x + Gamma_1 u_old + Gamma_0 u_in,      u_old+ = u_in
    Gamma_0 = int_0^{(1-f) Ts} expm(A s) ds B,          Gamma_1 = expm(A (1-f) Ts) int_0^{f Ts} expm(A s) ds B

(``Gamma_0 + Gamma_1 = Gamma``: a constant input sees no latency).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg as sla

from .._cache import Cache

__all__ = ["HELD_MAX", "SAMPLED", "split_delay", "zoh", "zoh_cost", "zoh_late"]

SAMPLED: Cache[tuple[np.ndarray, np.ndarray]] = Cache("ZOH of the plants", 256)


def zoh(A: np.ndarray, B: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretization ``(Phi, Gamma)`` of ``x' = A x + B u`` at period ``Ts``.

    Parameters
    ----------
    A : (n, n) array
    B : (n, m) array
    Ts : float
        Sample period in seconds.

    Returns
    -------
    Phi : (n, n) array
        ``expm(A Ts)``.
    Gamma : (n, m) array
        ``int_0^Ts expm(A s) ds B``.
    """
    A, B = np.ascontiguousarray(A, dtype=float), np.ascontiguousarray(B, dtype=float)
    return SAMPLED.get((A.shape, B.shape, A.tobytes(), B.tobytes(), float(Ts)), lambda: _zoh(A, B, Ts))


def _zoh(A: np.ndarray, B: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = sla.expm(M * Ts)
    E.setflags(write=False)  # Phi and Gamma are views of it, as they always were (a copy changes BLAS's sums)
    return E[:n, :n], E[:n, n:]


HELD_MAX = 1  # whole samples a controller holds in its state (u_prev); the rest is the plant's hold


def split_delay(delay: float) -> tuple[int, float]:
    """``(n, f)`` of a latency of ``delay = n + f`` samples: ``n`` whole (at most :data:`HELD_MAX`), ``f``
    the rest, ``0 <= f < 1`` (``f = 1`` only past ``HELD_MAX``: a latency of 2 is ``(1, 1.0)``).

    A latency of 0 or 1 gives ``f = 0.0`` exactly, so a whole-sample latency takes the same paths,
    with the same numbers, as it always did.
    """
    n = min(math.floor(delay), HELD_MAX)
    return int(n), float(delay - n)


def zoh_late(A: np.ndarray, B: np.ndarray, Ts: float, fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH of ``x' = A x + B u`` whose held input switches ``fraction * Ts`` into each sample.

    Parameters
    ----------
    A : (n, n) array
    B : (n, m) array
    Ts : float
        Sample period in seconds.
    fraction : float
        ``f`` in ``[0, 1]``: the part of the latency the controller does not hold (:func:`split_delay`).

    Returns
    -------
    Phi, Gamma : arrays
        :func:`zoh`'s for ``f = 0``; else the plant with state ``(x, u_old)``, ``(n + m, n + m)`` and
        ``(n + m, m)``: ``[[Phi, Gamma_1], [0, 0]]`` and ``[[Gamma_0], [I]]`` (the module's docstring).
    """
    if fraction == 0.0:
        return zoh(A, B, Ts)
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"fraction: expected a number in [0, 1], got {fraction!r}")
    A, B = np.ascontiguousarray(A, dtype=float), np.ascontiguousarray(B, dtype=float)
    key = ("late", A.shape, B.shape, A.tobytes(), B.tobytes(), float(Ts), float(fraction))
    return SAMPLED.get(key, lambda: _zoh_late(A, B, Ts, fraction))


def _zoh_late(A: np.ndarray, B: np.ndarray, Ts: float, f: float) -> tuple[np.ndarray, np.ndarray]:
    n, m = B.shape
    _, Gamma_head = _zoh(A, B, f * Ts)  # [t_k, t_k + f Ts): u_old held
    Phi_tail, Gamma_0 = _zoh(A, B, (1.0 - f) * Ts)  # the rest: u_in held (f = 1: none, Gamma_0 = 0)
    Phi_a = np.zeros((n + m, n + m))
    Phi_a[:n, :n] = _zoh(A, B, Ts)[0]  # expm(A Ts), as the undelayed plant's
    Phi_a[:n, n:] = Phi_tail @ Gamma_head
    Gamma_a = np.vstack([Gamma_0, np.eye(m)])
    for M in (Phi_a, Gamma_a):
        M.setflags(write=False)
    return Phi_a, Gamma_a


def zoh_cost(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, Ts: float):
    """Sample the cost ``int x'Q x + u'R u dt`` exactly for a ZOH input (Van Loan's method).

    Returns ``(Qd, Rd, Nd)`` such that, over one period with ``u`` held,
    ``int_0^Ts (x'Q x + u'R u) dt = x_k'Qd x_k + 2 x_k'Nd u_k + u_k'Rd u_k``. A discrete LQR with these
    weights minimises the continuous cost over all piecewise-constant inputs: the sampled-data
    optimum, not an approximation of it.
    """
    n, m = B.shape
    Ab = np.zeros((n + m, n + m))
    Ab[:n, :n] = A
    Ab[:n, n:] = B
    Wb = sla.block_diag(Q, R)
    H = np.zeros((2 * (n + m), 2 * (n + m)))
    H[: n + m, : n + m] = -Ab.T
    H[: n + m, n + m :] = Wb
    H[n + m :, n + m :] = Ab
    E = sla.expm(H * Ts)
    Phi = E[n + m :, n + m :]
    Wd = Phi.T @ E[: n + m, n + m :]
    Wd = (Wd + Wd.T) / 2
    return Wd[:n, :n], Wd[n:, n:], Wd[:n, n:]
