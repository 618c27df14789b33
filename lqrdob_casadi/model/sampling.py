"""Exact zero-order-hold sampling of a plant and of a quadratic cost (numpy/scipy only).

A design, its certificates, its margins and its comparisons sample the same plant at the same
``Ts`` many times; :func:`zoh` computes each ``(A, B, Ts)`` once and keeps it (:data:`SAMPLED`), and
returns read-only arrays, so no caller can change what the next one gets.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from .._cache import Cache

__all__ = ["SAMPLED", "zoh", "zoh_cost"]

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
