"""Item 3: the paper's closed loop, 40 s at 5 kHz, by the toolkit and by the alternatives.

Every method simulates the same sampled-data loop (the step at ``t_k = k Ts``, its ``u`` held over
the sample, the plant integrated between samples) and is judged by its wall time and by the largest
deviation of its plant state from :func:`lqrdob_casadi.analysis.reference.simulate_reference` (DOP853,
rtol 1e-12) over the samples it ran. Wall times cover the simulation only: like the toolkit's
``wall_s``, they leave out computing the input signals where a method takes them as data.

The per-sample Python loops run a shorter horizon and are scaled linearly to the full one by the
number of samples (their cost per sample is constant: one step and one integration each); their
deviation is taken on the horizon actually run.
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import os
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np

from .cstep import C_DIR, CFLAGS, _cc
from .design_header import design_header
from .numpy_impl import NumpyPlant, NumpyStep, loop_inputs, numpy_loop, stage_signals
from .stats import log, median

HERE = Path(__file__).resolve().parent


def _samples(duration: float, Ts: float) -> int:
    """The simulator's grid: samples at 0, Ts, ... up to the duration (as ``simulate.time_grid``)."""
    return int(np.floor(duration / Ts + 1e-9)) + 1


def _deviation(x: np.ndarray, x_ref: np.ndarray) -> dict:
    n = min(len(x), len(x_ref))
    err = np.abs(np.asarray(x[:n]) - np.asarray(x_ref[:n]))
    return {"max_state_deviation": float(np.max(err)), "max_deviation_by_state": [float(v) for v in err.max(axis=0)]}


def check_paper_scenario(scenario, axis) -> None:
    """The hand-written C loop hard-codes the paper scenario; refuse any other."""
    from lqrdob_casadi.model.scenario import Exp, Sine, Step

    ok = (
        scenario.r == Step(1.0, 0.0)
        and scenario.d == Sine(1.0, 1.0, 0.0)
        and scenario.F == Sine(1.0, 1.0, 0.0)
        and scenario.w == (Exp(1.0, 5.0),)
        and not scenario.has_noise
        and scenario.delay == 0
        and all(v == 0 for v in scenario.x0)
        and axis.nx == 2
        and axis.nw == 1
    )
    if not ok:
        raise ValueError(f"benchmarks/c/hand_loop.c simulates the paper scenario only; got {scenario}")


# --- the reference ---------------------------------------------------------------------------------


def _reference_key(design, scenario) -> str:
    from lqrdob_casadi import symbolic
    from lqrdob_casadi.analysis import simulate as sim_mod
    from lqrdob_casadi.symbolic import controller_parameters

    h = hashlib.sha256()
    h.update(controller_parameters(design.controller).tobytes())
    for m in (design.axis.A1, design.axis.B1, design.axis.D2, design.axis.E1, design.axis.Dw):
        h.update(np.asarray(m, float).tobytes())
    h.update(repr(scenario).encode())
    for mod in (sim_mod, symbolic):
        h.update(inspect.getsource(mod).encode())
    return h.hexdigest()[:16]


def reference(design, scenario, cache: Path) -> tuple[np.ndarray, dict]:
    """``simulate_reference`` on the scenario, from the cache when the same inputs ran before."""
    from lqrdob_casadi.analysis.reference import simulate_reference

    cache.mkdir(parents=True, exist_ok=True)
    path = cache / f"reference-{_reference_key(design, scenario)}.npy"
    if path.exists():
        return np.load(path), {"cached": True, "file": path.name}
    log(f"loop: the reference (DOP853, rtol 1e-12) over {scenario.duration:g} s; about 0.4 ms a sample")
    res = simulate_reference(design.axis, design.controller, scenario)
    np.save(path.with_suffix(".tmp.npy"), res.x)
    os.replace(path.with_suffix(".tmp.npy"), path)
    return res.x, {"cached": False, "wall_s": res.wall_s, "file": path.name}


def exact_interval_reference(design, scenario, n: int, cache: Path) -> np.ndarray:
    """A check on the reference: DOP853 (rtol 1e-12) over sample intervals of length exactly Ts.

    ``simulate_reference`` integrates each sample from ``t_k`` to ``fl(t_k + Ts)``: an interval
    whose length is Ts only to the rounding of ``t_k`` (4e-16 s at 2 s, 2e-12 of Ts), and whose end
    is not the next sample's start ``(k + 1) Ts``. Here each sample is integrated in local time
    ``tau`` in ``[0, Ts]`` with the signals at ``t_k + tau``. The two references differ by the floor
    below which a deviation from either says nothing (about 2e-14 over 2 s on the paper's run).
    """
    from scipy.integrate import solve_ivp

    path = cache / f"exact-reference-{_reference_key(design, scenario)}-{n}.npy"
    if path.exists():
        return np.load(path)
    ax, ctrl, sc = design.axis, design.controller, scenario
    Ts, step = ctrl.Ts, NumpyStep(ctrl)
    DE, B1, Dw = ax.D2 @ ax.E1, ax.B1[:, 0], ax.Dw
    t = np.arange(n) * Ts
    r = sc.r(t)

    def rhs(tau, x, u, tk):
        T = tk + tau
        w = np.array([float(sig(T)) for sig in sc.w])
        return (ax.A1 + float(sc.F(T)) * DE) @ x + B1 * (u + float(sc.d(T))) + Dw @ w

    x, s = np.asarray(sc.x0, float), np.zeros(step.ns)
    X = np.empty((n, ax.nx))
    for k in range(n):
        X[k] = x
        u, s, _, _ = step(x, r[k], s)
        x = solve_ivp(rhs, (0.0, Ts), x, method="DOP853", rtol=1e-12, atol=1e-14, args=(u, t[k])).y[:, -1]
    cache.mkdir(parents=True, exist_ok=True)
    np.save(path.with_suffix(".tmp.npy"), X)
    os.replace(path.with_suffix(".tmp.npy"), path)
    return X


# --- the toolkit -----------------------------------------------------------------------------------


def toolkit(design, scenario, cache_dir: Path, *, compiled: bool, step=None, substeps=None):
    """``simulate`` from a cold cache (compile and build timed); returns that and a timer of one more run."""
    from lqrdob_casadi.analysis.simulate import simulate

    if cache_dir.exists():
        shutil.rmtree(cache_dir)

    def once():
        return simulate(
            design.axis,
            design.controller,
            scenario,
            compiled=compiled,
            cache_dir=cache_dir,
            step=step,
            substeps=substeps,
        )

    first = once()
    info = {
        "first_wall_s": first.wall_s,
        "compile_s": first.compile_s,
        "build_s": first.build_s,
        "compiled": first.compiled,
        "x": first.x,
    }
    return info, lambda: once().wall_s


# --- per-sample Python loops -----------------------------------------------------------------------


def numpy_method(design, scenario, n: int, *, substeps: int, repeats: int) -> dict:
    inputs = loop_inputs(scenario, design.controller.Ts, substeps, n)
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        X = numpy_loop(design.axis, design.controller, scenario, inputs, substeps=substeps)
        walls.append(time.perf_counter() - t0)
    return {"wall_run_s": median(walls), "x": X}


def scipy_method(design, scenario, n: int, *, method: str, rtol: float, atol: float) -> dict:
    """One ``solve_ivp`` call per sample with the control held, the signals evaluated where it asks."""
    from scipy.integrate import solve_ivp

    ax, ctrl = design.axis, design.controller
    Ts = ctrl.Ts
    step = NumpyStep(ctrl)
    A1, B1, D2, E1, Dw = ax.A1, ax.B1[:, 0], ax.D2[:, 0], ax.E1[0], ax.Dw
    sc = scenario
    t = np.arange(n) * Ts
    r = sc.r(t)

    def rhs(tau, x, u):
        w = np.array([float(sig(tau)) for sig in sc.w])
        return A1 @ x + D2 * (float(sc.F(tau)) * (E1 @ x)) + B1 * (u + float(sc.d(tau))) + Dw @ w

    x = np.asarray(sc.x0, float)
    s = np.zeros(step.ns)
    X = np.empty((n, ax.nx))
    t0 = time.perf_counter()
    for k in range(n):
        X[k] = x
        u, s, _, _ = step(x, r[k], s)
        sol = solve_ivp(rhs, (t[k], t[k] + Ts), x, method=method, rtol=rtol, atol=atol, args=(u,))
        x = sol.y[:, -1]
    return {"wall_run_s": time.perf_counter() - t0, "x": X}


def _control_signals(design, scenario, n: int, substeps: int):
    Ts = design.controller.Ts
    t = np.arange(n) * Ts
    d, W, F = stage_signals(scenario, t, Ts, substeps)
    S, nw = d.shape[1], W.shape[2]
    U = np.vstack([scenario.r(t)[None, :], d.T, W.reshape(n, S * nw).T, F.T])
    return t, U, S, nw


def control_method(design, scenario, n: int, *, substeps: int, interconnect: bool) -> dict:
    """python-control's ``input_output_response`` on the sampled loop, all in discrete time (dt = Ts).

    python-control does not mix continuous and discrete systems, so the plant is a discrete-time
    nonlinear system whose update is RK4 over one sample (the stage values of ``d, w, F`` are its
    inputs). ``interconnect=True``: plant and controller are two systems joined by ``interconnect``
    (the controller's output and update functions each evaluate the step); else the whole loop is
    one system.
    """
    import control as ct

    ax, ctrl = design.axis, design.controller
    Ts, nx = ctrl.Ts, ax.nx
    step, plant = NumpyStep(ctrl), NumpyPlant(ax, Ts, substeps)
    ns = step.ns
    t, U, S, nw = _control_signals(design, scenario, n, substeps)

    def unpack(v):  # the signal inputs of one sample -> d, W, F
        return v[:S], v[S : S + S * nw].reshape(S, nw), v[S + S * nw :]

    sig_names = (
        [f"d{i}" for i in range(S)] + [f"w{i}_{c}" for i in range(S) for c in range(nw)] + [f"F{i}" for i in range(S)]
    )
    x_names = [f"x{i}" for i in range(nx)]
    X0 = np.asarray(scenario.x0, float)
    if interconnect:

        def plant_upd(_t, x, u, _p):
            d, W, F = unpack(u[1:])
            return plant.rk4(x, u[0], d, W, F)

        def ctrl_upd(_t, s, u, _p):
            return step(u[:nx], u[nx], s)[1]

        def ctrl_out(_t, s, u, _p):
            return np.array([step(u[:nx], u[nx], s)[0]])

        p_sys = ct.nlsys(
            plant_upd,
            lambda _t, x, _u, _p: x,
            inputs=["u", *sig_names],
            outputs=x_names,
            states=nx,
            dt=Ts,
            name="plant",
        )
        c_sys = ct.nlsys(ctrl_upd, ctrl_out, inputs=[*x_names, "r"], outputs=["u"], states=ns, dt=Ts, name="ctrl")
        sys = ct.interconnect([p_sys, c_sys], inplist=["r", *sig_names], outlist=x_names, dt=Ts)
        Z0 = np.concatenate([X0, np.zeros(ns)])
    else:

        def loop_upd(_t, z, u, _p):
            x, s = z[:nx], z[nx:]
            uc, s_next, _, _ = step(x, u[0], s)
            d, W, F = unpack(u[1:])
            return np.concatenate([plant.rk4(x, uc, d, W, F), s_next])

        sys = ct.nlsys(
            loop_upd,
            lambda _t, z, _u, _p: z[:nx],
            inputs=["r", *sig_names],
            outputs=x_names,
            states=nx + ns,
            dt=Ts,
            name="loop",
        )
        Z0 = np.concatenate([X0, np.zeros(ns)])
    t0 = time.perf_counter()
    resp = ct.input_output_response(sys, t, U, Z0, t_eval=t)
    wall = time.perf_counter() - t0
    return {"wall_run_s": wall, "x": np.asarray(resp.outputs).reshape(nx, -1).T}


# --- the hand-written C loop -----------------------------------------------------------------------


def hand_loop(design, n: int, out: Path, *, substeps: int):
    """Build and run the hand-written loop once with its trajectory; returns that and a timer of one run."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "design.h").write_text(design_header(design), encoding="utf-8")
    exe = out / "hand_loop"
    cmd = [
        _cc(),
        *CFLAGS,
        f"-DSUBSTEPS={substeps}",
        f"-I{out}",
        f"-I{C_DIR}",
        str(C_DIR / "hand_loop.c"),
        str(C_DIR / "hand_step.c"),
        "-lm",
        "-o",
        str(exe),
    ]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    traj = out / "hand_loop_traj.bin"
    fields = subprocess.run([str(exe), str(n), str(traj)], check=True, capture_output=True, text=True).stdout.split()
    X = np.fromfile(traj, dtype=np.float64).reshape(n, 2)
    info = {"signal_table_s": float(fields[1]), "x": X, "flags": " ".join(CFLAGS)}

    def once():
        return float(subprocess.run([str(exe), str(n)], check=True, capture_output=True, text=True).stdout.split()[0])

    return info, once


def interleaved(timers: dict, repeats: dict) -> dict:
    """Wall times of the fast methods, one run of each in turn, so that a slow phase of a shared
    machine falls on all of them rather than on whichever ran then."""
    walls = {k: [] for k in timers}
    for i in range(max(repeats.values())):
        for k, once in timers.items():
            if i < repeats[k]:
                walls[k].append(once())
    return walls


# --- all of it -------------------------------------------------------------------------------------


def run(design, scenario, build: Path, *, smoke: bool) -> dict:
    from lqrdob_casadi.analysis.simulate import default_substeps

    ctrl = design.controller
    Ts = ctrl.Ts
    substeps = default_substeps(design.axis, Ts)
    check_paper_scenario(scenario, design.axis)
    full_T = 0.2 if smoke else scenario.duration
    slow_T = 0.01 if smoke else 2.0
    repeats = 2 if smoke else 7
    full_sc = dataclasses.replace(scenario, duration=full_T)
    slow_sc = dataclasses.replace(scenario, duration=slow_T)
    n_full, n_slow = _samples(full_T, Ts), _samples(slow_T, Ts)
    x_ref, ref_info = reference(design, full_sc, build / "reference")
    log(f"loop: the exact-interval reference over {slow_T:g} s (a check on the reference)")
    x_exact = exact_interval_reference(design, slow_sc, n_slow, build / "reference")
    ref_info["exact_interval_vs_reference"] = _deviation(x_exact, x_ref[:n_slow])["max_state_deviation"]

    methods: dict = {}

    def record(key, res, *, label, horizon_s, scaled=False):
        x = res.pop("x")
        entry = {"label": label, **res, **_deviation(x, x_ref), "horizon_s": horizon_s, "samples_run": len(x)}
        entry["max_state_deviation_exact_ref"] = _deviation(x[:n_slow], x_exact)["max_state_deviation"]
        if scaled:
            entry["scaled_from_s"] = horizon_s
            entry["wall_s"] = res["wall_run_s"] * (n_full - 1) / (len(x) - 1)
        else:
            entry["scaled_from_s"] = None
            # On the slow loops' horizon too, to compare accuracy over the same samples.
            entry["max_state_deviation_slow_horizon"] = _deviation(x[:n_slow], x_ref[:n_slow])["max_state_deviation"]
        methods[key] = entry

    from lqrdob_casadi.symbolic import controller_step

    fast = {  # key: (label, prepare, repeats)
        "toolkit_compiled": (
            "lqrdob simulate, compiled C",
            lambda: toolkit(design, full_sc, build / "simcache", compiled=True),
            repeats,
        ),
        "toolkit_vm": (
            "lqrdob simulate, CasADi VM (compiled=False)",
            lambda: toolkit(design, full_sc, build / "simcache-vm", compiled=False),
            max(2, repeats // 2),
        ),
        # A given step is rebuilt on every call (about a second), hence fewer runs of the diagnostics.
        "toolkit_compiled_folded": (
            "diagnostic: compiled, step with gains as constants (step=controller_step(ctrl))",
            lambda: toolkit(design, full_sc, build / "simcache-folded", compiled=True, step=controller_step(ctrl)),
            min(repeats, 3),
        ),
        "toolkit_compiled_substeps8": (
            "diagnostic: compiled, substeps=8 (RK4 truncation below roundoff)",
            lambda: toolkit(design, full_sc, build / "simcache-ss8", compiled=True, substeps=8),
            min(repeats, 3),
        ),
        "hand_c": (
            "hand-written C loop (the limit)",
            lambda: hand_loop(design, n_full, build / "hand_loop", substeps=substeps),
            repeats,
        ),
    }
    infos, timers = {}, {}
    for key, (label, prepare, _) in fast.items():
        log(f"loop: {label}: first run ({n_full} samples)")
        infos[key], timers[key] = prepare()
    log("loop: the fast methods, interleaved")
    walls = interleaved(timers, {k: v[2] for k, v in fast.items()})
    for key, (label, _, _) in fast.items():
        info = infos[key]
        info.update(wall_s=median(walls[key]), wall_s_runs=walls[key])
        record(key, info, label=label, horizon_s=full_T)

    log(f"loop: per-sample numpy loop ({n_slow} samples)")
    record(
        "numpy_loop",
        numpy_method(design, slow_sc, n_slow, substeps=substeps, repeats=1 if smoke else 3),
        label="per-sample Python loop, numpy RK4",
        horizon_s=slow_T,
        scaled=True,
    )
    for key, method, rtol, atol, label in (
        ("scipy_rk45", "RK45", 1e-3, 1e-6, "per-sample solve_ivp, RK45, default tolerances"),
        ("scipy_dop853", "DOP853", 1e-10, 1e-12, "per-sample solve_ivp, DOP853, rtol 1e-10"),
    ):
        log(f"loop: {label}")
        record(
            key,
            scipy_method(design, slow_sc, n_slow, method=method, rtol=rtol, atol=atol),
            label=label,
            horizon_s=slow_T,
            scaled=True,
        )
    try:
        import control  # noqa: F401

        have_control = True
    except ImportError:
        have_control = False
    for key, inter, label in (
        ("control_one_system", False, "python-control input_output_response, loop as one discrete system"),
        ("control_interconnect", True, "python-control input_output_response, plant + controller interconnected"),
    ):
        if not have_control:
            methods[key] = {"label": label, "skipped": "python-control is not installed (pip install control)"}
            continue
        log(f"loop: {label}")
        record(
            key,
            control_method(design, slow_sc, n_slow, substeps=substeps, interconnect=inter),
            label=label,
            horizon_s=slow_T,
            scaled=True,
        )

    hand = methods["hand_c"]["wall_s"]
    comp = methods["toolkit_compiled"]["wall_s"]
    for m in methods.values():
        if "wall_s" in m:
            m["ratio_to_hand_c"] = m["wall_s"] / hand
            m["ratio_to_toolkit_compiled"] = m["wall_s"] / comp
    return {
        "duration_s": full_T,
        "samples": n_full,
        "Ts": Ts,
        "substeps": substeps,
        "slow_horizon_s": slow_T,
        "repeats": repeats,
        "reference": ref_info,
        "methods": methods,
        "reference_max_abs_by_state": [float(v) for v in np.max(np.abs(x_ref), axis=0)],
    }
