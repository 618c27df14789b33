"""Identification of the coupled two-axis (tip-tilt) mirror: ``y_i = G_i(s) (u_i + m_ij u_j)``.

``G(s) = diag(G_tip(s), G_tilt(s)) @ M``, ``M = [[1, m12], [m21, 1]]``: each axis a single-axis
structure of :mod:`.models` (``tf2`` or ``tf3``), the coupling static and at the input. Dynamic
cross terms (a cross response with poles of its own) are not identified.

1. *Start and structure, per axis*, by the single-axis :func:`.core.fit` and its BIC rule:
   frequency data: on the diagonal response ``H_ii`` (which is ``G_i`` alone), and ``m_ij`` the mean
   of ``Re(H_ij / H_ii)``; time data: on ``(u_i, y_i)``, then ``m_ij`` by linear least squares on
   what is left of ``y_i`` with the axis's response to ``u_j`` as regressor, then again on the
   effective input ``u_i + m_ij u_j``.
2. *One joint nonlinear least squares* over ``K_i, a_i, b_i[, T_i], m12, m21``: frequency data on all
   four responses (``log(G_i / H_ii)`` for the diagonal, as the single-axis fit, and
   ``(m_ij G_i - H_ij) / |H_ii|`` for the cross terms, which is the noise when it is relative to the
   direct response and stays defined at ``m = 0``); time data by output error on both outputs of the
   ZOH-sampled model.
3. *Weighted least squares.* The residuals are of different kinds and sizes (an analyser's cross
   responses are often measured far better, relative to the direct ones, than the direct responses'
   phase; two sensors differ), so one pooled variance would make some intervals too narrow and
   others too wide. Each block of residuals gets its own variance, estimated from its residuals at
   the solution and the fit solved again with those weights (:data:`REWEIGHTS` times): per axis its
   log magnitude, its phase and its cross response (real and imaginary parts together, a circular
   complex noise) for frequency data, per output for time data. The 95 % intervals come from the
   weighted Jacobian as in the single-axis fit (:func:`.models.intervals`; the weighted residuals
   then have unit variance in every block). A block's rms is floored at :data:`.coupled_weights.BLOCK_FLOOR` of the
   largest block's, so that a block the model fits exactly (a noise-free cross response) cannot take
   all the weight.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..._json import OMIT_NONE
from ...errors import DataError
from ...modes import FitModel
from .core import CRITERION, FitCandidate, FitResult, fit
from .coupled_weights import block_weights, blocks, independence, refuse_collinear
from .freq import frequency_solve
from .measured2 import AXES, MeasuredResponse2, TimeRecord2
from .models import CONFIDENCE, PARAMS, ModelFit, information, intervals, log_jacobian, response
from .time import fd_jacobian, output_error_solve, simulate

__all__ = ["AxisFit", "CoupledFit", "CoupledSummary", "Coupling", "IDENTIFIED", "fit_coupled"]

START_PASSES = 4  # refits of a time record's axis on its effective input, at most
START_TOL = 0.01  # ... until m changes by less than this fraction of |m| + 0.01
REWEIGHTS = 2  # weighted solves after the first: the block variances settle to a few per cent by then
IDENTIFIED = "static input coupling only: y_i = G_i(s) (u_i + m_ij u_j); dynamic cross terms are not identified"


@dataclass(frozen=True)
class AxisFit:
    """One axis of the joint fit: its structure, parameters, 95 % intervals, residual and criteria
    (those of its output's residuals in the joint fit), and the single-axis candidates that chose it."""

    model: str
    K: float
    a: float
    b: float
    T: float | None
    ci95: dict = field(default_factory=dict)
    fit_rms: dict = field(default_factory=dict)
    aic: float = math.nan
    bic: float = math.nan
    converged: bool = True
    candidates: dict = field(default_factory=dict)
    notes: tuple[str, ...] | None = field(default=None, metadata=OMIT_NONE)


@dataclass(frozen=True)
class Coupling:
    """``M = [[1, m12], [m21, 1]]`` and the 95 % intervals of ``m12``, ``m21``."""

    m12: float
    m21: float
    ci95: dict = field(default_factory=dict)


@dataclass(frozen=True)
class CoupledSummary:
    """The JSON of ``lqrdob fit --json`` on two-axis data."""

    data: str
    n_points: int
    tip: AxisFit
    tilt: AxisFit
    coupling: Coupling
    criterion: str = CRITERION
    confidence: float = CONFIDENCE
    ci_method: str = "jacobian"
    identified: str = IDENTIFIED
    converged: bool = True


@dataclass(frozen=True, eq=False)
class CoupledFit:
    """The joint fit of both axes and the coupling.

    Attributes
    ----------
    axes : dict
        ``{"tip": ModelFit, "tilt": ModelFit}``: each axis's parameters from the joint fit, their block
        of the joint covariance, their intervals, and its output's residuals (unweighted).
    m : (2,) array
        ``m12, m21``.
    cov : (p, p) array
        The joint covariance, parameters ordered as ``names``.
    names : tuple of str
        ``tip.K, tip.a, ..., tilt.K, ..., m12, m21``.
    ci95 : dict
        Every parameter's 95 % interval, by ``names``.
    selection : dict
        ``{"tip": FitResult, "tilt": FitResult}``: the single-axis fits that chose each structure and
        started the joint fit (on ``H_ii``, or on ``y_i`` against the effective input).
    kind : str
        ``"frequency"`` or ``"time"``.
    data : MeasuredResponse2 or TimeRecord2
    converged : bool
    """

    axes: dict
    m: np.ndarray
    cov: np.ndarray
    names: tuple
    ci95: dict
    selection: dict
    kind: str
    data: MeasuredResponse2 | TimeRecord2
    converged: bool = True

    @property
    def models(self) -> tuple:
        return tuple(self.axes[a].model for a in AXES)

    @property
    def M(self) -> np.ndarray:
        return np.array([[1.0, self.m[0]], [self.m[1], 1.0]])

    def axis_result(self, axis: str) -> FitResult:
        """One axis as a single-axis :class:`.core.FitResult` (for :func:`.core.config_text`)."""
        sel = self.selection[axis]
        return FitResult(self.axes[axis], sel.candidates, self.kind, sel.data, sel.notes)

    def response(self, s: np.ndarray) -> np.ndarray:
        """``G(s)`` of the fitted model, shape ``(n, 2, 2)``: ``diag(G_tip, G_tilt) @ M``."""
        d = np.stack([response(f.model, f.theta, s) for f in self.axes.values()], axis=1)
        return d[:, :, None] * self.M[None, :, :]

    def model_output(self) -> np.ndarray:
        """On the data's own grid: ``G(j w)`` (n, 2, 2), or the simulated ``y`` (n, 2)."""
        data = self.data
        if isinstance(data, MeasuredResponse2):
            return self.response(1j * data.omega)
        ue = data.u @ self.M.T
        return np.column_stack(
            [simulate(f.model, f.theta, ue[:, i], data.Ts) for i, f in enumerate(self.axes.values())]
        )

    def summary(self) -> CoupledSummary:
        def axis(name: str) -> AxisFit:
            f, sel = self.axes[name], self.selection[name]
            p = f.params
            cands = {
                m: FitCandidate(**c.params, ci95=c.ci95, fit_rms=c.fit_rms, aic=c.aic, bic=c.bic, converged=c.converged)
                for m, c in sel.candidates.items()
            }
            return AxisFit(
                f.model, p["K"], p["a"], p["b"], p["T"], f.ci95, f.fit_rms, f.aic, f.bic, f.converged, cands,
                tuple(sel.notes) or None,
            )  # fmt: skip

        ci = {k: self.ci95[k] for k in ("m12", "m21")}
        return CoupledSummary(
            data=self.kind,
            n_points=self.data.n_points,
            tip=axis("tip"),
            tilt=axis("tilt"),
            coupling=Coupling(float(self.m[0]), float(self.m[1]), ci),
            converged=self.converged,
        )


def _split(models, x):
    p1, p2 = (len(PARAMS[m]) for m in models)
    return (x[:p1], x[p1 : p1 + p2]), x[p1 + p2 :]


def _freq_residuals(models, x, s, H, w):
    """The residuals of the four responses, axis by axis ``[log|.|, phase, cross re, cross im]``, times ``w``
    (one weight a row, :func:`.coupled_weights.block_weights`)."""
    ths, m = _split(models, x)
    out = []
    for i in (0, 1):
        G = response(models[i], ths[i], s)
        rd = np.log(G / H[:, i, i])
        rc = (m[i] * G - H[:, i, 1 - i]) / np.abs(H[:, i, i])
        out.append(np.concatenate([rd.real, rd.imag, rc.real, rc.imag]))
    return w * np.concatenate(out)


def _freq_jacobian(models, x, s, H, w):
    ths, m = _split(models, x)
    n, p = s.size, [len(PARAMS[mm]) for mm in models]
    J = np.zeros((8 * n, sum(p) + 2))
    c = 0
    for i in (0, 1):
        G = response(models[i], ths[i], s)
        L = log_jacobian(models[i], ths[i], s)
        g = G / np.abs(H[:, i, i])
        rows = slice(4 * n * i, 4 * n * (i + 1))
        Lc = (m[i] * g)[:, None] * L
        J[rows, c : c + p[i]] = np.vstack([L.real, L.imag, Lc.real, Lc.imag])
        J[rows, sum(p) + i] = np.concatenate([np.zeros(2 * n), g.real, g.imag])
        c += p[i]
    return w[:, None] * J


def _time_residuals(models, x, data: TimeRecord2, w):
    """Both outputs' output errors, ``y1`` then ``y2``, times ``w`` (one weight a row, or a scalar)."""
    ths, m = _split(models, x)
    out = []
    for i in (0, 1):
        ue = data.u[:, i] + m[i] * data.u[:, 1 - i]
        out.append(data.y[:, i] - simulate(models[i], ths[i], ue, data.Ts))
    r = w * np.concatenate(out)
    return np.where(np.isfinite(r), r, 1e150)  # a diverging trial point: a huge residual


def _start_frequency(data: MeasuredResponse2, model):
    sel, m = {}, np.zeros(2)
    for i, name in enumerate(AXES):
        sel[name] = fit(data.pair(i + 1, i + 1), model=model, max_modes=1)
        m[i] = float(np.mean((data.H[:, i, 1 - i] / data.H[:, i, i]).real))  # G_ij / G_ii = m_ij exactly
    return sel, m


def _coupling(f: ModelFit, data: TimeRecord2, i: int) -> float:
    """``m_ij`` by linear least squares: what axis ``i``'s model leaves of ``y_i`` against its response to ``u_j``."""
    z = simulate(f.model, f.theta, data.u[:, 1 - i], data.Ts)
    rest = data.y[:, i] - simulate(f.model, f.theta, data.u[:, i], data.Ts)
    zz = float(np.sum(z * z))
    return float(np.sum(z * rest)) / zz if zz > 0 else 0.0


def _start_time(data: TimeRecord2, model):
    sel, m = {}, np.zeros(2)
    for i, name in enumerate(AXES):
        # The first pass takes the other input's share as noise, which biases the axis and so m (by 10 %
        # on the tests' record), and a biased m leaves a share of u_j that a small spurious lag fits: refit
        # on the effective input until m settles.
        m[i] = _coupling(fit(data.axis(i + 1), model=model, max_modes=1).best, data, i)
        for _ in range(START_PASSES):
            sel[name] = fit(data.axis(i + 1, data.u[:, i] + m[i] * data.u[:, 1 - i]), model=model, max_modes=1)
            m_new = _coupling(sel[name].best, data, i)
            settled = abs(m_new - m[i]) <= START_TOL * (abs(m[i]) + 0.01)
            m[i] = m_new
            if settled:
                break
    return sel, m


def _lag_to_log(models, x, inverse=False):
    """``T_i -> ln T_i`` (or back): the time fit's optimiser works in ``ln T`` (see :mod:`.time`)."""
    x = np.array(x, dtype=float)
    c = 0
    for mm in models:
        p = len(PARAMS[mm])
        if mm == FitModel.TF3:
            x[c + 3] = np.exp(x[c + 3]) if inverse else np.log(abs(x[c + 3]))
        c += p
    return x


def fit_coupled(data: MeasuredResponse2 | TimeRecord2, *, model: FitModel | str = FitModel.AUTO) -> CoupledFit:
    """Fit the coupled two-axis model to a 2x2 frequency response or a two-input time record.

    Parameters
    ----------
    data : MeasuredResponse2 or TimeRecord2
        From :func:`.measured2.read_any`.
    model : {FitModel.AUTO, FitModel.TF2, FitModel.TF3}
        Each axis's structure; ``"auto"`` chooses per axis by the single-axis BIC rule.

    Raises
    ------
    DataError
        What the single-axis fit refuses (too few points, a constant signal, a fit that explains
        nothing), a joint fit that fails numerically, or a time record whose inputs are (nearly)
        collinear: where ``u_j`` is (nearly) a multiple of ``u_i`` as axis ``i`` responds to them, its
        gain and ``m_ij`` move the fit alike and the record cannot tell them apart (below
        :data:`.coupled_weights.INDEPENDENCE_MIN` of ``m_ij``'s effect is its own,
        :func:`.coupled_weights.independence`).
    """
    freq = isinstance(data, MeasuredResponse2)
    if isinstance(data, TimeRecord2):
        for k in range(2):
            for name, v in ((f"u{k + 1}", data.u[:, k]), (f"y{k + 1}", data.y[:, k])):
                if not np.ptp(v) > 0:
                    raise DataError(f"{data.source}: {name} is constant over the record; a fit needs it to move")
    sel, m0 = _start_frequency(data, model) if isinstance(data, MeasuredResponse2) else _start_time(data, model)
    models = tuple(sel[a].best.model for a in AXES)
    x0 = np.concatenate([sel[a].best.theta for a in AXES] + [m0])
    names = (*(f"{a}.{k}" for a in AXES for k in PARAMS[sel[a].best.model]), "m12", "m21")
    npts = data.n_points
    rows = blocks("frequency" if freq else "time", npts)
    if isinstance(data, MeasuredResponse2):  # freq, spelled so that the type narrows
        s, H = 1j * data.omega, data.H
        w, theta = block_weights(_freq_residuals(models, x0, s, H, 1.0), rows), x0
        for _ in range(1 + REWEIGHTS):
            sol = frequency_solve(
                lambda x, w=w: _freq_residuals(models, x, s, H, w),
                theta,
                lambda x, w=w: _freq_jacobian(models, x, s, H, w),
            )
            theta = _lag_to_log(models, _lag_to_log(models, sol.x), inverse=True)  # |T|
            w = block_weights(_freq_residuals(models, theta, s, H, 1.0), rows)
        r = _freq_residuals(models, theta, s, H, w)
        J = _freq_jacobian(models, theta, s, H, w)
    else:
        # m12, m21 are often near 0, where a step relative to |m| vanishes: their natural size is 1.
        typical = np.r_[np.full(x0.size - 2, 1e-8), 1.0, 1.0]
        w, theta = block_weights(_time_residuals(models, x0, data, 1.0), rows), x0
        for _ in range(1 + REWEIGHTS):
            sol = output_error_solve(
                lambda x, w=w: _time_residuals(models, _lag_to_log(models, x, inverse=True), data, w),
                _lag_to_log(models, theta),
                typical,
            )
            theta = _lag_to_log(models, sol.x, inverse=True)
            w = block_weights(_time_residuals(models, theta, data, 1.0), rows)
        r = _time_residuals(models, theta, data, w)
        J = fd_jacobian(lambda th: _time_residuals(models, th, data, w), theta, typical=typical)
    if not np.all(np.isfinite(J)):
        raise DataError(f"{data.source}: the joint two-axis fit failed numerically (a non-finite Jacobian)")
    if isinstance(data, TimeRecord2):
        refuse_collinear(data.source, independence(J))
    cov, ci = intervals(names, theta, J, r)
    ths, m = _split(models, theta)
    axes, c = {}, 0
    for i, a in enumerate(AXES):
        p = len(PARAMS[models[i]])
        ri = np.split(r / w, 2)[i]  # unweighted: the residual in the data's own units
        if isinstance(data, MeasuredResponse2):
            q = ri.size // 4
            rms = {
                "log_magnitude": float(np.sqrt(np.mean(ri[:q] ** 2))),
                "phase_deg": float(np.degrees(np.sqrt(np.mean(ri[q : 2 * q] ** 2)))),
                "cross": float(np.sqrt(np.mean(ri[2 * q :] ** 2))),  # |m G - H_ij| / |H_ii|
            }
        else:
            out = float(np.sqrt(np.mean(ri**2)))
            rms = {"output": out, "relative": out / max(float(np.sqrt(np.mean(data.y[:, i] ** 2))), 1e-300)}
        aic, bic = information(ri, p + 1)
        axes[a] = ModelFit(
            models[i],
            np.array(ths[i]),
            cov[c : c + p, c : c + p],
            {k: ci[f"{a}.{k}"] for k in PARAMS[models[i]]},
            ri,
            npts,
            rms,
            aic,
            bic,
            converged=bool(sol.status > 0),
        )
        c += p
    return CoupledFit(
        axes, np.array(m), cov, names, ci, sel, "frequency" if freq else "time", data, bool(sol.status > 0)
    )
