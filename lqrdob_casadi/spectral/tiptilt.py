"""The spectrum DOB-LQR for both axes of a tip-tilt mirror, co-designed on the coupled loop.

The one-axis method (:mod:`.search`) on the coupled plant: the augmented model is
:func:`~lqrdob_casadi.model.augmented.augmented_model` of the
:class:`~lqrdob_casadi.model.tiptilt.TipTilt` (each axis's ``d`` its own realisation of the
scenario's spectrum, entering with its input through column ``j`` of ``B = diag(B_tip, B_tilt) M``;
each axis's sensors as measured), the regulator the LQR of ``E[|p|^2] + rho E[|u|^2]`` (``R = rho
I``), the estimator the Kalman filter for the noise ``s V``, and the law the paper's
``u = K1 xr + K2 r + K (x_hat - xr) - Gamma^+ G eta`` with two inputs
(:class:`~lqrdob_casadi.controllers.spectrum.SpectrumDobLqr`).

**Co-design.** ``rho`` and ``s`` are searched by the one-axis search
(:func:`~lqrdob_casadi.tuning.limit.search_weight_pairs`) for the least predicted line-of-sight
residual, ``sqrt(rms_tip^2 + rms_tilt^2)`` (:func:`~lqrdob_casadi.analysis.tiptilt.predict_tip_tilt`,
the prediction ``lqrdob analyze`` reports), within the targets of the coupled loop
(:func:`~lqrdob_casadi.synthesis.tiptilt_targets.misses`: peak ``sigma_max(S)`` and each input's delay
margin, the other loop closed) and each input's ``4 u_rms <= u_max`` (the jitter rule's). The two
weights are one pair for both axes: the cost is their sum and ``R = rho I``, ``s`` scales both axes'
noise alike, which suits a symmetric mirror (the ``tip-tilt`` preset); two different axes would want
a pair each, a four-weight search this does not do. The search grid is the rule's coarse one; the
chosen controller is judged again on the full grid.

**The two-axis jitter limit** (``limit=True``): the same search over the same augmented model with
the LQR's own feedforward ``Kd`` on the filter states in place of the cancellation ``-Gamma^+ G``
(``Dplus = -Kd``). At ``r = 0`` that controller is ``u = K xf`` on the current estimate, the
augmented LQG of :mod:`.limit` with two inputs (on one axis it is
:class:`~lqrdob_casadi.tuning.limit.LimitLqg`, ``tests/test_tiptilt_spectrum.py``): the least
line-of-sight residual a linear controller leaves within the same targets, as far as the search
finds it. Its ``d_hat`` is then the feedforward, not an estimate of ``d``, and its tracking is not
the paper's: a yardstick, not a controller to run.

**Certificate**: :func:`~lqrdob_casadi.spectral.design.certify_spectrum_loop`, a Lyapunov matrix
of the sampled loop at the nominal plant and every corner of the uncertainty box, checked in numpy.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..analysis.tiptilt import CoupledLoopAnalysis, TipTiltPrediction, analyze_tip_tilt, predict_tip_tilt
from ..controllers.spectrum import SpectrumDobLqr
from ..errors import ScenarioError
from ..loop.frequency import default_frequencies
from ..loop.targets import Targets
from ..model.augmented import AugmentedModel, augmented_model
from ..model.scenario import Scenario
from ..model.tiptilt import TipTilt
from ..model.tiptilt_config import TipTiltConfig
from ..synthesis.certify import LyapunovCertificate, vertex_label
from ..synthesis.tiptilt_targets import coupling_corners, loop_of, misses, targets_of
from ..tuning.limit import search_weight_pairs
from ..tuning.rule import ANALYSIS_DECADES, ANALYSIS_POINTS
from .design import SpectrumWeights, certify_spectrum_loop, spectrum_dob_lqr

__all__ = [
    "LIMIT_NAME",
    "NAME",
    "TipTiltSpectrumDesign",
    "TipTiltSpectrumSummary",
    "TipTiltTuned",
    "design_tip_tilt_spectrum",
    "evaluate_tip_tilt",
]

NAME = "DOB-LQR (spectrum, two-axis)"
LIMIT_NAME = "limit (augmented LQG, two-axis)"


@dataclass(frozen=True, eq=False)
class TipTiltTuned:
    """A two-axis controller judged on the coupled loop: its prediction and the targets it misses."""

    controller: SpectrumDobLqr
    prediction: TipTiltPrediction
    spectral_radius: float
    violations: tuple[str, ...]

    @property
    def feasible(self) -> bool:
        return not self.violations

    @property
    def residual_rms(self) -> float:
        """The line of sight's predicted rms, rad: the vector sum of the two axes'."""
        return self.prediction.jitter.vector_sum_rad


def evaluate_tip_tilt(
    plant: TipTilt,
    controller: SpectrumDobLqr,
    scenario: Scenario,
    targets: Targets,
    *,
    f=None,
    exhaustive: bool = True,
) -> TipTiltTuned:
    """The prediction and the verdict of the targets: :func:`misses` on the grid ``f``, and each input's
    ``u_peak_sigmas u_rms <= u_max`` (:meth:`~lqrdob_casadi.loop.targets.Targets.u_misses`).

    Without ``exhaustive`` (the search) the checks stop at the first kind that misses, cheapest first
    (stability, the control's budget, peak ``sigma_max(S)``, each input's margins): a point that
    misses is infeasible whatever else it misses, and loop-at-a-time margins cost the most.
    """
    loop = loop_of(plant, controller)
    pred = predict_tip_tilt(loop, plant, scenario)
    if pred is None:
        raise ScenarioError("the two-axis spectrum DOB-LQR needs a [scenario] d of kind 'psd'")
    bad = [] if loop.stable else targets.unstable(loop.spectral_radius)
    bad += targets.u_misses(pred.u_rms, controller.u_max)
    if loop.stable:
        for part in (targets.only("peak_sensitivity_db"), targets.without("peak_sensitivity_db")):
            if bad and not exhaustive:
                break
            bad += misses(loop, part, f) if part else []
    return TipTiltTuned(controller, pred, loop.spectral_radius, tuple(bad))


@dataclass(frozen=True, eq=False)
class TipTiltSpectrumDesign:
    """The co-designed two-axis spectrum DOB-LQR, how it was found, its analysis and its certificate.

    Attributes
    ----------
    tuned : TipTiltTuned
        Judged on the full frequency grid.
    analysis : CoupledLoopAnalysis
        :func:`~lqrdob_casadi.analysis.tiptilt.analyze_tip_tilt` of it (what ``lqrdob analyze`` prints).
    model : AugmentedModel
    evaluations : int
        Controllers judged by the search.
    certificate : LyapunovCertificate
    targets : Targets
        The coupled loop's targets (:func:`~lqrdob_casadi.synthesis.tiptilt_targets.targets_of`).
    """

    tuned: TipTiltTuned
    analysis: CoupledLoopAnalysis
    model: AugmentedModel
    evaluations: int
    certificate: LyapunovCertificate
    targets: Targets

    @property
    def controller(self) -> SpectrumDobLqr:
        return self.tuned.controller

    def summary(self) -> TipTiltSpectrumSummary:
        """What ``lqrdob design`` reports of it (``--json``: ``spectrum``)."""
        c, t, a = self.controller, self.tuned, self.analysis
        return TipTiltSpectrumSummary(
            **SpectrumWeights.of(c, self.model, self.evaluations, self.certificate),
            certificate_corners=len(self.certificate.spectral_radius),
            K=c.K,
            predicted_residual_rms=t.prediction.jitter.per_axis_rad,
            predicted_line_of_sight_rms=t.residual_rms,
            predicted_u_rms=t.prediction.u_rms,
            peak_sigma_sensitivity_db=a.peak_sigma_sensitivity_db,
            delay_margin_samples=tuple(m.delay_margin_samples for m in a.loop_at_a_time),
            meets_targets=t.feasible,
            violations=t.violations,
        )


@dataclass(frozen=True)
class TipTiltSpectrumSummary(SpectrumWeights):
    """The two-axis spectrum DOB-LQR in numbers: its weights (one pair for both axes) and certificate
    (:class:`~.design.SpectrumWeights`), gain ``K`` (2, nx) on the filtered state, each axis's and the
    line of sight's predicted residual (rad), each input's predicted rms (V), and the coupled loop's margins."""

    certificate_corners: int
    K: np.ndarray
    predicted_residual_rms: tuple[float, float]
    predicted_line_of_sight_rms: float
    predicted_u_rms: tuple[float, float]
    peak_sigma_sensitivity_db: float
    delay_margin_samples: tuple[float, ...]
    meets_targets: bool
    violations: tuple[str, ...]


def design_tip_tilt_spectrum(
    config: TipTiltConfig,
    scenario: Scenario | None = None,
    targets: Targets | None = None,
    *,
    line_settling: float | None = None,
    sensor: str | None = None,
    limit: bool = False,
) -> TipTiltSpectrumDesign:
    """Co-design the two-axis spectrum DOB-LQR for ``scenario`` (default the config's) within ``targets``.

    Parameters
    ----------
    config : TipTiltConfig
    scenario : Scenario, optional
        Its ``d`` spectrum (on each axis) and sensor noise are the observer's model and the residual's metric.
    targets : Targets, optional
        Default :func:`~lqrdob_casadi.synthesis.tiptilt_targets.targets_of` the config (its
        ``u_peak_sigmas``: each input's peak is taken as this many predicted rms, within ``u_max``).
    line_settling : float, optional
        Each line resonator's decay time constant, s (default the tip axis's ``[observer] line_settling``).
    sensor : str, optional
        ``"differenced"`` or ``"independent"`` on both axes, overriding what the noise says.
    limit : bool
        Search the two-axis jitter limit instead (the LQR's feedforward for the cancellation; the module).

    Raises
    ------
    ScenarioError
        When the scenario has no ``d`` spectrum or no sensor noise, or no weight pair meets the targets.
    """
    scenario = config.scenario if scenario is None else scenario
    if scenario is None:
        raise ScenarioError("the spectrum DOB-LQR needs a [scenario] with d of kind 'psd' and sensor noise")
    targets = targets_of(config) if targets is None else targets
    settling = config.tip.observer.line_settling if line_settling is None else line_settling
    if not (settling > 0 and np.isfinite(settling)):
        raise ScenarioError(f"line_settling must be a positive number of seconds; got {settling!r}")
    plant = config.plant
    model = augmented_model(plant, scenario, config.loop.Ts, settling=settling, sensor=sensor)
    coarse = default_frequencies(config.loop.Ts, ANALYSIS_POINTS, decades=ANALYSIS_DECADES)

    def at(rho: float, scale: float, K: np.ndarray, M: np.ndarray) -> TipTiltTuned:
        c = spectrum_dob_lqr(config, model, rho, scale, K=K, M=M, name=LIMIT_NAME if limit else NAME)
        if limit:
            c = dataclasses.replace(c, Dplus=-K[:, plant.nx :])
        return evaluate_tip_tilt(plant, c, scenario, targets, f=coarse, exhaustive=False)

    def cost(t: TipTiltTuned) -> float:
        return t.residual_rms if t.feasible else math.inf

    def least_missing(seen: list[TipTiltTuned]) -> TipTiltTuned:  # no rho met the targets at this scale
        return min(seen, key=lambda t: (len(t.violations), t.spectral_radius))

    searched = search_weight_pairs(model, at, cost, least_missing)
    found, count = searched
    if found is None:
        raise ScenarioError("no two-axis spectrum DOB-LQR meets the targets for this config")
    c = found.controller
    final = evaluate_tip_tilt(plant, c, scenario, targets)
    # The search holds the targets at the nominal coupling (each point costs a loop-at-a-time analysis);
    # the chosen controller is held to them at every corner of the coupling's uncertainty too, as the
    # paper observer's design is (synthesis/tiptilt.py), and a miss there is reported, not hidden.
    corner_misses = tuple(
        f"{m} (coupling {vertex_label(F)})"
        for F in coupling_corners(plant)[1:]
        for m in misses(loop_of(plant, c, F), targets)
    )
    final = dataclasses.replace(final, violations=final.violations + corner_misses)
    lines = tuple(float(f) for f, _ in getattr(scenario.d, "lines", ())) or (1.0, 10.0, 29.0, 100.0)
    analysis = analyze_tip_tilt(plant, c, scenario=scenario, lines_hz=lines)
    return TipTiltSpectrumDesign(final, analysis, model, count, certify_spectrum_loop(plant, c), targets)
