"""The paper's comparison methods (Tables 1-2) and the ablations, built from their names.

The paper names its two baselines but gives neither's design; these are our readings, stated so
they can be argued with:

- **LQR + DOB with H-infinity performance**: the proposed controller's LQR term ``K`` with an
  observer gain from :func:`hinf_dob`, the LMI that minimises the L2 gain from ``(w, d')`` to the
  observer error ``e_d`` over the nominal error dynamics (eq. 26 with ``dA1 = 0``)
  ``e_d' = -L B1 e_d - L Dw w + d'``. That gain is ``|[-L Dw, 1]| / (L B1)``: it falls without bound
  as the observer gets faster, so the LMI needs the bandwidth cap that the sample rate imposes
  anyway; we give it the same cap as the proposed observer (``[observer] bandwidth``), so the two
  differ only in how they spend ``L``: the H-infinity one uses its free direction to null ``L Dw``.
- **DOB with L2-Linf performance**, without the LQR term: ``K = 0`` and the project's own observer
  design (the bandwidth gain certified by the LMIs (33), (37) for ``K = 0``). This is also the
  "no LQR term" ablation.
- **no observer**: the proposed ``K`` with ``L = 0`` (``d_hat = 0``: model matching and LQR only).
- **continuous LMI design**: ``[lqr] method = "continuous"``, the paper's own step 3, which is
  unstable when run at 5 kHz; it is reported by its sampled-loop certificate, never simulated.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..model.axis import Axis
from ..model.config import Config
from ..design import design
from ..design.certify import Check, SampledLoopCertificate, certify_sampled
from ..design.controller import DiscreteController, closed_loop_matrix, discretize

__all__ = ["HinfDob", "hinf_dob", "Method", "methods"]

# The margin the solved LMI keeps. The optimum makes the bounded-real LMI singular, so this margin is
# all the strictness there is: 1e-6 against entries up to 2 L B1 P ~ 1e3 clears the numpy check's
# relative 1e-10 and moves gamma by about 1e-6 of itself.
LMI_MARGIN = 1e-6


@dataclass(frozen=True, eq=False)
class HinfDob:
    """An H-infinity-performance observer gain and its certificate.

    Attributes
    ----------
    L : (1, nx) array
    P : float
        Storage function ``V = P e_d^2``.
    gamma : float
        The certified bound on the L2 gain from ``(w, d')`` to ``e_d``.
    hinf_norm : float
        That gain computed in closed form, ``|[-L Dw, 1]| / (L B1)`` (the peak of a first-order
        lag is at DC): the independent check of ``gamma``.
    bandwidth_cap : float
        The cap on ``L B1`` (rad/s).
    checks : tuple of Check
    """

    L: np.ndarray
    P: float
    gamma: float
    hinf_norm: float
    bandwidth_cap: float
    checks: tuple[Check, ...]

    @property
    def holds(self) -> bool:
        return all(c.holds for c in self.checks)


def _brl(a_P, bP, P, g, nw):
    """Bounded-real-lemma matrix of ``e' = -a e + b u``, output ``e``, in the variables ``(P a, P b, P, g)``."""
    import cvxpy as cp

    Z = np.zeros
    rows = [
        [-2 * a_P, bP, np.ones((1, 1))],
        [bP.T, -g * np.eye(nw + 1), Z((nw + 1, 1))],
        [np.ones((1, 1)), Z((1, nw + 1)), -g * np.eye(1)],
    ]
    return cp.bmat(rows) if any(isinstance(v, cp.Expression) for v in (a_P, bP, g)) else np.block(rows)


def hinf_dob(axis: Axis, *, bandwidth: float, solver: str | None = None) -> HinfDob:
    """Minimise the L2 gain from ``(w, d')`` to ``e_d`` subject to ``L B1 <= bandwidth``.

    With ``L~ = P L`` the bounded real lemma for ``e_d' = -L B1 e_d + [-L Dw, 1] (w, d')`` is the
    LMI ``[[-2 L~ B1, [-L~ Dw, P], 1], [*, -g I, 0], [*, *, -g]] < 0`` and the cap is the affine
    ``L~ B1 <= bandwidth P``; ``g`` is minimised and ``L = L~ / P``. The status is checked, then the
    LMI, ``P > 0`` and the cap are checked with numpy at the returned values, and ``g`` against the
    closed-form gain.

    Raises
    ------
    DesignInfeasibleError
        When the solver finds no solution.
    """
    import cvxpy as cp

    from ..design._sdp import solve

    nx, nw = axis.nx, axis.nw
    B1, Dw = axis.B1, axis.Dw
    P = cp.Variable((1, 1), symmetric=True)
    Lt = cp.Variable((1, nx))
    g = cp.Variable(nonneg=True)
    M = _brl(Lt @ B1, cp.hstack([-Lt @ Dw, P]), P, g, nw)
    n = M.shape[0]
    cons = [M << -LMI_MARGIN * np.eye(n), P >> LMI_MARGIN, Lt @ B1 <= bandwidth * P]
    solve(
        cp.Problem(cp.Minimize(g), cons),
        what="the H-infinity observer LMI",
        relax="raise the observer bandwidth cap",
        solver=solver,
    )
    Pv, gv = float(P.value[0, 0]), float(g.value)
    L = np.asarray(Lt.value) / Pv
    a = float((L @ B1)[0, 0])
    Mv = _brl(np.array([[a * Pv]]), np.hstack([-Pv * L @ Dw, [[Pv]]]), Pv, gv, nw)
    lam = float(np.linalg.eigvalsh((Mv + Mv.T) / 2).max())
    scale = max(float(np.abs(Mv).max()), 1e-300)
    checks = (
        Check("P > 0", Pv / max(abs(Pv), 1e-300), Pv > 0),
        Check("BRL < 0", -lam / scale, -lam / scale > 1e-10),
        Check("L B1 <= cap", 1 - a / bandwidth, a <= bandwidth * (1 + 1e-9)),
    )
    norm = float(np.linalg.norm(np.hstack([-L @ Dw, [[1.0]]])) / a) if a > 0 else float("inf")
    checks += (Check("||T||inf <= gamma", 1 - norm / gv, norm <= gv * (1 + 1e-9)),)
    return HinfDob(L, Pv, gv, norm, float(bandwidth), checks)


@dataclass(frozen=True, eq=False)
class Method:
    """One row of the comparison: a controller, or the reason it is not simulated.

    Attributes
    ----------
    name : str
    description : str
    controller : DiscreteController
    sampled : SampledLoopCertificate
        Its loop at ``Ts``; a method whose loop is unstable is reported, not simulated.
    """

    name: str
    description: str
    controller: DiscreteController
    sampled: SampledLoopCertificate

    @property
    def stable(self) -> bool:
        return self.sampled.holds


def _certify_without_observer(axis: Axis, ctrl: DiscreteController) -> SampledLoopCertificate:
    """The sampled loop of an ``L = 0`` controller without its observer state.

    With ``L = 0`` the observer state ``sigma`` never moves from 0 (``sigma+ = sigma``): its eigenvalue
    1 is neither excited nor seen, so it is left out of the spectral radius.
    """
    i = 2 * axis.nx  # sigma's place in z = (x, e_r, sigma, r_prev)

    def without_sigma(M):
        return np.delete(np.delete(M, i, axis=0), i, axis=1)

    rho = {F: float(np.max(np.abs(np.linalg.eigvals(without_sigma(closed_loop_matrix(axis, ctrl, F)))))) for F in axis.vertices(nominal=True)}
    return SampledLoopCertificate(ctrl.Ts, rho)


def _with_lqr(config: Config, **changes) -> Config:
    return dataclasses.replace(config, lqr=dataclasses.replace(config.lqr, **changes))


def _observer_bandwidth(d) -> float:
    return float((d.L @ d.axis.B1)[0, 0])


def methods(config: Config, *, others: dict[str, Config] | None = None, main=None) -> list[Method]:
    """The proposed design of ``config``, the given ``others`` (e.g. the paper's printed gains),
    the two baselines and the ablations, in table order.

    ``others`` maps a row name to a config of the same axis; each is designed as it is. ``main`` is
    ``design(config)`` when the caller has it already.
    """
    ax, ref = config.axis, config.ref
    main = design(config) if main is None else main
    rows = [Method(f"LQR-DOB ({config.name})", "the proposed controller, designed by this package", main.controller, main.sampled)]
    for name, other in (others or {}).items():
        d = design(other)
        rows.append(Method(name, f"the proposed controller of config {other.name!r}", d.controller, d.sampled))

    c = main.controller
    hinf = hinf_dob(ax, bandwidth=_observer_bandwidth(main), solver=config.solver)
    ctrl = discretize(ax, ref, main.K1, main.K2, main.K, hinf.L, c.Ts, c.u_max)
    rows.append(
        Method(
            "LQR + DOB, H-inf",
            f"K of the proposed design, L from the H-infinity LMI (gamma = {hinf.gamma:.3g}, L B1 <= {hinf.bandwidth_cap:.4g} rad/s)",
            ctrl,
            certify_sampled(ax, ctrl),
        )
    )
    no_lqr = design(_with_lqr(config, method="given", K=np.zeros((1, ax.nx))))
    rows.append(Method("DOB L2-Linf, K = 0", "no LQR term; the project's certified observer for K = 0", no_lqr.controller, no_lqr.sampled))
    ctrl = discretize(ax, ref, main.K1, main.K2, main.K, np.zeros((1, ax.nx)), c.Ts, c.u_max)
    rows.append(Method("no observer, L = 0", "K of the proposed design, d_hat = 0", ctrl, _certify_without_observer(ax, ctrl)))
    cont = design(_with_lqr(config, method="continuous", K=None), strict=False)
    rows.append(Method("continuous LMI K", "[lqr] method = 'continuous' (eq. 20-24) run at Ts", cont.controller, cont.sampled))
    return rows
