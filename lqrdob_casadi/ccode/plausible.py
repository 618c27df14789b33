"""The plausibility bound on each measured state of the generated C: what the plant can reach.

A reading the plant cannot be in is a sensor or protocol fault and the step rejects it; a reading
it can be in must be controlled, never rejected. The bound used to be ten times the *reference
model's* range (2.73 rad, 4.77 rad/s on the paper's axis), which the plant itself exceeds in the
first samples after ``init`` or ``rearm`` 0.02 rad from the reference: the step saturated, the true
speed passed 4.77 rad/s, the samples were rejected, the held output kept accelerating the mirror and
the fault latched within 74 samples (issue 32). Now, by default, each ``|x_i|`` is bounded by what
the sampled plant reaches from rest anywhere within its position range under ``|u| <= u_max``, at
the nominal plant and every corner of its uncertainty:

    x_max_i = max over F of [ max_k sum_j |(Phi^k E)_ij| P_j  +  u_max sum_k sum_j |(Phi^k Gamma)_ij| ]

``E`` maps a position ``y`` to the state at rest there (``A x + B v = 0``, ``C1 x = y``), ``P`` is
the position range (``[loop] position_max``, default :data:`~.options.X_MAX_FACTOR` times the
reference model's range of ``C1 xr``). The first term is the free plant released from rest at the
position bound (so the bound is never below it), the second the l1 norm of the impulse response
times the limit, the most any input within the limit adds at any sample. Their sum bounds every
trajectory from that set. :func:`x_bounds` is the one place every controller family's C takes its
bounds from.

A state whose sum does not converge (a plant without a spring: the position under a constant input
drifts), and every state of a design without an actuator limit, has no reachable bound: it keeps
the reference-model bound, or the free release if that is larger. Give ``[loop] x_max`` for those.
"""

from __future__ import annotations

import math
from decimal import ROUND_CEILING, Decimal

import numpy as np

from ..errors import ConfigError
from .options import X_MAX_FACTOR, CodegenOptions
from .target import Target, u_limit

__all__ = ["reference_range", "position_range", "plant_reach", "x_bounds"]

_CHUNK = 2048  # samples per block of the sums
_MAX_SAMPLES = 2**22  # 14 min at 5 kHz: past the settling of any plant this toolkit designs for
_TAIL = 1e-12  # a block adding less than this of the sum ends it
# The digits of a bound the plant's reach gives, rounded up. The sums run over thousands of powers of
# Phi, and their last digits follow the BLAS kernel by up to 1e-11 (a 1 kHz mirror at 20 kHz), more
# than the 12 digits of lqrdob_casadi._digits absorb; a bound needs no such digits (it is up to twice
# what the plant reaches), and rounded up it never drops below the reach.
BOUND_DIGITS = 6
# A reach is often a round number (a lag state's u_max, a position bound times a whole gain), and a
# round number sits on a rounding-up boundary where the kernels' last digits would pick either side
# (10010.0 against 10010.1 on a 1 kHz mirror with a lag): the slack moves it off the boundary.
BOUND_SLACK = 1e-9


def _l1(Phi: np.ndarray, cols: np.ndarray, *, C: np.ndarray | None = None, peak: bool = False):
    """Per row of ``C`` (default: every state): ``sum_k sum_j |(C Phi^k cols)_ij|``, or with ``peak``
    the ``max_k`` of ``sum_j``; and whether it converged (the last block of samples added less than
    ``_TAIL`` of the sum; for a peak, the trajectory has stopped moving or decayed below ``_TAIL``)."""
    n = Phi.shape[0]
    out = np.eye(n) if C is None else C
    block = np.empty((_CHUNK, n, cols.shape[1]))
    v = np.array(cols, float)
    for k in range(_CHUNK):
        block[k] = v
        v = Phi @ v
    step = np.linalg.matrix_power(Phi, _CHUNK)
    total = np.zeros(out.shape[0])
    done = np.zeros(out.shape[0], bool)
    for _ in range(_MAX_SAMPLES // _CHUNK):
        y = np.einsum("ij,kjl->kil", out, block)
        rows = np.abs(y).sum(axis=2)  # (chunk, rows)
        if peak:
            last = rows.max(axis=0)
            moving = np.abs(y[-1] - y[-2]).sum(axis=1) > _TAIL * np.maximum(total, last)
            total = np.maximum(total, last)
            done = ~moving | (last <= _TAIL * total)
        else:
            add = rows.sum(axis=0)
            total = total + add
            done = add <= _TAIL * total
        if np.all(done):
            break
        block = np.einsum("ij,kjl->kil", step, block)
    return total, done


def reference_range(target: Target, C: np.ndarray | None = None) -> np.ndarray:
    """The largest ``|xr_i|`` (or ``|(C xr)_i|``) a reference within ``+-max(1, max |r|)`` of the
    config's scenario can produce: the l1 norm of the sampled reference model's impulse response,
    ``sum_k |C Phi_r^k Gamma_r|``, times that bound on ``r``; a bound for every reference signal."""
    from ..model.sampling import zoh
    from .vectors import scenario_of

    ref, Ts = target.config.ref, float(target.controller.Ts)
    Ar = np.asarray(ref.Ar, float)
    Phi_r, Gam_r = zoh(Ar, np.asarray(ref.Br, float).reshape(Ar.shape[0], -1), Ts)  # a column per input
    sc = scenario_of(target)
    t = np.arange(0.0, sc.duration + Ts / 2, Ts)
    r_max = max(1.0, float(np.max(np.abs(sc.r(t)))))
    total, _ = _l1(Phi_r, Gam_r, C=C)
    return total * r_max


def _config_loop(config, key: str):
    """``[loop] key`` of each axis's config, side by side (a one-axis config's alone); None if one has none."""
    given = [getattr(a.loop, key) for a in config.axes]
    if any(g is None for g in given):
        return None
    return [v for g in given for v in g] if key == "x_max" else given


def position_range(target: Target) -> np.ndarray:
    """The range of each position ``|(C1 x)_j|``: ``[loop] position_max``, else
    :data:`~.options.X_MAX_FACTOR` times the reference model's range of ``C1 xr``."""
    C1 = np.asarray(target.axis.C1, float).reshape(-1, target.axis.nx)
    given = _config_loop(target.config, "position_max")
    if given is not None:
        return np.broadcast_to(np.asarray(given, float), (C1.shape[0],)).copy()
    return X_MAX_FACTOR * reference_range(target, C1)


def _at_rest(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> np.ndarray:
    """``E``, ``(nx, ny)``: the state at rest at position ``y`` is ``E y`` (``A x + B v = 0``, ``C x = y``)."""
    nx, nu, ny = A.shape[0], B.shape[1], C.shape[0]
    lhs = np.block([[A, B], [C, np.zeros((ny, nu))]])
    rhs = np.vstack([np.zeros((nx, ny)), np.eye(ny)])
    sol = np.linalg.lstsq(lhs, rhs, rcond=None)[0]
    return sol[:nx]


def plant_reach(plant, Ts: float, position_max, u_max: float) -> tuple[np.ndarray, np.ndarray]:
    """The largest ``|x_i|`` the sampled plant reaches from rest within ``|C1 x| <= position_max``
    under ``|u_j| <= u_max``, at the nominal plant and every corner of its uncertainty.

    Returns
    -------
    reach : (nx,) array
        The bound per state (``inf`` where the forced sum does not converge or ``u_max`` is ``inf``).
    free : (nx,) array
        Its first term alone: the most the free plant (``u = 0``) reaches released from rest at the
        position bound.
    """
    from ..model.sampling import zoh

    C = np.asarray(plant.C1, float).reshape(-1, plant.nx)
    P = np.asarray(position_max, float).reshape(-1)
    reach, free = np.zeros(plant.nx), np.zeros(plant.nx)
    for F in plant.vertices(nominal=True):
        A, B = np.asarray(plant.A(F), float), np.asarray(plant.B(F), float).reshape(plant.nx, -1)
        Phi, Gam = zoh(A, B, Ts)
        f, _ = _l1(Phi, _at_rest(A, B, C) * P, peak=True)
        if np.isfinite(u_max):
            g, ok = _l1(Phi, Gam)
            forced = np.where(ok, u_max * g, np.inf)
        else:
            forced = np.full(plant.nx, np.inf)
        free, reach = np.maximum(free, f), np.maximum(reach, f + forced)
    return reach, free


def _rounded_up(v: float) -> float:
    """``v`` (plus :data:`BOUND_SLACK`) rounded up to :data:`BOUND_DIGITS` significant digits, exactly
    (decimal arithmetic, no BLAS)."""
    if not (math.isfinite(v) and v > 0):
        return v
    d = Decimal(v * (1 + BOUND_SLACK))
    return float(d.quantize(Decimal(1).scaleb(d.adjusted() - BOUND_DIGITS + 1), rounding=ROUND_CEILING))


def x_bounds(target: Target, options: CodegenOptions) -> list[float]:
    """The plausibility bound on each ``|x_i|`` of the generated C: the option, the config's
    ``[loop] x_max``, or what the plant reaches (:func:`plant_reach`); each capped by ``input_max``."""
    nx = int(target.controller.ny)  # the step's input: the position alone with [loop] sensors = "position"
    given = options.x_max if options.x_max is not None else _config_loop(target.config, "x_max")
    if given is not None:
        if len(given) != nx:
            raise ConfigError(f"x_max must have {nx} entries, one per state; got {len(given)}")
        xs = [float(v) for v in given]
    else:
        reach, free = plant_reach(target.axis, float(target.controller.Ts), position_range(target), u_limit(target))
        fallback = np.maximum(X_MAX_FACTOR * reference_range(target), free)
        # Rounded up to a few digits, so the bound is the same on every machine (BOUND_DIGITS).
        xs = [_rounded_up(float(v)) for v in np.where(np.isfinite(reach), reach, fallback)][:nx]
    return [min(v, float(options.input_max)) for v in xs]
