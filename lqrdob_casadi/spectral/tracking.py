"""The tracking DOB-LQR designed: the spectrum DOB-LQR's schedule over the lines' range, and its certificates.

``[observer] method = "spectrum"``, ``line_tracking = true``, ``line_drift = 0.05``: the spectrum
DOB-LQR is co-designed at the nominal lines (:func:`~lqrdob_casadi.spectral.search.design_spectrum_dob`,
one resonator a line settling in ``line_settling``), and at each point ``x_i`` of a uniform grid over
``+-line_drift`` its observer is designed again for the lines moved to ``(1 + x_i) f``
(:func:`~lqrdob_casadi.spectral.drift.drifted`) at the same two weights: ``Phi_a(x_i)``, the Kalman gain
``M(x_i)``, the cancellation row ``Dplus(x_i)``. The step (:mod:`lqrdob_casadi.controllers.tracking`)
interpolates that table at its estimate of the lines' offset.

Certificates (:class:`TrackingDesign`): the schedule's common Lyapunov matrix over the whole range
(:func:`~lqrdob_casadi.spectral.schedule.certify_schedule`), and the rule's targets (peak ``|S|``,
delay margin, actuator budget) on the loop frozen at every point of the grid, each with the lines at
that point (:func:`~lqrdob_casadi.tuning.rule.evaluate` on the drifted scenario).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..controllers.spectrum import SpectrumDobLqr, cancellation_row
from ..controllers.tracking import MAX_PHASE_ADVANCE, TrackingDobLqr
from ..errors import ConfigError, ScenarioError
from ..loop.frequency import default_frequencies
from ..loop.targets import Targets
from ..model.augmented import augmented_model, filter_gain
from ..model.config import Config
from ..model.scenario import Scenario
from ..model.scenario.spectrum import spectral_sources
from ..tuning.rule import Tuned, evaluate
from .drift import drifted
from .schedule import ScheduleCertificate, certify_schedule
from .search import SpectrumDesign, SpectrumSummary, design_spectrum_dob

__all__ = [
    "TRACKING_POINTS",
    "TRACKING_SETTLING",
    "TRACKING_TIME",
    "TrackingDesign",
    "TrackingSummary",
    "design_tracking_dob",
    "tracking_dob_lqr",
]

TRACKING_POINTS = 11  # the table's grid over +-line_drift (1 % apart at 5 %)
RATE_MARGIN = 0.5  # the schedule's slew limit, a fraction of the rate its certificate holds for
TRACKING_TIME = 0.2  # s: the lag-one products' averaging time (doubly smoothed: no lag in a ramp)
LINE_FLOOR = 0.01  # a line counts in the estimate above this fraction of the weakest line's amplitude
NAME = "DOB-LQR (spectrum, tracking)"
# s: the line models' decay time of the tracking row of `lqrdob jitter --drift`: the narrowest of those
# tried (0.5, 1, 2, 5, 10, 20, 100 s) whose schedule has a common Lyapunov matrix, so its estimate may
# move at any rate (docs/jitter.md, "Lines that move").
TRACKING_SETTLING = 10.0


@dataclass(frozen=True, eq=False)
class TrackingDesign:
    """The tracking DOB-LQR, the nominal design it extends, and its certificates.

    Attributes
    ----------
    controller : TrackingDobLqr
    nominal : SpectrumDesign
        The co-designed spectrum DOB-LQR at the nominal lines (its weights are the table's).
    certificate : ScheduleCertificate
        The common Lyapunov matrix over the range.
    grid_points : tuple of Tuned
        The loop frozen at each point of the grid, judged on the lines at that point.
    """

    controller: TrackingDobLqr
    nominal: SpectrumDesign
    certificate: ScheduleCertificate
    grid_points: tuple[Tuned, ...]

    @property
    def tuned(self) -> Tuned:
        """The loop frozen at the nominal lines (the grid's middle point), judged on them."""
        return self.grid_points[len(self.grid_points) // 2]

    @property
    def evaluations(self) -> int:
        return self.nominal.evaluations

    @property
    def model(self):
        return self.nominal.model

    def summary(self) -> TrackingSummary:
        """What ``lqrdob design`` reports of it (``--json``: ``spectrum``): the nominal design's numbers,
        its certificates over the range, and the worst margins over the grid."""
        base = self.nominal.summary()
        fields = {f.name: getattr(base, f.name) for f in dataclasses.fields(base)}
        fields.update(certificate_holds=self.certificate.holds, meets_targets=self.meets_targets)
        return TrackingSummary(
            **fields,
            line_drift=self.controller.drift,
            grid=tuple(float(x) for x in self.controller.grid),
            schedule_bound=max(self.certificate.bound.values()),  # inf: no common P, the slow-variation bound holds
            worst_peak_sensitivity_db=max(t.analysis.peak_sensitivity_db for t in self.grid_points),
            worst_delay_margin_samples=min(t.analysis.delay_margin_samples for t in self.grid_points),
            tracking_time=-self.controller.Ts / math.log(self.controller.forgetting),
            max_rate_pct_per_s=100 * self.controller.max_rate / self.controller.Ts,
        )

    @property
    def meets_targets(self) -> bool:
        """The targets at every point of the grid."""
        return all(t.feasible for t in self.grid_points)

    @property
    def holds(self) -> bool:
        """Certified over the range and within the targets at every grid point."""
        return self.certificate.holds and self.meets_targets


@dataclass(frozen=True)
class TrackingSummary(SpectrumSummary):
    """:class:`~lqrdob_casadi.spectral.search.SpectrumSummary` of the nominal design, with the
    schedule's range and grid (fractions), the certificate's bound on ``sup ||A(x)||_P`` (< 1), the
    worst margins over the grid, the frequency estimate's averaging time (s) and the schedule's slew
    limit (%/s, half the certified rate; ``inf``: a common Lyapunov matrix, any rate)."""

    line_drift: float
    grid: tuple[float, ...]
    schedule_bound: float
    worst_peak_sensitivity_db: float
    worst_delay_margin_samples: float
    tracking_time: float
    max_rate_pct_per_s: float


def _lines(config: Config, scenario: Scenario, settlings: tuple[float, ...]) -> np.ndarray:
    """Per modelled line ``(first state in xa, frequency Hz, output gain c, rms)``, in the augmented model's order."""
    ax = config.axis
    out, i = [], ax.nx
    tau = iter(settlings)
    for which in ("d", "w"):
        for spec, _ in spectral_sources(scenario, ax.nw, which):
            for f, rms in spec.lines:
                if rms <= 0:
                    continue
                out.append((i, f, rms * 2 / math.sqrt(next(tau)), rms))  # c = rms sqrt(4 zeta w), zeta w = 1 / tau
                i += 2
            if spec.floor > 0:
                i += 2
    return np.array(out, dtype=float).reshape(-1, 4)


def power_floor(rms: np.ndarray, fraction: float = LINE_FLOOR) -> np.ndarray:
    """Each line's floor on its lag-one power ``D_l``: the power of a line ``fraction`` of the weakest
    configured line's amplitude, ``(fraction sqrt(2) min rms)^2`` (V^2), the same for every line.

    The phasor is scaled so that ``|z|`` is its line's amplitude in V (``c = rms sqrt(4 zeta w)`` is
    the resonator's output gain), so ``D_l``, the smoothed ``Re z_k conj(z_k-1) = |z|^2 cos(w Ts)``, is
    the amplitude squared of what the resonator holds (``cos(w Ts) >= 0.97`` below ``fs / 25``). A line
    a hundredth of the weakest the scenario declares is not one the design was asked to track (on
    paper-jitter, 1.4e-6 V against the 3 Hz line's 1.4e-4 V: 2e-12 V^2). What lies below it without
    any line is what the high-pass leaves of a constant disturbance's deflection: it decays (by
    ``exp(-2 t / line_tracking_time)`` in power once the deflection settles; under 0.2 V on
    paper-jitter it is below 2e-12 V^2 0.75 s after the disturbance appears), turns at no frequency in
    particular, and Brown's ``2 R1 - R2`` makes it of either sign while it decays. Counted, its angles
    threw the schedule between the range's edges. A smaller floor only delays the crossing (by the
    logarithm), a larger one would drop the weakest line. One number for all lines, not each line's own
    fraction, because what it screens out does not scale with a line's configured amplitude.

    It is no noise floor: sensor noise alone drives each resonator's estimate to a power that may be
    above it (on paper-jitter's noise, of order 1e-5 V^2 on the 29 Hz model), so with noise and no line
    the estimate follows the noise.
    """
    return np.full(rms.size, (fraction * math.sqrt(2) * float(np.min(rms))) ** 2)


def tracking_dob_lqr(
    config: Config,
    nominal: SpectrumDobLqr,
    scenario: Scenario,
    *,
    drift: float,
    settlings: tuple[float, ...],
    points: int = TRACKING_POINTS,
    tracking_time: float = TRACKING_TIME,
) -> TrackingDobLqr:
    """The :class:`TrackingDobLqr` that extends ``nominal`` (one resonator a line) over ``+-drift``.

    ``settlings``: each modelled line's decay time, s, in the scenario's order (the nominal model's
    ``line_settlings``), kept at every point of the table."""
    if not 0 < drift < 0.5:
        raise ConfigError(f"[observer] line_drift must be a fraction in (0, 0.5); got {drift!r}")
    if points < 3 or points % 2 == 0:
        raise ConfigError(
            f"the tracking table needs an odd number of points >= 3 (the nominal in the middle); got {points}"
        )
    lines, rms = np.hsplit(_lines(config, scenario, settlings), [3])
    if lines.shape[0] == 0:
        raise ScenarioError("line_tracking needs vibration lines in [scenario] d or w of kind 'psd'; there are none")
    fastest = 2 * math.pi * float(lines[:, 1].max()) * (1 + drift) * config.loop.Ts
    if fastest > MAX_PHASE_ADVANCE:
        raise ScenarioError(
            f"line_tracking estimates each line's phase advance a sample; the {lines[:, 1].max():g} Hz line "
            f"moved by +{100 * drift:g} % turns {fastest:.3g} rad a sample, above {MAX_PHASE_ADVANCE} "
            f"(lines below {MAX_PHASE_ADVANCE / (2 * math.pi * config.loop.Ts * (1 + drift)):.4g} Hz)"
        )
    grid = np.linspace(-drift, drift, points)
    Phis, Ms, Ds = [], [], []
    for x in grid:
        # Each line keeps its own width where it moved (drifted's f (1 + x), the same float).
        taus = dict(zip((f * (1.0 + float(x)) for f in lines[:, 1]), settlings, strict=True))
        model = augmented_model(config.axis, drifted(scenario, float(x)), config.loop.Ts, line_settling=taus)
        if model.Phi.shape != nominal.Phi.shape:
            raise ScenarioError("the tracking table's models differ in size from the nominal one")
        Phis.append(model.Phi)
        Ms.append(filter_gain(model, nominal.scale))
        Ds.append(cancellation_row(model.Phi, model.Gamma, config.axis.nx))
    return TrackingDobLqr(
        NAME,
        nominal.Ts,
        nominal.u_max,
        nominal.delay,
        nominal.nx,
        nominal.knob,
        nominal.knob_name,
        nominal=nominal,
        grid=grid,
        Phi_table=np.stack(Phis),
        M_table=np.stack(Ms),
        Dplus_table=np.stack(Ds),
        lines=lines,
        forgetting=math.exp(-config.loop.Ts / tracking_time),
        power_floor=power_floor(rms[:, 0]),
        reference=nominal.reference,
    )


def design_tracking_dob(
    config: Config,
    scenario: Scenario | None = None,
    targets: Targets | None = None,
    *,
    drift: float | None = None,
    settling: float | None = None,
    nominal: SpectrumDesign | None = None,
    settle: float | None = None,
) -> TrackingDesign:
    """Co-design the spectrum DOB-LQR at the nominal lines, schedule it over the range, certify it.

    ``drift`` and ``settling`` default to the config's ``[observer] line_drift`` and ``line_settling``;
    ``nominal``, if given, is the co-designed spectrum DOB-LQR to extend (one resonator a line);
    ``settle`` (s): co-design it for the protocol's record after ``settle`` s from rest.
    """
    targets = Targets() if targets is None else targets
    scenario = config.scenario if scenario is None else scenario
    if scenario is None:
        raise ScenarioError("the tracking DOB-LQR needs a [scenario] with d or w of kind 'psd' and sensor noise")
    drift = config.observer.line_drift if drift is None else drift
    settling = config.observer.line_settling if settling is None else settling
    if nominal is None:
        nominal = design_spectrum_dob(config, scenario, targets, line_settling=settling, settle=settle)
    if nominal.model.damping is not None:
        raise ConfigError(
            "line_tracking extends a spectrum DOB-LQR with one resonator a line, not one modelled across a drift"
        )
    c = tracking_dob_lqr(config, nominal.controller, scenario, drift=drift, settlings=nominal.model.line_settlings)
    f = default_frequencies(config.loop.Ts)
    frozen = tuple(
        evaluate(config.axis, c.frozen(float(x)), drifted(scenario, float(x)), targets, frequencies=f) for x in c.grid
    )
    # The schedule slews at half the rate its certificate holds for (any rate with a common Lyapunov matrix).
    cert = certify_schedule(config.axis, c)
    c = dataclasses.replace(c, max_rate=RATE_MARGIN * cert.certified_rate)
    return TrackingDesign(c, nominal, cert.with_slew(c.max_rate), frozen)
