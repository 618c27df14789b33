"""Step 1: model matching (Assumption 2), ``Ar = A1 + B1 K1`` and ``Br = B1 K2``."""

from __future__ import annotations

import numpy as np

from ..errors import MatchingError
from ..model.axis import ReferenceModel
from ..model.tiptilt import Plant

__all__ = ["match_reference"]

# Relative residual below which a least-squares solution is taken as exact (rounding only).
MATCH_TOL = 1e-9


def match_reference(axis: Plant, ref: ReferenceModel) -> tuple[np.ndarray, np.ndarray]:
    """Solve Assumption 2 for the feedforward gains ``K1`` (1 x nx) and ``K2`` (1 x 1).

    The equations are solved by least squares and the residual is checked: a reference model that
    differs from the plant outside the range of ``B1`` cannot be matched by any input, and that is
    an error, never a warning.

    Raises
    ------
    MatchingError
        When ``Ar - A1`` or ``Br`` has a component outside the range of ``B1``.
    """
    if ref.Ar.shape != axis.A1.shape:
        raise MatchingError(
            f"Ar must have the plant's shape {axis.nx}x{axis.nx}; got {ref.Ar.shape[0]}x{ref.Ar.shape[1]}"
        )
    gains = []
    for name, target in (("Ar - A1", ref.Ar - axis.A1), ("Br", ref.Br)):
        G, *_ = np.linalg.lstsq(axis.B1, target, rcond=None)
        resid = target - axis.B1 @ G
        scale = max(np.abs(target).max(), np.abs(axis.A1).max(), 1.0)
        if np.abs(resid).max() > MATCH_TOL * scale:
            rows = [i for i in range(axis.nx) if np.abs(resid[i]).max() > MATCH_TOL * scale]
            raise MatchingError(
                f"the reference model cannot be matched (Assumption 2): {name} has a part outside the "
                f"range of B1 in row(s) {rows} (max residual {np.abs(resid).max():.3g}); only the rows "
                "of Ar and Br that the input drives may differ from the plant"
            )
        gains.append(G)
    return gains[0], gains[1]
