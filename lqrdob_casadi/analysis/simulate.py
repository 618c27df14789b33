"""The sampled-data closed loop: the continuous plant between samples, the controller step at them.

At every sample ``t_k = k Ts`` the controller step (:func:`lqrdob_casadi.symbolic.controller_step`,
the single definition of the step) reads the measured state ``x_k + n_k``, the reference ``r(t_k)``
and its state ``s_k = (xr_k, sigma_k)``; its ``u_k`` is held over ``[t_k, t_k+1)`` (zero-order hold),
or over ``[t_k+1, t_k+2)`` with one sample of computational delay. Between samples the plant

    x' = (A1 + D2 F(t) E1) x + B1 (u + d(t)) + Dw w(t)

is integrated with fixed-step RK4, ``substeps`` steps a sample, the signals ``d, w, F`` taken at the
RK4 stage times (precomputed with numpy and fed in as data).

One loop for one axis or two: the plant is an :class:`~lqrdob_casadi.model.axis.Axis` or a tip-tilt
mirror (:class:`~lqrdob_casadi.model.tiptilt.TipTilt`, ``nu = 2``: ``r, u, d`` an entry per input).
The mirror is integrated as the axis is, not by its exact zero-order-hold map: LTI only for a
constant ``F`` and ``d, w`` held over each sample, which the scenario need not give (an ``F(t)``,
the vibration spectrum's ``d``); one integrator keeps one path, and at the default sub-steps it
meets the exact ZOH to ~1e-12 relative (``tests/test_simulate_nu.py`` holds 1e-9 on the mirror).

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

import casadi as ca
import numpy as np

from .._cache import Cache
from .._validate import is_count
from ..controllers.base import Controller, Setpoint
from ..errors import ConfigError, ScenarioError
from ..model.axis import Axis
from ..model.sampling import split_delay
from ..model.scenario import Scenario
from .result import SimResult
from .sample import (  # noqa: F401  (re-exported: the simulator's integrator settings)
    DEFAULT_SUBSTEPS,
    H_LAMBDA_MAX,
    UNROLL_MAX,
    block_function,
    default_substeps,
    evaluate_run,
    held_controls,
    layout,
    per_input,
    rk4_function,
    sample_data,
    sample_function,
    shared_w,
)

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
    nx, nu, nw = axis.nx, axis.nu, axis.nw
    data = layout(nx, nw, substeps, noise, nu)["size"]
    y = nx + ns + 3 * nu
    result = 1 + 4 * nx + ns + nw + 10 * nu  # t, x, x_meas, xr, noise, s, w and the per-input signals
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


def _noise(scenario: Scenario, n: int, axis: Axis, Ts: float) -> np.ndarray:
    """``(n, nx)`` sensor-noise samples of the scenario's model (a differenced speed: ``(n_k - n_k-1) / Ts``).

    Each axis of a mirror draws its own sensors' noise from the one seeded generator, tip's first.
    """
    rng = np.random.default_rng(scenario.noise_seed)
    return np.hstack([model.draw(n, rng) for model in scenario.sensor_noises(Ts, axis)])


def step_and_parameters(controller: Controller, step: ca.Function | None):
    """The step to run and its parameter vector (empty for a step without the ``p`` input).

    A controller whose step takes its numbers as data (:meth:`Controller.parameters`) runs its
    parametric step, so one compiled loop serves every gain; any other runs its own step.
    """
    p = controller.parameters()
    if step is None:
        return (controller.step_function(parametric=True), p) if p is not None else (controller.step_function(), _NONE)
    if step.n_in() == 4 and p is not None:
        return step, p
    if step.n_in() != 3 or step.n_out() != 4:
        raise ConfigError(
            f"step must map (x, r, s[, p]) to (u, s_next, d_hat, u_raw); "
            f"got {step.n_in()} inputs and {step.n_out()} outputs"
        )
    return step, _NONE


_NONE = np.zeros(0)


# Built (and compiled) loops, by everything they depend on: the plant (or only its shape, when it is
# data), the step (only its shape, when its numbers are data), Ts, the integrator, the options and
# the length. Building one costs seconds; a run costs milliseconds.
LOOPS: Cache[tuple[ca.Function, bool]] = Cache("compiled simulation loops", 16)


def loop(axis, step, n_p, Ts, substeps, delay, noise, n_blocks, compiled, cache_dir, *, plant_as_data=False):
    """The run Function, whether it is compiled, and the seconds spent compiling it now."""
    args = (axis, step, n_p, Ts, substeps, delay, noise, n_blocks, compiled, cache_dir, plant_as_data)
    if not _is_expression(step):  # an External (software in the loop): nothing to know it by
        return _build_loop(*args, stacklevel=4)
    if plant_as_data:
        plant_key: tuple = (axis.nx, axis.nw)
    else:
        plant_key = tuple(np.asarray(m, float).tobytes() for m in (axis.A1, axis.B1, axis.D2, axis.E1, axis.Dw))
    # A parametric step is known by its shape (its numbers are data); any other by its expressions.
    step_key = (step.size1_in(0), step.size1_in(2), n_p) if n_p else step.serialize()
    key = (plant_key, plant_as_data, step_key, Ts, substeps, delay, noise, n_blocks, compiled, str(cache_dir))
    built: tuple = ()

    def make():
        nonlocal built
        built = _build_loop(*args, stacklevel=6)  # under make and Cache.get
        return built[:2]

    run, use_c = LOOPS.get(key, make)
    return run, use_c, built[2] if built else 0.0


def _build_loop(
    axis, step, n_p, Ts, substeps, delay, noise, n_blocks, compiled, cache_dir, plant_as_data, *, stacklevel
):
    """Build (and compile) the run; ``stacklevel`` makes a warning point at the caller of ``simulate``."""
    from .._build import c_compiler, compile_function

    sample = sample_function(
        axis, step, Ts, substeps=substeps, delay=delay, noise=noise, n_p=n_p, plant_as_data=plant_as_data
    )
    run = block_function(sample, BLOCK).mapaccum("lqrdob_sim", n_blocks)
    use_c = compiled
    if compiled and not _is_expression(step):
        warnings.warn(
            "the step is not a CasADi expression (e.g. an External): the loop runs in the VM",
            RuntimeWarning,
            stacklevel=stacklevel,
        )
        use_c = False
    elif compiled and c_compiler() is None:
        warnings.warn("no C compiler found: the simulation runs in CasADi's VM", RuntimeWarning, stacklevel=stacklevel)
        use_c = False
    compile_s = 0.0
    if use_c:
        built = compile_function(run, cache_dir=cache_dir)
        run, compile_s = built.function, built.compile_s
    return run, use_c, compile_s


def simulate(
    axis: Axis,
    controller: Controller,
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
    axis : Axis or TipTilt
        The plant as it is (with its uncertainty; the controller only knows the nominal model): one
        axis, or both axes of a tip-tilt mirror (``nu = 2``; ``[scenario] F`` moves each axis's own
        uncertainty, the coupling stays the plant's).
    controller : Controller
        DOB-LQR (``design.controller``) or any other family's controller, of ``axis.nu`` inputs.
    scenario : Scenario
        For ``nu = 2`` a scalar ``r`` or ``d`` drives both inputs alike, a
        :class:`~lqrdob_casadi.model.scenario.PerInput` one each its own; ``w`` has a signal per
        column of ``Dw`` (tip's channels, then tilt's), or one axis's that both axes share.
    step : casadi.Function, optional
        The controller step, ``(x, r, s) -> (u, s_next, d_hat, u_raw)`` (or with a fourth input
        ``p``, fed ``controller.parameters()``). Default: the controller's own step, parametric where
        it can be (DOB-LQR), whose loop is then built and compiled once for every design of the same
        axis. A compiled C step (software in the loop) can be given here;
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
    scenario = controller.follow(scenario)  # a competitor follows the reference model's output; DOB-LQR its own
    Ts, nx, nu = controller.Ts, axis.nx, axis.nu
    if controller.nu != nu:
        raise ConfigError(f"controller: a plant of {nu} input(s) needs a controller of as many; got {controller.nu}")
    scenario = shared_w(scenario, axis)
    substeps = default_substeps(axis, Ts) if substeps is None else substeps
    if not is_count(substeps, 1):
        raise ConfigError(f"substeps must be an integer >= 1; got {substeps!r}")
    step, p = step_and_parameters(controller, step)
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
    noise = _noise(scenario, n_run, axis, Ts) if scenario.has_noise else None
    run, use_c, compile_s = loop(
        axis, step, p.size, Ts, substeps, scenario.delay, noise is not None, chunk, compiled, cache_dir
    )
    build_s = time.perf_counter() - t0 - compile_s

    # s(0) = 0: the controller starts at rest; u_prev = 0 before the first sample.
    ns = step.size1_in(2)
    acc = np.concatenate([scenario.x0, np.zeros(ns + held_controls(scenario.delay) * nu), p])
    y = np.empty((n_run, nx + ns + 3 * nu))
    wall_s = 0.0
    rows = chunk * BLOCK
    for c in range(n_chunks):
        k = slice(c * rows, (c + 1) * rows)
        n_k = None if noise is None else noise[k]
        data = sample_data(scenario, np.arange(k.start, k.stop) * Ts, Ts, substeps, n_k, nu, scenario.delay)
        t1 = time.perf_counter()
        acc = evaluate_run(run, acc, data, y[k])
        wall_s += time.perf_counter() - t1
    return result(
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


def record_state(controller, s: np.ndarray, scenario: Scenario, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(xr, sigma)`` of a run: the controller's own, or for a competitor the reference model it followed."""
    xr, sigma = controller.split_state(s)
    return (scenario.r.states(t) if isinstance(scenario.r, Setpoint) else xr), sigma


def result(axis, controller, scenario, t, y, noise, *, C1_ref=None, F_gain: float = 1.0, **info) -> SimResult:
    """The :class:`SimResult` of a run's recorded rows ``y = (x, s, u, u_raw, d_hat)``.

    ``axis`` is the plant run (its ``C1`` gives ``z``); ``C1_ref`` the position of the controller's
    own axis (``z_r``; default the plant's), for a plant with states the design does not have.
    One input: ``(N,)`` signals; ``nu`` inputs: ``(N, nu)``.
    """
    nx, nu = axis.nx, axis.nu
    n = t.size
    ns = y.shape[1] - nx - 3 * nu
    x, s = y[:, :nx], y[:, nx : nx + ns]
    xr, sigma = record_state(controller, s, scenario, t)
    k = nx + ns
    u, u_raw, d_hat = (y[:, k + i * nu : k + (i + 1) * nu] for i in range(3))
    x_meas = x + noise[:n] if noise is not None else x.copy()
    delay = info.pop("delay", scenario.delay)
    C1r = axis.C1 if C1_ref is None else np.atleast_2d(np.asarray(C1_ref, dtype=float))
    if nu == 1:  # one axis: (N,) signals, as they always were
        u, u_raw, d_hat = u[:, 0], u_raw[:, 0], d_hat[:, 0]
        z, z_r, r, d = x @ axis.C1[0], xr @ C1r[0], scenario.r(t), scenario.d(t)
    else:
        z, z_r = x @ axis.C1.T, xr @ C1r.T
        r, d = (np.column_stack(per_input(sig, t, nu)) for sig in (scenario.r, scenario.d))
    # From t_k + f Ts to t_k+1 (all of it without a fraction): the control of the whole samples ago.
    u_applied = np.concatenate([np.zeros_like(u[:1]), u[:-1]]) if split_delay(delay)[0] else u.copy()
    return SimResult(
        t=t,
        x=x,
        x_meas=x_meas,
        s=s,
        xr=xr,
        sigma=sigma,
        z=z,
        z_r=z_r,
        r=r,
        d=d,
        w=np.column_stack([sig(t) for sig in scenario.w]),
        F=F_gain * scenario.F(t),
        d_hat=d_hat,
        u=u,
        u_raw=u_raw,
        u_applied=u_applied,
        delay=delay,
        **info,
    )
