"""The digits every number of the controller is given: the same on every machine.

The design's numbers are functions of the config computed in double precision, and the last one or
two bits of a matrix exponential, a Riccati or a least-squares solve follow the machine's BLAS
kernel (fused multiply-adds or not, the order of a sum). Every number the controller runs with is
therefore rounded to ``SIGNIFICANT`` significant decimal digits where it is made, a thousand times
the reach of that rounding noise (the design's gains agree to about 1e-15 across kernels,
docs/design.md), so the same config gives the same bits and the same generated C on every machine;
the exception is a value that falls within 1e-15 of a rounding boundary, about one number in a
thousand, which then differs in its twelfth digit, still far below anything the loop can feel. The
certificates are checked on the rounded numbers, which are the ones that run.

A number that is the sum of rounded ones is formed from them here, exactly rounded (``fsum``), and
not rounded on its own: ``Phi_r M_r = M_r + (Phi_r - I) M_r`` differs from ``M_r`` by 1e-8 on the
paper's axis, and two independent roundings would lose that difference.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["SIGNIFICANT", "significant", "exact_affine"]

SIGNIFICANT = 12


def significant(M, digits: int = SIGNIFICANT) -> np.ndarray:
    """``M`` rounded elementwise to ``digits`` significant decimal digits (correctly rounded, so exact)."""
    A = np.asarray(M, dtype=float)
    flat = [float(f"{x:.{digits - 1}e}") if np.isfinite(x) else float(x) for x in A.ravel()]
    return np.array(flat, dtype=float).reshape(A.shape)


def exact_affine(c: np.ndarray, A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``c + A x``, each entry an exactly rounded sum of exactly rounded products: no BLAS, the same bits anywhere."""
    A = np.atleast_2d(np.asarray(A, dtype=float))
    x = np.asarray(x, dtype=float).reshape(A.shape[1], -1)
    c = np.asarray(c, dtype=float).reshape(A.shape[0], x.shape[1])
    out = np.empty(c.shape)
    for i in range(c.shape[0]):
        for j in range(c.shape[1]):
            out[i, j] = math.fsum([float(c[i, j]), *(float(A[i, k]) * float(x[k, j]) for k in range(A.shape[1]))])
    return out
