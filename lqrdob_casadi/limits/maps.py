"""The closed-loop maps of the parameterised loop, ``T = T1 + T2 Q T3``, at any point ``zeta``.

With the estimation error ``eps = xp - xh`` the loop around the centre (:mod:`.plant`) is::

    xp+  = (A + B F) xp - B F eps + B v + b          b: what a disturbance adds over the sample
    eps+ = (A + H C) eps + b + H n
    z = Cz xp,   u = F xp - F eps + v,   e = C eps + n

so ``T3`` (to the innovation ``e``) is ``C (zeta I - A - H C)^-1 (b, H) + (0, I)`` and ``T2`` (from
``v``) is ``(Cz, F) (zeta I - A - B F)^-1 B + (0, 1)``. The sensitivity at the plant input is the
map from a disturbance added to the applied control to the applied control with it.
"""

from __future__ import annotations

import numpy as np

from .plant import Centre

__all__ = ["Maps", "OUTPUTS"]

OUTPUTS = ("z", "u", "S")  # the position, the computed control, the applied control under an input disturbance


def _resolvent(M: np.ndarray, zeta: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``(zeta I - M)^-1 rhs`` for each ``zeta`` (``(N,)``); ``rhs`` ``(n, k)`` or ``(N, n, k)``."""
    n = M.shape[0]
    Z = zeta[:, None, None] * np.eye(n) - M
    if rhs.ndim == 2:
        rhs = np.broadcast_to(rhs, (zeta.size, *rhs.shape))
    return np.linalg.solve(Z, rhs.astype(complex))


class Maps:
    """``T1``, ``T2``, ``T3`` of the parameterised loop around ``centre``."""

    def __init__(self, centre: Centre):
        self.c = centre
        p = centre.plant
        row, direct = p.u_applied
        self._row, self._direct = row, direct

    def t2(self, zeta) -> np.ndarray:
        """``(N, 3)``: from ``v`` to ``z``, ``u`` and the applied control."""
        c, p = self.c, self.c.plant
        zeta = np.atleast_1d(np.asarray(zeta, dtype=complex))
        X = _resolvent(c.Ar, zeta, p.B)[:, :, 0]  # (N, n)
        z = X @ p.Cz[0]
        u = X @ c.F[0] + 1.0
        s = X @ self._row[0] + self._direct * u
        return np.column_stack([z, u, s])

    def t3(self, zeta, b: np.ndarray) -> np.ndarray:
        """``(N, ny)``: from the per-sample input ``b`` (``(n,)``, or ``(N, n)`` one per point) to ``e``."""
        c, p = self.c, self.c.plant
        zeta = np.atleast_1d(np.asarray(zeta, dtype=complex))
        rhs = b[:, :, None] if b.ndim == 2 else b[:, None]
        E = _resolvent(c.Ae, zeta, rhs)[:, :, 0]
        return E @ p.C.T

    def t3_noise(self, zeta) -> np.ndarray:
        """``(N, ny, ny)``: from each sensor's noise (last axis) to each channel of ``e``."""
        c, p = self.c, self.c.plant
        zeta = np.atleast_1d(np.asarray(zeta, dtype=complex))
        E = _resolvent(c.Ae, zeta, c.H)
        return p.C[None] @ E + np.eye(p.ny)[None]

    def t1(self, zeta, b: np.ndarray) -> np.ndarray:
        """``(N, 3)``: the centre's own map from the per-sample input ``b`` to ``z``, ``u``, applied control."""
        c, p = self.c, self.c.plant
        zeta = np.atleast_1d(np.asarray(zeta, dtype=complex))
        rhs = b[:, :, None] if b.ndim == 2 else b[:, None]
        eps = _resolvent(c.Ae, zeta, rhs)
        xp = _resolvent(c.Ar, zeta, (rhs if rhs.ndim == 3 else np.broadcast_to(rhs, eps.shape)) - p.B @ c.F @ eps)
        xp, eps = xp[:, :, 0], eps[:, :, 0]
        z = xp @ p.Cz[0]
        u = xp @ c.F[0] - eps @ c.F[0]
        s = xp @ self._row[0] + self._direct * u
        return np.column_stack([z, u, s])

    def t1_noise(self, zeta) -> np.ndarray:
        """``(N, 3, ny)``: the centre's map from each sensor's noise to ``z``, ``u``, applied control."""
        c, p = self.c, self.c.plant
        zeta = np.atleast_1d(np.asarray(zeta, dtype=complex))
        eps = _resolvent(c.Ae, zeta, c.H)  # (N, n, ny)
        xp = _resolvent(c.Ar, zeta, -p.B @ c.F @ eps)
        z = np.einsum("i,nij->nj", p.Cz[0], xp)
        u = np.einsum("i,nij->nj", c.F[0], xp - eps)
        s = np.einsum("i,nij->nj", self._row[0], xp) + self._direct * u
        return np.stack([z, u, s], axis=1)

    def sensitivity(self, zeta) -> tuple[np.ndarray, np.ndarray]:
        """``(S1, S23)``: ``S = S1 + sum_ch S23[:, ch] Q_ch`` at the plant input, ``(N,)`` and ``(N, ny)``."""
        b = self.c.plant.b_in[:, 0]
        S1 = 1.0 + self.t1(zeta, b)[:, 2]
        S23 = self.t2(zeta)[:, 2:3] * self.t3(zeta, b)
        return S1, S23
