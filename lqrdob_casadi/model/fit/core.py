"""Identification of the axis from measured data: ``fit(read_csv(path))`` and the config it implies.

The model structures of :mod:`.models` are fitted (by :mod:`.freq` for a frequency response: one
to three modes, with and without the lag; by :mod:`.time` for a time record: ``tf2``, ``tf3``) and
``model="auto"`` keeps the one with the lower BIC, ``n ln(SSR/n) + p ln n`` on the real residuals:
the lag ``T`` (or a mode's three parameters) must lower the residual by more than ``ln n`` per
point of log-likelihood to be kept. BIC rather than AIC because a lag far above the measured band
lowers the residual by chance only, and AIC's fixed penalty of 2 keeps it too often on the
thousands of residuals of a time record.

The config it implies is written by :mod:`.write` (:func:`config_text`, :func:`uncertainty`, here too).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ...errors import DataError
from ...modes import FitModel
from .freq import fit_frequency, refine
from .measured import MeasuredResponse, TimeRecord, require_points
from .models import CONFIDENCE, MODELS, PARAMS, ModelFit, has_lag, model_of, n_modes, response
from .summary import CRITERION, FitCandidate, FitResult, FitSummary
from .time import fit_time, simulate
from .write import _lag_reference as _lag_reference  # model/mirror.py imports it from here
from .write import config_text, sections, uncertainty

__all__ = ["CRITERION", "FitCandidate", "FitResult", "FitSummary", "config_text", "fit", "sections", "uncertainty"]

# A time fit whose output error is this fraction of rms y or more has not found the axis.
NO_FIT = 0.5
# A lag whose corner lies this far above the data's band is no lag the data can see (the fit ran to T -> 0).
LAG_INVISIBLE = 1e-4  # T times the highest measured angular frequency (or times pi / Ts)
# A mode that is nowhere in the band this fraction of the response is no mode the data shows (on
# noise-free data BIC alone keeps any mode that lowers the residual's rounding).
MODE_VISIBLE = 1e-3


def _fit_one(model, data):
    return fit_frequency(model, data) if isinstance(data, MeasuredResponse) else fit_time(model, data)


def _lag_invisible(f: ModelFit, data) -> bool:
    w_max = data.omega[-1] if isinstance(data, MeasuredResponse) else np.pi / data.Ts
    return f.theta[-1] * w_max < LAG_INVISIBLE


def _candidates(data, model: FitModel, max_modes: int) -> tuple[list, list]:
    """The structures to fit and the notes on those left out: time data and ``max_modes`` limit the modes."""
    if model != FitModel.AUTO:
        if n_modes(model) > 1 and not isinstance(data, MeasuredResponse):
            raise DataError(
                f"{data.source}: model {str(model)!r} has {n_modes(model)} modes, which are fitted to frequency "
                "data only (a time record's output error fits 'tf2' or 'tf3'): measure a frequency response"
            )
        if n_modes(model) > max_modes:
            raise DataError(
                f"model {str(model)!r} has {n_modes(model)} modes; this fit takes at most {max_modes} "
                "(the two-axis fit: one mode per axis, 'tf2' or 'tf3')"
            )
        require_points(data, len(PARAMS[model]), model)
        return [model], []
    require_points(data, len(PARAMS[FitModel.TF2]), FitModel.TF2)
    top = max_modes if isinstance(data, MeasuredResponse) else 1
    wanted, notes = [], []
    for m in MODELS:
        if n_modes(m) > top:
            continue
        if data.n_points >= 3 * len(PARAMS[m]):
            wanted.append(m)
        elif m == FitModel.TF3 or n_modes(m) > 1:
            notes.append(f"{m} not fitted: {data.n_points} points, it needs {3 * len(PARAMS[m])}")
    return wanted, notes


def _ineligible(f: ModelFit, data, model: FitModel) -> str | None:
    """Why an ``auto`` candidate cannot be the answer (a lag or a mode the data cannot tell from none)."""
    names = PARAMS[f.model]
    if has_lag(f.model) and f.ci95["T"][0] <= 0:
        lo, hi = f.ci95["T"]
        return f"the 95 % interval of T, [{lo:.3g}, {hi:.3g}] s, includes 0"
    m = n_modes(f.model)
    if m > 1:
        s = 1j * data.omega
        parts = [th[0] / (s * s + th[1] * s + th[2]) for th in f.theta[: 3 * m].reshape(m, 3)]
        share = [float(np.max(np.abs(g / sum(parts)))) for g in parts]
    for i in range(m if m > 1 else 0):
        K, b = names[3 * i], names[3 * i + 2]
        if f.theta[3 * i + 2] <= 0:
            return f"mode {i + 1} has {b} = {f.theta[3 * i + 2]:.3g} <= 0, no resonance"
        if share[i] < MODE_VISIBLE:
            return f"mode {i + 1} is at most {share[i]:.2g} of the response in the band, below {MODE_VISIBLE:g}"
        lo, hi = f.ci95[K]
        if lo <= 0 <= hi:
            return f"the 95 % interval of {K}, [{lo:.3g}, {hi:.3g}], includes 0"
    return None


def fit(
    data: MeasuredResponse | TimeRecord,
    *,
    model: FitModel | str = FitModel.AUTO,
    bootstrap: int = 0,
    seed: int = 0,
    max_modes: int = 3,
) -> FitResult:
    """Fit one structure, or the best of them (``"auto"``, by BIC), to measured data.

    Parameters
    ----------
    data : MeasuredResponse or TimeRecord
        From :func:`.measured.read_csv`.
    model : FitModel or str
        ``auto``, ``tf2``, ``tf3``, ``modes2``, ``modes2-lag``, ``modes3`` or ``modes3-lag``. ``auto``
        fits one to ``max_modes`` modes with and without the lag (a time record: ``tf2`` and ``tf3``).
    bootstrap : int
        If > 0, that many residual-bootstrap refits of the chosen model replace the Jacobian
        intervals by percentile intervals (the Jacobian ones stay in ``ci95_jacobian``).
    seed : int
        Seed of the bootstrap's resampling.
    max_modes : int
        The most modes ``auto`` tries (1 to 3; the coupled two-axis fit asks for 1).

    Raises
    ------
    DataError
        Too few points for the model, ``model="tf3"`` on data that cannot see the lag, or a
        several-mode model on a time record.
    """
    if model not in (FitModel.AUTO, *MODELS):
        names = ", ".join(repr(str(m)) for m in (FitModel.AUTO, *MODELS))
        raise DataError(f"model must be one of {names}; got {str(model)!r}")
    model = FitModel(model)
    if not (isinstance(bootstrap, int) and bootstrap >= 0):
        raise DataError(f"bootstrap must be a number of resamples >= 0; got {bootstrap!r}")
    if isinstance(max_modes, bool) or max_modes not in (1, 2, 3):
        raise DataError(f"max_modes must be 1, 2 or 3; got {max_modes!r}")
    kind = "frequency" if isinstance(data, MeasuredResponse) else "time"
    if not isinstance(data, MeasuredResponse):  # kind == "time", spelled so that the type narrows
        for name, v in (("u", data.u), ("y", data.y)):
            if not np.ptp(v) > 0:
                raise DataError(
                    f"{data.source}: {name} is constant over the record; a fit needs an input that moves the axis"
                )
    wanted, notes = _candidates(data, model, max_modes)
    cands = {}
    for m in wanted:
        try:
            cands[m] = _fit_one(m, data)
        except np.linalg.LinAlgError as exc:  # a numerical failure of the optional candidate only
            if model != FitModel.AUTO or m == FitModel.TF2:
                raise DataError(f"{data.source}: the {m} fit failed numerically ({exc})") from None
            notes.append(f"{m} not fitted: {exc}")
    eligible = dict(cands)
    for m, f in cands.items():
        if has_lag(m) and _lag_invisible(f, data):
            if model == m:
                raise DataError(
                    f"{data.source}: the lag T is not identifiable from this data (the fit runs to T = "
                    f"{f.theta[-1]:.3g} s, a corner far above the data's band): fit model "
                    f"{str(model_of(n_modes(m), False))!r}"
                )
            notes.append(f"{m} not eligible: its lag ran to T = {f.theta[-1]:.3g} s (no lag visible in the data)")
            del eligible[m]
        elif model == FitModel.AUTO and (why := _ineligible(f, data, model)) is not None:
            notes.append(f"{m} not eligible: {why}")
            del eligible[m]
    best = min(eligible.values(), key=lambda f: f.bic)
    if kind == "time" and best.fit_rms["relative"] > NO_FIT:
        raise DataError(
            f"{data.source}: the fitted model explains almost none of y (rms output error "
            f"{100 * best.fit_rms['relative']:.0f} % of rms y): the output error did not converge. For an unstable "
            "axis, fit a window of a few of its time constants (docs/fit.md, 'Time records'); check that u is the "
            "plant input actually applied and that the record starts at rest"
        )
    if not best.converged:
        notes.append(f"{best.model}: the least squares stopped at its evaluation limit before its tolerances")
    if bootstrap:
        best = _bootstrap(best, data, bootstrap, seed)
    return FitResult(best, cands, kind, data, tuple(notes))


def _bootstrap(f: ModelFit, data, n: int, seed: int) -> ModelFit:
    """Residual bootstrap: refit ``n`` data sets made of the fit plus resampled residuals."""
    rng = np.random.default_rng(seed)
    thetas = []
    if isinstance(data, MeasuredResponse):
        G = response(f.model, f.theta, 1j * data.omega)
        m = data.n_points
        r = f.residuals[:m] + 1j * f.residuals[m:]  # log(G / H) per frequency, kept as pairs
        for _ in range(n):
            H = G * np.exp(-rng.choice(r, m))
            thetas.append(refine(f.model, replace(data, H=H), f.theta)[0])
    else:
        y_fit = simulate(f.model, f.theta, data.u, data.Ts)
        for _ in range(n):
            y = y_fit + rng.choice(f.residuals, f.residuals.size)
            thetas.append(fit_time(f.model, replace(data, y=y), f.theta).theta)
    lo, hi = np.percentile(np.array(thetas), [50 * (1 - CONFIDENCE), 50 * (1 + CONFIDENCE)], axis=0)
    ci = {k: (float(a), float(b)) for k, a, b in zip(PARAMS[f.model], lo, hi)}
    return replace(f, ci95=ci, ci_method="bootstrap", ci95_jacobian=f.ci95)
