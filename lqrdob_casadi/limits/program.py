"""The convex program of the limit, its solution as a controller, and the solution checked.

Over ``Q = sum_i q_i b_i`` (:mod:`.basis`), every closed-loop map is affine in ``q``
(:mod:`.maps`), so with ``x = (1, q)``:

- **objective**: the residual the scenario's protocol measures, ``x' (G_record + G_noise) x``
  (:mod:`.record`: the record after ``settle`` from rest, the noise stationary), or the settled
  (stationary) residual where that is larger, so that no transient is rewarded for cancelling the
  steady state inside the record's window; with a line drift
  ``delta``, the worst of the lines moved by ``-delta, -delta/2, 0, delta/2, delta`` (a maximum of
  convex quadratics);
- **peak |S|**: ``|S(e^jw)| <= 10^(peak/20)`` at every grid frequency, a second-order cone each;
- **delay margin**, in its small-gain form: ``|T(e^jw)| |1 - e^(-j w tau)| < 1``, ``tau`` the
  target's delay. It is sufficient: an extra delay up to ``tau`` is a perturbation
  ``e^(-j w tau') - 1`` that ``T`` cannot close into ``-1``; the margin the analysis then reports
  can only be larger;
- **the drive**: ``u_peak_sigmas * u_rms <= u_max``, the control's stationary variance a quadratic.

The grid is refined after each solve where a constraint is broken between its points (cutting
planes, on a grid of 20,000 frequencies) until none is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from ..errors import ScenarioError
from .basis import Basis
from .controller import YoulaController
from .maps import Maps
from .record import noise_gram, record_gram, stationary_rows

__all__ = ["Components", "Solution", "solve", "realize", "target_use"]

DENSE = 20000  # frequencies on which a solution's constraints are checked between the grid's points
ROUNDS = 6  # cutting-plane rounds at most


@dataclass(frozen=True)
class Components:
    """The disturbance's sinusoids: points ``zeta`` on the unit circle, per-sample input vectors, powers."""

    zeta: np.ndarray
    b: np.ndarray
    power: np.ndarray

    def __add__(self, other: Components) -> Components:
        return Components(
            np.concatenate([self.zeta, other.zeta]),
            np.vstack([self.b, other.b]),
            np.concatenate([self.power, other.power]),
        )


@dataclass(frozen=True, eq=False)
class Solution:
    """What the program found: ``q``, its objective (rad^2), the cases' values, the grid it ended on."""

    q: np.ndarray
    value: float
    cases: np.ndarray
    u_rms: float
    grid: np.ndarray
    rounds: int


def _factor(G: np.ndarray) -> np.ndarray:
    """``R`` with ``R' R = G`` (``G`` symmetric PSD up to round-off)."""
    G = 0.5 * (G + G.T)
    w, V = np.linalg.eigh(G)
    keep = w > 1e-13 * max(float(w.max()), 0.0)
    return (V[:, keep] * np.sqrt(w[keep])).T


def _whitening(Gqq: np.ndarray, MS: np.ndarray) -> np.ndarray:
    """``(nq, r)``: coordinates in which the objective and the sensitivity are both well scaled.

    The basis functions are far from orthogonal (neighbouring poles, taps against a pole near the
    origin), which leaves the program's matrices with a condition number beyond what an interior
    point method can work with. The metric is the objective's Gram plus that of ``S`` on the grid,
    each normalised; directions that move neither by more than ``1e-11`` of the largest are left out
    (they change nothing the program sees).
    """
    d = 1.0 / np.sqrt(np.maximum(np.diag(Gqq), 1e-300))
    Gs = Gqq * d[:, None] * d[None, :]
    Ms = MS * d[None, :]
    Gm = np.real(Ms.conj().T @ Ms)
    metric = Gs / np.trace(Gs) + Gm / np.trace(Gm)
    w, V = np.linalg.eigh(0.5 * (metric + metric.T))
    keep = w > 1e-11 * w.max()
    return d[:, None] * (V[:, keep] / np.sqrt(w[keep]))


def _affine_s(maps: Maps, basis: Basis, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``S(f) = s0 + M q`` at the plant input, ``(N,)`` and ``(N, nq)``."""
    zeta = np.exp(2j * np.pi * f * maps.c.plant.Ts)
    S1, S23 = maps.sensitivity(zeta)
    bz = basis.response(zeta)
    M = np.hstack([S23[:, ch : ch + 1] * bz for ch in range(S23.shape[1])])
    return S1, M


def _violations(maps, basis, q, f, s_max, tau) -> np.ndarray:
    """The frequencies of ``f`` where ``q`` breaks the peak or the small-gain bound."""
    s0, M = _affine_s(maps, basis, f)
    S = s0 + M @ q
    T = 1.0 - S
    w = 2 * np.pi * f
    bad = (np.abs(S) > s_max * (1 + 1e-6)) | (np.abs(T) * np.abs(1 - np.exp(-1j * w * tau)) > 1 + 1e-6)
    return f[bad]


def target_use(
    maps: Maps, basis: Basis, sol: Solution, *, peak_db: float, delay_samples: float, u_bound: float
) -> dict[str, float]:
    """How much of each target ``sol`` uses on the dense grid (1: on its bound).

    ``peak_sensitivity``: ``max |S|`` over the bound; ``delay_margin``: the small-gain term
    ``max |T| |1 - e^(-j w tau)|`` (the form the program imposes, not the margin the analysis
    reports, which is larger); ``u_rms``: the control's rms over its bound.
    """
    p = maps.c.plant
    f = np.geomspace(float(sol.grid[0]), 0.5 / p.Ts * (1 - 1e-9), DENSE)
    s0, M = _affine_s(maps, basis, f)
    S = s0 + M @ sol.q
    use = {"peak_sensitivity": float(np.abs(S).max() / 10 ** (peak_db / 20))}
    if delay_samples > 0:
        wt = np.abs(1 - np.exp(-2j * np.pi * f * delay_samples * p.Ts))
        use["delay_margin"] = float((np.abs(1.0 - S) * wt).max())
    if math.isfinite(u_bound):
        use["u_rms"] = sol.u_rms / u_bound
    return use


def solve(
    maps: Maps,
    basis: Basis,
    cases: list[Components],
    grid: np.ndarray,
    *,
    settle_k: int,
    end_k: int,
    peak_db: float,
    delay_samples: float,
    u_bound: float,
    rho_u: float = 0.0,
    refine: bool = True,
) -> Solution:
    """Minimise the worst case's record residual within the targets; see the module.

    ``cases`` are the disturbance's components at each drift (the floor repeated in each; the
    sensors' noise is always in); ``u_bound`` the control's rms bound (V,
    ``inf`` for none); ``rho_u`` weighs the control's stationary variance into the objective (for
    the comparison with an LQG optimum). Raises :class:`ScenarioError` if the program is infeasible
    or the solver fails.
    """
    p = maps.c.plant
    nq = p.ny * basis.size
    Gn_z = noise_gram(maps, basis, 0)
    Gn_u = noise_gram(maps, basis, 1)
    u_rows = [stationary_rows(maps, basis, c.zeta, c.b, c.power, 1) for c in cases]
    Gus = [Gn_u + R.T @ R for R in u_rows]  # the control's stationary variance, per case
    # Each case twice: as the record measures it, and settled (the record's window must not reward a
    # transient that happens to cancel the steady state inside it).
    objs = []
    for c, Gu in zip(cases, Gus):
        R = stationary_rows(maps, basis, c.zeta, c.b, c.power, 0)
        objs += [
            record_gram(maps, basis, c.zeta, c.b, c.power, settle_k, end_k) + Gn_z + rho_u * Gu,
            R.T @ R + Gn_z + rho_u * Gu,
        ]
    scale = float(objs[2 * (len(cases) // 2)][0, 0])  # the centre's own value: the program works in its units
    if not scale > 0:
        raise ScenarioError("the limit's centre leaves no residual to minimise: the scenario has no disturbance")
    s_max = 10 ** (peak_db / 20)
    tau = delay_samples * p.Ts
    f = np.sort(grid)
    T = _whitening(objs[2 * (len(cases) // 2)][1:, 1:] / scale, _affine_s(maps, basis, f)[1])
    Tx = np.zeros((1 + nq, 1 + T.shape[1]))
    Tx[0, 0], Tx[1:, 1:] = 1.0, T
    # Factored in the whitened coordinates: in q's the Grams span 30 decades, and the optimum's large
    # coefficients on nearly null directions would fall through any truncation.
    factors = [_factor(Tx.T @ G @ Tx / scale) for G in objs]
    u_factors = [_factor(Tx.T @ Gu @ Tx / u_bound**2) for Gu in Gus] if math.isfinite(u_bound) else []
    rounds = 0
    while True:
        rounds += 1
        s0, M = _affine_s(maps, basis, f)
        M = M @ T
        w = 2 * np.pi * f
        wt = np.abs(1 - np.exp(-1j * w * tau))
        y = cp.Variable(T.shape[1])
        t = cp.Variable()
        x = cp.hstack([np.ones(1), y])
        Sre = s0.real + M.real @ y
        Sim = s0.imag + M.imag @ y
        cons = [cp.norm(cp.vstack([Sre, Sim]), 2, axis=0) <= s_max] if math.isfinite(s_max) else []
        if tau > 0:
            cons += [cp.norm(cp.vstack([cp.multiply(wt, 1 - Sre), cp.multiply(wt, -Sim)]), 2, axis=0) <= 1.0]
        cons += [cp.norm(R @ x, 2) <= t for R in factors]
        cons += [cp.norm(R @ x, 2) <= 1.0 for R in u_factors]
        prob = cp.Problem(cp.Minimize(t), cons)
        try:
            prob.solve(solver=cp.CLARABEL)
        except cp.error.SolverError as e:
            raise ScenarioError(f"the limit's program failed in the solver: {e}") from e
        if prob.status not in ("optimal", "optimal_inaccurate") or y.value is None:
            raise ScenarioError(
                f"the limit's program is {prob.status}: no controller of the basis meets the targets "
                f"(peak |S| <= {peak_db:g} dB, delay margin >= {delay_samples:g} samples, u_rms <= {u_bound:.3g} V)"
            )
        q = T @ y.value
        if not refine or rounds >= ROUNDS:
            break
        bad = _violations(maps, basis, q, np.geomspace(f[0], 0.5 / p.Ts * (1 - 1e-9), DENSE), s_max, tau)
        if bad.size == 0:
            break
        f = np.unique(np.concatenate([f, bad]))
    xv = np.concatenate([[1.0], q])
    values = np.array([max(float(xv @ objs[2 * i] @ xv), float(xv @ objs[2 * i + 1] @ xv)) for i in range(len(cases))])
    u_rms = math.sqrt(max(max(float(xv @ Gu @ xv) for Gu in Gus), 0.0))
    return Solution(q, float(values.max()), values, u_rms, f, rounds)


def realize(maps: Maps, basis: Basis, q: np.ndarray, *, name: str, u_max: float) -> YoulaController:
    """The controller of ``q``: the centre with ``Q = sum_i q_i b_i`` on each measured channel."""
    c, p = maps.c, maps.c.plant
    Ab, Bb, Cb, Db = basis.realization()
    nb, ns = basis.size, Ab.shape[0]
    ny = p.ny
    Aq = np.kron(np.eye(ny), Ab)
    Bq = np.kron(np.eye(ny), Bb)
    qs = q.reshape(ny, nb)
    Cq = np.hstack([qs[ch] @ Cb for ch in range(ny)]).reshape(1, ny * ns)
    Dq = np.array([[float(qs[ch] @ Db[:, 0]) for ch in range(ny)]])
    return YoulaController(
        name,
        p.Ts,
        u_max,
        p.delay,
        p.axis.nx,
        None,
        "",
        p.A,
        p.B,
        p.C,
        c.F,
        c.H,
        p.select,
        Aq,
        Bq,
        Cq,
        Dq,
    )
