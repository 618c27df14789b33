"""The one place where input is coerced and checked: matrices, numbers, config keys, signals, names.

Every function names what it checks (``name``), says what was expected and what came, and raises the
error class its caller passes (``ModelError`` for the model constructors, ``ConfigError`` for config
keys, ``ScenarioError`` for the scenario, ``SignalError`` for arrays handed to the metrics), so the
CLI blames the right thing.

The scale rules of a double-precision SDP (:func:`check_magnitude`, :func:`check_sample_period`)
live here too: data the solver cannot carry is refused before it reaches the solver.
"""

from __future__ import annotations

import math
import re

import numpy as np

from .errors import ConfigError, ModelError, SignalError

__all__ = [
    "is_count",
    "as_matrix",
    "as_positive",
    "as_finite",
    "number",
    "describe",
    "get",
    "signal",
    "time_vector",
    "check_magnitude",
    "check_sample_period",
    "safe_name",
    "MAX_MAGNITUDE",
    "TS_RATE_MIN",
    "TS_RATE_MAX",
    "NAME_PATTERN",
]

# The LMIs are solved in double precision to a tolerance of about 1e-10 and checked with margins of
# 1e-12: a number beyond 1e12 (in the config's own units) squares past 1e24 in the gramians, where
# these tolerances no longer separate a solution from rounding. Refused up front with the range.
MAX_MAGNITUDE = 1e12
# Ts times the slowest reference-model rate must exceed 1e-6: below it, Phi_r = expm(Ar Ts) is the
# identity to within the solver's tolerance and the sampled certificates cannot be resolved.
# Ts times the plant's fastest rate must stay below 50: above it expm(A1 Ts) spans exp(50) ~ 5e21.
TS_RATE_MIN = 1e-6
TS_RATE_MAX = 50.0
# What a name may hold: it is pasted into C comments, file names and plot titles.
NAME_PATTERN = re.compile(r"[A-Za-z0-9_.+-]{1,64}")


def describe(value) -> str:
    """``value`` as an error message shows it: a number as it was written (``-0.1``, not numpy 2's
    ``np.float64(-0.1)``), an array as a nested list, anything else by its ``repr``; at most 60 characters."""
    if isinstance(value, (np.generic, np.ndarray)):
        value = value.tolist()  # numpy scalars and arrays as the plain Python numbers they hold
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def as_matrix(name: str, value, shape: tuple[int | None, int | None] | None = None, *, error=ModelError) -> np.ndarray:
    """Return ``value`` as a finite 2-D float array, or raise ``error`` naming ``name``.

    A flat list is read as a row when ``shape`` asks for one row and as a column when it asks for
    one column; a scalar is a 1x1 matrix. ``None`` in ``shape`` accepts any size on that axis.
    """
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise error(f"{name} must be a matrix of numbers; got {describe(value)}") from None
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    elif arr.ndim == 1:
        if shape is not None and shape[1] in (1, None) and shape[0] not in (1, None):
            arr = arr.reshape(-1, 1)
        else:
            arr = arr.reshape(1, -1)
    elif arr.ndim > 2:
        raise error(f"{name} must be a 2-D matrix; got an array of {arr.ndim} dimensions")
    if arr.size == 0:
        raise error(f"{name} must not be empty; got {describe(value)}")
    if not np.all(np.isfinite(arr)):
        raise error(f"{name} must contain only finite numbers; got {describe(value)}")
    if shape is not None:
        want = tuple("any" if s is None else s for s in shape)
        if any(s is not None and s != got for s, got in zip(shape, arr.shape)):
            raise error(f"{name} must have shape {want[0]}x{want[1]}; got {arr.shape[0]}x{arr.shape[1]}")
    return arr


def number(
    name: str,
    v,
    *,
    error=ConfigError,
    positive: bool = False,
    nonneg: bool = False,
    finite: bool = True,
    bound: float | None = None,
    expected: str | None = None,
) -> float:
    """``v`` as a float, or raise ``error`` naming ``name``: a number (not a bool), not NaN.

    ``finite`` refuses +-inf, ``positive`` asks ``> 0``, ``nonneg`` ``>= 0``, ``bound`` ``|v| <= bound``.
    """

    def fail(what, got):
        return error(f"{name} must be {expected or what}; got {describe(got)}")

    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise fail("a number", v)
    try:
        v = float(v)
    except OverflowError:  # an int beyond 1.8e308
        raise fail("a number of double range", v) from None
    if math.isnan(v):
        raise fail("a finite number" if finite else "a number", v)
    if finite and math.isinf(v):
        raise fail("a finite number", v)
    if positive and not v > 0:
        raise fail("a positive number", v)
    if nonneg and v < 0:
        raise fail("a number >= 0", v)
    if bound is not None and abs(v) > bound:
        raise fail(f"a number in [-{bound:g}, {bound:g}]", v)
    return v


LATENCY_MAX = 2.0  # samples: the controller holds one, the plant's hold the rest (model/sampling.py)


def latency(name: str, v, *, error=ConfigError) -> int | float:
    """A latency in samples, a number in ``[0, LATENCY_MAX]``: an ``int`` when whole (the paths of a
    whole-sample delay stay as they were), else a ``float``; or raise ``error`` naming ``name``."""
    expected = f"a latency in samples, a number in [0, {LATENCY_MAX:g}] (e.g. 0.3, or 1.5 for a pipelined output)"
    d = number(name, v, error=error, nonneg=True, bound=LATENCY_MAX, expected=expected)
    return int(d) if d == int(d) else d


def as_positive(name: str, value, *, allow_inf: bool = False) -> float:
    """Return ``value`` as a float > 0, or raise a ModelError naming ``name``."""
    return number(
        name,
        value,
        error=ModelError,
        positive=True,
        finite=not allow_inf,
        expected="a positive finite number" if not allow_inf else None,
    )


def as_finite(name: str, value) -> float:
    """Return ``value`` as a finite float, or raise a ModelError naming ``name``."""
    return number(name, value, error=ModelError)


_MISSING = ...


def get(sec: dict, section: str, key: str, kind=float, default=_MISSING, **number_options):
    """``sec[key]`` checked as ``kind`` (float, str, bool), or ``default``; errors say ``[section] key``."""
    where = f"[{section}] {key}" if section else key
    if key not in sec:
        if default is _MISSING:
            raise ConfigError(f"{where} is missing")
        return default
    v = sec[key]
    if kind is float:
        return number(where, v, finite=False, **number_options)
    if kind is str:
        if not isinstance(v, str):
            raise ConfigError(f"{where} must be a string; got {describe(v)}")
        return v
    if kind is bool:
        if not isinstance(v, bool):
            raise ConfigError(f"{where} must be true or false; got {describe(v)}")
        return v
    return v


def is_count(value, lo: int = 0) -> bool:
    """Whether ``value`` is an integer (a ``bool`` is not one, though Python says so) of at least ``lo``.

    The one test of a seed, a number of samples or workers, a count of sub-steps; the caller's error
    names the key.
    """
    return isinstance(value, int) and not isinstance(value, bool) and value >= lo


def check_magnitude(where: str, value, *, error=ConfigError) -> None:
    """Refuse a number (or any entry of a matrix) beyond :data:`MAX_MAGNITUDE`, naming ``where``."""
    arr = np.abs(np.asarray(value, dtype=float))
    if arr.size and float(arr.max()) > MAX_MAGNITUDE:
        worst = float(np.asarray(value, dtype=float).ravel()[int(np.argmax(arr))])
        raise error(
            f"{where} = {worst:.6g} is beyond the usable range |value| <= {MAX_MAGNITUDE:g}: the LMI design and "
            "the simulation run in double precision; rescale the units (e.g. mrad, ms) so the numbers stay within it"
        )


def check_sample_period(Ts: float, *, rate_slow: float, rate_fast: float, error=ConfigError) -> None:
    """Refuse a ``Ts`` a double-precision sampled design cannot resolve, with the usable range.

    ``rate_slow`` is the reference model's slowest rate (rad/s), ``rate_fast`` the plant's fastest.
    The rule: ``Ts * rate_slow >= TS_RATE_MIN`` and ``Ts * rate_fast <= TS_RATE_MAX``.
    """
    lo = TS_RATE_MIN / rate_slow if rate_slow > 0 else 0.0
    hi = TS_RATE_MAX / rate_fast if rate_fast > 0 else math.inf
    if not lo <= Ts <= hi:
        raise error(
            f"[loop] Ts = {Ts:g} s is outside the usable range [{lo:.3g}, {hi:.3g}] s for this axis: Ts times "
            f"the reference model's slowest rate ({rate_slow:.4g} rad/s) must be >= {TS_RATE_MIN:g} and Ts times "
            f"the plant's fastest rate ({rate_fast:.4g} rad/s) <= {TS_RATE_MAX:g}, or a double-precision "
            "sampled design cannot resolve the loop"
        )


def safe_name(where: str, value) -> str:
    """A name for files, C comments and titles: 1 to 64 of ``A-Z a-z 0-9 _ . + -``."""
    if not isinstance(value, str) or not NAME_PATTERN.fullmatch(value):
        raise ConfigError(
            f"{where} must be 1 to 64 characters from A-Z, a-z, 0-9 and _ . + - (it is written into C "
            f"comments and file names); got {describe(value)}"
        )
    return value


def signal(name: str, x, n: int | None = None) -> np.ndarray:
    """``x`` as a finite 1-D float array (of length ``n`` when given), or a :class:`SignalError`."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise SignalError(f"{name} must be an array of real numbers; got {type(x).__name__}") from exc
    if a.ndim != 1:
        raise SignalError(f"{name} must be a 1-D array; got shape {a.shape}")
    if n is not None and a.size != n:
        raise SignalError(f"{name} must have the same length as t ({n}); got length {a.size}")
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise SignalError(f"{name} must be finite; got {name}[{bad[0]}] = {a[bad[0]]}")
    return a


def time_vector(t) -> np.ndarray:
    """Sample times: a finite, strictly increasing 1-D array of at least 2 samples."""
    a = signal("t", t)
    if a.size < 2:
        raise SignalError(f"t must have at least 2 samples; got {a.size}")
    bad = np.flatnonzero(np.diff(a) <= 0)
    if bad.size:
        i = bad[0]
        raise SignalError(f"t must be strictly increasing; got t[{i + 1}] = {a[i + 1]} after t[{i}] = {a[i]}")
    return a
