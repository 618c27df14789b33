"""Golden vectors: what the generated step was fed and what it output, in the project's own simulation.

The rows come from :func:`lqrdob_casadi.analysis.simulate.simulate` run on the config's scenario
(the paper's Section 4.1 scenario when the config has none) with the very Function that was
code-generated as its step, so the delay, the limit and every other switch of the loop are the
simulator's: there is no second loop here. ``r`` and ``x`` are what the step read (``x`` measured,
noise included), ``u`` what it returned; the C code is checked by replaying ``(r, x)`` and
comparing ``u``.

A two-axis step (``nu = 2``) runs in the same simulator, on the coupled plant, with the scenario's
reference replaced by :func:`tip_tilt_reference`: a step on axis 1, then one on axis 2 (its
disturbance and sensor noise the scenario's); its file has ``r1,r2,x1,...,xN,u1,u2`` columns.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import casadi as ca
import numpy as np

__all__ = ["golden_vectors", "scenario_of", "tip_tilt_reference", "write_vectors", "read_vectors"]

# The two-axis run's reference: a step of this amplitude on axis 1 at t = 0, on axis 2 at half the run
# (rad, the one-axis paper scenario's unit step), unless the scenario's step is larger.
TIP_TILT_STEP = 1.0


def scenario_of(design):
    """The config's scenario, else the paper's (built through ``model.scenario``, with the config's delay)."""
    from ..model.scenario import paper_scenario
    from .target import as_target

    t = as_target(design)
    sc = t.config.scenario
    if sc is None:
        sc = paper_scenario(nx=t.axis.nx, nw=t.axis.nw)
        if t.controller.latency:  # its fraction too: the plant's hold switches when the firmware writes u
            sc = replace(sc, delay=t.controller.latency)
    return sc


def golden_vectors(design, step: ca.Function, *, scenario=None):
    """Simulate the closed loop with ``step`` and return what the step saw and did.

    Parameters
    ----------
    design : Design or Target
        Supplies the axis, the controller (and its numbers, ``p`` of a parametric ``step``) and the scenario.
    step : casadi.Function
        ``step(x, r, s[, p]) -> (u, s_next, d_hat, u_raw)``: the generated Function.
    scenario : Scenario, optional
        Default :func:`scenario_of`.

    Returns
    -------
    r : (N,) array
    x : (N, nx) array
        The measured state fed to the step at each sample.
    u : (N,) array
        The control the step produced for it.
    """
    from ..analysis.simulate import simulate
    from .target import as_target

    t = as_target(design)
    sc = scenario if scenario is not None else scenario_of(t)
    if t.nu > 1:  # both axes: a step on each in turn (the --params step is fed the default numbers)
        sc = replace(sc, r=tip_tilt_reference(sc, t.controller.Ts))
        if step.n_in() == 4:
            step = _bound(step, t.parameters())
    elif step.n_in() == 4 and t.controller.parameters() is None:  # the spectrum's --params step: bound here
        step = _bound(step, t.parameters())
    sim = simulate(t.axis, t.controller, sc, step=step)  # type: ignore[arg-type]
    # The step's input: the plant's first ny measured states (the position alone, [loop] sensors = "position").
    return sim.r.copy(), sim.x_meas[:, : t.controller.ny].copy(), sim.u.copy()


def _bound(step: ca.Function, p) -> ca.Function:
    """The ``--params`` step with the numbers ``p`` bound: ``(x, r, s) -> (u, s_next, d_hat, u_raw)``."""
    ins = [ca.SX.sym(n, step.size1_in(i)) for i, n in enumerate(("x", "r", "s"))]
    outs = list(step(*ins, ca.DM(p)))
    return ca.Function("golden_step", ins, outs, ["x", "r", "s"], step.name_out())


def tip_tilt_reference(scenario, Ts: float):
    """A :class:`~lqrdob_casadi.model.scenario.PerInput` reference: a step on axis 1 from the first
    sample, a step on axis 2 from the sample at half the run on."""
    from ..analysis.simulate import time_grid
    from ..model.scenario import PerInput, Step

    t = time_grid(scenario, Ts)
    amp = max(TIP_TILT_STEP, float(np.max(np.abs(scenario.r(t)))))
    return PerInput((Step(amp), Step(amp, time=float(t[t.size // 2]))))


def write_vectors(path: str | Path, r, x, u) -> Path:
    """Write ``r,x1,...,xN,u`` rows with ``%.17g`` (every double round-trips exactly).

    ``r`` and ``u`` of shape ``(N, nu)`` with ``nu > 1`` (both axes): ``r1,...,r<nu>,x1,...,xN,u1,...,u<nu>``."""
    x = np.atleast_2d(np.asarray(x, float))
    r, u = np.asarray(r, float), np.asarray(u, float)
    nu = 1 if r.ndim == 1 else r.shape[1]
    names = (lambda v: [v]) if nu == 1 else (lambda v: [f"{v}{i + 1}" for i in range(nu)])
    header = ",".join(names("r") + [f"x{i + 1}" for i in range(x.shape[1])] + names("u"))
    data = np.column_stack([r, x, u])
    path = Path(path)
    with open(path, "w", encoding="ascii", newline="\n") as fh:
        np.savetxt(fh, data, fmt="%.17g", delimiter=",", header=header, comments="")
    return path


def read_vectors(path: str | Path):
    """``(r, x, u)`` from a file written by :func:`write_vectors` (``r``, ``u`` ``(N, nu)`` with ``r1`` columns)."""
    with open(path, encoding="ascii") as fh:
        header = fh.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if header[0] == "r":
        return data[:, 0], data[:, 1:-1], data[:, -1]
    nu = sum(1 for h in header if h.startswith("r"))
    return data[:, :nu], data[:, nu:-nu], data[:, -nu:]
