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

A solve too ill-conditioned for the rounding noise to stay below those digits (the spectrum step's
bumpless start, a least-squares problem whose normal equations have a condition number of 1e13) is
solved in exact rational arithmetic from its double data (:func:`rational`, :func:`rational_solve`):
the exact solution of the problem as stated, rounded once, owes nothing to the kernel.

An entry that is zero in exact arithmetic (the speed of the reference model's equilibrium ``M_r``,
a row of ``Phi - I`` the plant's lag does not couple) comes out of the computation as round-off,
``-5.7e-13`` on one kernel and ``-6.0e-13`` on another, which rounding to significant digits keeps:
:func:`controller_digits` sets such an entry to exactly 0 before it rounds (:data:`ZERO_BELOW`).
"""

from __future__ import annotations

import math
import operator
from fractions import Fraction

import numpy as np

__all__ = [
    "SIGNIFICANT",
    "ZERO_BELOW",
    "significant",
    "without_roundoff",
    "controller_digits",
    "exact_affine",
    "rational",
    "rational_solve",
    "rational_gram",
    "dyadic",
    "nearest_float",
]

SIGNIFICANT = 12
# An entry at most this fraction of its matrix's largest is round-off, and is set to exactly 0. The
# round-off of an entry that cancels to zero is a small multiple of eps times the size of the terms
# that cancelled, which are of the matrix's scale: across the 720 axes of benchmarks/mirror_grid.py
# it reaches 404 eps of the largest entry (Phi - I [2, 0] of a lagged axis; M_r [1], 262 eps), while
# the smallest true entry of any of those matrices is 8.8e6 eps of it (2e-9, Phi_r - I [0, 2]).
# 4096 eps (9.1e-13, about the 1e-12 of SIGNIFICANT digits) is ten times the worst round-off and
# four decades below the smallest true entry; the largest magnitude is the norm because it is exact
# (no BLAS sum), so the threshold is the same on every machine too.
ZERO_BELOW = 4096 * float(np.finfo(float).eps)


def significant(M, digits: int = SIGNIFICANT) -> np.ndarray:
    """``M`` rounded elementwise to ``digits`` significant decimal digits (correctly rounded, so exact)."""
    A = np.asarray(M, dtype=float)
    flat = [float(f"{x:.{digits - 1}e}") if np.isfinite(x) else float(x) for x in A.ravel()]
    return np.array(flat, dtype=float).reshape(A.shape)


def without_roundoff(M) -> np.ndarray:
    """``M`` with every entry of magnitude at most ``ZERO_BELOW * max|M|`` set to exactly ``+0.0``.

    Parameters
    ----------
    M : array_like
        A matrix (or vector) of the controller; a non-finite entry is kept, and not counted in the scale.

    Returns
    -------
    ndarray
        A float copy of ``M``; a zero's sign is dropped too, since it is as much round-off as the
        entry (``-0.0`` prints as ``-0.0`` in C).
    """
    A = np.asarray(M, dtype=float)
    finite = np.isfinite(A)
    if not finite.any():  # empty, or nothing to measure a scale by: left as it is, for the caller to refuse
        return A.copy()
    scale = float(np.max(np.abs(A[finite])))
    return np.where(finite & (np.abs(A) <= ZERO_BELOW * scale), 0.0, A)


def controller_digits(M) -> np.ndarray:
    """``M`` as the controller runs it: :func:`without_roundoff`, then :func:`significant` digits.

    Parameters
    ----------
    M : array_like
        A matrix (or vector) of the controller's numbers, one scale: a gain, a sampled matrix, the
        bumpless start's ``Gamma^+ (Phi - I)``. Not a vector of unrelated numbers (bounds of
        different states), where the largest says nothing of the others' round-off.

    Returns
    -------
    ndarray
        The same bits on every machine, but for a value within 1e-15 of a rounding boundary.
    """
    return significant(without_roundoff(M))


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


def rational(M) -> np.ndarray:
    """``M``'s entries as the exact rationals their doubles are (an object array of ``Fraction``).

    Sums and products of such arrays (``@`` included: numpy runs it in Python's arithmetic for
    objects, never in BLAS) are exact, so they are the same on every machine.
    """
    A = np.asarray(M, dtype=float)
    return np.array([Fraction(float(x)) for x in A.ravel()], dtype=object).reshape(A.shape)


def dyadic(M) -> tuple[np.ndarray, int]:
    """``(N, d)`` with ``M = N / d`` exactly: ``N`` an object array of Python ints, ``d`` a power of two.

    Every double is an integer over a power of two, so a whole matrix is one over the largest:
    products and sums of such matrices are integer ones (``@`` on object arrays, in Python's
    arithmetic, no BLAS), exact and far faster than a ``Fraction`` normalised at every operation.
    """
    A = np.asarray(M, dtype=float)
    ratios = [float(x).as_integer_ratio() for x in A.ravel()]
    d = max((q for _, q in ratios), default=1)
    return np.array([p * (d // q) for p, q in ratios], dtype=object).reshape(A.shape), d


def rational_gram(A, B) -> np.ndarray:
    """``A' B`` of two double matrices, exactly (an object array of ``Fraction``).

    What ``rational(A).T @ rational(B)`` is, in integer dot products: a tall matrix's Gram matrix
    (the bumpless start's 500 rows) without a rational normalisation at every sum.
    """
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    ca = [dyadic(A[:, i]) for i in range(A.shape[1])]  # each column over its own power of two
    cb = [dyadic(B[:, j]) for j in range(B.shape[1])]
    out = np.empty((A.shape[1], B.shape[1]), dtype=object)
    for i, (x, dx) in enumerate(ca):
        for j, (y, dy) in enumerate(cb):
            out[i, j] = Fraction(sum(map(operator.mul, x, y)), dx * dy)
    return out


def nearest_float(Q) -> np.ndarray:
    """The double nearest each exact entry of ``Q`` (``float`` of a ``Fraction`` is correctly rounded)."""
    A = np.asarray(Q, dtype=object)
    return np.array([float(x) for x in A.ravel()], dtype=float).reshape(A.shape)


def rational_solve(A, B) -> np.ndarray:
    """``A^-1 B`` in exact rational arithmetic (Gauss-Jordan on ``Fraction`` arrays, any non-zero pivot).

    Parameters
    ----------
    A : (n, n) array of Fraction
        Square; :func:`rational` of a double matrix, or an exact expression of such matrices.
    B : (n, k) array of Fraction

    Returns
    -------
    (n, k) object array of Fraction
        The exact solution: no pivot order or rounding can move it, so it is the same on every machine.

    Raises
    ------
    numpy.linalg.LinAlgError
        When ``A`` is singular (exactly: a column with no non-zero pivot left).
    """
    T = np.hstack([np.asarray(A, dtype=object), np.asarray(B, dtype=object)])
    n = T.shape[0]
    for j in range(n):
        p = next((i for i in range(j, n) if T[i, j] != 0), None)
        if p is None:
            raise np.linalg.LinAlgError(f"the matrix is singular in exact arithmetic (column {j})")
        T[[j, p]] = T[[p, j]]
        T[j] = T[j] / T[j, j]
        for i in range(n):
            if i != j and T[i, j] != 0:
                T[i] = T[i] - T[i, j] * T[j]
    return T[:, n:]
