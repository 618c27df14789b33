"""Identification of the axis from measured data: ``fit(read_csv(path))`` and the config it implies.

Both model structures of :mod:`.models` are fitted (by :mod:`.freq` for a frequency
response, :mod:`.time` for a time record) and ``model="auto"`` keeps the one with the lower
BIC, ``n ln(SSR/n) + p ln n`` on the real residuals: the lag ``T`` must lower the residual by
more than ``ln n`` per point of log-likelihood to be kept. BIC rather than AIC because a lag far
above the measured band lowers the residual by chance only, and AIC's fixed penalty of 2 keeps it
too often on the thousands of residuals of a time record.

:func:`uncertainty` turns the 95 % intervals of ``a`` and ``b`` into the axis's ``D2 F E1``, and
:func:`config_text` writes a complete config with it (docs/fit.md derives both).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace

import numpy as np

from ..._json import OMIT_NONE
from ...errors import DataError
from ...modes import FitModel
from .freq import fit_frequency, refine
from .measured import FrequencyResponse, TimeRecord, require_points
from .models import CONFIDENCE, MODELS, PARAMS, ModelFit, has_lag, model_of, n_modes, response
from .time import fit_time, simulate

__all__ = ["CRITERION", "FitCandidate", "FitResult", "FitSummary", "config_text", "fit", "sections", "uncertainty"]

CRITERION = "BIC"
# A time fit whose output error is this fraction of rms y or more has not found the axis.
NO_FIT = 0.5
# A lag whose corner lies this far above the data's band is no lag the data can see (the fit ran to T -> 0).
LAG_INVISIBLE = 1e-4  # T times the highest measured angular frequency (or times pi / Ts)


def _params(f: ModelFit) -> dict:
    """``K, a, b`` (of the lowest mode), ``T`` (None without the lag), every parameter, and the modes."""
    th, m = f.theta, n_modes(f.model)
    modes = [_mode(*(float(x) for x in row)) for row in th[: 3 * m].reshape(m, 3)]
    one = {"K": float(th[0]), "a": float(th[1]), "b": float(th[2]), "T": f.params.get("T")}
    return one | {"params": {k: float(x) for k, x in zip(PARAMS[f.model], th)}, "modes": modes if m > 1 else None}


def _mode(K: float, a: float, b: float) -> dict:
    """One mode as the JSON gives it: ``K, a, b`` and, for a resonance (``b > 0``), ``gain, f0_hz, zeta``."""
    if b <= 0:
        return {"K": K, "a": a, "b": b}
    return {
        "K": K,
        "a": a,
        "b": b,
        "gain": K / b,
        "f0_hz": math.sqrt(b) / (2 * math.pi),
        "zeta": a / (2 * math.sqrt(b)),
    }


@dataclass(frozen=True)
class FitCandidate:
    """One fitted structure: its parameters (``T`` None without the lag; ``K, a, b`` the lowest mode's, every
    parameter in ``params`` and each mode's ``K, a, b, gain, f0_hz, zeta`` in ``modes``), intervals, residual
    and criteria."""

    K: float
    a: float
    b: float
    T: float | None
    params: dict = field(default_factory=dict)
    modes: list | None = field(default=None, metadata=OMIT_NONE)
    ci95: dict = field(default_factory=dict)
    fit_rms: dict = field(default_factory=dict)
    aic: float = math.nan
    bic: float = math.nan
    converged: bool = True


@dataclass(frozen=True)
class FitSummary:
    """The JSON of ``lqrdob fit --json``: the chosen model, its parameters (as :class:`FitCandidate`) and
    95 % intervals (``[lo, hi]`` by parameter), every candidate, the criterion; the Jacobian's intervals
    beside the bootstrap's, and the notes, when there are any."""

    model: str
    K: float
    a: float
    b: float
    T: float | None
    params: dict = field(default_factory=dict)
    modes: list | None = field(default=None, metadata=OMIT_NONE)
    ci95: dict = field(default_factory=dict)
    ci_method: str = ""
    fit_rms: dict = field(default_factory=dict)
    n_points: int = 0
    data: str = ""
    criterion: str = CRITERION
    confidence: float = CONFIDENCE
    candidates: dict = field(default_factory=dict)
    ci95_jacobian: dict | None = field(default=None, metadata=OMIT_NONE)
    notes: tuple[str, ...] | None = field(default=None, metadata=OMIT_NONE)


@dataclass(frozen=True, eq=False)
class FitResult:
    """The chosen fit, every candidate, and the data.

    Attributes
    ----------
    best : ModelFit
    candidates : dict
        ``{"tf2": ModelFit, "tf3": ModelFit}`` (those fitted).
    kind : str
        ``"frequency"`` or ``"time"``.
    data : FrequencyResponse or TimeRecord
    notes : tuple of str
        Why a candidate was not fitted or not eligible.
    """

    best: ModelFit
    candidates: dict
    kind: str
    data: FrequencyResponse | TimeRecord
    notes: tuple = ()

    def summary(self) -> FitSummary:
        """What ``lqrdob fit --json`` prints: the chosen model, its parameters with their 95 % intervals,
        every candidate, the criterion."""
        b = self.best

        def candidate(f: ModelFit) -> FitCandidate:
            return FitCandidate(
                **_params(f), ci95=f.ci95, fit_rms=f.fit_rms, aic=f.aic, bic=f.bic, converged=f.converged
            )

        return FitSummary(
            model=b.model,
            **_params(b),
            ci95=b.ci95,
            ci_method=b.ci_method,
            fit_rms=b.fit_rms,
            n_points=b.n_points,
            data=self.kind,
            criterion=CRITERION,
            confidence=CONFIDENCE,
            candidates={m: candidate(f) for m, f in self.candidates.items()},
            ci95_jacobian=b.ci95_jacobian,
            notes=tuple(self.notes) or None,
        )

    def model_output(self, fit: ModelFit | None = None):
        """The fitted model on the data's own grid: ``G(j w)`` or the simulated ``y``."""
        f, data = fit or self.best, self.data
        if isinstance(data, FrequencyResponse):  # self.kind == "frequency"
            return response(f.model, f.theta, 1j * data.omega)
        return simulate(f.model, f.theta, data.u, data.Ts)


def _fit_one(model, data):
    return fit_frequency(model, data) if isinstance(data, FrequencyResponse) else fit_time(model, data)


def _lag_invisible(f: ModelFit, data) -> bool:
    w_max = data.omega[-1] if isinstance(data, FrequencyResponse) else np.pi / data.Ts
    return f.theta[-1] * w_max < LAG_INVISIBLE


def _candidates(data, model: FitModel, max_modes: int) -> tuple[list, list]:
    """The structures to fit and the notes on those left out: time data and ``max_modes`` limit the modes."""
    if model != FitModel.AUTO:
        if n_modes(model) > 1 and not isinstance(data, FrequencyResponse):
            raise DataError(
                f"{data.source}: model {str(model)!r} has {n_modes(model)} modes, which are fitted to frequency "
                "data only (a time record's output error fits 'tf2' or 'tf3'): measure a frequency response"
            )
        if n_modes(model) > max_modes:
            raise DataError(f"model must have at most {max_modes} mode(s) here; got {str(model)!r}")
        require_points(data, len(PARAMS[model]), model)
        return [model], []
    require_points(data, len(PARAMS[FitModel.TF2]), FitModel.TF2)
    top = max_modes if isinstance(data, FrequencyResponse) else 1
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
    for i in range(n_modes(f.model) if n_modes(f.model) > 1 else 0):
        K, b = names[3 * i], names[3 * i + 2]
        if f.theta[3 * i + 2] <= 0:
            return f"mode {i + 1} has {b} = {f.theta[3 * i + 2]:.3g} <= 0, no resonance"
        lo, hi = f.ci95[K]
        if lo <= 0 <= hi:
            return f"the 95 % interval of {K}, [{lo:.3g}, {hi:.3g}], includes 0"
    return None


def fit(
    data: FrequencyResponse | TimeRecord,
    *,
    model: FitModel | str = FitModel.AUTO,
    bootstrap: int = 0,
    seed: int = 0,
    max_modes: int = 3,
) -> FitResult:
    """Fit one structure, or the best of them (``"auto"``, by BIC), to measured data.

    Parameters
    ----------
    data : FrequencyResponse or TimeRecord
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
    kind = "frequency" if isinstance(data, FrequencyResponse) else "time"
    if not isinstance(data, FrequencyResponse):  # kind == "time", spelled so that the type narrows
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
    if isinstance(data, FrequencyResponse):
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


def uncertainty(f: ModelFit) -> tuple[np.ndarray, np.ndarray]:
    """``(D2, E1)`` such that ``D2 F E1``, ``|F| <= 1``, spans the 95 % intervals of ``b`` and ``a``.

    In the axis's coordinates ``x = (position, speed[, lag])`` the second row of ``A1`` is
    ``[-b, -a(, K)]``, so ``b -> b + db`` and ``a -> a + da`` change ``A1`` by ``-[db, da]`` in that
    row only. With ``D2 = s e2`` and ``E1 = [h_b, sigma h_a(, 0)] / s`` (``h`` the half-widths of the
    intervals about the estimate, ``sigma`` the sign of the estimates' correlation, ``s`` balancing
    ``|D2| = |E1|``), ``D2 F E1`` gives ``db = -F h_b`` and ``da = -F sigma h_a``: ``F`` from -1 to 1
    sweeps both intervals end to end, along the direction in which the estimates err together. A
    scalar ``F`` spans a segment, not the rectangle: the corners off that diagonal are not covered
    (docs/fit.md).
    """
    names = PARAMS[f.model]
    i_a, i_b = names.index("a"), names.index("b")
    h = []
    for i, k in ((i_b, "b"), (i_a, "a")):
        lo, hi = f.ci95[k]
        h.append(max(hi - f.theta[i], f.theta[i] - lo, 0.0))
    hb, ha = h
    sigma = 1.0 if f.cov[i_a, i_b] >= 0 else -1.0
    nx = 2 if f.model == FitModel.TF2 else 3
    norm = float(np.hypot(hb, ha))
    s = np.sqrt(norm) if norm > 0 else 1.0
    D2 = np.zeros((nx, 1))
    D2[1, 0] = s
    E1 = np.zeros((1, nx))
    E1[0, :2] = [hb / s, sigma * ha / s]
    return D2, E1


def _num(v: float) -> str:
    return repr(float(v))


def _vec(v) -> str:
    return "[" + ", ".join(_num(x) for x in np.ravel(v)) + "]"


def _mat(M) -> str:
    return "[" + ", ".join(_vec(r) for r in np.atleast_2d(M)) + "]"


def sections(text: str) -> dict:
    """The preset's text cut at its ``[section]`` lines (the part before the first under ``""``)."""
    out: dict[str, list[str]] = {"": []}
    key = ""
    for line in text.splitlines():
        if line.startswith("["):
            key = line.split("]")[0][1:]
            out[key] = []
        out[key].append(line)
    return out


def config_text(result: FitResult, *, name: str = "fitted", preset: str = "paper") -> str:
    """A complete config: the fitted axis with its ``D2``, ``E1``, the rest from ``preset``.

    For ``tf3`` (three states) the preset's two-state sections are extended: the reference model
    keeps the preset's two poles and adds the lag's own pole ``-1/T``, matched through the lag
    (``Ar`` rows 1-2 are the plant's), and ``Q`` gets a zero weight on the lag state.
    """
    from ..config import parse, preset_text

    f = result.best
    p = f.params
    base = tomllib.loads(preset_text(preset))
    sec = sections(preset_text(preset))
    D2, E1 = uncertainty(f)
    nx = D2.shape[0]
    Dw = np.zeros(nx)
    Dw[:2] = np.ravel(base["axis"]["Dw"])[:2]
    ci = "; ".join(f"{k} in [{lo:.6g}, {hi:.6g}]" for k, (lo, hi) in f.ci95.items())
    rms = ", ".join(f"{k} {v:.3g}" for k, v in f.fit_rms.items())
    head = [
        (
            f"# Written by `lqrdob fit {result.data.source}`: model {f.model} chosen by {CRITERION} "
            f"from {', '.join(result.candidates)} on {f.n_points} {result.kind} points."
        ),
        f"# 95 % intervals ({f.ci_method}): {ci}.",
        f"# Fit rms: {rms}. Sections after [axis] come from the {preset!r} preset.",
        *(
            [
                "# Three states: the design report's cross-check (the nominal sampled LQR LMI) may make the solver",
                "# give up; the report then says so and the design is unaffected (docs/fit.md, Limits).",
            ]
            if p["T"] is not None
            else []
        ),
        f'name = "{name}"',
        "",
        "[axis]",
        'model = "transfer_function"',
        f"K = {_num(p['K'])}",
        f"a = {_num(p['a'])}",
        f"b = {_num(p['b'])}",
    ]
    if p["T"] is not None:
        head.append(f"T = {_num(p['T'])}")
    head += [
        "# D2 F E1, |F| <= 1, sweeps b and a over their 95 % intervals (docs/fit.md, 'The uncertainty').",
        f"D2 = {_vec(D2)}",
        f"E1 = {_vec(E1)}",
        f"Dw = {_vec(Dw)}",
        "",
    ]
    body = []
    for key, lines in sec.items():
        if key in ("", "axis"):
            continue
        if nx == 3 and key == "reference":
            Ar, Br = _lag_reference(p, np.array(base["reference"]["Ar"]), np.ravel(base["reference"]["Br"]))
            lines = [
                "[reference]                   # the preset's two poles and the lag's own pole -1/T",
                f"Ar = {_mat(Ar)}",
                f"Br = {_vec(Br)}",
                "",
            ]
        elif nx == 3 and key == "lqr":
            Q = np.zeros((3, 3))
            Q[:2, :2] = base["lqr"]["Q"]
            lines = [
                (
                    f"Q = {_mat(Q)}   # the lag state (the input seen through the lag) costs through R only"
                    if ln.startswith("Q =")
                    else ln
                )
                for ln in lines
            ]
        body += lines
    text = "\n".join(head + body) + "\n"
    parse(tomllib.loads(text), name=name)  # never write a config that does not load
    return text


def _lag_reference(p: dict, Ar2: np.ndarray, Br2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A three-state reference model matched by the ``tf3`` axis (Assumption 2).

    Rows 1-2 are the plant's, row 3 (the range of ``B1``) places the characteristic polynomial at
    ``(s^2 + c1 s + c0)(s + 1/T)``, the preset's reference poles and the lag's; ``Br = [0, 0,
    br2 / (K T)]`` makes the position response the preset reference's times ``1/(T s + 1)``.
    """
    K, a, b, T = p["K"], p["a"], p["b"], p["T"]
    c0, c1, br2 = -Ar2[1, 0], -Ar2[1, 1], Br2[1]
    lam = 1.0 / T
    # det(sI - Ar) = (s - r3)(s^2 + a s + b) - K r2 s - K r1; equate with (s^2 + c1 s + c0)(s + lam).
    r3 = a - c1 - lam
    r2 = (b - a * r3 - c0 - c1 * lam) / K
    r1 = (-b * r3 - c0 * lam) / K
    Ar = np.array([[0.0, 1.0, 0.0], [-b, -a, K], [r1, r2, r3]])
    return Ar, np.array([0.0, 0.0, br2 * lam / K])
