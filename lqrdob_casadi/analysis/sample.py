"""One sample of the sampled-data loop as a CasADi Function: the controller step, then RK4.

:func:`sample_function` composes the controller step with the plant integrated over the sample by
fixed-step RK4 (:func:`rk4_function`), the signals ``d, w, F`` taken at the RK4 stage times and fed in
as data (:func:`sample_data` lays them out). Up to :data:`UNROLL_MAX` sub-steps are written out; more
(a slow ``Ts`` on a fast axis) are one sub-step folded by CasADi, so the generated C grows with the
number of digits of the count, not the count. :mod:`.simulate` runs these Functions over the samples.

A fractional latency ``d = n + f`` (``[scenario] delay``, :func:`~lqrdob_casadi.model.sampling.split_delay`)
switches the held input ``f Ts`` into the sample, exactly: the sample is two segments
(:func:`segments`), ``[t_k, t_k + f Ts)`` on the control of ``n + 1`` samples ago and the rest on
that of ``n`` samples ago, each integrated by its own RK4 with its own stage times, so the switch
is a segment boundary, never rounded to a sub-step. A whole-sample latency is one segment, as it
always was.

The plant may have ``nu`` inputs (both axes of a tip-tilt mirror, :class:`~lqrdob_casadi.model.tiptilt.TipTilt`,
``nu = 2``): ``u``, ``r`` and each stage's ``d`` then have ``nu`` entries, one path for one axis or two.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import casadi as ca
import numpy as np

from ..errors import ConfigError
from ..model.axis import Axis
from ..model.sampling import split_delay
from ..model.scenario import Scenario
from ..symbolic import plant_function

__all__ = [
    "sample_function",
    "segments",
    "held_controls",
    "plant_parameters",
    "rk4_function",
    "default_substeps",
    "sample_data",
    "per_input",
    "shared_w",
    "layout",
    "block_function",
    "evaluate_run",
    "DEFAULT_SUBSTEPS",
    "H_LAMBDA_MAX",
    "UNROLL_MAX",
]

# RK4 steps per sample, at least. On the paper's axis (fastest open-loop mode |lambda| = 34 rad/s,
# Ts = 200 us) 2 steps give a largest state error of 1.7e-13 over the 40 s run against DOP853 at
# rtol 1e-12 (1 step: 3e-12; docs/simulation.md). A stiffer axis gets enough steps to keep
# h |lambda| <= 0.02: RK4's global error grows as (h lambda)^4, which extrapolates the measured
# 1.7e-13 at h |lambda| = 0.0034 to about 2e-10 there (an extrapolation, not a measurement).
DEFAULT_SUBSTEPS = 2
H_LAMBDA_MAX = 0.02
# Sub-steps written out in the generated C; above this the RK4 step is one Function looped over by
# CasADi's fold, so the generated simulator (and its compile time) does not grow with the count.
UNROLL_MAX = 16


def default_substeps(axis: Axis, Ts: float) -> int:
    """RK4 steps per sample: ``DEFAULT_SUBSTEPS``, or more for an axis with faster modes."""
    lam = max(float(np.max(np.abs(np.linalg.eigvals(axis.A1 + F * (axis.D2 @ axis.E1))))) for F in (-1.0, 0.0, 1.0))
    return max(DEFAULT_SUBSTEPS, int(np.ceil(Ts * lam / H_LAMBDA_MAX)))


def segments(Ts: float, substeps: int, delay: float = 0) -> tuple[tuple[float, float, int], ...]:
    """``(start, length, sub-steps)`` of each piece of a sample over which the plant's input is held.

    One, ``(0, Ts, substeps)``, for a whole-sample latency; with a fraction ``f`` of ``delay`` two,
    ``[0, f Ts)`` and ``[f Ts, Ts)``, each with enough sub-steps that none is longer than ``Ts / substeps``.
    """
    _, f = split_delay(delay)
    if f in (0.0, 1.0):
        return ((0.0, Ts, substeps),)
    return tuple(
        (start, length, max(1, math.ceil(substeps * share - 1e-9)))
        for start, length, share in ((0.0, f * Ts, f), (f * Ts, (1.0 - f) * Ts, 1.0 - f))
    )


def held_controls(delay: float, *, plant_as_data: bool = False) -> int:
    """Past controls the loop's accumulator holds (each ``nu`` entries): ``u_prev``, and ``u_prev2``
    when the plant's input switches, within the sample, from the control of two samples ago."""
    n, f = split_delay(delay)
    return 2 if f > 0.0 and (n == 1 or plant_as_data) else 1


def _rk4_substep(plant, h: float, x, u, D, W, F):
    """One RK4 step of length ``h`` of ``plant(x, u, d, w, F) -> xdot``; ``D`` (a row per input), ``W``
    (a row per channel) and ``F`` hold the start, middle and end stage values."""
    k1 = plant(x, u, D[:, 0], W[:, 0], F[0])
    k2 = plant(x + h / 2 * k1, u, D[:, 1], W[:, 1], F[1])
    k3 = plant(x + h / 2 * k2, u, D[:, 1], W[:, 1], F[1])
    k4 = plant(x + h * k3, u, D[:, 2], W[:, 2], F[2])
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def plant_parameters(plant: Axis) -> np.ndarray:
    """The plant's matrices as the data ``q`` of a loop whose plant is data (:func:`sample_function`)."""
    return np.concatenate(
        [plant.A1.ravel("F"), (plant.D2 @ plant.E1).ravel("F"), plant.B1.ravel("F"), plant.Dw.ravel("F")]
    )


def _plant_of(q, n: int, nw: int):
    """``plant(x, u, d, w, F) -> xdot`` with its matrices read from the data ``q``."""
    A1 = ca.reshape(q[: n * n], n, n)
    DE = ca.reshape(q[n * n : 2 * n * n], n, n)
    B1 = q[2 * n * n : 2 * n * n + n]
    Dw = ca.reshape(q[2 * n * n + n :], n, nw)

    def plant(x, u, d, w, F):
        return ca.mtimes(A1, x) + ca.mtimes(DE, F * x) + B1 * (u + d) + ca.mtimes(Dw, w)

    return plant


def rk4_function(axis: Axis, Ts: float, substeps: int) -> ca.Function:
    """The plant over one sample with ``u`` held: ``rk4(x, u, d, w, F) -> x_next``.

    ``d`` and ``F`` hold the signal at the ``2 substeps + 1`` stage times ``t_k + i h / 2``
    (``h = Ts / substeps``); ``d`` for every input and ``w`` for every channel, one after the other. Up to
    :data:`UNROLL_MAX` sub-steps are written out (SX); more are one sub-step Function folded over
    the sub-steps (``mapaccum``), whose generated C grows only with the count's number of digits.
    """
    if substeps <= UNROLL_MAX:
        return _rk4_unrolled(axis, Ts, substeps)
    nx, nu, nw, S = axis.nx, axis.nu, axis.nw, 2 * substeps + 1
    # Convenience form of the folded integrator: the stage values as the unrolled one takes them.
    x, u = ca.MX.sym("x", nx), ca.MX.sym("u", nu)
    d, w, F = ca.MX.sym("d", nu * S), ca.MX.sym("w", nw * S), ca.MX.sym("F", S)
    D, W = ca.reshape(d, S, nu).T, ca.reshape(w, S, nw).T  # (nu, S), (nw, S)
    per_step = [
        ca.vertcat(ca.vec(D[:, 2 * j : 2 * j + 3]), ca.vec(W[:, 2 * j : 2 * j + 3]), F[2 * j : 2 * j + 3])
        for j in range(substeps)
    ]
    x_next = _rk4_folded(axis, Ts, substeps)(x, u, ca.vertcat(*per_step))
    return ca.Function("rk4", [x, u, d, w, F], [x_next], ["x", "u", "d", "w", "F"], ["x_next"])


def _rk4_unrolled(axis: Axis, Ts: float, substeps: int, *, plant_as_data: bool = False) -> ca.Function:
    """:func:`rk4_function` with every sub-step written out (SX); with ``plant_as_data`` the plant's
    matrices are a sixth input ``q`` (:func:`plant_parameters`) instead of constants."""
    nx, nu, nw, S = axis.nx, axis.nu, axis.nw, 2 * substeps + 1
    h = Ts / substeps
    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
    d, w, F = ca.SX.sym("d", nu * S), ca.SX.sym("w", nw * S), ca.SX.sym("F", S)
    q = ca.SX.sym("q", plant_parameters(axis).size)
    plant = _plant_of(q, nx, nw) if plant_as_data else plant_function(axis)
    D, W = ca.reshape(d, S, nu).T, ca.reshape(w, S, nw).T  # column i: d, w at stage time i
    xi = x
    for j in range(substeps):
        a, b = 2 * j, 2 * j + 3  # start, middle and end of the sub-step
        xi = _rk4_substep(plant, h, xi, u, D[:, a:b], W[:, a:b], F[a:b])
    if plant_as_data:
        return ca.Function("rk4q", [x, u, d, w, F, q], [xi], ["x", "u", "d", "w", "F", "q"], ["x_next"])
    return ca.Function("rk4", [x, u, d, w, F], [xi], ["x", "u", "d", "w", "F"], ["x_next"])


def _rk4_folded(axis: Axis, Ts: float, substeps: int) -> ca.Function:
    """``rk4(x, u, stages) -> x_next`` as one sub-step folded over the sub-steps (``mapaccum``).

    ``stages`` holds, sub-step after sub-step, the three stage values (start, middle, end) of every
    ``d`` input, of every ``w`` channel (stage after stage, each with every input or channel) and of
    ``F``: ``3 (nu + nw + 1)`` numbers each. The
    data is laid out so that the fold reads it by a reshape, with no index list: the Function's
    generated C is the same size for any number of sub-steps.
    """
    nx, nu, nw = axis.nx, axis.nu, axis.nw
    h = Ts / substeps
    per = 3 * (nu + nw + 1)
    xu, st = ca.SX.sym("xu", nx + nu), ca.SX.sym("stage", per)
    x, u = xu[:nx], xu[nx:]
    D, W = ca.reshape(st[: 3 * nu], nu, 3), ca.reshape(st[3 * nu : 3 * (nu + nw)], nw, 3)
    x_next = _rk4_substep(plant_function(axis), h, x, u, D, W, st[3 * (nu + nw) :])
    one = ca.Function("rk4_substep", [xu, st], [ca.vertcat(x_next, u)])
    fold = one.fold(substeps)  # the final accumulator only
    # The Function's own inputs are MX (a fold is an MX node), the sub-step's above SX.
    xm, um, stages = ca.MX.sym("x", nx), ca.MX.sym("u", nu), ca.MX.sym("stages", per * substeps)
    out = fold(ca.vertcat(xm, um), ca.reshape(stages, per, substeps))
    return ca.Function("rk4", [xm, um, stages], [out[:nx]], ["x", "u", "stages"], ["x_next"])


def _stage_sizes(nw: int, substeps: int, nu: int, tag: str = "") -> list[tuple[str, int]]:
    """One segment's stage values in the input column: unrolled ``d, w, F`` or the folded ``stages``."""
    S = 2 * substeps + 1
    if substeps > UNROLL_MAX:
        return [("stages" + tag, 3 * (nu + nw + 1) * substeps)]
    return [("d" + tag, nu * S), ("w" + tag, nw * S), ("F" + tag, S)]


def layout(nx: int, nw: int, substeps: int, noise: bool, nu: int = 1, delay: float = 0) -> dict[str, Any]:
    """Where each quantity sits in one sample's input column (folded sub-steps: :func:`_rk4_folded`).

    A slice per quantity, and ``"size"``: the column's length (an int). ``r`` has ``nu`` entries.
    A fractional ``delay``'s second segment (:func:`segments`) has its stage values after the first's,
    under the same keys with a ``1`` (``d1, w1, F1`` or ``stages1``).
    """
    sizes = [("r", nu), ("noise", nx if noise else 0)]
    for i, (_, _, m) in enumerate(segments(1.0, substeps, delay)):
        sizes += _stage_sizes(nw, m, nu, str(i) if i else "")
    out: dict[str, Any] = {}
    k = 0
    for key, n in sizes:
        out[key] = slice(k, k + n)
        k += n
    out["size"] = k
    return out


def sample_function(
    axis: Axis,
    step: ca.Function,
    Ts: float,
    *,
    substeps: int,
    delay: float,
    noise: bool,
    n_p: int = 0,
    plant_as_data: bool = False,
) -> ca.Function:
    """One sample of the loop: ``sample(acc, data) -> (acc_next, y)``.

    ``acc = (x, s, u_prev[, u_prev2], p)`` is the plant state, the controller state, the last
    computed control (``nu`` entries, as ``r`` and each of ``y``'s ``u, u_raw, d_hat``), with a
    fractional latency past one sample the one before it (:func:`held_controls`),
    and the step's parameter vector (``n_p`` entries, carried through unchanged, so that one
    compiled loop serves every design of the same axis); ``data`` is the sample's input column
    (``r``, noise, stage values of ``d, w, F`` per segment); ``y = (x, s, u, u_raw, d_hat)`` is recorded. The
    step reads the first ``step.size1_in(0)`` states of the plant (a driver lag it was not designed
    for is a state it does not measure). ``delay`` is the plant's latency in samples: the held input
    is the control of ``n`` samples ago, and of ``n + 1`` over the first ``f Ts`` (:func:`segments`).

    With ``plant_as_data`` (the robustness sweep: one compiled loop for every drawn plant) ``acc``
    also carries, after ``p`` and unchanged, the plant's matrices ``q`` (:func:`plant_parameters`,
    of ``axis``' shape), a gain on ``F`` and the plant's whole latency (``> 0.5``: one sample), and
    only ``delay``'s fraction is read; its sub-steps are written out, at most :data:`UNROLL_MAX`.
    """
    nx, nu, nw = axis.nx, axis.nu, axis.nw
    ns, n_meas = step.size1_in(2), step.size1_in(0)
    lay = layout(nx, nw, substeps, noise, nu, delay)
    pieces = segments(Ts, substeps, delay)
    folded = any(m > UNROLL_MAX for _, _, m in pieces)
    if plant_as_data and nu > 1:
        raise ValueError(f"a loop with the plant as data is one-axis; got a plant of {nu} inputs")
    if folded and plant_as_data:
        raise ValueError(
            f"a loop with the plant as data writes its sub-steps out: at most {UNROLL_MAX}, not {substeps}"
        )
    n_q = plant_parameters(axis).size + 2 if plant_as_data else 0
    nh = held_controls(delay, plant_as_data=plant_as_data)
    # MX keeps the folded sub-steps a loop. The stubs type SX and MX expressions apart; this code is
    # the same for both, so the symbols are untyped (Any) rather than cast at every use.
    sym: Any = ca.MX if folded else ca.SX
    acc, data = sym.sym("acc", nx + ns + nh * nu + n_p + n_q), sym.sym("data", lay["size"])
    k = nx + ns + nh * nu
    x, s, p = acc[:nx], acc[nx : nx + ns], acc[k : k + n_p]
    held = [acc[nx + ns + i * nu : nx + ns + (i + 1) * nu] for i in range(nh)]  # u_prev[, u_prev2]
    x_meas = x + data[lay["noise"]] if noise else x
    args = [x_meas[:n_meas], data[lay["r"]], s] + ([p] if n_p else [])
    u, s_next, d_hat, u_raw = step(*args)
    whole, fraction = split_delay(delay)
    past = [u, *held]  # the control of 0, 1[, 2] samples ago
    gain = 1.0
    if plant_as_data:
        q, gain, late = acc[k + n_p : k + n_p + n_q - 2], acc[k + n_p + n_q - 2], acc[k + n_p + n_q - 1]
        inputs = [ca.if_else(late > 0.5, past[i + 1], past[i]) for i in range(len(past) - 1)]
    else:
        q, inputs = None, past[whole : whole + 2]
    # Over the first segment the older control (with a fraction), over the second the newer one.
    applied = inputs[1:2] + inputs[:1] if fraction > 0.0 else inputs[:1]
    x_next = x
    for i, ((_, length, m), u_held) in enumerate(zip(pieces, applied if len(pieces) > 1 else applied[:1])):
        tag = str(i) if i else ""
        x_next = _segment(axis, length, m, x_next, u_held, data, lay, tag, gain, q)
    acc_next = ca.vertcat(x_next, s_next, u, *held[: nh - 1], acc[k:])
    return ca.Function(
        "lqrdob_sample",
        [acc, data],
        [acc_next, ca.vertcat(x, s, u, u_raw, d_hat)],
        ["acc", "data"],
        ["acc_next", "y"],
    )


def _segment(axis: Axis, length: float, m: int, x, u, data, lay: dict, tag: str, gain, q):
    """The plant over one segment of ``length`` s, ``u`` held, by ``m`` RK4 sub-steps; ``q``: the plant as data."""
    if m > UNROLL_MAX:
        return _rk4_folded(axis, length, m)(x, u, data[lay["stages" + tag]])
    d, w, F = data[lay["d" + tag]], data[lay["w" + tag]], data[lay["F" + tag]]
    if q is not None:
        return _rk4_unrolled(axis, length, m, plant_as_data=True)(x, u, d, w, gain * F, q)
    return _rk4_unrolled(axis, length, m)(x, u, d, w, F)


def block_function(sample: ca.Function, block: int) -> ca.Function:
    """``block`` samples in one Function, on the samples' columns stacked into one."""
    n_in = sample.size1_in(1)
    sym: Any = ca.SX if sample.is_a("SXFunction") else ca.MX  # either kind: see sample_function
    acc, data = sym.sym("acc", sample.size1_in(0)), sym.sym("data", n_in * block)
    ys = []
    a = acc
    for j in range(block):
        a, y = sample(a, data[j * n_in : (j + 1) * n_in])
        ys.append(y)
    return ca.Function("lqrdob_block", [acc, data], [a, ca.vertcat(*ys)], ["acc", "data"], ["acc_next", "y"])


def per_input(signal, t: np.ndarray, nu: int) -> list[np.ndarray]:
    """``signal`` at the times ``t``, one array per input: a scalar signal drives every input alike, a
    :class:`~lqrdob_casadi.model.scenario.PerInput` one each input its own (its values' last axis)."""
    v = np.asarray(signal(t), dtype=float)
    if v.ndim == t.ndim + 1:
        if v.shape[-1] != nu:
            raise ConfigError(f"a per-input signal of {v.shape[-1]} inputs drives a plant of {nu}")
        return [v[..., j] for j in range(nu)]
    return [v] * nu


def shared_w(scenario: Scenario, plant) -> Scenario:
    """A mirror's scenario with a ``w`` signal per column of its ``Dw``: one axis's channels (a
    :class:`~lqrdob_casadi.model.tiptilt_config.TipTiltConfig`'s scenario is the tip axis's) drive both."""
    if plant.nu == 1 or len(scenario.w) == plant.nw or len(scenario.w) * plant.nu != plant.nw:
        return scenario
    return replace(scenario, w=tuple(scenario.w) * plant.nu)


def sample_data(scenario, t, Ts, substeps, noise, nu: int = 1, delay: float = 0) -> np.ndarray:
    """The input columns of every sample, one row per sample, in :func:`layout` order (``delay``: its
    fraction's two segments, :func:`segments`, each at its own stage times)."""
    parts = [np.column_stack(per_input(scenario.r, t, nu))]
    if noise is not None:
        parts.append(noise)
    for start, length, m in segments(Ts, substeps, delay):
        parts += _stage_data(scenario, t + start, length, m, nu)
    return np.hstack(parts)


def _stage_data(scenario, t0: np.ndarray, length: float, substeps: int, nu: int) -> list[np.ndarray]:
    """The stage values of ``d, w, F`` of one segment starting at the times ``t0``, of ``substeps`` RK4 steps."""
    S = 2 * substeps + 1
    stages = t0[:, None] + (length / substeps / 2) * np.arange(S)[None, :]
    d, F = per_input(scenario.d, stages, nu), scenario.F(stages)
    w = [sig(stages) for sig in scenario.w]
    if substeps <= UNROLL_MAX:
        return [*d, *w, F]
    # Sub-step j reads stages 2j, 2j+1, 2j+2: each d input's three, w's three (channel-major), F's three.
    idx = 2 * np.arange(substeps)[:, None] + np.arange(3)[None, :]  # (substeps, 3)
    n = t0.size
    block = [np.stack([dc[:, idx] for dc in d], axis=-1).reshape(n, substeps, 3 * nu)]
    block.append(np.stack([wc[:, idx] for wc in w], axis=-1).reshape(n, substeps, 3 * len(w)))
    block.append(F[:, idx])
    return [np.concatenate(block, axis=2).reshape(n, -1)]


# A run's FunctionBuffer, once a thread: making one costs most of a millisecond (its work memory), a
# robustness plant's whole run some 20. Kept with the Function it belongs to (an id can be reused).
_BUFFERS = threading.local()


def _buffer(run: ca.Function) -> tuple[ca.FunctionBuffer, Callable[[], None]]:
    held = _BUFFERS.__dict__.setdefault("held", {})
    entry = held.get(id(run))
    if entry is None or entry[0] is not run:
        if len(held) >= 4:
            held.clear()
        entry = held[id(run)] = (run, *run.buffer())
    return entry[1], entry[2]


def evaluate_run(run: ca.Function, acc0: np.ndarray, data: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Evaluate the run on numpy memory, without converting to and from DM.

    A C-contiguous ``(samples, rows)`` array is, byte for byte, CasADi's column-major
    ``(rows * BLOCK, blocks)`` input with one block per column, and likewise for the output ``y``;
    converting 5 million doubles through DM would cost more than the simulation itself. Returns
    the accumulator after the last sample, to start the next chunk from.
    """
    acc_out = np.empty((run.size2_out(0), run.size1_out(0)))
    buf, evaluate = _buffer(run)
    for i, a in enumerate((np.ascontiguousarray(acc0), np.ascontiguousarray(data))):
        # CasADi's binding takes a buffer alone (its stubs want a size too), and numpy's stubs give
        # ndarray the buffer protocol only for Python >= 3.12: two stub gaps, not errors.
        buf.set_arg(i, memoryview(a))  # type: ignore[call-arg, arg-type]
    buf.set_res(0, memoryview(acc_out))  # type: ignore[call-arg, arg-type]
    buf.set_res(1, memoryview(y))  # type: ignore[call-arg, arg-type]
    evaluate()
    if buf.ret() != 0:
        raise RuntimeError(f"the simulation Function {run.name()} returned {buf.ret()}")
    return acc_out[-1].copy()
