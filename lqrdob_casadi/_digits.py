"""The digits every number of the controller is given: the same on every machine.

The design's numbers are functions of the config computed in double precision, and the last one or
two bits of a matrix exponential, a Riccati or a least-squares solve follow the machine's BLAS
kernel (fused multiply-adds or not, the order of a sum). Every number the controller runs with is
therefore rounded to ``SIGNIFICANT`` significant decimal digits where it is made: a millionth of the
rounding noise's reach, so the same config gives the same bits, and the same generated C, on every
machine (unless a value falls within 1e-15 of a rounding boundary, about one number in 10^5), and
far below anything the loop can feel (a relative change of 1e-10 in a gain). The certificates are
checked on the rounded numbers, which are the ones that run.
"""

from __future__ import annotations

import numpy as np

__all__ = ["SIGNIFICANT", "significant"]

SIGNIFICANT = 10


def significant(M, digits: int = SIGNIFICANT) -> np.ndarray:
    """``M`` rounded elementwise to ``digits`` significant decimal digits (correctly rounded, so exact)."""
    A = np.asarray(M, dtype=float)
    flat = [float(f"{x:.{digits - 1}e}") if np.isfinite(x) else float(x) for x in A.ravel()]
    return np.array(flat, dtype=float).reshape(A.shape)
