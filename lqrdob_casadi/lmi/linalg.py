"""The small matrix helpers the design's steps share: symmetric part, PSD square root, the Jacobi-scaled sign test."""

from __future__ import annotations

import numpy as np

__all__ = ["sym", "psd_sqrt", "jacobi_max_eig"]


def sym(M) -> np.ndarray:
    """The symmetric part ``(M + M') / 2``."""
    M = np.asarray(M, dtype=float)
    return (M + M.T) / 2


def psd_sqrt(M) -> np.ndarray:
    """The PSD square root of the symmetric part of ``M`` (negative eigenvalues of rounding clipped to 0)."""
    w, V = np.linalg.eigh(sym(M))
    return (V * np.sqrt(np.clip(w, 0.0, None))) @ V.T


def jacobi_max_eig(M) -> float:
    """The largest eigenvalue of ``D M D``, ``D = diag(|M_ii|)^-1/2``: the sign test without the user's units.

    ``D M D`` is a congruence of ``M``, so every eigenvalue keeps its sign; the scaling makes the
    diagonal one, so the margin is relative to the matrix's own scale rather than to its largest entry.
    A zero diagonal entry already rules out definiteness; its unit scale lets the eigenvalue say so.
    """
    M = sym(M)
    d = np.abs(np.diag(M))
    D = 1.0 / np.sqrt(np.where(d > 0, d, 1.0))
    return float(np.linalg.eigvalsh(M * D[:, None] * D[None, :]).max())
