"""Golden vectors: the paper scenario run in closed loop with the CasADi controller step.

The C code is checked against these rows: ``r, x`` are what the step was fed and ``u`` what the
CasADi step (the Function that was code-generated) produced. Until ``lqrdob_casadi.analysis.simulate`` lands,
the loop is the smallest one that exercises the step: the nominal plant sampled exactly (ZOH), the
disturbance ``d = sin(t)`` held over each sample and added to ``u``, ``r = 1``, from rest.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np

from ..model.sampling import zoh

__all__ = ["paper_scenario", "write_vectors", "read_vectors"]

DURATION = 40.0  # s, the paper's simulation (Section 4)


def paper_scenario(design, step: ca.Function, *, p=None, duration: float = DURATION, r: float = 1.0):
    """Run the sampled loop and return what the step saw and did.

    Parameters
    ----------
    design : Design
        Supplies the plant (``axis.A1, axis.B1``) and ``Ts``.
    step : casadi.Function
        ``step(x, r, s[, p]) -> (u, s_next, d_hat, u_raw)``, evaluated as it is (one call a sample).
    p : (np,) array_like, optional
        The parameter vector, for a parametric ``step``.
    duration : float
        s; ``round(duration / Ts)`` samples.
    r : float
        The constant reference.

    Returns
    -------
    r : (N,) array
    x : (N, nx) array
        The measured state fed to the step at each sample.
    u : (N,) array
        The control the step produced for it.
    """
    ctrl, axis = design.controller, design.axis
    nx, Ts = ctrl.nx, ctrl.Ts
    n = int(round(duration / Ts))
    Phi, Gam = zoh(axis.A1, axis.B1, Ts)
    x, s = ca.MX.sym("x", nx), ca.MX.sym("s", ctrl.ns)
    rd = ca.MX.sym("rd", 2)  # (r_k, d_k)
    args = [x, rd[0], s] + ([ca.DM(np.asarray(p, float))] if p is not None else [])
    u, s_next = step(*args)[:2]
    x_next = ca.mtimes(ca.DM(Phi), x) + ca.mtimes(ca.DM(Gam), u + rd[1])
    loop = ca.Function("loop", [ca.vertcat(x, s), rd], [ca.vertcat(x_next, s_next), ca.vertcat(x, u)])
    t = np.arange(n) * Ts
    rs = np.full(n, float(r))
    _, ys = loop.mapaccum(n)(np.zeros(nx + ctrl.ns), np.vstack([rs, np.sin(t)]))
    ys = np.asarray(ys)
    return rs, ys[:nx].T.copy(), ys[nx].copy()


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
