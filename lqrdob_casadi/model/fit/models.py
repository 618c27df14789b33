"""The model structures that ``lqrdob fit`` identifies, and what every fit shares.

``tf2``: ``G(s) = K / (s^2 + a s + b)`` (eq. 4); ``tf3``: ``G(s) = K / ((s^2 + a s + b)(T s + 1))``
(eq. 3, the driver lag). Parameters are always ordered ``K, a, b[, T]``. ``modesN[-lag]``: the modal
sum ``sum_i K_i / (s^2 + a_i s + b_i)`` of ``N`` modes (:mod:`..modal`), ``[/ (T s + 1)]``, ordered
``K1, a1, b1, K2, ...[, T]``: ``tf2`` and ``tf3`` are its one-mode members, with the names of eq. (4).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from ...modes import FitModel
from ..modal import modal_matrices

__all__ = [
    "CONFIDENCE",
    "MODELS",
    "PARAMS",
    "has_lag",
    "model_of",
    "n_modes",
    "ModelFit",
    "information",
    "intervals",
    "log_jacobian",
    "canonical",
    "response",
    "state_space",
]

# Structure -> (modes, lag): the one place that says what each name is.
STRUCTURE = {
    FitModel.TF2: (1, False),
    FitModel.TF3: (1, True),
    FitModel.MODES2: (2, False),
    FitModel.MODES2_LAG: (2, True),
    FitModel.MODES3: (3, False),
    FitModel.MODES3_LAG: (3, True),
}
MODELS = tuple(STRUCTURE)


def _names(m: int, lag: bool) -> tuple[str, ...]:
    base = ("K", "a", "b") if m == 1 else tuple(f"{k}{i}" for i in range(1, m + 1) for k in ("K", "a", "b"))
    return (*base, *(("T",) if lag else ()))


PARAMS = {model: _names(*mm) for model, mm in STRUCTURE.items()}
CONFIDENCE = 0.95


def n_modes(model: FitModel) -> int:
    """The number of modes of a structure (1 for ``tf2``, ``tf3``)."""
    return STRUCTURE[model][0]


def has_lag(model: FitModel) -> bool:
    """Whether the structure has the lag ``1 / (T s + 1)``."""
    return STRUCTURE[model][1]


def model_of(m: int, lag: bool) -> FitModel:
    """The structure of ``m`` modes with or without the lag."""
    return next(k for k, v in STRUCTURE.items() if v == (m, lag))


@dataclass(frozen=True, eq=False)
class ModelFit:
    """One model structure fitted to one data set.

    Attributes
    ----------
    model : str
        ``"tf2"`` or ``"tf3"``.
    theta : (p,) array
        ``K, a, b[, T]`` at the optimum.
    cov : (p, p) array
        ``s^2 (J^T J)^-1``: the residual variance estimate times the inverse Gauss-Newton Hessian.
    ci95 : dict
        ``{name: (low, high)}``: ``theta +- t_{0.975, dof} sqrt(diag(cov))`` (Student t, ``dof =
        n_residuals - p``), or the bootstrap percentiles when ``ci_method == "bootstrap"``.
    residuals : (n_residuals,) array
        Weighted residuals at the optimum (log-magnitude and phase in rad, or output error in rad).
    n_points : int
        Frequency points or samples.
    fit_rms : dict
        ``log_magnitude`` (natural log) and ``phase_deg``, or ``output`` (rad) and ``relative``.
    aic, bic : float
        ``n ln(SSR/n) + 2 p`` and ``n ln(SSR/n) + p ln n``, ``n`` the number of real residuals.
    ci_method : str
        ``"jacobian"`` or ``"bootstrap"``.
    ci95_jacobian : dict
        The Jacobian intervals, kept when the bootstrap replaces them.
    converged : bool
        The nonlinear least squares reported convergence.
    """

    model: FitModel
    theta: np.ndarray
    cov: np.ndarray
    ci95: dict
    residuals: np.ndarray
    n_points: int
    fit_rms: dict
    aic: float
    bic: float
    ci_method: str = "jacobian"
    ci95_jacobian: dict | None = None
    converged: bool = True

    @property
    def params(self) -> dict:
        """``{"K": ..., "a": ..., "b": ..., "T": ... or None}``."""
        p: dict[str, float | None] = dict(zip(PARAMS[self.model], (float(v) for v in self.theta)))
        p.setdefault("T", None)
        return p

    @property
    def stderr(self) -> np.ndarray:
        return np.sqrt(np.diag(self.cov))


def response(model: FitModel, theta, s: np.ndarray) -> np.ndarray:
    """``G(s)`` of ``model`` at the complex frequencies ``s``."""
    m = n_modes(model)
    G = sum(theta[3 * i] / (s * s + theta[3 * i + 1] * s + theta[3 * i + 2]) for i in range(m))
    if has_lag(model):  # |T|: the fits run unconstrained (MINPACK's lm), and only T > 0 is a lag
        G = G / (abs(theta[-1]) * s + 1)
    return G


def log_jacobian(model: FitModel, theta, s: np.ndarray) -> np.ndarray:
    """``d log G(s) / d theta``, one column per parameter (complex).

    For one mode ``1/K, -s/D, -1/D``; for several, each mode's ``dG/dtheta`` over the sum ``S``.
    """
    m = n_modes(model)
    Ds = [s * s + theta[3 * i + 1] * s + theta[3 * i + 2] for i in range(m)]
    S = sum(theta[3 * i] / D for i, D in enumerate(Ds))
    cols = []
    for i, D in enumerate(Ds):
        K = theta[3 * i]
        cols += [1 / (D * S), -K * s / (D * D * S), -K / (D * D * S)]
    if has_lag(model):
        cols.append(-np.sign(theta[-1]) * s / (abs(theta[-1]) * s + 1))
    return np.column_stack(cols)


def canonical(model: FitModel, theta) -> np.ndarray:
    """``theta`` with the modes sorted by ``b`` (the modal sum is the same in any order) and ``T`` as ``|T|``."""
    th = np.array(theta, dtype=float)
    m = n_modes(model)
    if m > 1:
        modes = th[: 3 * m].reshape(m, 3)
        th[: 3 * m] = modes[np.argsort(modes[:, 2], kind="stable")].ravel()
    if has_lag(model):
        th[-1] = abs(th[-1])
    return th


def state_space(model: FitModel, theta) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A1, B1, C1)`` in the axis's own coordinates (position, speed[, lag]), as :mod:`.axis` builds them.

    Several modes: :func:`..modal.modal_matrices` (position, speed, the other modes[, lag]).
    """
    K, a, b = theta[:3]
    if n_modes(model) > 1:
        th = canonical(model, theta)
        m = n_modes(model)
        return modal_matrices(
            th[0 : 3 * m : 3], th[1 : 3 * m : 3], th[2 : 3 * m : 3], th[-1] if has_lag(model) else None
        )
    if model == FitModel.TF2:
        return np.array([[0.0, 1.0], [-b, -a]]), np.array([[0.0], [K]]), np.array([[1.0, 0.0]])
    T = abs(theta[3])
    A = np.array([[0.0, 1.0, 0.0], [-b, -a, K], [0.0, 0.0, -1.0 / T]])
    return A, np.array([[0.0], [0.0], [1.0 / T]]), np.array([[1.0, 0.0, 0.0]])


def intervals(model: FitModel | tuple, theta, J: np.ndarray, residuals: np.ndarray) -> tuple[np.ndarray, dict]:
    """Covariance and 95 % intervals from the Jacobian ``J`` of the residuals at the optimum.

    ``model`` names the parameters (``PARAMS[model]``), or is the tuple of their names (a joint fit's).

    ``cov = s^2 (J^T J)^-1`` with ``s^2 = SSR / (n - p)``; the half-width is the Student-t quantile
    ``t_{0.975, n - p}`` times the standard error (for the hundreds of residuals of real data it is
    the normal 1.96 to three digits). A pseudo-inverse keeps an unidentifiable direction (a lag ``T``
    far above the data's band) from raising: its interval then comes out huge, which is the truth.
    """
    n, p = J.shape
    dof = max(n - p, 1)
    # Sums by numpy's own loops, not BLAS: on a busy machine a threaded ddot/dgemm of 20,000 rows
    # can wait tens of milliseconds for its threads, longer than the arithmetic.
    s2 = float(np.sum(residuals * residuals)) / dof
    # Columns scaled to unit norm before the pseudo-inverse: K, a, b, T of a fast mirror span 1e-4
    # to 1e5, so J^T J's eigenvalues span ~1e18 and pinv's cutoff (1e-15 of the largest) would drop
    # b's direction and report a zero-width interval for it. Scaling changes nothing else:
    # (J D)^+ maps back exactly by D, and an unidentifiable direction still comes out huge.
    norms = np.sqrt(np.einsum("ij,ij->j", J, J))
    d = np.where(norms > 0, 1.0 / np.where(norms > 0, norms, 1.0), 1.0)
    Js = J * d
    cov = s2 * (d[:, None] * np.linalg.pinv(np.einsum("ij,ik->jk", Js, Js)) * d[None, :])
    half = stats.t.ppf(0.5 + CONFIDENCE / 2, dof) * np.sqrt(np.maximum(np.diag(cov), 0.0))
    names = model if isinstance(model, tuple) else PARAMS[model]
    ci = {name: (float(v - h), float(v + h)) for name, v, h in zip(names, theta, half)}
    return cov, ci


def information(residuals: np.ndarray, p: int) -> tuple[float, float]:
    """``(AIC, BIC)`` of a Gaussian least-squares fit with ``p`` parameters."""
    n = residuals.size
    ll = n * np.log(max(float(np.sum(residuals * residuals)), 1e-300) / n)
    return float(ll + 2 * p), float(ll + p * np.log(n))
