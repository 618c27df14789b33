"""The spectrum DOB-LQR co-designed: its two weights searched for the least residual within the targets.

**Co-design** (the method): ``rho`` and ``s`` are searched together for the least predicted
residual (:func:`~lqrdob_casadi.analysis.jitter.predict_jitter`, the sampled position's rms on
the scenario's own spectrum and noise: the H2 norm of the loop from the shaped disturbance and the
noise to ``p``) subject to the rule's targets, peak ``|S| <= 6 dB``, delay margin ``>= 1`` sample and
``4 u_rms <= u_max``, checked on the sampled loop as it runs (with ``delay = 1`` the delayed,
predicting loop) by :func:`~lqrdob_casadi.tuning.rule.evaluate`. The search is the limit's own
(:func:`~lqrdob_casadi.tuning.limit.search_weights`: bracket and refine ``rho`` for each
``s``, and ``s`` over the best ``rho``), so the two differ only in the compensation's structure.
This is not an LMI co-design: the LMIs of issue 20 would bound the H2 norm and the sensitivity
conservatively; here each weight pair is exactly optimal for its weights and the margins are
exact on the sampled loop, and the search ends on the constraint boundary.

**The lines' width searched by the protocol** (:func:`search_line_settling`, issue 29). Every line is
a pure sinusoid: the model that rejects it best remembers it for ever, and what stops that is the
time its estimate takes to converge from rest and, when the lines drift, how far a moved line stays
inside its model. ``line_settling`` sets both (the resonator's decay time, its driving noise tied to
it), and is searched down a decade grid by the protocol itself: each candidate co-designed as above,
then simulated on an independent realization of the scenario (the record after its settle time,
from rest, so a line model that has not converged is charged for it); a drift, when the scenario has
one, is charged by the worst predicted residual over the drifted lines, and each line is then
modelled across its drift (:data:`DRIFT_RESONATORS` resonators sharing its variance, ``line_spread``),
the knob then ``kappa``, each resonator's width in units of its line's drift ``delta f``: a fractional
drift moves a high line further in Hz than a low one, so one ``line_settling`` for all is the wrong width.
(Undamped resonators with
their drive a knob of its own were tried too: at the nominal lines they leave the same residual as
this family at the same drive time, and more under a drift; ``docs/jitter.md``.)
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..analysis.jitter import predict_jitter, shared_input_loop
from ..controllers.spectrum import SpectrumDobLqr
from ..errors import ScenarioError
from ..limits.limit import DRIFT_CHECK
from ..loop.frequency import default_frequencies
from ..loop.targets import Targets
from ..model.augmented import AugmentedModel, augmented_model, regulator_gain
from ..model.config import Config
from ..model.scenario import Scenario
from ..model.scenario.spectrum import spectral_lines
from ..synthesis.certify import LyapunovCertificate
from ..tuning.limit import search_weights
from ..tuning.protocol import jitter_scenario, simulate_record
from ..tuning.rule import Tuned, evaluate
from .design import SpectrumWeights, certify_spectrum_loop, spectrum_dob_lqr
from .drift import drifted

__all__ = [
    "DRIFT_RESONATORS",
    "DRIFT_WIDTHS",
    "SETTLINGS",
    "SpectrumDesign",
    "SpectrumSummary",
    "design_spectrum_dob",
    "search_line_settling",
]

SETTLINGS = (1e6, 1e5, 1e4, 1e3, 1e2, 10.0, 1.0, 0.3, 0.1, 0.03)  # s: the line widths tried, narrowest first
# With a drift: each resonator's half-power width in units of its line's drift delta f, narrowest first
# (the resonators are delta f / 4 apart), and how many model each line across its +-delta.
DRIFT_WIDTHS = (0.08, 0.12, 0.17, 0.24, 0.34, 0.48, 0.7, 1.0)
DRIFT_RESONATORS = 9
SEARCH_SEED = 7919  # the realization the width is chosen on: not the one its row is measured on


@dataclass(frozen=True, eq=False)
class SpectrumDesign:
    """The co-designed spectrum DOB-LQR, how it was found, and its certificate.

    Attributes
    ----------
    tuned : Tuned
        The controller with its margins (full analysis grid) and predicted jitter.
    model : AugmentedModel
    evaluations : int
        Controllers analysed by the search.
    certificate : LyapunovCertificate
    Kd : (1, nf) array
        The LQR's optimal feedforward on the filter states at the chosen ``rho``: what the
        cancellation row ``-Gamma^+ G`` stands in for.
    """

    tuned: Tuned
    model: AugmentedModel
    evaluations: int
    certificate: LyapunovCertificate
    Kd: np.ndarray

    @property
    def controller(self) -> SpectrumDobLqr:
        assert isinstance(self.tuned.controller, SpectrumDobLqr)
        return self.tuned.controller

    @property
    def feedforward_gap(self) -> float:
        """``|Kd + Gamma^+ G| / |Kd|`` in the filter states' stationary covariance: 0 if the cancellation is optimal."""
        c = self.controller
        # Weigh each filter state by its open-loop stationary rms, so the gap is in volts of u, not units of eta.
        Ad, W = self.model.Phi[c.nx :, c.nx :], self.model.W[c.nx :, c.nx :]
        X = sla.solve_discrete_lyapunov(Ad, W)
        diff = self.Kd + c.Dplus
        return float(np.sqrt((diff @ X @ diff.T)[0, 0] / (self.Kd @ X @ self.Kd.T)[0, 0]))

    def summary(self) -> SpectrumSummary:
        """What ``lqrdob design`` and ``lqrdob jitter`` report of it (``--json``: ``spectrum``, ``spectrum_design``)."""
        c, t = self.controller, self.tuned
        return SpectrumSummary(
            **SpectrumWeights.of(c, self.model, self.evaluations, self.certificate),
            feedforward_gap=self.feedforward_gap,
            K=np.ravel(c.K),
            predicted_residual_rms=t.prediction.residual_rms,
            predicted_u_rms=t.prediction.u_rms,
            peak_sensitivity_db=t.analysis.peak_sensitivity_db,
            delay_margin_samples=t.analysis.delay_margin_samples,
            meets_targets=t.feasible,
        )


@dataclass(frozen=True)
class SpectrumSummary(SpectrumWeights):
    """The co-designed spectrum DOB-LQR in numbers: its weights and certificate (:class:`SpectrumWeights`),
    its gap to the LQR's feedforward, its gain ``K`` on the filtered state, its predicted residual (rad)
    and control (V) rms and its margins."""

    feedforward_gap: float
    K: np.ndarray
    predicted_residual_rms: float
    predicted_u_rms: float
    peak_sensitivity_db: float
    delay_margin_samples: float
    meets_targets: bool


def design_spectrum_dob(
    config: Config,
    scenario: Scenario | None = None,
    targets: Targets | None = None,
    *,
    line_settling: float | None = None,
    line_spread: float = 0.0,
    line_damping: float | None = None,
    line_points: int = 5,
    sensor: str | None = None,
    per_line: Mapping[float, float] | None = None,
    settle: float | None = None,
) -> SpectrumDesign:
    """Co-design the spectrum DOB-LQR for ``scenario`` (default the config's) within ``targets``.

    Parameters
    ----------
    config : Config
    scenario : Scenario, optional
        Its spectra and sensor noise are the observer's model and the residual's metric.
    targets : Targets, optional
        Default the rule's: 6 dB, one sample, ``4 u_rms <= u_max``.
    line_settling : float, optional
        Each line resonator's decay time constant, s (default the config's ``[observer] line_settling``).
    line_spread : float
        Each line modelled across ``(1 +- line_spread)`` of its frequency (five resonators): a line
        that drifts (0: one resonator at the line).
    sensor : str, optional
        ``"differenced"`` or ``"independent"``, overriding what the noise says
        (:func:`~lqrdob_casadi.model.augmented.speed_sensor`).
    per_line : mapping of float to float, optional
        A line's own decay time, s, by its frequency (Hz), in place of ``line_settling``.
    settle : float, optional
        Co-design for the protocol's record after ``settle`` s from rest, not the stationary residual.

    Raises
    ------
    ScenarioError
        When the scenario is not spectral, has no sensor noise, or no weight pair meets the targets.
    """
    targets = Targets() if targets is None else targets
    scenario = config.scenario if scenario is None else scenario
    if scenario is None:
        raise ScenarioError("the spectrum DOB-LQR needs a [scenario] with d or w of kind 'psd' and sensor noise")
    line_settling = config.observer.line_settling if line_settling is None else line_settling
    if not (line_settling > 0 and np.isfinite(line_settling)):
        raise ScenarioError(f"line_settling must be a positive number of seconds; got {line_settling!r}")
    model = augmented_model(
        config.axis,
        scenario,
        config.loop.Ts,
        settling=line_settling,
        spread=line_spread,
        damping=line_damping,
        points=line_points,
        sensor=sensor,
        line_settling=per_line,
    )

    def make(rho: float, scale: float, K: np.ndarray, M: np.ndarray) -> SpectrumDobLqr:
        return spectrum_dob_lqr(config, model, rho, scale, K=K, M=M)

    found, count = search_weights(config, scenario, targets, model, make, settle=settle)
    if found is None:
        raise ScenarioError("no spectrum DOB-LQR meets the targets for this config")
    final = evaluate(
        config.axis, found.controller, scenario, targets, frequencies=default_frequencies(config.loop.Ts), settle=settle
    )
    c = final.controller
    assert isinstance(c, SpectrumDobLqr)
    Kd = regulator_gain(model, c.rho)[:, config.axis.nx :]
    return SpectrumDesign(final, model, count, certify_spectrum_loop(config.axis, c), Kd)


def search_line_settling(
    config: Config,
    scenario: Scenario,
    targets: Targets | None = None,
    *,
    settle: float,
    drift: float = 0.0,
) -> tuple[SpectrumDesign, dict]:
    """The spectrum DOB-LQR whose line widths leave the least protocol residual (see the module).

    Without ``drift``: each line's width walked on its own (:func:`_search_per_line`), each candidate
    co-designed by :func:`design_spectrum_dob` for the protocol's record after ``settle`` s from rest
    (:func:`~lqrdob_casadi.analysis.jitter.record_residual`, exact over the lines' phases) and judged
    by that record. Returns the best design and the cost of each set of widths tried (rad rms,
    ``inf`` where no weight pair met the targets), keyed by the widths in line order.

    With ``drift``: each line is modelled across its drift by :data:`DRIFT_RESONATORS` resonators,
    each of half-power width ``kappa drift f`` (damping ``kappa drift / 2``: the same fraction of
    every line's drift band), ``kappa`` walked up :data:`DRIFT_WIDTHS`, and the cost is the larger of
    the record's (simulated on an independent realization of ``scenario``, seeds from
    :data:`SEARCH_SEED`) and the worst predicted residual with the lines moved anywhere in
    ``+-drift`` (the drift limit's own :data:`~lqrdob_casadi.limits.limit.DRIFT_CHECK` points). The
    walk stops at the first width that does no better than the best before it; the costs are keyed
    by ``kappa``.
    """
    targets = Targets() if targets is None else targets
    if not drift:
        return _search_per_line(config, scenario, targets, settle)
    # The scenario as given (its duration, its spectra), on a realization of its own.
    trial = jitter_scenario(dataclasses.replace(config, scenario=scenario), seed=SEARCH_SEED)
    moved = [drifted(scenario, f * drift) for f in np.linspace(-1.0, 1.0, DRIFT_CHECK)]
    costs: dict[float, float] = {}
    best: tuple[float, SpectrumDesign] | None = None
    for knob in DRIFT_WIDTHS:
        try:
            d = design_spectrum_dob(
                config,
                scenario,
                targets,
                line_spread=drift,
                line_damping=knob * drift / 2,
                line_points=DRIFT_RESONATORS,
            )
        except ScenarioError:
            costs[knob] = math.inf
            continue
        _, z, _ = simulate_record(config, d.controller, trial, settle)
        loop = shared_input_loop(config.axis, d.controller)
        cost = max(float(np.sqrt(np.mean(z**2))), *(predict_jitter(loop, sc).residual_rms for sc in moved))
        costs[knob] = cost
        if best is None or cost < costs[best[0]]:
            best = knob, d
        else:
            break  # past the best: a wider model only loses more of the lines
    if best is None:
        raise ScenarioError("no spectrum DOB-LQR meets the targets for this config at any line width")
    return best[1], costs


def _search_per_line(
    config: Config, scenario: Scenario, targets: Targets, settle: float
) -> tuple[SpectrumDesign, dict[tuple[float, ...], float]]:
    """Every line at the narrowest width of :data:`SETTLINGS`, then each line's own width walked down
    the grid while the record improves, the lowest line first.

    One width for every line is the wrong trade when the lines differ: an estimate converges in a
    number of its own line's periods (and faster the more of the position the line moves), so a line
    a few hertz above the mirror's mode may still be converging when the record starts while lines
    at tens of hertz have long settled. A narrower model rejects its line better once settled and
    passes less noise; a wider one converges sooner. Each line is walked from the narrowest, so the
    lines that settle anyway keep the narrowest model. Each candidate is co-designed for the record
    (its own ``rho`` and noise scale), so the walk compares optima.
    """
    lines = spectral_lines(scenario)
    widths = dict.fromkeys(lines, SETTLINGS[0])
    costs: dict[tuple[float, ...], float] = {}

    def tried(w: dict[float, float]) -> SpectrumDesign | None:
        try:
            d = design_spectrum_dob(config, scenario, targets, line_settling=SETTLINGS[0], per_line=w, settle=settle)
        except ScenarioError:
            costs[tuple(w.values())] = math.inf
            return None
        assert d.tuned.prediction.record_rms is not None
        costs[tuple(w.values())] = d.tuned.prediction.record_rms
        return d

    best = tried(widths)
    for f in lines:  # ascending: the lowest line is the slowest to converge in seconds
        for tau in SETTLINGS[SETTLINGS.index(widths[f]) + 1 :]:
            w = {**widths, f: tau}
            d = tried(w)
            if d is None or costs[tuple(w.values())] >= costs[tuple(widths.values())]:
                break  # past this line's best: a wider model only loses more of it
            best, widths = d, w
    if best is None:
        raise ScenarioError("no spectrum DOB-LQR meets the targets for this config at any line width")
    return best, costs
