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
from .measured import MeasuredResponse
from .models import PARAMS, ModelFit, canonical, has_lag, information, intervals, log_jacobian, n_modes, response

__all__ = ["fit_frequency", "linear_start", "modal_start", "refine"]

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


def linear_start(model: FitModel, data: MeasuredResponse) -> np.ndarray:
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


# Evaluations a several-mode fit may take: one that has not converged by then is a mode too many
# wandering over a flat cost (on a one-mode record modes3 used all 2000 and 0.7 s).
MODAL_NFEV = 400


def frequency_solve(fun, x0, jac, max_nfev: int = 2000):
    """The least squares of a frequency fit (one axis, or the four responses of a coupled mirror):
    MINPACK's ``lm`` on an analytic Jacobian, to the tolerances the response's accuracy allows."""
    return least_squares(
        fun, x0, jac=jac, x_scale="jac", method="lm", xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=max_nfev
    )


def refine(model: FitModel, data: MeasuredResponse, theta0: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """Nonlinear least squares from ``theta0``: ``(theta, residuals, converged)``."""
    s, H = 1j * data.omega, data.H

    def jac(theta):
        J = log_jacobian(model, theta, s)
        return np.vstack([J.real, J.imag])

    theta0 = np.array(theta0, dtype=float)
    # MINPACK's Levenberg-Marquardt, unconstrained: the model uses |T|, so no bound is needed, and
    # no threaded LAPACK call runs per iteration (trf's SVD of J fights the BLAS threads on a busy machine).
    nfev = MODAL_NFEV if n_modes(model) > 1 else 2000
    sol = frequency_solve(lambda th: _residuals(model, th, s, H), theta0, jac, nfev)
    if not np.all(np.isfinite(sol.fun)):
        raise np.linalg.LinAlgError(f"the {model} least squares left the finite numbers")
    return canonical(model, sol.x), sol.fun, bool(sol.status > 0)


def _starts(model: FitModel, data: MeasuredResponse) -> list[np.ndarray]:
    """The starts of the nonlinear least squares: its own linear start, and one without the lag's root."""
    if n_modes(model) == 1:
        K, a, b = linear_start(FitModel.TF2, data)
        starts = [linear_start(model, data)]
        if model == FitModel.TF3:  # a lag the data cannot see may run off to T -> 0: tf2's start too
            starts.append(np.array([K, a, b, 0.1 / data.omega[-1]]))
        return starts
    starts = [modal_start(n_modes(model), has_lag(model), data)]
    if has_lag(model):
        starts.append(np.r_[modal_start(n_modes(model), False, data), 0.1 / data.omega[-1]])
    return starts


def modal_start(m: int, lag: bool, data: MeasuredResponse) -> np.ndarray:
    """``K1, a1, b1, ...[, T]`` of ``m`` modes from a Sanathanan-Koerner fit of the rational model.

    Levy's equation error ``H D - N`` with ``D`` of degree ``2m`` (``2m + 1`` with the lag, normalised
    by its ``s^2m`` coefficient as ``tf3``'s is) and ``N`` of degree ``2m - 2`` (the degree of a modal
    sum's numerator), in ``s / w_ref`` (``w_ref`` the geometric mean of the band, so that the powers of
    ``s`` stay within ``(w_max / w_min)^(2m+1)`` of one another), then :data:`SK_ITERATIONS` reweightings
    by ``1 / |H D_prev|`` (Sanathanan and Koerner, IEEE Trans. Automatic Control 8, 1963). The roots of
    ``D`` give the modes (conjugate pairs, or real roots paired in order) and, with the lag, its
    fastest stable real root ``-1/T``; the gains ``K_i`` then follow from one linear least squares of
    the relative error with the poles fixed. Only the poles are kept from the rational fit: its
    numerator has ``2m - 1`` free coefficients where the modal sum has ``m``.
    """
    w_ref = float(np.sqrt(data.omega[0] * data.omega[-1]))
    s, H = 1j * data.omega / w_ref, data.H
    nd = 2 * m  # coefficients d_0 .. d_(2m-1) of D; s^2m has coefficient 1
    cols = ([H * s ** (nd + 1)] if lag else []) + [H * s**k for k in range(nd)] + [-(s**k) for k in range(nd - 1)]
    rhs = -H * s**nd
    w = 1 / np.abs(H)
    x: np.ndarray
    for _ in range(SK_ITERATIONS + 1):
        x = _solve(cols, rhs, w)
        D = s**nd + sum(x[int(lag) + k] * s**k for k in range(nd)) + (x[0] * s ** (nd + 1) if lag else 0)
        w_new = 1 / np.abs(H * D)
        if not np.all(np.isfinite(w_new)):
            break
        w = w_new
    coeffs = np.r_[x[0] if lag else [], 1.0, x[int(lag) : int(lag) + nd][::-1]]
    roots = np.roots(coeffs) * w_ref
    T = 0.1 / data.omega[-1]
    if lag:
        real = roots[(np.abs(roots.imag) <= 1e-9 * np.abs(roots)) & (roots.real < 0)]
        if x[0] > 0 and real.size:
            fast = real[np.argmin(real.real)]
            T = -1.0 / fast.real
            roots = np.delete(roots, np.flatnonzero(roots == fast)[0])
        else:  # no lag in the rational fit: the fastest root goes, the nonlinear step finds T
            roots = np.delete(roots, np.argmax(np.abs(roots)))
    quads = _pairs(roots, m, data)
    L = 1 / (T * 1j * data.omega + 1) if lag else np.ones_like(H)
    fr = [L / (-(data.omega**2) + a * 1j * data.omega + b) for a, b in quads]
    K = _solve(fr, H, 1 / np.abs(H))
    return np.r_[np.column_stack([K, quads]).ravel(), [T] if lag else []]


def _pairs(roots: np.ndarray, m: int, data: MeasuredResponse) -> np.ndarray:
    """``m`` quadratics ``(a, b)`` from ``2m`` roots: conjugate pairs, then real roots paired in order."""
    upper = roots[roots.imag > 1e-9 * np.abs(roots)]
    quads = [(-2 * p.real, abs(p) ** 2) for p in upper]
    real = np.sort(roots[np.abs(roots.imag) <= 1e-9 * np.abs(roots)].real)
    quads += [(-(p + q), p * q) for p, q in zip(real[0::2], real[1::2])]
    # A rational fit that found fewer modes than asked: the rest spread over the band, lightly damped.
    for w in np.geomspace(data.omega[0], data.omega[-1], m + 2)[1:-1][len(quads) :]:
        quads.append((0.2 * w, w * w))
    return np.array(sorted(quads[:m], key=lambda q: q[1]))


def fit_frequency(model: FitModel, data: MeasuredResponse) -> ModelFit:
    """Fit ``model`` to ``data``: linear starts, nonlinear refinement (the best optimum), Jacobian intervals."""
    best = None
    for start in _starts(model, data):
        try:
            trial = refine(model, data, start)
        except np.linalg.LinAlgError:
            continue
        if best is None or trial[1] @ trial[1] < best[1] @ best[1]:
            best = trial
    if best is None:
        raise np.linalg.LinAlgError(f"no start of the {model} least squares reached a finite optimum")
    theta, r, ok = best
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
