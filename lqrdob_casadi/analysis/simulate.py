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
is refused before it starts (:func:`check_run_length`).
:func:`~lqrdob_casadi.analysis.reference.simulate_reference` is the slow second method for tests: the
same step, the plant by ``scipy.integrate.solve_ivp`` (DOP853) from the axis matrices.
"""

from __future__ import annotations

import math
import time
import warnings
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ..controllers.base import Setpoint
from ..controllers.discrete import DiscreteController
from ..errors import ScenarioError
from ..model.axis import Axis
from ..model.scenario import Scenario
from ..symbolic import controller_parameters, controller_step
from .result import SimResult
from .sample import (  # noqa: F401  (re-exported: the simulator's integrator settings)
    DEFAULT_SUBSTEPS,
    H_LAMBDA_MAX,
    UNROLL_MAX,
    block_function,
    default_substeps,
    layout,
    rk4_function,
    sample_data,
    sample_function,
)

if TYPE_CHECKING:
    from ..controllers.base import Competitor

__all__ = [
    "SimResult",
    "record_state",
    "simulate",
    "time_grid",
    "evaluate_run",
    "sample_function",
    "rk4_function",
    "default_substeps",
    "check_run_length",
    "run_bytes",
    "DEFAULT_SUBSTEPS",
    "MEMORY_BUDGET",
    "UNROLL_MAX",
]

# Samples per call of the mapaccum'd Function. CasADi builds mapaccum in time linear in the number
# of calls (about 6 us each), 1.2 s for 200,000 samples; a block of samples per call divides that
# and leaves the arithmetic (and the generated C) unchanged.
BLOCK = 25
# Blocks per evaluated chunk: 204,800 samples, so the paper's 40 s run (200,001) is one chunk.
CHUNK_BLOCKS = 8192
# What a run may hold in memory: its inputs, outputs and the SimResult arrays (run_bytes). A longer
# run is refused before it starts, with the samples and memory it would need.
MEMORY_BUDGET = 1.5e9  # bytes


def run_bytes(axis: Axis, *, ns: int, substeps: int, noise: bool) -> int:
    """Bytes a run holds per sample: its input column, its output row and the SimResult arrays."""
    nx, nw = axis.nx, axis.nw
    data = layout(nx, nw, substeps, noise)["size"]
    y = nx + ns + 3
    result = 1 + 4 * nx + ns + nw + 10  # t, x, x_meas, xr, noise, s, w and the scalar signals
    return 8 * (data + y + result)


def check_run_length(
    axis: Axis,
    scenario: Scenario,
    Ts: float,
    *,
    ns: int,
    substeps: int | None = None,
    runs: int = 1,
    budget: float = MEMORY_BUDGET,
) -> int:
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


def _is_expression(step: ca.Function) -> bool:
    """True for a step CasADi can inline and generate (not an External or a Callback)."""
    return step.is_a("SXFunction") or step.is_a("MXFunction")


def time_grid(scenario: Scenario, Ts: float) -> np.ndarray:
    """The sample times ``k Ts`` of a run, ``0 <= t <= duration`` (shared by every simulator of the loop)."""
    n = int(np.floor(scenario.duration / Ts + 1e-9)) + 1
    if n < 2:
        raise ScenarioError(
            f"[scenario] duration must be at least one sample period Ts = {Ts:g} s; got {scenario.duration!r}"
        )
    return np.arange(n) * Ts


def _noise(scenario: Scenario, n: int) -> np.ndarray:
    rng = np.random.default_rng(scenario.noise_seed)
    return rng.standard_normal((n, len(scenario.noise_std))) * np.asarray(scenario.noise_std)


def _step_and_parameters(controller: DiscreteController | Competitor, step: ca.Function | None):
    """The step to run and its parameter vector (empty for a step without the ``p`` input)."""
    if not isinstance(controller, DiscreteController):  # a competitor: its own step, gains folded in
        step = controller.step_function() if step is None else step
    elif step is None:
        # The parametric step is controller_step with the gains as data instead of folded constants.
        return controller_step(controller, parametric=True), controller_parameters(controller)
    if step.n_in() == 4 and isinstance(controller, DiscreteController):
        return step, controller_parameters(controller)
    if step.n_in() != 3 or step.n_out() != 4:
        raise ValueError(
            f"step must map (x, r, s[, p]) to (u, s_next, d_hat, u_raw); "
            f"got {step.n_in()} inputs and {step.n_out()} outputs"
        )
    return step, np.zeros(0)


# Built (and compiled) loops of the default step, by everything they depend on: the plant, Ts, the
# integrator, the options and the length, but not the gains (which are data).
_LOOPS: dict[tuple, tuple[ca.Function, bool]] = {}
_MAX_LOOPS = 8


def _loop(axis, step, n_p, Ts, substeps, delay, noise, n_blocks, compiled, cache_dir, *, reuse):
    """The run Function, whether it is compiled, and the seconds spent compiling it now."""
    from .._build import c_compiler, compile_function

    key = None
    if reuse:
        mats = tuple(np.asarray(m, float).tobytes() for m in (axis.A1, axis.B1, axis.D2, axis.E1, axis.Dw))
        # The step's state size tells its structure apart (ns grows by u_prev for a delay design).
        key = (
            mats,
            axis.nx,
            axis.nw,
            step.size1_in(2),
            n_p,
            Ts,
            substeps,
            delay,
            noise,
            n_blocks,
            compiled,
            str(cache_dir),
        )
        if key in _LOOPS:
            return (*_LOOPS[key], 0.0)
    sample = sample_function(axis, step, Ts, substeps=substeps, delay=delay, noise=noise, n_p=n_p)
    run = block_function(sample, BLOCK).mapaccum("lqrdob_sim", n_blocks)
    use_c, compile_s = compiled, 0.0
    if compiled and not _is_expression(step):
        warnings.warn(
            "the step is not a CasADi expression (e.g. an External): the loop runs in the VM",
            RuntimeWarning,
            stacklevel=3,
        )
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
    controller: DiscreteController | Competitor,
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
        Where compiled runs are kept (default :func:`lqrdob_casadi._build.default_cache_dir`).

    Returns
    -------
    SimResult
    """
    t0 = time.perf_counter()
    if not isinstance(controller, DiscreteController):
        scenario = controller.follow(scenario)  # a competitor follows the reference model's output
    Ts, nx = controller.Ts, axis.nx
    substeps = default_substeps(axis, Ts) if substeps is None else substeps
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise ValueError(f"substeps must be an integer >= 1; got {substeps!r}")
    reuse = step is None and isinstance(controller, DiscreteController)  # gains as data: one loop for all
    step, p = _step_and_parameters(controller, step)
    check_run_length(axis, scenario, Ts, ns=step.size1_in(2), substeps=substeps)
    t = time_grid(scenario, Ts)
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
        data = sample_data(scenario, np.arange(k.start, k.stop) * Ts, Ts, substeps, None if noise is None else noise[k])
        t1 = time.perf_counter()
        acc = evaluate_run(run, acc, data, y[k])
        wall_s += time.perf_counter() - t1
    return _result(
        axis,
        controller,
        scenario,
        t,
        y[:n],
        noise,
        wall_s=wall_s,
        compile_s=compile_s,
        build_s=build_s,
        compiled=use_c,
        substeps=substeps,
    )


def evaluate_run(run: ca.Function, acc0: np.ndarray, data: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Evaluate the run on numpy memory, without converting to and from DM.

    A C-contiguous ``(samples, rows)`` array is, byte for byte, CasADi's column-major
    ``(rows * BLOCK, blocks)`` input with one block per column, and likewise for the output ``y``;
    converting 5 million doubles through DM would cost more than the simulation itself. Returns
    the accumulator after the last sample, to start the next chunk from.
    """
    acc_out = np.empty((run.size2_out(0), run.size1_out(0)))
    buf, evaluate = run.buffer()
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


def record_state(controller, s: np.ndarray, scenario: Scenario, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(xr, sigma)`` of a run: the controller's own, or for a competitor the reference model it followed."""
    xr, sigma = controller.split_state(s)
    return (scenario.r.states(t) if isinstance(scenario.r, Setpoint) else xr), sigma


def _result(axis, controller, scenario, t, y, noise, **info) -> SimResult:
    nx = axis.nx
    n = t.size
    ns = y.shape[1] - nx - 3
    x, s = y[:, :nx], y[:, nx : nx + ns]
    xr, sigma = record_state(controller, s, scenario, t)
    u, u_raw, d_hat = y[:, nx + ns], y[:, nx + ns + 1], y[:, nx + ns + 2]
    x_meas = x + noise[:n] if noise is not None else x.copy()
    u_applied = np.concatenate([[0.0], u[:-1]]) if scenario.delay else u.copy()
    C1 = axis.C1[0]
    return SimResult(
        t=t,
        x=x,
        x_meas=x_meas,
        s=s,
        xr=xr,
        sigma=sigma,
        z=x @ C1,
        z_r=xr @ C1,
        r=scenario.r(t),
        d=scenario.d(t),
        w=np.column_stack([sig(t) for sig in scenario.w]),
        F=scenario.F(t),
        d_hat=d_hat,
        u=u,
        u_raw=u_raw,
        u_applied=u_applied,
        delay=scenario.delay,
        **info,
    )
