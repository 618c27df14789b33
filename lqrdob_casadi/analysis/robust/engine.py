"""One sample of the robustness study: the designed controller, unchanged, on a drawn plant.

Per sample (:func:`evaluate`): the perturbed plant (:func:`perturbed_axis`, or its matrices for a
whole batch, :func:`plant_matrices`), the spectral radius of the sampled loop it closes with the
nominal controller (:func:`loop_matrix`) and, optionally, the scenario simulated on it with all the
measures of :mod:`lqrdob_casadi.analysis.performance`.

**The loop with a plant the controller was not designed for** is :mod:`lqrdob_casadi.loop.closed`'s:
the plant may carry a driver lag (a third state the controller never reads: it measures the first
``nx``) and a latency the design did not assume; the controller's recursion stays as designed, only
the plant's input changes. Its plant-independent blocks are built once per controller and latency.

**The simulation** is :mod:`lqrdob_casadi.analysis.robust.sim`: one compiled loop with the plant as data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...controllers.base import Controller
from ...errors import ConfigError
from ...loop.closed import loop_structure, plant_latency
from ...model import axis as axis_mod
from ...model.axis import Axis
from ...model.config import Config
from ...model.scenario.spread import Spread
from ...modes import Family
from .. import simulate as sim
from .sim import METRICS, batch_measures, measures, simulate_plant

__all__ = [
    "METRICS",
    "Job",
    "evaluate",
    "loop_matrix",
    "loop_measures",
    "perturbed_axis",
    "plant_matrices",
    "simulate_plant",
]

MARGINS = ("peak_sensitivity_db", "delay_margin_samples")


@dataclass(frozen=True, eq=False)
class Job:
    """Everything a worker needs, picklable: the config, the designed controller, what to compute.

    ``batched`` measures a chunk's runs together (:func:`~lqrdob_casadi.analysis.robust.sim.batch_measures`);
    False measures each run alone, the reference the batch is tested against (the same rows).
    """

    config: Config
    controller: Controller
    spread: Spread
    simulate: bool = True
    margins: bool = False
    batched: bool = True


def _nominal_tf(axis: Axis) -> tuple[float, float, float, float | None]:
    """``K, a, b`` and the lag ``T`` (or None) of a transfer-function axis (eq. 4, or eq. 3)."""
    A1 = axis.A1
    if axis.nx == 3:
        return float(A1[1, 2]), -float(A1[1, 1]), -float(A1[1, 0]), -1.0 / float(A1[2, 2])
    return float(axis.B1[1, 0]), -float(A1[1, 1]), -float(A1[1, 0]), None


def _pad(axis: Axis, n: int):
    """``D2, E1, Dw`` with zero rows/columns for the added lag state."""
    k = n - axis.nx
    return (
        np.vstack([axis.D2, np.zeros((k, 1))]),
        np.hstack([axis.E1, np.zeros((1, k))]),
        np.vstack([axis.Dw, np.zeros((k, axis.nw))]),
    )


def spread_of(config: Config) -> Spread:
    """The config's ``[robustness]`` (``parse`` always sets it; a hand-built Config may not)."""
    if config.robustness is None:
        raise ConfigError("the config has no [robustness] spread; build it with lqrdob_casadi.model.config.parse")
    return config.robustness


def perturbed_axis(config: Config, draw: dict) -> Axis:
    """The plant of one sample, built by the model's own constructors (which validate it)."""
    ax, spread = config.axis, spread_of(config)
    if spread.entries:
        mats = {"A1": ax.A1.copy(), "B1": ax.B1.copy()}
        for e in spread.entries:
            for (i, j), name in zip(e.entries, e.names()):
                mats[e.matrix][i, j] *= 1.0 + draw[name]
        return axis_mod.from_state_space(
            mats["A1"], mats["B1"], ax.C1, D2=ax.D2, E1=ax.E1, Dw=ax.Dw, state_names=ax.state_names
        )
    K, a, b, T = _nominal_tf(ax)
    K, a, b = (v * (1.0 + draw[k]) for k, v in zip(("K", "a", "b"), (K, a, b)))
    T = draw.get("T", T)
    n = 2 if T is None else 3
    D2, E1, Dw = _pad(ax, n)
    return axis_mod.from_transfer_function(K, a, b, T=T, D2=D2, E1=E1, Dw=Dw)


def plant_matrices(config: Config, draws: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """``A1`` (N, n, n) and ``B1`` (N, n, 1) of many samples at once (the same as :func:`perturbed_axis`)."""
    ax, spread = config.axis, spread_of(config)
    N = len(draws)
    if spread.entries:
        A1 = np.repeat(ax.A1[None], N, axis=0)
        B1 = np.repeat(ax.B1[None], N, axis=0)
        mats = {"A1": A1, "B1": B1}
        for e in spread.entries:
            for (i, j), name in zip(e.entries, e.names()):
                mats[e.matrix][:, i, j] *= 1.0 + np.array([d[name] for d in draws])
        return A1, B1
    K0, a0, b0, T0 = _nominal_tf(ax)
    K, a, b = (v * (1.0 + np.array([d[k] for d in draws])) for k, v in zip(("K", "a", "b"), (K0, a0, b0)))
    lag = spread.T is not None or T0 is not None
    n = 3 if lag else 2
    A1, B1 = np.zeros((N, n, n)), np.zeros((N, n, 1))
    A1[:, 0, 1] = 1.0
    A1[:, 1, 0], A1[:, 1, 1] = -b, -a
    if lag:
        T = np.array([d["T"] for d in draws]) if spread.T is not None else np.full(N, T0)
        A1[:, 1, 2], A1[:, 2, 2], B1[:, 2, 0] = K, -1.0 / T, 1.0 / T
    else:
        B1[:, 1, 0] = K
    return A1, B1


def _expm_batch(X: np.ndarray, terms: int = 12) -> np.ndarray:
    """``expm`` of each matrix of ``X`` (N, n, n): Taylor on ``X / 2^s`` with ``|X / 2^s|_inf <= 1/4``.

    The truncation error is below ``(1/4)^13 / 13! < 1e-17`` relative before squaring. ``s`` is each
    matrix's own, so a matrix's exponential does not depend on the others in the batch (results
    identical for any chunking). 20x faster than ``scipy.linalg.expm`` on a stack of 4x4 matrices,
    which calls its Pade kernel once a matrix.
    """
    norm = np.abs(X).sum(axis=2).max(axis=1)
    s = np.maximum(0, np.ceil(np.log2(np.maximum(norm, 1e-300) / 0.25))).astype(int)
    Y = X / (2.0**s)[:, None, None]
    E = np.broadcast_to(np.eye(X.shape[1]), X.shape).copy()
    T = E.copy()
    for k in range(1, terms + 1):
        T = T @ Y / k
        E = E + T
    for k in range(int(s.max(initial=0))):
        m = s > k
        E[m] = E[m] @ E[m]
    return E


def _zoh_batch(A: np.ndarray, B: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    N, n = A.shape[0], A.shape[1]
    blk = np.zeros((N, n + 1, n + 1))
    blk[:, :n, :n], blk[:, :n, n:] = A * Ts, B * Ts
    E = _expm_batch(blk)
    return E[:, :n, :n], E[:, :n, n:]


def _zoh_late_batch(A: np.ndarray, B: np.ndarray, Ts: float, f: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`~lqrdob_casadi.model.sampling.zoh_late` of a stack of plants (``f = 0``: :func:`_zoh_batch`)."""
    if f == 0.0:
        return _zoh_batch(A, B, Ts)
    N, n = A.shape[0], A.shape[1]
    Phi, _ = _zoh_batch(A, B, Ts)
    _, G_head = _zoh_batch(A, B, f * Ts)
    P_tail, G_0 = _zoh_batch(A, B, (1.0 - f) * Ts)
    Phi_a = np.zeros((N, n + 1, n + 1))
    Phi_a[:, :n, :n], Phi_a[:, :n, n:] = Phi, P_tail @ G_head
    Gam_a = np.concatenate([G_0, np.ones((N, 1, 1))], axis=1)
    return Phi_a, Gam_a


def loop_matrix(plant: Axis, ctrl: Controller, *, F: float = 0.0, delay: float | None = None) -> np.ndarray:
    """The sampled loop of ``ctrl`` (unchanged) on ``plant`` frozen at ``F``, with plant latency ``delay``.

    :func:`lqrdob_casadi.loop.closed.closed_loop` with the plant sampled as :func:`loop_measures` does.
    """
    f = plant_latency(ctrl, delay)[1]
    Phi, Gam = _zoh_late_batch((plant.A1 + F * plant.D2 @ plant.E1)[None], plant.B1[None], ctrl.Ts, f)
    return loop_structure(ctrl, Phi.shape[1], delay=delay, reference=True).close(Phi, Gam)[0]


def loop_measures(job: Job, draws: list[dict], F_peak: float, *, stable_only: bool = False) -> dict[str, np.ndarray]:
    """``rho`` and (with ``job.margins``) the margins of each sample, the worse of ``F = +-F F_peak``.

    ``rho`` is the largest ``|eig|`` of the sampled loop frozen at the uncertainty's extremes; the
    margins are those of the same frozen loops (:mod:`lqrdob_casadi.analysis.robust.margins`).
    ``stable_only`` computes the margins of the samples with ``rho < 1`` alone (nan for the others:
    a margin of an unstable loop is undefined); each sample's margins are its own, so the stable
    ones are the same numbers either way.
    """
    from .margins import batch_margins

    A1, B1 = plant_matrices(job.config, draws)
    D2, E1, _ = _pad(job.config.axis, A1.shape[1])
    DE, ctrl = D2 @ E1, job.controller
    delays = np.array([d["delay"] for d in draws])
    Fv = np.array([d["F"] for d in draws]) * F_peak
    N = len(draws)
    out = {"rho": np.zeros(N), "rho_feedback": np.zeros(N)}
    if job.margins:
        out |= {"peak_sensitivity_db": np.full(N, -np.inf), "delay_margin_samples": np.full(N, np.inf)}
    for dl in np.unique(delays):
        idx = np.flatnonzero(delays == dl)
        # The plant-independent blocks once per latency: every loop (for rho, with the reference's
        # states) and the loop broken at the plant input (for the margins, without) of the batch.
        dl = dl.item()  # an int or a float, as drawn
        f = plant_latency(ctrl, dl)[1]
        n = A1.shape[1] + (1 if f else 0)  # a fractional latency: the hold's u_old is the plant's
        loop = loop_structure(ctrl, n, delay=dl, reference=True)
        broken = loop_structure(ctrl, n, delay=dl) if job.margins else None
        keep = _feedback_states(loop.A0, n)
        zohs = []
        for sign in (1.0, -1.0):
            Phi, Gam = _zoh_late_batch(A1[idx] + (sign * Fv[idx])[:, None, None] * DE, B1[idx], ctrl.Ts, f)
            zohs.append((Phi, Gam))
            M = loop.close(Phi, Gam)
            out["rho"][idx] = np.maximum(out["rho"][idx], np.abs(np.linalg.eigvals(M)).max(axis=1))
            fb = np.abs(np.linalg.eigvals(M[:, keep][:, :, keep])).max(axis=1) if keep.size else np.zeros(idx.size)
            out["rho_feedback"][idx] = np.maximum(out["rho_feedback"][idx], fb)
        if not job.margins:
            continue
        sel = out["rho"][idx] < 1.0 if stable_only else np.ones(idx.size, dtype=bool)
        for Phi, Gam in zohs if sel.any() else ():
            m = batch_margins(Phi[sel], Gam[sel], ctrl, dl, loop=broken)
            at = idx[sel]
            out["peak_sensitivity_db"][at] = np.maximum(out["peak_sensitivity_db"][at], m["peak_sensitivity_db"])
            out["delay_margin_samples"][at] = np.minimum(out["delay_margin_samples"][at], m["delay_margin_samples"])
        out["peak_sensitivity_db"][idx[~sel]] = out["delay_margin_samples"][idx[~sel]] = np.nan
    return out


def _feedback_states(M0: np.ndarray, n: int) -> np.ndarray:
    """The states of ``z+ = M z`` that are not an autonomous part of the controller.

    The reference model (``e_r``, ``r_prev``) runs on ``r`` alone: no other state enters its rows,
    so ``M`` is block triangular and its eigenvalues, fixed by the design, are in every sample's
    ``rho`` (0.999717 for the paper's, the slowest pole of the loop). What the plant's spread moves
    is the rest: the largest set of controller states whose rows see only each other is removed
    (found on ``M0``, whose controller rows are every sample's; the plant's first ``n`` rows are
    never removed).
    """
    auto = set(range(n, M0.shape[0]))
    changed = True
    while changed:
        changed = False
        for i in sorted(auto):
            outside = [j for j in range(M0.shape[0]) if j not in auto]
            if np.any(M0[i, outside] != 0.0):
                auto.discard(i)
                changed = True
    return np.array([i for i in range(M0.shape[0]) if i not in auto], dtype=int)


def F_peak(job: Job) -> float:
    """The largest ``|F(t)|`` of the scenario on its sample grid: the gain ``F`` scales it."""
    sc = job.config.scenario
    if sc is None:
        raise ConfigError("the config has no [scenario]; build it with lqrdob_casadi.model.config.parse")
    return float(np.max(np.abs(sc.F(sim.time_grid(sc, job.controller.Ts)))))


def values(job: Job, draw: dict) -> dict:
    """The drawn parameters as the plant's values under their config keys (``K`` in rad/s^2/V, ...)."""
    ax, out = job.config.axis, dict(draw)
    if job.spread.entries:
        mats = {"A1": ax.A1, "B1": ax.B1}
        for e in job.spread.entries:
            for (i, j), name in zip(e.entries, e.names()):
                out[name] = float(mats[e.matrix][i, j] * (1.0 + draw[name]))
    else:
        for k, v in zip(("K", "a", "b"), _nominal_tf(ax)[:3]):
            out[k] = v * (1.0 + draw[k])
    return out


def nominal_values(job: Job) -> dict:
    """The parameters of the nominal plant under the same keys (delay: the design's, F: 0)."""
    zero = {n: 0.0 for n in job.spread.parameter_names()} | {"delay": job.controller.latency, "F": 0.0}
    out = values(job, zero)
    if job.spread.T is not None:
        out.pop("T")
    return out


def certified(job: Job, draw: dict, F_peak: float) -> bool:
    """Whether the sample lies in the set the design certifies: ``A1 + D2 F E1``, ``|F| <= 1``, at its latency.

    The relative draws must all be zero (``D2 F E1`` is the only deviation the LMIs cover), no lag
    added, the latency the design assumed.
    """
    c = job.controller
    if c.family is not Family.DOB_LQR or c.knob is not None:
        return False  # only the config's design carries a certificate: not a competitor, not a retuned DOB-LQR
    rel = [k for k, _ in job.spread.tf] + [n for e in job.spread.entries for n in e.names()]
    return (
        all(draw[k] == 0.0 for k in rel)
        and "T" not in draw
        and draw["delay"] == job.controller.latency
        and abs(draw["F"]) * F_peak <= 1.0
    )


def evaluate(job: Job, indices) -> list[dict]:
    """The CSV rows of samples ``indices``: draw, ``rho``, ``stable``, metrics (and margins)."""
    import warnings

    spread = job.spread
    draws = [spread.draw(int(i)) for i in indices]
    peak = F_peak(job)
    loop = loop_measures(job, draws, peak, stable_only=True)  # unstable: margins undefined, not computed
    rows = []
    for k, (i, dr) in enumerate(zip(indices, draws)):
        r = float(loop["rho"][k])
        row = {"sample": int(i), **values(job, dr), "rho": r, "rho_feedback": float(loop["rho_feedback"][k])}
        row["stable"] = bool(r < 1.0)
        row["certified"] = certified(job, dr, peak)
        # A margin measures how far a stable loop is from instability: for an unstable one it is undefined.
        row |= {m: float(loop[m][k]) if row["stable"] else math.nan for m in MARGINS if m in loop}
        rows.append(row)
    if job.simulate:
        plants = [perturbed_axis(job.config, dr) for dr in draws]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # a diverging run overflows: measured as diverged
            if job.batched:
                sims = batch_measures(job, plants, draws)
            else:
                sims = [
                    measures(job, simulate_plant(job, p, F_gain=dr["F"], delay=dr["delay"]))
                    for p, dr in zip(plants, draws)
                ]
        for row, m in zip(rows, sims):
            row |= m
    return rows
