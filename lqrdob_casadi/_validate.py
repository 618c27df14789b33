"""Coercion at the boundary: every matrix the package accepts passes through here once."""

from __future__ import annotations

import math

import numpy as np

from .errors import ModelError


def _describe(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def as_matrix(name: str, value, shape: tuple[int | None, int | None] | None = None) -> np.ndarray:
    """Return ``value`` as a finite 2-D float array, or raise a ModelError naming ``name``.

    A flat list is read as a row when ``shape`` asks for one row and as a column when it asks for
    one column; a scalar is a 1x1 matrix. ``None`` in ``shape`` accepts any size on that axis.
    """
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ModelError(f"{name} must be a matrix of numbers; got {_describe(value)}") from None
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    elif arr.ndim == 1:
        if shape is not None and shape[1] in (1, None) and shape[0] not in (1, None):
            arr = arr.reshape(-1, 1)
        else:
            arr = arr.reshape(1, -1)
    elif arr.ndim > 2:
        raise ModelError(f"{name} must be a 2-D matrix; got an array of {arr.ndim} dimensions")
    if not np.all(np.isfinite(arr)):
        raise ModelError(f"{name} must contain only finite numbers; got {_describe(value)}")
    if shape is not None:
        want = tuple("any" if s is None else s for s in shape)
        if any(s is not None and s != got for s, got in zip(shape, arr.shape)):
            raise ModelError(
                f"{name} must have shape {want[0]}x{want[1]}; got {arr.shape[0]}x{arr.shape[1]}"
            )
    return arr


def as_positive(name: str, value, *, allow_inf: bool = False) -> float:
    """Return ``value`` as a float > 0, or raise a ModelError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ModelError(f"{name} must be a positive number; got {_describe(value)}")
    v = float(value)
    if math.isnan(v) or v <= 0 or (math.isinf(v) and not allow_inf):
        raise ModelError(f"{name} must be a positive finite number; got {v!r}")
    return v


def as_finite(name: str, value) -> float:
    """Return ``value`` as a finite float, or raise a ModelError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ModelError(f"{name} must be a number; got {_describe(value)}")
    v = float(value)
    if not math.isfinite(v):
        raise ModelError(f"{name} must be a finite number; got {v!r}")
    return v
