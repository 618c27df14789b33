"""The sampled-data closed loop: the continuous plant between samples, the controller step at them.

At every sample ``t_k = k Ts`` the controller step (:func:`lqrdob_casadi.symbolic.controller_step`,
the single definition of the step) reads the measured state ``x_k + n_k``, the reference ``r(t_k)``
and its state ``s_k = (xr_k, sigma_k)``; its ``u_k`` is held over ``[t_k, t_k+1)`` (zero-order hold),
or over ``[t_k+1, t_k+2)`` with one sample of computational delay. Between samples the plant

    x' = (A1 + D2 F(t) E1) x + B1 (u + d(t)) + Dw w(t)

is integrated with fixed-step RK4, ``substeps`` steps a sample, the signals ``d, w, F`` taken at the
RK4 stage times (precomputed with numpy and fed in as data).

A run is one CasADi Function evaluated chunk after chunk: a per-sample Function (step + RK4)
composed with ``mapaccum`` over up to ``CHUNK_BLOCKS`` blocks of samples, the state carried between
chunks, through generated and compiled C where a compiler is present and CasADi's virtual machine
otherwise. Above ``UNROLL_MAX`` RK4 sub-steps a sample (a slow ``Ts``) the sub-steps are folded, not
written out, so the generated C does not grow with them. A run longer than ``MEMORY_BUDGET`` allows
is refused before it starts (:func:`check_run_length`). :func:`simulate_reference` is the slow second method for tests:
the same step, the plant by ``scipy.integrate.solve_ivp`` (DOP853) from the axis matrices.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..model.axis import Axis
from ..design.controller import DiscreteController
from ..errors import ScenarioError
from ..model.scenario import Scenario
from ..symbolic import controller_parameters, controller_step, plant_function

__all__ = [
    "SimResult",
    "simulate",
    "simulate_reference",
    "sample_function",
    "rk4_function",
    "default_substeps",
    "check_run_length",
    "run_bytes",
    "DEFAULT_SUBSTEPS",
    "MEMORY_BUDGET",
    "UNROLL_MAX",
]

# RK4 steps per sample, at least. On the paper's axis (fastest open-loop mode |lambda| = 34 rad/s,
# Ts = 200 us) 2 steps give a largest state error of 1.7e-13 over the 40 s run against DOP853 at
# rtol 1e-12 (1 step: 3e-12; docs/simulation.md). A stiffer axis gets enough steps to keep
# h |lambda| <= 0.02: RK4's global error grows as (h lambda)^4, which extrapolates the measured
# 1.7e-13 at h |lambda| = 0.0034 to about 2e-10 there (an extrapolation, not a measurement).
DEFAULT_SUBSTEPS = 2
H_LAMBDA_MAX = 0.02
# Samples per call of the mapaccum'd Function. CasADi builds mapaccum in time linear in the number
# of calls (about 6 us each), 1.2 s for 200,000 samples; a block of samples per call divides that
# and leaves the arithmetic (and the generated C) unchanged.
BLOCK = 25
# Blocks per evaluated chunk: 204,800 samples, so the paper's 40 s run (200,001) is one chunk.
CHUNK_BLOCKS = 8192
# Sub-steps written out in the generated C; above this the RK4 step is one Function looped over by
# CasADi's fold, so the generated simulator (and its compile time) does not grow with the count.
UNROLL_MAX = 16
# What a run may hold in memory: its inputs, outputs and the SimResult arrays (run_bytes). A longer
# run is refused before it starts, with the samples and memory it would need.
MEMORY_BUDGET = 1.5e9  # bytes


@dataclass(frozen=True, eq=False)
class SimResult:
    """A simulated run, one row per sample ``t_k = k Ts``.

    Attributes
    ----------
    t : (N,) array
        Sample times, s.
    x, x_meas : (N, nx) arrays
        Plant state at the samples, and the state the controller read (``x`` plus noise).
    s : (N, ns) array
        The controller's own state fed to the step at each sample, ``(e_r, sigma, r_prev)``.
    xr : (N, nx) array
        Reference state (from ``s``, :meth:`DiscreteController.split_state`).
    sigma : (N,) array
        Observer state (``s[nx]``).
    z, z_r : (N,) arrays
        Position ``C1 x`` and reference position ``C1 xr``.
    r, d, F : (N,) arrays
        Reference, input disturbance and uncertainty at the samples.
    w : (N, nw) array
        Exogenous disturbance at the samples.
    d_hat : (N,) array
        Disturbance estimate of the step.
    u, u_raw : (N,) arrays
        The step's output (after saturation) and its value before saturation.
    u_applied : (N,) array
        The control held over ``[t_k, t_k+1)``: ``u`` itself, or ``u`` one sample late with a delay.
    wall_s : float
        Seconds of the evaluation of the run (data in and out included; compile and build excluded).
    compile_s : float
        Seconds spent generating and compiling C in this call (0 when the cache had it).
    build_s : float
        Seconds spent building the CasADi Functions and the input data.
    compiled : bool
        Whether the run went through compiled C (False: CasADi's VM, or the reference integrator).
    substeps : int
        RK4 steps per sample (0 for the reference integrator).
    delay : int
    """

    t: np.ndarray
    x: np.ndarray
    x_meas: np.ndarray
    s: np.ndarray
    xr: np.ndarray
    sigma: np.ndarray
    z: np.ndarray
    z_r: np.ndarray
    r: np.ndarray
    d: np.ndarray
    w: np.ndarray
    F: np.ndarray
    d_hat: np.ndarray
    u: np.ndarray
    u_raw: np.ndarray
    u_applied: np.ndarray
    wall_s: float
    compile_s: float
    build_s: float
    compiled: bool
    substeps: int
    delay: int

    @property
    def Ts(self) -> float:
        return float(self.t[1] - self.t[0])

    @property
    def diverged_at(self) -> float | None:
        """The first sample time at which the plant state is no longer finite, or None."""
        bad = np.flatnonzero(~np.isfinite(self.x).all(axis=1))
        return float(self.t[bad[0]]) if bad.size else None


def default_substeps(axis: Axis, Ts: float) -> int:
    """RK4 steps per sample: ``DEFAULT_SUBSTEPS``, or more for an axis with faster modes."""
    lam = max(float(np.max(np.abs(np.linalg.eigvals(axis.A(F))))) for F in (-1.0, 0.0, 1.0))
    return max(DEFAULT_SUBSTEPS, int(np.ceil(Ts * lam / H_LAMBDA_MAX)))


def run_bytes(axis: Axis, *, ns: int, substeps: int, noise: bool) -> int:
    """Bytes a run holds per sample: its input column, its output row and the SimResult arrays."""
    nx, nw = axis.nx, axis.nw
    data = _layout(nx, nw, substeps, noise)["size"]
    y = nx + ns + 3
    result = 1 + 4 * nx + ns + nw + 10  # t, x, x_meas, xr, noise, s, w and the scalar signals
    return 8 * (data + y + result)


def check_run_length(axis: Axis, scenario: Scenario, Ts: float, *, ns: int, substeps: int | None = None,
                     runs: int = 1, budget: float = MEMORY_BUDGET) -> int:
    """Refuse, before anything is built, a run whose arrays would exceed ``budget`` bytes.

    ``runs`` is how many such runs are held at once (a comparison keeps every method's). Returns
    the number of samples. Raises :class:`~lqrdob_casadi.errors.ScenarioError` naming
    ``[scenario] duration`` with the samples and memory the run would need.
    """
    substeps = default_substeps(axis, Ts) if substeps is None else substeps
    samples = math.floor(scenario.duration / Ts + 1e-9) + 1 if math.isfinite(scenario.duration / Ts) else math.inf
    need = samples * run_bytes(axis, ns=ns, substeps=substeps, noise=scenario.has_noise) * runs
    if need > budget:
        longest = budget / (run_bytes(axis, ns=ns, substeps=substeps, noise=scenario.has_noise) * runs) * Ts
        raise ScenarioError(
            f"[scenario] duration = {scenario.duration:g} s is {samples:.4g} samples at Ts = {Ts:g} s and would "
            f"need {need / 1e9:.3g} GB of memory{f' for {runs} runs' if runs > 1 else ''}, over the budget of "
            f"{budget / 1e9:g} GB; shorten it to at most {longest:.4g} s"
            + (" (or simulate the design alone with --no-compare)" if runs > 1 else "")
        )
    return int(samples)


def _rk4_substep(axis: Axis, h: float, x, u, d, W, F):
    """One RK4 step of length ``h``; ``d, W, F`` hold the start, middle and end stage values."""
    plant = plant_function(axis)
    k1 = plant(x, u, d[0], W[:, 0], F[0])
    k2 = plant(x + h / 2 * k1, u, d[1], W[:, 1], F[1])
    k3 = plant(x + h / 2 * k2, u, d[1], W[:, 1], F[1])
    k4 = plant(x + h * k3, u, d[2], W[:, 2], F[2])
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def rk4_function(axis: Axis, Ts: float, substeps: int) -> ca.Function:
    """The plant over one sample with ``u`` held: ``rk4(x, u, d, w, F) -> x_next``.

    ``d`` and ``F`` hold the signal at the ``2 substeps + 1`` stage times ``t_k + i h / 2``
    (``h = Ts / substeps``); ``w`` holds them for every channel, channel after channel. Up to
    :data:`UNROLL_MAX` sub-steps are written out (SX); more are one sub-step Function folded over
    the sub-steps (``mapaccum``), whose size does not depend on their number.
    """
    nx, nw, S = axis.nx, axis.nw, 2 * substeps + 1
    h = Ts / substeps
    if substeps <= UNROLL_MAX:
        x, u = ca.SX.sym("x", nx), ca.SX.sym("u")
        d, w, F = ca.SX.sym("d", S), ca.SX.sym("w", nw * S), ca.SX.sym("F", S)
        W = ca.reshape(w, S, nw).T  # column i: w at stage time i
        xi = x
        for j in range(substeps):
            a, b = 2 * j, 2 * j + 3  # start, middle and end of the sub-step
            xi = _rk4_substep(axis, h, xi, u, d[a:b], W[:, a:b], F[a:b])
        return ca.Function("rk4", [x, u, d, w, F], [xi], ["x", "u", "d", "w", "F"], ["x_next"])
    # Convenience form of the folded integrator: the stage values as the unrolled one takes them.
    x, u = ca.MX.sym("x", nx), ca.MX.sym("u")
    d, w, F = ca.MX.sym("d", S), ca.MX.sym("w", nw * S), ca.MX.sym("F", S)
    W = ca.reshape(w, S, nw).T  # (nw, S)
    per_step = [ca.vertcat(d[2 * j:2 * j + 3], ca.vec(W[:, 2 * j:2 * j + 3]), F[2 * j:2 * j + 3])
                for j in range(substeps)]
    x_next = _rk4_folded(axis, Ts, substeps)(x, u, ca.vertcat(*per_step))
    return ca.Function("rk4", [x, u, d, w, F], [x_next], ["x", "u", "d", "w", "F"], ["x_next"])


def _rk4_folded(axis: Axis, Ts: float, substeps: int) -> ca.Function:
    """``rk4(x, u, stages) -> x_next`` as one sub-step folded over the sub-steps (``mapaccum``).

    ``stages`` holds, sub-step after sub-step, the three stage values (start, middle, end) of ``d``,
    of every ``w`` channel (channel-major per stage) and of ``F``: ``3 (2 + nw)`` numbers each. The
    data is laid out so that the fold reads it by a reshape, with no index list: the Function's
    generated C is the same size for any number of sub-steps.
    """
    nx, nw = axis.nx, axis.nw
    h = Ts / substeps
    xu, st = ca.SX.sym("xu", nx + 1), ca.SX.sym("stage", 3 * (2 + nw))
    x, u = xu[:nx], xu[nx]
    x_next = _rk4_substep(axis, h, x, u, st[0:3], ca.reshape(st[3:3 + 3 * nw], nw, 3), st[3 + 3 * nw:])
    one = ca.Function("rk4_substep", [xu, st], [ca.vertcat(x_next, u)])
    fold = one.fold(substeps)  # the final accumulator only
    x, u, stages = ca.MX.sym("x", nx), ca.MX.sym("u"), ca.MX.sym("stages", 3 * (2 + nw) * substeps)
    out = fold(ca.vertcat(x, u), ca.reshape(stages, 3 * (2 + nw), substeps))
    return ca.Function("rk4", [x, u, stages], [out[:nx]], ["x", "u", "stages"], ["x_next"])


def _layout(nx: int, nw: int, substeps: int, noise: bool) -> dict[str, slice]:
    """Where each quantity sits in one sample's input column (folded sub-steps: :func:`_rk4_folded`)."""
    S = 2 * substeps + 1
    if substeps > UNROLL_MAX:
        sizes = [("r", 1), ("noise", nx if noise else 0), ("stages", 3 * (2 + nw) * substeps)]
    else:
        sizes = [("r", 1), ("noise", nx if noise else 0), ("d", S), ("w", nw * S), ("F", S)]
    out, k = {}, 0
    for key, n in sizes:
        out[key] = slice(k, k + n)
        k += n
    out["size"] = k
    return out


def sample_function(
    axis: Axis, step: ca.Function, Ts: float, *, substeps: int, delay: int, noise: bool, n_p: int = 0
) -> ca.Function:
    """One sample of the loop: ``sample(acc, data) -> (acc_next, y)``.

    ``acc = (x, s, u_prev, p)`` is the plant state, the controller state, the last computed control
    and the step's parameter vector (``n_p`` entries, carried through unchanged, so that one
    compiled loop serves every design of the same axis); ``data`` is the sample's input column
    (``r``, noise, stage values of ``d, w, F``); ``y = (x, s, u, u_raw, d_hat)`` is recorded.
    """
    nx, nw = axis.nx, axis.nw
    ns = step.size1_in(2)
    lay = _layout(nx, nw, substeps, noise)
    folded = substeps > UNROLL_MAX
    rk4 = _rk4_folded(axis, Ts, substeps) if folded else rk4_function(axis, Ts, substeps)
    sym = ca.MX if folded else ca.SX  # MX keeps the folded sub-steps a loop
    acc, data = sym.sym("acc", nx + ns + 1 + n_p), sym.sym("data", lay["size"])
    x, s, u_prev, p = acc[:nx], acc[nx : nx + ns], acc[nx + ns], acc[nx + ns + 1 :]
    x_meas = x + data[lay["noise"]] if noise else x
    args = [x_meas, data[lay["r"]], s] + ([p] if n_p else [])
    u, s_next, d_hat, u_raw = step(*args)
    u_applied = u_prev if delay else u
    if folded:
        x_next = rk4(x, u_applied, data[lay["stages"]])
    else:
        x_next = rk4(x, u_applied, data[lay["d"]], data[lay["w"]], data[lay["F"]])
    return ca.Function(
        "lqrdob_sample", [acc, data], [ca.vertcat(x_next, s_next, u, p), ca.vertcat(x, s, u, u_raw, d_hat)],
        ["acc", "data"], ["acc_next", "y"],
    )


def _block_function(sample: ca.Function, block: int) -> ca.Function:
    """``block`` samples in one Function, on the samples' columns stacked into one."""
    n_in = sample.size1_in(1)
    sym = ca.SX if sample.is_a("SXFunction") else ca.MX
    acc, data = sym.sym("acc", sample.size1_in(0)), sym.sym("data", n_in * block)
    ys = []
    a = acc
    for j in range(block):
        a, y = sample(a, data[j * n_in : (j + 1) * n_in])
        ys.append(y)
    return ca.Function("lqrdob_block", [acc, data], [a, ca.vertcat(*ys)], ["acc", "data"], ["acc_next", "y"])


def _is_expression(step: ca.Function) -> bool:
    """True for a step CasADi can inline and generate (not an External or a Callback)."""
    return step.is_a("SXFunction") or step.is_a("MXFunction")


def _grid(scenario: Scenario, Ts: float) -> np.ndarray:
    n = int(np.floor(scenario.duration / Ts + 1e-9)) + 1
    if n < 2:
        raise ScenarioError(
            f"[scenario] duration must be at least one sample period Ts = {Ts:g} s; got {scenario.duration!r}"
        )
    return np.arange(n) * Ts


def _noise(scenario: Scenario, n: int) -> np.ndarray:
    rng = np.random.default_rng(scenario.noise_seed)
    return rng.standard_normal((n, len(scenario.noise_std))) * np.asarray(scenario.noise_std)


def _data(scenario, t, Ts, substeps, noise) -> np.ndarray:
    """The input columns of every sample, one row per sample, in :func:`_layout` order."""
    S = 2 * substeps + 1
    stages = t[:, None] + (Ts / substeps / 2) * np.arange(S)[None, :]
    parts = [scenario.r(t)[:, None]]
    if noise is not None:
        parts.append(noise)
    d, F = scenario.d(stages), scenario.F(stages)
    w = [sig(stages) for sig in scenario.w]
    if substeps <= UNROLL_MAX:
        parts += [d, *w, F]
        return np.hstack(parts)
    # Sub-step j reads stages 2j, 2j+1, 2j+2: d's three, w's three (channel-major), F's three.
    idx = 2 * np.arange(substeps)[:, None] + np.arange(3)[None, :]  # (substeps, 3)
    n = t.size
    block = [d[:, idx]]  # (n, substeps, 3)
    block.append(np.stack([wc[:, idx] for wc in w], axis=-1).reshape(n, substeps, 3 * len(w)))
    block.append(F[:, idx])
    parts.append(np.concatenate(block, axis=2).reshape(n, -1))
    return np.hstack(parts)


def _step_and_parameters(controller: DiscreteController, step: ca.Function | None):
    """The step to run and its parameter vector (empty for a step without the ``p`` input)."""
    if step is None:
        # The parametric step is controller_step with the gains as data instead of folded constants.
        return controller_step(controller, parametric=True), controller_parameters(controller)
    if step.n_in() == 4:
        return step, controller_parameters(controller)
    if step.n_in() != 3 or step.n_out() != 4:
        raise ValueError(
            f"step must map (x, r, s[, p]) to (u, s_next, d_hat, u_raw); got {step.n_in()} inputs and {step.n_out()} outputs"
        )
    return step, np.zeros(0)


# Built (and compiled) loops of the default step, by everything they depend on: the plant, Ts, the
# integrator, the options and the length, but not the gains (which are data).
_LOOPS: dict[tuple, tuple[ca.Function, bool]] = {}
_MAX_LOOPS = 8


def _loop(axis, step, n_p, Ts, substeps, delay, noise, n_blocks, compiled, cache_dir, *, reuse):
    """The run Function, whether it is compiled, and the seconds spent compiling it now."""
    from ..ccode.build import c_compiler, compile_function

    key = None
    if reuse:
        mats = tuple(np.asarray(m, float).tobytes() for m in (axis.A1, axis.B1, axis.D2, axis.E1, axis.Dw))
        # The step's state size tells its structure apart (ns grows by u_prev for a delay design).
        key = (mats, axis.nx, axis.nw, step.size1_in(2), n_p, Ts, substeps, delay, noise, n_blocks, compiled, str(cache_dir))
        if key in _LOOPS:
            return (*_LOOPS[key], 0.0)
    sample = sample_function(axis, step, Ts, substeps=substeps, delay=delay, noise=noise, n_p=n_p)
    run = _block_function(sample, BLOCK).mapaccum("lqrdob_sim", n_blocks)
    use_c, compile_s = compiled, 0.0
    if compiled and not _is_expression(step):
        warnings.warn("the step is not a CasADi expression (e.g. an External): the loop runs in the VM", RuntimeWarning, stacklevel=3)
        use_c = False
    elif compiled and c_compiler() is None:
        warnings.warn("no C compiler found: the simulation runs in CasADi's VM", RuntimeWarning, stacklevel=3)
        use_c = False
    if use_c:
        built = compile_function(run, cache_dir=cache_dir)
        run, compile_s = built.function, built.compile_s
    if key is not None:
        if len(_LOOPS) >= _MAX_LOOPS:
            _LOOPS.pop(next(iter(_LOOPS)))
        _LOOPS[key] = (run, use_c)
    return run, use_c, compile_s


def simulate(
    axis: Axis,
    controller: DiscreteController,
    scenario: Scenario,
    *,
    step: ca.Function | None = None,
    substeps: int | None = None,
    compiled: bool = True,
    cache_dir=None,
) -> SimResult:
    """Simulate the sampled-data loop in one CasADi evaluation.

    Parameters
    ----------
    axis : Axis
        The plant as it is (with its uncertainty; the controller only knows the nominal model).
    controller : DiscreteController
        The numbers of the step (``design.controller``).
    scenario : Scenario
    step : casadi.Function, optional
        The controller step, ``(x, r, s) -> (u, s_next, d_hat, u_raw)`` (or with a fourth input
        ``p``, fed :func:`~lqrdob_casadi.symbolic.controller_parameters`). Default:
        ``controller_step(controller, parametric=True)``, whose loop is built and compiled once for
        every design of the same axis. A compiled C step (software in the loop) can be given here;
        a step that CasADi cannot generate (an External) runs the loop in the VM.
    substeps : int, optional
        RK4 steps per sample; default :func:`default_substeps` (2 for the paper's axis).
    compiled : bool
        Generate C for the run, compile it with ``$CC`` (default gcc) ``-O2`` into a cache and
        evaluate that. Without a compiler (or with an opaque step) the VM runs it, with a warning.
    cache_dir : path, optional
        Where compiled runs are kept (default :func:`lqrdob_casadi.ccode.build.default_cache_dir`).

    Returns
    -------
    SimResult
    """
    t0 = time.perf_counter()
    Ts, nx = controller.Ts, axis.nx
    substeps = default_substeps(axis, Ts) if substeps is None else substeps
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise ValueError(f"substeps must be an integer >= 1; got {substeps!r}")
    reuse = step is None
    step, p = _step_and_parameters(controller, step)
    check_run_length(axis, scenario, Ts, ns=step.size1_in(2), substeps=substeps)
    t = _grid(scenario, Ts)
    n = t.size
    n_blocks = -(-n // BLOCK)
    # A long run is evaluated in chunks of CHUNK_BLOCKS blocks through one Function, the state carried
    # from chunk to chunk: building a mapaccum costs time and memory beyond linear in its calls
    # (800,000 samples in one took 30 s and 2 GB), and each chunk's input data is made just in time.
    chunk = min(n_blocks, CHUNK_BLOCKS)
    n_chunks = -(-n_blocks // chunk)
    # The last block (and chunk) runs past the duration; its extra samples are dropped.
    n_run = n_chunks * chunk * BLOCK
    noise = _noise(scenario, n_run) if scenario.has_noise else None
    run, use_c, compile_s = _loop(
        axis, step, p.size, Ts, substeps, scenario.delay, noise is not None, chunk, compiled, cache_dir, reuse=reuse
    )
    build_s = time.perf_counter() - t0 - compile_s

    # s(0) = 0: the controller starts at rest; u_prev = 0 before the first sample.
    ns = step.size1_in(2)
    acc = np.concatenate([scenario.x0, np.zeros(ns + 1), p])
    y = np.empty((n_run, nx + ns + 3))
    wall_s = 0.0
    rows = chunk * BLOCK
    for c in range(n_chunks):
        k = slice(c * rows, (c + 1) * rows)
        data = _data(scenario, np.arange(k.start, k.stop) * Ts, Ts, substeps, None if noise is None else noise[k])
        t1 = time.perf_counter()
        acc = _evaluate(run, acc, data, y[k])
        wall_s += time.perf_counter() - t1
    return _result(
        axis, controller, scenario, t, y[:n], noise, wall_s=wall_s, compile_s=compile_s, build_s=build_s,
        compiled=use_c, substeps=substeps,
    )


def _evaluate(run: ca.Function, acc0: np.ndarray, data: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Evaluate the run on numpy memory, without converting to and from DM.

    A C-contiguous ``(samples, rows)`` array is, byte for byte, CasADi's column-major
    ``(rows * BLOCK, blocks)`` input with one block per column, and likewise for the output ``y``;
    converting 5 million doubles through DM would cost more than the simulation itself. Returns
    the accumulator after the last sample, to start the next chunk from.
    """
    acc_out = np.empty((run.size2_out(0), run.size1_out(0)))
    buf, evaluate = run.buffer()
    for i, a in enumerate((np.ascontiguousarray(acc0), np.ascontiguousarray(data))):
        buf.set_arg(i, memoryview(a))
    buf.set_res(0, memoryview(acc_out))
    buf.set_res(1, memoryview(y))
    evaluate()
    if buf.ret() != 0:
        raise RuntimeError(f"the simulation Function {run.name()} returned {buf.ret()}")
    return acc_out[-1].copy()


def _result(axis, controller, scenario, t, y, noise, **info) -> SimResult:
    nx = axis.nx
    n = t.size
    ns = y.shape[1] - nx - 3
    x, s = y[:, :nx], y[:, nx : nx + ns]
    xr, sigma = controller.split_state(s)
    u, u_raw, d_hat = y[:, nx + ns], y[:, nx + ns + 1], y[:, nx + ns + 2]
    x_meas = x + noise[:n] if noise is not None else x.copy()
    u_applied = np.concatenate([[0.0], u[:-1]]) if scenario.delay else u.copy()
    C1 = axis.C1[0]
    return SimResult(
        t=t, x=x, x_meas=x_meas, s=s, xr=xr, sigma=sigma, z=x @ C1, z_r=xr @ C1,
        r=scenario.r(t), d=scenario.d(t), w=np.column_stack([sig(t) for sig in scenario.w]), F=scenario.F(t),
        d_hat=d_hat, u=u, u_raw=u_raw, u_applied=u_applied, delay=scenario.delay, **info,
    )


def simulate_reference(
    axis: Axis,
    controller: DiscreteController,
    scenario: Scenario,
    *,
    step: ca.Function | None = None,
    rtol: float = 1e-12,
    atol: float = 1e-14,
) -> SimResult:
    """The same loop with the plant integrated by ``solve_ivp`` (DOP853) between samples.

    A second method for tests: a Python loop over the samples (about a millisecond each), the plant
    written from the axis matrices with numpy, the signals evaluated wherever DOP853 asks.
    """
    from scipy.integrate import solve_ivp

    Ts, nx = controller.Ts, axis.nx
    step, p = _step_and_parameters(controller, step)
    extra = [p] if p.size else []
    t = _grid(scenario, Ts)
    noise = _noise(scenario, t.size) if scenario.has_noise else None
    B1, Dw = axis.B1[:, 0], axis.Dw
    DE = axis.D2 @ axis.E1
    r = scenario.r(t)

    def rhs(tau, x, u):
        w = np.array([sig(tau) for sig in scenario.w]).reshape(-1)
        return (axis.A1 + float(scenario.F(tau)) * DE) @ x + B1 * (u + float(scenario.d(tau))) + Dw @ w

    t1 = time.perf_counter()
    x = np.asarray(scenario.x0, dtype=float)
    s = np.zeros(step.size1_in(2))
    u_prev = 0.0
    y = np.empty((t.size, nx + s.size + 3))
    for k in range(t.size):
        x_meas = x + noise[k] if noise is not None else x
        u, s_next, d_hat, u_raw = (float(v) if v.numel() == 1 else np.asarray(v).ravel() for v in step(x_meas, r[k], s, *extra))
        y[k] = np.concatenate([x, s, [u, u_raw, d_hat]])
        u_applied = u_prev if scenario.delay else u
        sol = solve_ivp(rhs, (t[k], t[k] + Ts), x, method="DOP853", rtol=rtol, atol=atol, args=(u_applied,))
        x, s, u_prev = sol.y[:, -1], s_next, u
    wall_s = time.perf_counter() - t1
    return _result(axis, controller, scenario, t, y, noise, wall_s=wall_s, compile_s=0.0, build_s=0.0, compiled=False, substeps=0)
