"""Peak sensitivity and delay margin of many drawn plants at once, with the controller unchanged.

The loop is the one of :mod:`lqrdob_casadi.loop.frequency`, broken at the plant input:
``L(z) = -C(z) P(z)`` with the controller of :meth:`~lqrdob_casadi.controllers.base.Controller.state_space`
and ``P`` the ZOH of the drawn plant. :func:`lqrdob_casadi.loop.margins.loop_margins` refines every
crossing with ``brentq`` (about 50 ms a plant); 100,000 plants need a batch: each open loop is
diagonalised once, ``L(z) = -sum_k r_k / (z - lambda_k)``, evaluated on a log grid for a whole chunk
of plants, the peak of ``|S|`` refined on a finer grid and a parabola in ``log f`` and each gain crossover by secant
steps on ``log |L|``. ``tests/test_robust_margins.py`` compares both with ``loop_margins``.

The open loops are :meth:`lqrdob_casadi.loop.closed.LoopStructure.open_loop`'s, so a plant the design
did not expect (a driver lag, a latency it did not assume) is the builder's: see that module.
"""

from __future__ import annotations

import numpy as np

from ...loop.closed import LoopStructure, loop_structure, plant_latency

__all__ = ["GRID_POINTS", "MARGINS", "batch_margins"]

MARGINS = ("peak_sensitivity_db", "delay_margin_samples")
GRID_POINTS = 400
DECADES = 6.0
_SECANT_STEPS = 4
_FINE = 33


def _gain(lam, res, z):
    """``L = -sum_k res_k / (z - lam_k)`` for plants ``(N, m)`` at points ``z`` (N, J) -> (N, J)."""
    return -(res[:, None, :] / (z[:, :, None] - lam[:, None, :])).sum(axis=2)


def batch_margins(
    Phi, Gam, ctrl, delay: float, *, points: int = GRID_POINTS, loop: LoopStructure | None = None
) -> dict[str, np.ndarray]:
    """``peak_sensitivity_db`` and ``delay_margin_samples`` (inf: no crossover) of each plant.

    Parameters
    ----------
    Phi, Gam : (N, n, n), (N, n, 1) arrays
        The drawn plants' ZOH (``n >= ctrl.nx``; the controller reads the first ``nx`` states).
    ctrl : DobLqr
    delay : int or float
        The plants' latency in samples (a fraction: ``Phi, Gam`` are the hold's, ``zoh_late``'s).
    loop : LoopStructure, optional
        ``loop_structure(ctrl, n, delay=delay)`` when the caller has it (once per controller and latency).
    """
    shift = 0
    if loop is None:
        loop = loop_structure(ctrl, Phi.shape[1], delay=delay)
    whole, fraction = plant_latency(ctrl, delay)
    if fraction and whole == 1:
        # The hold's u_old and a sample's buffer are two zero modes in a chain: the open loop is not
        # diagonalisable. The loop is one input's, so its gain is the same taken before the buffer,
        # times the buffer's z^-1.
        loop, shift = loop_structure(ctrl, Phi.shape[1], delay=delay - 1), 1

    def gain(lam, res, z):
        return _gain(lam, res, z) * z**-shift if shift else _gain(lam, res, z)

    A, B, C = loop.open_loop(Phi, Gam)
    lam, V = np.linalg.eig(A)
    res = (C @ V)[:, 0, :] * np.linalg.solve(V, B.astype(complex))[:, :, 0]
    Ts = ctrl.Ts
    f_nyq = 0.5 / Ts
    logf = np.linspace(np.log10(f_nyq) - DECADES, np.log10(f_nyq), points)
    z = np.exp(2j * np.pi * 10.0**logf * Ts)
    N = A.shape[0]
    L = gain(lam, res, np.broadcast_to(z, (N, points)))
    s_db = -20 * np.log10(np.abs(1.0 + L))
    # Peak of |S|: a fine grid between the neighbours of the grid's best point, then a parabola there.
    rows = np.arange(N)
    j = np.clip(np.argmax(s_db, axis=1), 1, points - 2)
    fine = logf[j - 1][:, None] + (logf[j + 1] - logf[j - 1])[:, None] * np.linspace(0.0, 1.0, _FINE)[None, :]
    s_fine = -20 * np.log10(np.abs(1.0 + gain(lam, res, np.exp(2j * np.pi * 10.0**fine * Ts))))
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
        gc = np.log(np.abs(gain(lam[pi], res[pi], np.exp(2j * np.pi * 10.0 ** c[:, None] * Ts))[:, 0]))
        a, ga, b, gb = b, gb, c, gc
    fc = 10.0**b
    Lc = gain(lam[pi], res[pi], np.exp(2j * np.pi * fc[:, None] * Ts))[:, 0]
    ang = np.degrees(np.angle(Lc))
    dm = ((ang + 180.0) % 360.0) / 360.0 / fc / Ts
    dm_min = np.full(N, np.inf)
    np.minimum.at(dm_min, pi, dm)
    return {"peak_sensitivity_db": peak, "delay_margin_samples": dm_min}
