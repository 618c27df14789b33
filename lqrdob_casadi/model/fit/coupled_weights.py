"""The coupled fit's residual blocks, their weights, and the test that the two inputs can be told apart.

Split from :mod:`.coupled`, whose steps 2 and 3 use them: each block of residuals gets a variance
of its own (:func:`blocks`, :func:`block_weights`), and a time record whose inputs are (nearly)
collinear is refused before any interval is computed from it (:func:`independence`,
:func:`refuse_collinear`).
"""

from __future__ import annotations

import numpy as np

from ...errors import DataError

__all__ = ["BLOCK_FLOOR", "INDEPENDENCE_MIN", "block_weights", "blocks", "independence", "refuse_collinear"]

INDEPENDENCE_MIN = 1e-3  # a time record is refused below this (independence): the inputs are collinear
BLOCK_FLOOR = 1e-6  # a block's rms, at least this fraction of the largest block's (see block_weights)


def blocks(kind: str, n: int) -> list[slice]:
    """The rows of each residual block with a variance of its own (the module's docstring, step 3)."""
    if kind == "time":
        return [slice(0, n), slice(n, 2 * n)]
    return [slice(4 * n * i + a * n, 4 * n * i + b * n) for i in (0, 1) for a, b in ((0, 1), (1, 2), (2, 4))]


def block_weights(r: np.ndarray, rows: list[slice]) -> np.ndarray:
    """One weight a row: the inverse rms of its block's unweighted residuals ``r``, the rms floored at
    :data:`BLOCK_FLOOR` of the largest block's. A block the model can fit exactly (a noise-free cross
    response) would otherwise take an ever larger weight at each solve, and its rows would swamp the
    Jacobian and zero every interval."""
    rms = np.array([float(np.sqrt(np.mean(r[b] ** 2))) for b in rows])
    rms = np.maximum(rms, max(BLOCK_FLOOR * float(rms.max()), 1e-300))
    w = np.empty(r.size)
    for b, v in zip(rows, rms):
        w[b] = 1.0 / v
    return w


def independence(J: np.ndarray) -> np.ndarray:
    """For ``m12``, ``m21`` (the last two columns of ``J``): the fraction of the residuals' sensitivity
    to it that no combination of the other parameters' reproduces, ``|(I - P) j_m| / |j_m|`` with ``P``
    the projection on the other columns (on columns scaled to unit norm). 1: nothing else moves the
    fit as it does; 0: another parameter (the axis's gain, when ``u_j`` is a multiple of ``u_i``) does
    exactly the same, and the data cannot tell them apart."""
    norms = np.sqrt(np.einsum("ij,ij->j", J, J))
    Js = J / np.where(norms > 0, norms, 1.0)
    out = np.zeros(2)
    for k, col in enumerate((J.shape[1] - 2, J.shape[1] - 1)):
        if norms[col] == 0:
            continue
        others = np.delete(Js, col, axis=1)
        coef, *_ = np.linalg.lstsq(others, Js[:, col], rcond=None)
        out[k] = float(np.linalg.norm(Js[:, col] - others @ coef))
    return out


def refuse_collinear(source: str, independence: np.ndarray) -> None:
    """Refuse a record in which ``m12`` or ``m21`` cannot be told apart from its axis's own parameters."""
    bad = []
    for k, (name, axis, i, j) in enumerate((("m12", "tip", 1, 2), ("m21", "tilt", 2, 1))):
        if independence[k] < INDEPENDENCE_MIN:
            bad.append(
                f"{name} (how much of u{j} the {axis} axis feels) cannot be told apart from the {axis} axis's own "
                f"parameters: the part of its effect on y{i} that they cannot reproduce is {independence[k]:.2g} "
                f"of it, and the fit needs at least {INDEPENDENCE_MIN:g}"
            )
    if bad:
        raise DataError(
            f"{source}: the inputs u1 and u2 are (nearly) collinear, one (nearly) a multiple of the other as the "
            "axes respond to them: " + "; ".join(bad) + ". Drive the two inputs with independent signals "
            "(e.g. a chirp on one and a multisine on the other) and record again"
        )
