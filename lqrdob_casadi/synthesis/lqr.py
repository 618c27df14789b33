"""Step 3: the LQR tracking gain ``K`` by LMI, continuous (eq. 20-24) or sampled at ``Ts``.

Both designs bound the cost ``J = int e'(Q + K'R K) e dt`` of the error system (16) by
``trace(sqrt(Q) X sqrt(Q)) + trace(Y)``, where ``X`` bounds the state's gramian from the initial
error term ``G`` (the paper's ``x0 x0^T``) and ``Y >= sqrt(R) W X^-1 W' sqrt(R)`` (eq. 22).

- ``continuous``: eq. (23), the robust Lyapunov LMI with one multiplier ``alpha`` for
  ``dA1 = D2 F E1``. This is the paper's design. Its optimum puts a pole near -65,000 rad/s for the
  paper's axis, which a 5 kHz loop cannot realise (see the sampled-loop certificate).
- ``sampled``: the same cost sampled exactly for a zero-order-hold input (Van Loan), on the ZOH
  plant, with the Lyapunov LMI ``[[X - G, Ad X + Bd W], [*, X]] >= 0`` imposed at the uncertainty's
  vertices ``F = -1, +1`` (a common ``X``: a polytopic guaranteed-cost design). Its gain is exactly
  implementable at ``Ts`` and is the default whenever the loop rate is known.

Without uncertainty the minimiser is the Riccati gain (``solve_continuous_are``,
``solve_discrete_are``) for every ``G > 0``, and its gramian bound the Lyapunov solution of the closed
loop: the design computes that optimum exactly instead of the solver's approximation of it, which
is only determined to the square root of the solver's tolerance (the cost is flat at its minimum:
Clarabel at 1e-10 leaves ``K`` about 1e-5 off, by an amount that follows the machine's BLAS
kernel). With uncertainty the nominal Riccati gain is tried first and kept when the robust LMI
certifies it (``X`` sought for the given gain, at the vertices); only when it cannot is the gain
synthesised by the LMI, and then its last digits are the solver's (the design warns). The
cross-check (``exact=False``) solves the synthesis LMI without uncertainty and compares its gain
with the Riccati one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from .._digits import significant
from .._json import FLAT
from ..errors import DesignInfeasibleError, SolverFailedError
from ..lmi.linalg import sym
from ..lmi.lqr import solve_scaled
from ..model.sampling import zoh, zoh_cost
from ..model.tiptilt import Plant
from ..modes import LqrKind, LqrSource

__all__ = [
    "source_warnings",
    "LqrKind",
    "LqrSource",
    "LqrDesign",
    "RiccatiCheck",
    "SampledRiccati",
    "CrossChecks",
    "lqr_lmi",
    "lyapunov_bound",
    "riccati_gain",
]


@dataclass(frozen=True, eq=False)
class LqrDesign:
    """An LQR gain with the matrices that certify it.

    Attributes
    ----------
    K : (1, nx) array
        Gain of ``u_l = K e_x`` (eq. 18).
    X : (nx, nx) array
        Gramian bound of the LMI (``K = W X^-1``, eq. 24).
    alpha : float
        Multiplier of the uncertainty in eq. (23) (continuous LMI only; ``nan`` otherwise).
    kind : LqrKind
        Synthesised continuous or sampled, or given and analysed.
    G : (nx, nx) array
        The initial-error term in place of ``x0 x0^T``.
    Ts : float or None
        The sample period of the LMI (sampled, or given and analysed at ``Ts``); None when the
        LMI is the continuous one.
    source : LqrSource
        Where the digits of ``K`` came from.
    """

    K: np.ndarray
    X: np.ndarray
    alpha: float
    kind: LqrKind
    G: np.ndarray
    Ts: float | None
    source: LqrSource = LqrSource.LMI

    @property
    def sampled(self) -> bool:
        """The certificate ``X`` is one of the loop sampled at ``Ts`` (else of the continuous loop)."""
        return self.Ts is not None

    @property
    def given(self) -> bool:
        """``K`` was given and only ``X`` was sought: an analysis, not a synthesis."""
        return self.kind is LqrKind.GIVEN


def initial_error_term(initial_error, nx: int) -> np.ndarray:
    """The matrix ``G`` that stands for ``x0 x0^T`` in eq. (20).

    ``"identity"`` averages the cost over unit initial errors in every direction (the H2 form, whose
    minimiser is the Riccati gain). A vector ``x0`` gives ``x0 x0^T + 1e-3 |x0|^2 I``: the small full
    rank part makes the minimiser unique and the Lyapunov certificate strict, which the rank-one
    term of the paper does not (with it every stabilising gain is feasible for ``x0 = 0``).
    """
    if isinstance(initial_error, str):
        return np.eye(nx)
    x0 = np.asarray(initial_error, dtype=float).reshape(-1, 1)
    return x0 @ x0.T + 1e-3 * float(x0.T @ x0) * np.eye(nx)


def lqr_lmi(
    axis: Plant,
    Q: np.ndarray,
    R: np.ndarray,
    *,
    Ts: float | None = None,
    initial_error="identity",
    robust: bool = True,
    K: np.ndarray | None = None,
    solver: str | None = None,
    exact: bool = True,
    K0: np.ndarray | None = None,
) -> LqrDesign:
    """The LQR gain of the LMI, continuous (``Ts=None``, eq. 20-24) or sampled at ``Ts``.

    Parameters
    ----------
    axis : Axis
    Q : (nx, nx) array
        State weight, positive semidefinite.
    R : (1, 1) array
        Control weight, positive definite.
    Ts : float, optional
        Sample period in seconds; ``None`` gives the paper's continuous design.
    initial_error : "identity" or (nx,) array_like
        What replaces ``x0 x0^T``; see :func:`initial_error_term`.
    robust : bool
        Include the uncertainty ``D2 F E1`` (ignored when it is zero).
    K : (1, nx) array, optional
        A given gain: only the cost bound ``X`` is sought (analysis of e.g. the paper's printed gain).
    solver : str, optional
        cvxpy solver name, default Clarabel.
    K0 : (nu, nx) array, optional
        A stabilising gain from which the Riccati gain is found by Newton's iteration alone (see
        :func:`riccati_gain`): the two-axis design's start.
    exact : bool
        Return the LMI's optimum where it is known in closed form (the Riccati gain without
        uncertainty, or the nominal gain where the robust LMI certifies it) rather than the solver's
        approximation of it. ``False`` returns the synthesis LMI's own solution (the cross-check).

    Returns
    -------
    LqrDesign
        Its ``kind`` is ``GIVEN`` with ``K``, else ``CONTINUOUS`` or ``SAMPLED`` as ``Ts`` says;
        its ``source`` says where the digits of ``K`` came from.

    Raises
    ------
    DesignInfeasibleError
        When the LMI has no solution (e.g. a given ``K`` that is not robustly stabilising).

    See Also
    --------
    riccati_gain : the nominal gain by the Riccati equation, the second method.
    lqrdob_casadi.synthesis.certify.certify_lqr : the numpy check of the returned certificate.
    """
    G = initial_error_term(initial_error, axis.nx)
    robust = robust and axis.is_uncertain
    kind = LqrKind.GIVEN if K is not None else LqrKind.CONTINUOUS if Ts is None else LqrKind.SAMPLED
    Ts_out = None if Ts is None else float(Ts)

    def result(Kout, X, alpha, source):
        return LqrDesign(K=Kout, X=X, alpha=alpha, kind=kind, G=G, Ts=Ts_out, source=source)

    if K is not None:
        Kg = np.asarray(K, dtype=float).reshape(axis.nu, -1)
        X, alpha = _given(axis, Q, R, G, Kg, Ts=Ts, robust=robust, solver=solver)
        return result(Kg, X, alpha, LqrSource.GIVEN)
    if exact:
        K_ric = significant(riccati_gain(axis.A1, axis.B1, Q, R, Ts=Ts, K0=K0)[0])
        if not robust:
            return result(K_ric, lyapunov_bound(axis.A1, axis.B1, K_ric, G, Ts), float("nan"), LqrSource.RICCATI)
        try:
            X, alpha = _given(axis, Q, R, G, K_ric, Ts=Ts, robust=True, solver=solver)
            return result(K_ric, X, alpha, LqrSource.NOMINAL_CERTIFIED)
        except DesignInfeasibleError:
            pass  # the nominal gain is not robust enough: synthesise one
    # Coordinates x = S z in which the gramian bound has a unit diagonal: the paper's axis has a slow
    # position mode and a fast speed mode, and the unscaled X spans ten decades, which costs the
    # solver its accuracy or its convergence. The first scaling comes from the nominal Riccati
    # closed loop, a refinement from the LMI's own solution. Scaling changes coordinates, not the
    # problem: the LMI alone decides the gain.
    K_start = None if K0 is None else riccati_gain(axis.A1, axis.B1, Q, R, Ts=Ts, K0=K0)[0]
    S = _initial_scaling(axis, Q, R, G, Ts, K_start)
    for _ in range(2):
        (X, Kz), alpha = solve_scaled(axis, Q, R, G, S, Ts=Ts, robust=robust, K=None, solver=solver)
        S = np.diag(np.sqrt(np.abs(np.diag(X))))
    return result(significant(Kz) if exact else Kz, X, alpha, LqrSource.LMI)


def _given(axis, Q, R, G, K, *, Ts, robust, solver):
    """``(X, alpha)``: the least cost bound of a given gain by the LMI, in the scaling of its gramian."""
    S = _initial_scaling(axis, Q, R, G, Ts, K)
    (X, _), alpha = solve_scaled(axis, Q, R, G, S, Ts=Ts, robust=robust, K=K, solver=solver)
    return X, alpha


def lyapunov_bound(A: np.ndarray, B: np.ndarray, K: np.ndarray, G: np.ndarray, Ts: float | None) -> np.ndarray:
    """The gramian of the nominal closed loop from ``G``: the LMI's ``X`` at its optimum without uncertainty.

    Continuous: ``Acl X + X Acl' + G = 0``; sampled: ``Acl X Acl' - X + G = 0`` with the ZOH ``Acl``.
    """
    if Ts is None:
        X = sla.solve_continuous_lyapunov(A + B @ K, -G)
    else:
        Ad, Bd = zoh(A, B, Ts)
        X = sla.solve_discrete_lyapunov(Ad + Bd @ K, G)
    return sym(X)


def _initial_scaling(axis, Q, R, G, Ts, K) -> np.ndarray:
    try:
        Kc = riccati_gain(axis.A1, axis.B1, Q, R, Ts=Ts)[0] if K is None else np.asarray(K, float).reshape(axis.nu, -1)
        d = np.diag(lyapunov_bound(axis.A1, axis.B1, Kc, G, Ts))
        if np.all(np.isfinite(d)) and np.all(d > 0):
            return np.diag(np.sqrt(d))
    except (np.linalg.LinAlgError, ValueError):
        pass
    return np.eye(axis.nx)


def riccati_gain(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, *, Ts: float | None = None, K0: np.ndarray | None = None
):
    """The nominal LQR gain from the Riccati equation (a second method to cross-check the LMIs).

    Continuous (``Ts=None``): ``solve_continuous_are``. Sampled: ``solve_discrete_are`` on the ZOH
    plant with the exactly sampled cost, cross term included. Returns ``(K, P)`` with ``u = K x``.

    The Schur solution is then refined by Newton's method on the Riccati equation (Kleinman's
    iteration, Hewer's in discrete time: the cost of the current gain by a Lyapunov equation, then
    the gain that is optimal against it). On a stiff mirror in SI units the Schur solution is only
    good to 1e-9 and follows the machine's BLAS kernel; two Newton steps bring it to 1e-15, the
    same on every kernel.

    With ``K0``, a gain that stabilises the sampled plant, the sampled solution is Hewer's iteration
    from it alone, run to convergence, with no Schur step: the two-axis design starts it from the
    axes' own gains decoupled through ``M^-1``. Two identical axes give the Hamiltonian pencil every
    eigenvalue twice, and the Schur method's reordering then fails (``Reordering of (A, B) failed``);
    Newton's iteration does not reorder anything and converges quadratically from a stabilising gain.

    See Also
    --------
    lqr_lmi : the LMI design that this cross-checks.
    """
    if Ts is None:
        P = sla.solve_continuous_are(A, B, Q, R)
        K = -np.linalg.solve(R, B.T @ P)
        for _ in range(NEWTON_STEPS):
            Acl = A + B @ K
            if np.max(np.linalg.eigvals(Acl).real) >= 0:
                break
            P = sym(sla.solve_continuous_lyapunov(Acl.T, -(Q + K.T @ R @ K)))
            K = -np.linalg.solve(R, B.T @ P)
        return K, P
    Ad, Bd = zoh(A, B, Ts)
    Qd, Rd, Nd = zoh_cost(A, B, Q, R, Ts)
    W = np.block([[Qd, Nd], [Nd.T, Rd]])

    def hewer(K):
        Acl = Ad + Bd @ K
        if np.max(np.abs(np.linalg.eigvals(Acl))) >= 1:
            return None
        IK = np.vstack([np.eye(A.shape[0]), K])
        P = sym(sla.solve_discrete_lyapunov(Acl.T, IK.T @ W @ IK))
        return -np.linalg.solve(Rd + Bd.T @ P @ Bd, Bd.T @ P @ Ad + Nd.T), P

    if K0 is not None:
        K = np.asarray(K0, dtype=float)
        last = np.inf
        for _ in range(HEWER_MAX):
            step = hewer(K)
            if step is None:
                raise SolverFailedError(
                    "the LQR's Newton iteration left the stabilising gains (the start does not stabilise the "
                    "sampled plant): the coupling is too strong for the axes' own gains to start from"
                )
            K_new, P = step
            change = float(np.abs(K_new - K).max() / np.abs(K_new).max())
            K = K_new
            # Quadratic convergence until the Lyapunov solves' rounding: then the change stops halving.
            if change <= HEWER_TOL or (change <= HEWER_FLOOR and change > last / 2):
                return K, P
            last = change
        raise SolverFailedError(f"the LQR's Newton iteration did not converge in {HEWER_MAX} steps")
    P = sla.solve_discrete_are(Ad, Bd, Qd, Rd, s=Nd)
    K = -np.linalg.solve(Rd + Bd.T @ P @ Bd, Bd.T @ P @ Ad + Nd.T)
    for _ in range(NEWTON_STEPS):
        step = hewer(K)
        if step is None:
            break
        K, P = step
    return K, P


NEWTON_STEPS = 2  # after the Schur solution: quadratic convergence, so two reach rounding
HEWER_MAX = 60  # Newton steps from a given stabilising gain (quadratic near the end; linear far from it)
HEWER_TOL = 1e-14  # relative change of the gain at which the iteration has converged
HEWER_FLOOR = 1e-8  # below this a change that no longer halves is the Lyapunov solves' rounding: converged


@dataclass(frozen=True, eq=False)
class RiccatiCheck:
    """An LMI gain of the nominal axis against the Riccati gain of the same problem.

    Attributes
    ----------
    K_lmi : (1, nx) array or None
        None when the nominal LMI itself failed (``failed`` says how).
    K_riccati : (1, nx) array
    relative_error : float
        ``max |K_lmi - K_riccati| / max |K_riccati|``; nan when the LMI failed.
    failed : str or None
        Why the nominal LMI gave no gain. The cross-check is a diagnostic of the design, not part of
        it: its identity initial error and zero uncertainty can make the solver give up where the
        design's own problem did not (seen on three-state axes with a fast driver lag).
    """

    K_lmi: np.ndarray | None = field(metadata=FLAT)
    K_riccati: np.ndarray = field(metadata=FLAT)
    relative_error: float
    failed: str | None = None


@dataclass(frozen=True)
class SampledRiccati:
    """The continuous Riccati gain run at ``Ts``.

    Attributes
    ----------
    spectral_radius : float
        Of the nominal ZOH loop ``Phi + Gamma K``; ``>= 1`` is unstable.
    fastest_pole_rad_s : float
        The most negative real part of ``A1 + B1 K`` (rad/s): what the sample rate must resolve.
    """

    spectral_radius: float
    fastest_pole_rad_s: float


@dataclass(frozen=True, eq=False)
class CrossChecks:
    """The second-method checks of the LQR step (see :func:`lqrdob_casadi.synthesis.pipeline.cross_checks`).

    Attributes
    ----------
    continuous : RiccatiCheck
        The continuous LMI without uncertainty vs ``solve_continuous_are``.
    sampled : RiccatiCheck
        The sampled LMI without uncertainty vs ``solve_discrete_are`` on the ZOH plant.
    continuous_riccati_at_Ts : SampledRiccati
        The continuous Riccati gain in the sampled loop (unstable for the paper's axis at 5 kHz).
    R : float
        The control weight of every check: the design's (the one ``[lqr] targets`` chose, when given),
        which is not the config's ``R`` that the comparison's "continuous LMI K" row runs at.
    """

    continuous: RiccatiCheck
    sampled: RiccatiCheck
    continuous_riccati_at_Ts: SampledRiccati
    R: float


def source_warnings(lqr: LqrDesign) -> tuple[str, ...]:
    """A gain synthesised by the solver is certified, but its last digits are the solver's, not the config's."""
    if lqr.source is not LqrSource.LMI:
        return ()
    return (
        "the nominal LQR gain is not robust to [axis] D2 F E1, so K was synthesised by the robust LMI: it is "
        "certified, but its digits beyond about 1e-5 follow the solver and the machine's BLAS, not the config alone",
    )
