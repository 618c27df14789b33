"""Golden vectors: what the generated step was fed and what it output, in the project's own simulation.

The rows come from :func:`lqrdob_casadi.analysis.simulate.simulate` run on the config's scenario
(the paper's Section 4.1 scenario when the config has none) with the very Function that was
code-generated as its step, so the delay, the limit and every other switch of the loop are the
simulator's: there is no second loop here. ``r`` and ``x`` are what the step read (``x`` measured,
noise included), ``u`` what it returned; the C code is checked by replaying ``(r, x)`` and
comparing ``u``.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np

__all__ = ["golden_vectors", "scenario_of", "write_vectors", "read_vectors"]


def scenario_of(design):
    """The config's scenario, else the paper's (built through ``model.scenario``, with the config's delay)."""
    from ..model.scenario import paper_scenario
    from .target import as_target

    t = as_target(design)
    sc = t.config.scenario
    if sc is None:
        sc = paper_scenario(nx=t.axis.nx, nw=t.axis.nw)
        if t.controller.delay:
            from dataclasses import replace

            sc = replace(sc, delay=t.controller.delay)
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
    sim = simulate(t.axis, t.controller, scenario if scenario is not None else scenario_of(t), step=step)
    return sim.r.copy(), sim.x_meas.copy(), sim.u.copy()


def write_vectors(path: str | Path, r, x, u) -> Path:
    """Write ``r,x1,...,xN,u`` rows with ``%.17g`` (every double round-trips exactly)."""
    x = np.atleast_2d(np.asarray(x, float))
    header = ",".join(["r"] + [f"x{i + 1}" for i in range(x.shape[1])] + ["u"])
    data = np.column_stack([np.asarray(r, float), x, np.asarray(u, float)])
    path = Path(path)
    with open(path, "w", encoding="ascii", newline="\n") as fh:
        np.savetxt(fh, data, fmt="%.17g", delimiter=",", header=header, comments="")
    return path


def read_vectors(path: str | Path):
    """``(r, x, u)`` from a file written by :func:`write_vectors`."""
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return data[:, 0], data[:, 1:-1], data[:, -1]
