"""What ``lqrdob fit --json`` prints of a fit: the chosen structure, every candidate, each mode.

``K, a, b`` (and ``T``) keep the names of eq. (4)/(3) for the one-mode structures; for several modes
they are the lowest mode's, every parameter is in ``params`` and each mode in ``modes``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..._json import OMIT_NONE
from .measured import MeasuredResponse, TimeRecord
from .models import CONFIDENCE, PARAMS, ModelFit, n_modes, response
from .time import simulate

__all__ = ["CRITERION", "FitCandidate", "FitResult", "FitSummary", "params_of"]

CRITERION = "BIC"


def params_of(f: ModelFit) -> dict:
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
    data : MeasuredResponse or TimeRecord
    notes : tuple of str
        Why a candidate was not fitted or not eligible.
    """

    best: ModelFit
    candidates: dict
    kind: str
    data: MeasuredResponse | TimeRecord
    notes: tuple = ()

    def summary(self) -> FitSummary:
        """What ``lqrdob fit --json`` prints: the chosen model, its parameters with their 95 % intervals,
        every candidate, the criterion."""
        b = self.best

        def candidate(f: ModelFit) -> FitCandidate:
            return FitCandidate(
                **params_of(f), ci95=f.ci95, fit_rms=f.fit_rms, aic=f.aic, bic=f.bic, converged=f.converged
            )

        return FitSummary(
            model=b.model,
            **params_of(b),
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
        if isinstance(data, MeasuredResponse):  # self.kind == "frequency"
            return response(f.model, f.theta, 1j * data.omega)
        return simulate(f.model, f.theta, data.u, data.Ts)
