"""Peak sensitivity and delay margin of many drawn plants at once, with the controller unchanged.

The loop is the one of :mod:`lqrdob_casadi.loop.frequency`, broken at the plant input:
``L(z) = -C(z) P(z)`` with the controller of :meth:`~lqrdob_casadi.controllers.base.Controller.state_space`
and ``P`` the ZOH of the drawn plant. :func:`lqrdob_casadi.loop.margins.loop_margins` refines every
crossing with ``brentq`` (about 50 ms a plant); 100,000 plants need a batch: each open loop is
diagonalised once, ``L(z) = -sum_k r_k / (z - lambda_k)``, evaluated on a log grid for a whole chunk
of plants, the peak of ``|S|`` refined on a finer grid and a parabola in ``log f`` and each gain crossover by secant
steps on ``log |L|``. ``tests/test_robust_margins.py`` compares both with ``loop_margins``.

A plant the design did not expect changes only the plant side: a driver lag is a third plant state
the controller does not read; a latency of one sample the design did not assume is a buffer state
in front of the plant; a ``delay = 1`` design run without the latency hands the control it computed
straight to the plant (its observer still assumes the previous one).
"""

from __future__ import annotations

import numpy as np

__all__ = ["GRID_POINTS", "MARGINS", "batch_margins", "open_loops"]

MARGINS = ("peak_sensitivity_db", "delay_margin_samples")
GRID_POINTS = 400
DECADES = 6.0
_SECANT_STEPS = 4
_FINE = 33


def open_loops(Phi: np.ndarray, Gam: np.ndarray, ctrl, delay: int):
    """``A_ol (N, m, m), B_ol (N, m, 1), C_ol (1, m)`` of the loops broken at the plant input."""
    N, n = Phi.shape[0], Phi.shape[1]
    Ac, Bc, Cc, Dc = ctrl.state_space()
    if ctrl.delay and not delay:
        Cc, Dc = Ac[-1:], Bc[-1:]  # u_prev's update, the new control, computed for a latency the plant does not have
    if delay and not ctrl.delay:  # a buffer in front of the plant: (x, u_buf)
        P = np.zeros((N, n + 1, n + 1))
        P[:, :n, :n], P[:, :n, n:] = Phi, Gam
        G = np.zeros((N, n + 1, 1))
        G[:, n, 0] = 1.0
        Phi, Gam, n = P, G, n + 1
    nx, nc = ctrl.ny, Ac.shape[0]  # the step reads the plant's first ny states
    Bc_pad = np.hstack([Bc, np.zeros((nc, n - nx))])
    Dc_pad = np.hstack([Dc, np.zeros((1, n - nx))])
    A = np.zeros((N, n + nc, n + nc))
    A[:, :n, :n] = Phi
    A[:, n:, :n] = Bc_pad
    A[:, n:, n:] = Ac
    B = np.concatenate([Gam, np.zeros((N, nc, 1))], axis=1)
    return A, B, np.hstack([Dc_pad, Cc])


def _gain(lam, res, z):
    """``L = -sum_k res_k / (z - lam_k)`` for plants ``(N, m)`` at points ``z`` (N, J) -> (N, J)."""
    return -(res[:, None, :] / (z[:, :, None] - lam[:, None, :])).sum(axis=2)


def batch_margins(Phi, Gam, ctrl, delay: int, *, points: int = GRID_POINTS) -> dict[str, np.ndarray]:
    """``peak_sensitivity_db`` and ``delay_margin_samples`` (inf: no crossover) of each plant.

    Parameters
    ----------
    Phi, Gam : (N, n, n), (N, n, 1) arrays
        The drawn plants' ZOH (``n >= ctrl.nx``; the controller reads the first ``nx`` states).
    ctrl : DobLqr
    delay : int
        The plants' latency in samples.
    """
    A, B, C = open_loops(Phi, Gam, ctrl, delay)
    lam, V = np.linalg.eig(A)
    res = (C @ V)[:, 0, :] * np.linalg.solve(V, B.astype(complex))[:, :, 0]
    Ts = ctrl.Ts
    f_nyq = 0.5 / Ts
    logf = np.linspace(np.log10(f_nyq) - DECADES, np.log10(f_nyq), points)
    z = np.exp(2j * np.pi * 10.0**logf * Ts)
    N = A.shape[0]
    L = _gain(lam, res, np.broadcast_to(z, (N, points)))
    s_db = -20 * np.log10(np.abs(1.0 + L))
    # Peak of |S|: a fine grid between the neighbours of the grid's best point, then a parabola there.
    rows = np.arange(N)
    j = np.clip(np.argmax(s_db, axis=1), 1, points - 2)
    fine = logf[j - 1][:, None] + (logf[j + 1] - logf[j - 1])[:, None] * np.linspace(0.0, 1.0, _FINE)[None, :]
    s_fine = -20 * np.log10(np.abs(1.0 + _gain(lam, res, np.exp(2j * np.pi * 10.0**fine * Ts))))
    k = np.clip(np.argmax(s_fine, axis=1), 1, _FINE - 2)
    y0, y1, y2 = s_fine[rows, k - 1], s_fine[rows, k], s_fine[rows, k + 1]
    den = y0 - 2 * y1 + y2
    safe = np.where(den < 0, den, -1.0)
    peak = np.where(den < 0, y1 - (y0 - y2) ** 2 / (8 * safe), y1)
    peak = np.maximum(peak, np.maximum(s_fine.max(axis=1), s_db.max(axis=1)))
    # Gain crossovers: sign changes of log|L|, refined by secant steps on log|L| in log f.
    g = np.log(np.abs(L))
    pi, pj = np.nonzero(np.sign(g[:, :-1]) != np.sign(g[:, 1:]))
    a, b = logf[pj], logf[pj + 1]
    ga, gb = g[pi, pj], g[pi, pj + 1]
    for _ in range(_SECANT_STEPS):
        c = b - gb * (b - a) / np.where(gb != ga, gb - ga, 1.0)
        c = np.clip(c, np.minimum(a, b) - 0.1, np.maximum(a, b) + 0.1)
        gc = np.log(np.abs(_gain(lam[pi], res[pi], np.exp(2j * np.pi * 10.0 ** c[:, None] * Ts))[:, 0]))
        a, ga, b, gb = b, gb, c, gc
    fc = 10.0**b
    Lc = _gain(lam[pi], res[pi], np.exp(2j * np.pi * fc[:, None] * Ts))[:, 0]
    ang = np.degrees(np.angle(Lc))
    dm = ((ang + 180.0) % 360.0) / 360.0 / fc / Ts
    dm_min = np.full(N, np.inf)
    np.minimum.at(dm_min, pi, dm)
    return {"peak_sensitivity_db": peak, "delay_margin_samples": dm_min}
