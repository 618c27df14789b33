"""Fit ``tf2`` / ``tf3`` to a measured frequency response.

1. Linear start: Levy's equation error ``H(jw) D(jw) - N(jw)``, linear in the coefficients, then
   Sanathanan-Koerner iterations, which divide each equation by ``|H D_prev|`` so that the equation
   error approaches the relative error of the response.
2. Nonlinear least squares (``scipy.optimize.least_squares``) on ``log G(jw; theta) - log H(jw)``:
   its real part is the log-magnitude error, its imaginary part the phase error in rad (the phase of
   ``G / H``, so wrapping never matters), with the analytic Jacobian.

A multiplicative noise ``H = G exp(e)``, ``e`` complex with independent parts of equal variance, makes
these residuals exactly the noise: then the least-squares estimate is the maximum-likelihood one
and its Jacobian intervals are the usual asymptotic ones.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from ...modes import FitModel
from .measured import FrequencyResponse
from .models import PARAMS, ModelFit, information, intervals, log_jacobian, response

__all__ = ["fit_frequency", "linear_start", "refine"]

SK_ITERATIONS = 8


def _solve(columns: list[np.ndarray], rhs: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted real least squares of the complex equations ``sum_i x_i columns_i = rhs``."""
    M = np.column_stack(columns) * w[:, None]
    A = np.vstack([M.real, M.imag])
    y = np.concatenate([(rhs * w).real, (rhs * w).imag])
    scale = np.linalg.norm(A, axis=0)
    scale[scale == 0] = 1.0
    x, *_ = np.linalg.lstsq(A / scale, y, rcond=None)
    return x / scale


def linear_start(model: FitModel, data: FrequencyResponse) -> np.ndarray:
    """``K, a, b[, T]`` from Levy's linear fit refined by Sanathanan-Koerner iterations.

    ``tf2``: ``H (s^2 + a s + b) = K``. ``tf3``: the cubic ``c3 s^3 + s^2 + c1 s + c0`` (normalised by
    its ``s^2`` coefficient ``1 + a T``) with numerator ``n0``; its fastest stable real root is
    ``-1/T`` and the quadratic left over gives ``a, b``. If the cubic has no such root, the ``tf2``
    start with ``T`` a tenth of the shortest period measured is used: the nonlinear step takes it from there.
    """
    s, H = 1j * data.omega, data.H
    w = 1 / np.abs(H)
    if model == FitModel.TF2:
        cols, rhs = [H * s, H, -np.ones_like(H)], -H * s * s
    else:
        cols, rhs = [H * s**3, H * s, H, -np.ones_like(H)], -H * s * s
    x: np.ndarray  # set by the first pass: the loop runs at least once
    for _ in range(SK_ITERATIONS + 1):
        x = _solve(cols, rhs, w)
        if model == FitModel.TF2:
            D = s * s + x[0] * s + x[1]
        else:
            D = x[0] * s**3 + s * s + x[1] * s + x[2]
        w_new = 1 / np.abs(H * D)
        if not np.all(np.isfinite(w_new)):
            break
        w = w_new
    if model == FitModel.TF2:
        a, b, K = x
        return np.array([K, a, b])
    c3, c1, c0, n0 = x
    if c3 > 0:
        roots = np.roots([c3, 1.0, c1, c0])
        real = roots[(np.abs(roots.imag) <= 1e-9 * np.abs(roots)) & (roots.real < 0)].real
        if real.size:
            p = real.min()
            quad = np.polydiv([c3, 1.0, c1, c0], [1.0, -p])[0] / c3
            T = -1.0 / p
            if np.all(np.isfinite(quad)) and quad.size == 3:
                return np.array([n0 * T / c3, quad[1], quad[2], T])
    K, a, b = linear_start(FitModel.TF2, data)
    return np.array([K, a, b, 0.1 / data.omega[-1]])


def _residuals(model, theta, s, H):
    r = np.log(response(model, theta, s) / H)
    return np.concatenate([r.real, r.imag])


def frequency_solve(fun, x0, jac):
    """The least squares of a frequency fit (one axis, or the four responses of a coupled mirror):
    MINPACK's ``lm`` on an analytic Jacobian, to the tolerances the response's accuracy allows."""
    return least_squares(
        fun, x0, jac=jac, x_scale="jac", method="lm", xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=2000
    )


def refine(model: FitModel, data: FrequencyResponse, theta0: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """Nonlinear least squares from ``theta0``: ``(theta, residuals, converged)``."""
    s, H = 1j * data.omega, data.H

    def jac(theta):
        J = log_jacobian(model, theta, s)
        return np.vstack([J.real, J.imag])

    theta0 = np.array(theta0, dtype=float)
    # MINPACK's Levenberg-Marquardt, unconstrained: the model uses |T|, so no bound is needed, and
    # no threaded LAPACK call runs per iteration (trf's SVD of J fights the BLAS threads on a busy machine).
    sol = frequency_solve(lambda th: _residuals(model, th, s, H), theta0, jac)
    theta = sol.x.copy()
    if model == FitModel.TF3:
        theta[3] = abs(theta[3])
    return theta, sol.fun, bool(sol.status > 0)


def fit_frequency(model: FitModel, data: FrequencyResponse) -> ModelFit:
    """Fit ``model`` to ``data``: linear start, nonlinear refinement, Jacobian intervals."""
    theta, r, ok = refine(model, data, linear_start(model, data))
    if model == FitModel.TF3:  # a lag the data cannot see may run off to T -> 0: compare with tf2's start too
        K, a, b = linear_start(FitModel.TF2, data)
        alt, r_alt, ok_alt = refine(model, data, np.array([K, a, b, 0.1 / data.omega[-1]]))
        if r_alt @ r_alt < r @ r:
            theta, r, ok = alt, r_alt, ok_alt
    s = 1j * data.omega
    J = log_jacobian(model, theta, s)
    cov, ci = intervals(model, theta, np.vstack([J.real, J.imag]), r)
    n = data.n_points
    rms = {
        "log_magnitude": float(np.sqrt(np.mean(r[:n] ** 2))),
        "phase_deg": float(np.degrees(np.sqrt(np.mean(r[n:] ** 2)))),
    }
    aic, bic = information(r, len(PARAMS[model]))
    return ModelFit(model, theta, cov, ci, r, n, rms, aic, bic, converged=ok)
