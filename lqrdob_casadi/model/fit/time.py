"""Fit ``tf2`` / ``tf3`` to a time record ``t, u, y``: output error on the ZOH-sampled model.

The record's input is taken as held over each period (a DAC's zero-order hold) and the axis as at
rest at the first sample. The model is sampled exactly at the record's own period with
:func:`.sampling.zoh`, and its output ``y_sim(theta) = G_d(q; theta) u`` is compared with ``y``:

1. Linear start (ARX): ``y_k + alpha_1 y_(k-1) + ... = beta_1 u_(k-1) + ...`` by least squares; the
   poles of ``z^n + alpha_1 z^(n-1) + ...`` mapped back by ``s = ln(z) / Ts`` give ``a, b[, T]``, and
   ``K`` follows from one linear least squares on the simulated output.
2. Output error: ``scipy.optimize.least_squares`` on ``y - y_sim(theta)``, the Jacobian by finite
   differences, the simulation by ``scipy.signal.lfilter`` (C speed: 20,000 samples in well under a
   millisecond).

Unstable axes (``b < 0``): an open-loop record of an unstable plant diverges, and so does the
simulated output of every model near it. Output error works on such a record while the growth stays
within the floating-point range and the fit's sensitivity is usable: in practice a short record (a
few time constants ``1/p`` of the unstable pole ``p``; the tests use 0.6 s for ``p = 3.5 rad/s``), or a
closed-loop record in which ``u`` is the plant input actually applied and the model error does not
grow over the record. A long closed-loop record of an unstable plant does not fit by output error
(the model's open-loop simulation diverges from the data): fit a short window of it.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import bilinear, lfilter

from ...modes import FitModel
from ..sampling import zoh
from .measured import TimeRecord
from .models import PARAMS, ModelFit, information, intervals, state_space

__all__ = ["arx_start", "fd_jacobian", "fit_time", "simulate", "svf_start", "zoh_modal"]


# Eigenvector matrices worse conditioned than this (near-repeated poles) go to sampling.zoh.
EIG_COND_MAX = 1e6


def zoh_modal(A: np.ndarray, B: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """The ZOH ``(Phi, Gamma)`` of :func:`.sampling.zoh`, through the eigenvalues ``A = V diag(lam) V^-1``.

    ``Phi = V diag(e^(lam Ts)) V^-1`` and ``Gamma = V diag((e^(lam Ts) - 1) / lam) V^-1 B``: exact
    for a diagonalisable ``A``, and numpy-only. The fit samples the model a thousand times, and
    scipy's ``expm`` of a 3x3 matrix, a few microseconds on an idle machine, now and then waits tens
    of milliseconds for its BLAS threads on a busy one. Near-repeated poles fall back to ``zoh``.
    """
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) > EIG_COND_MAX:
        return zoh(A, B, Ts)
    Vi = np.linalg.inv(V)
    x = lam * Ts
    g = np.where(np.abs(x) > 1e-12, np.expm1(x) / np.where(lam == 0, 1, lam), Ts)
    return ((V * np.exp(x)) @ Vi).real, ((V * g) @ (Vi @ B)).real


def _discrete_tf(model: FitModel, theta, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator (in ``z^-1``) of the ZOH-sampled model."""
    A, B, C = state_space(model, theta)
    Phi, Gamma = zoh_modal(A, B, Ts)
    den = np.real(np.poly(np.linalg.eigvals(Phi)))
    # num(z) = C adj(zI - Phi) Gamma = det(zI - Phi + Gamma C) - det(zI - Phi): the single-output identity.
    num = np.real(np.poly(np.linalg.eigvals(Phi - Gamma @ C))) - den
    num[0] = 0.0  # strictly proper: the leading coefficients cancel exactly
    return num, den


def simulate(model: FitModel, theta, u: np.ndarray, Ts: float) -> np.ndarray:
    """Position of the ZOH-sampled model from rest for the held input ``u`` (one value per sample)."""
    num, den = _discrete_tf(model, theta, Ts)
    with np.errstate(over="ignore", invalid="ignore"):
        return lfilter(num, den, u)


def _continuous_poles(alpha: np.ndarray, Ts: float) -> np.ndarray | None:
    z = np.roots(np.r_[1.0, alpha])
    if np.any(np.abs(z) == 0) or np.any((np.abs(z.imag) <= 1e-12) & (z.real <= 0)):
        return None  # a pole on the negative real axis has no continuous-time counterpart
    return np.log(z.astype(complex)) / Ts


def arx_start(model: FitModel, data: TimeRecord) -> np.ndarray:
    """``K, a, b[, T]`` from an ARX fit of the model's order (see the module docstring).

    Falls back to the second-order ARX with ``T = 2 Ts`` when the third-order poles have no
    fast real pole to read ``T`` from.
    """
    y, u, Ts = data.y, data.u, data.Ts
    n = 2 if model == FitModel.TF2 else 3
    rows = np.column_stack(
        [-y[n - i - 1 : y.size - i - 1] for i in range(n)] + [u[n - i - 1 : u.size - i - 1] for i in range(n)]
    )
    sol, *_ = np.linalg.lstsq(rows, y[n:], rcond=None)
    s = _continuous_poles(sol[:n], Ts)
    theta = None
    if s is not None and n == 2:
        theta = np.array([1.0, -np.sum(s).real, np.prod(s).real])
    elif s is not None:
        real = s[np.abs(s.imag) <= 1e-9 * np.abs(s)].real
        if real.size and real.min() < 0:
            fast = real.min()
            rest = np.delete(s, np.argmin(np.where(np.abs(s.imag) <= 1e-9 * np.abs(s), s.real, np.inf)))
            theta = np.array([1.0, -np.sum(rest).real, np.prod(rest).real, -1.0 / fast])
    if theta is None:
        if n == 3:
            return np.r_[arx_start(FitModel.TF2, data), 2 * Ts]
        theta = np.array([1.0, 1.0 / Ts, 1.0])  # a slow, well-damped guess; output error takes over
    y1 = simulate(model, theta, u, Ts)
    if np.all(np.isfinite(y1)) and np.sum(y1 * y1) > 0:
        theta[0] = np.sum(y1 * y) / np.sum(y1 * y1)  # y_sim is linear in K
    return theta


def svf_start(model: FitModel, data: TimeRecord) -> np.ndarray | None:
    """``K, a, b[, T]`` from a continuous-time equation error through a state-variable filter.

    Both sides of ``D(s) y = K u`` pass through ``F(s) = lam^n / (s + lam)^n`` (``n`` the model's
    order), so the derivatives ``s^k F y`` are filtered signals and the coefficients solve one linear
    least squares. Unlike discrete ARX, this stays well conditioned when the sample rate is far above
    the dynamics. ``lam`` is set at the frequency below which 99 % of the input's energy lies.
    """
    y, u, Ts = data.y, data.u, data.Ts
    n = 2 if model == FitModel.TF2 else 3
    U = np.abs(np.fft.rfft(u - u.mean())) ** 2
    f = np.fft.rfftfreq(u.size, Ts)
    cum = np.cumsum(U)
    if not cum[-1] > 0:
        return None
    lam = 2 * np.pi * max(f[np.searchsorted(cum, 0.99 * cum[-1])], 1 / (u.size * Ts))
    lam = min(lam, 0.2 / Ts)  # keep the filter well below the Nyquist frequency
    den = np.poly(-lam * np.ones(n))

    def filt(x, k):
        num = np.zeros(n + 1)
        num[n - k] = lam**n  # s^k lam^n / (s + lam)^n
        b, a = bilinear(num, den, fs=1 / Ts)
        return lfilter(b, a, x)

    with np.errstate(over="ignore", invalid="ignore"):
        Y = [filt(y, k) for k in range(n + 1)]
        uf = filt(u, 0)
    if not all(np.all(np.isfinite(v)) for v in (*Y, uf)):
        return None
    # tf2: s^2 y = -a s y - b y + K u; tf3 divided by 1 + aT: s^2 y = -c3 s^3 y - c1 s y - c0 y + k u.
    cols = ([-Y[1], -Y[0]] if n == 2 else [-Y[3], -Y[1], -Y[0]]) + [uf]
    x, *_ = np.linalg.lstsq(np.column_stack(cols), Y[2], rcond=None)
    if n == 2:
        return np.array([x[2], x[0], x[1]])
    c3, c1, c0, k = x
    if not c3 > 0:
        return None
    roots = np.roots([c3, 1.0, c1, c0])
    real = roots[(np.abs(roots.imag) <= 1e-9 * np.abs(roots)) & (roots.real < 0)].real
    if not real.size:
        return None
    p = real.min()
    quad = np.polydiv([c3, 1.0, c1, c0], [1.0, -p])[0] / c3
    T = -1.0 / p
    return np.array([k * T / c3, quad[1], quad[2], T])


def fd_jacobian(fun, theta: np.ndarray, *, central: bool = True, typical=1e-8) -> np.ndarray:
    """Finite differences: forward ones while iterating (half the simulations), central ones for the intervals.

    The step is relative to ``max(|theta|, typical)``: ``typical`` (a scalar or one per parameter) is
    the size below which a parameter counts as zero. A parameter that may sit at 0 (a coupling) needs
    its natural size there, or its step shrinks with it into the rounding of the residuals.
    """
    h = (1e-6 if central else 1e-7) * np.maximum(np.abs(theta), typical)
    f0 = None if central else fun(theta)
    cols = []
    for i in range(theta.size):
        e = np.zeros_like(theta)
        e[i] = h[i]
        cols.append((fun(theta + e) - fun(theta - e)) / (2 * h[i]) if central else (fun(theta + e) - f0) / h[i])
    return np.column_stack(cols)


def output_error_solve(fun_x, x0, typical=1e-8):
    """The output-error least squares of a time fit (one axis, or both of a coupled mirror): MINPACK's
    ``lm``, unconstrained (see :func:`.freq.refine`), on a forward-difference Jacobian (``typical``
    as for :func:`fd_jacobian`)."""
    return least_squares(
        fun_x,
        x0,
        jac=lambda x: fd_jacobian(fun_x, x, central=False, typical=typical),
        method="lm",
        x_scale="jac",
        xtol=1e-8,
        ftol=1e-9,
        gtol=1e-8,
        max_nfev=200,
    )


def fit_time(model: FitModel, data: TimeRecord, theta0=None) -> ModelFit:
    """Output-error fit of ``model`` to ``data`` from the ARX start (or ``theta0``)."""
    y, u, Ts = data.y, data.u, data.Ts
    scale = max(float(np.sqrt(np.mean(y**2))), 1e-300)

    def fun(theta):
        r = (y - simulate(model, theta, u, Ts)) / scale
        return np.where(np.isfinite(r), r, 1e150)  # a diverging trial point: a huge residual, not a crash

    if theta0 is None:
        starts = [th for th in (arx_start(model, data), svf_start(model, data)) if th is not None]
        theta0 = min(starts, key=lambda th: float(np.sum(fun(th) ** 2)))  # the better start by the OE cost
    theta0 = np.array(theta0, dtype=float)
    if model == FitModel.TF3:
        theta0[3] = max(abs(theta0[3]), 0.1 * Ts)

    # The optimiser works on (K, a, b, ln T): on a record without a lag the cost flattens as T -> 0
    # and the search stops there, where in T itself it would creep towards 0 step after step.
    def to_x(th):
        return th if model == FitModel.TF2 else np.r_[th[:3], np.log(th[3])]

    def to_theta(x):
        return x if model == FitModel.TF2 else np.r_[x[:3], np.exp(x[3])]

    def fun_x(x):
        return fun(to_theta(x))

    sol = output_error_solve(fun_x, to_x(theta0))
    theta = to_theta(sol.x)
    r = fun(theta) * scale
    cov, ci = intervals(model, theta, fd_jacobian(fun, theta) * scale, r)
    rms = float(np.sqrt(np.mean(r**2)))
    aic, bic = information(r, len(PARAMS[model]))
    return ModelFit(
        model,
        theta,
        cov,
        ci,
        r,
        data.n_points,
        {"output": rms, "relative": rms / scale},
        aic,
        bic,
        converged=bool(sol.status > 0),
    )
