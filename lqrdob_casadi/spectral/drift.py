"""The vibration lines drift: each controller of the comparison, unchanged, on lines moved by a few per cent.

A controller that carries a model of each line (the spectrum DOB-LQR, the augmented LQG)
rejects the line where its resonator sits; a line that moves away from it meets the loop's ordinary
``|S|``. How narrow the model is, is ``[observer] line_settling`` (``tau``: the resonator's damping is
``zeta = 1 / (w tau)``, its half-power width ``2 zeta f = 1 / (pi tau)`` Hz): a longer ``tau`` rejects
the nominal line better and a drifted one worse.

For each drift ``delta`` every line of the scenario's ``psd`` sources moves to ``(1 + delta) f``
(the floor and the noise stay); the controller is the one designed for the nominal lines; the
residual is the prediction :func:`~lqrdob_casadi.analysis.jitter.predict_jitter` of every row of
the table (the sampled position's rms, exact for the lines). No simulation: a drift study costs a
millisecond a point. The tracking DOB-LQR (:mod:`lqrdob_casadi.controllers.tracking`) is predicted
frozen at each drift, its estimate converged on the lines moved there (what it is certified for;
how fast it gets there is the simulated record's business).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ..analysis.jitter import predict_jitter, shared_input_loop
from ..controllers.base import Controller
from ..controllers.tracking import TrackingDobLqr
from ..errors import ConfigError
from ..model.axis import Axis
from ..model.scenario import Scenario
from ..model.scenario.spectrum import Spectrum

__all__ = ["DEFAULT_DRIFTS", "DriftStudy", "drift_study", "drifted"]

DEFAULT_DRIFTS = (-0.05, -0.02, -0.01, 0.0, 0.01, 0.02, 0.05)


def drifted(scenario: Scenario, delta: float) -> Scenario:
    """``scenario`` with every vibration line of its ``psd`` sources at ``(1 + delta)`` times its frequency."""
    if not -1.0 < delta < 1.0:
        raise ConfigError(f"a line drift must lie in (-1, 1) (a fraction of the line's frequency); got {delta!r}")
    moved: dict[int, Spectrum] = {}

    def move(sig):
        if not isinstance(sig, Spectrum):
            return sig
        if id(sig) not in moved:  # one spectrum on several channels stays one (the same realization)
            moved[id(sig)] = dataclasses.replace(sig, lines=tuple((f * (1.0 + delta), a) for f, a in sig.lines))
        return moved[id(sig)]

    return dataclasses.replace(scenario, d=move(scenario.d), w=tuple(move(s) for s in scenario.w))


@dataclass(frozen=True)
class DriftStudy:
    """Predicted residual rms (rad) of each controller at each drift.

    Attributes
    ----------
    drifts : tuple of float
        The relative moves of the lines.
    residuals : dict
        Controller name -> the residual at each drift, in the order of ``drifts``.
    """

    drifts: tuple[float, ...]
    residuals: dict[str, tuple[float, ...]]

    def degradation(self, name: str) -> float:
        """The worst residual over the drifts over the nominal one (1: no loss)."""
        r = self.residuals[name]
        nominal = r[self.drifts.index(0.0)] if 0.0 in self.drifts else min(r)
        return max(r) / nominal


def drift_study(
    axis: Axis, controllers: dict[str, Controller], scenario: Scenario, drifts=DEFAULT_DRIFTS
) -> DriftStudy:
    """The predicted residual of each of ``controllers`` (by name) with the scenario's lines drifted."""
    drifts = tuple(float(d) for d in drifts)
    scenarios = [drifted(scenario, d) for d in drifts]
    residuals = {}
    for name, c in controllers.items():
        if isinstance(c, TrackingDobLqr):  # at a frozen offset: its estimate converged on the lines moved there
            residuals[name] = tuple(
                predict_jitter(shared_input_loop(axis, c.frozen(d)), sc).residual_rms
                for d, sc in zip(drifts, scenarios)
            )
            continue
        loop = shared_input_loop(axis, c)
        residuals[name] = tuple(predict_jitter(loop, sc).residual_rms for sc in scenarios)
    return DriftStudy(drifts, residuals)
