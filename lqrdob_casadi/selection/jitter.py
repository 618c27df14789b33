"""The jitter comparison: every controller tuned by the one rule, then simulated on the same spectrum.

For each family of :data:`~lqrdob_casadi.tuning.registry.FAMILIES` the knob is tuned
(:func:`~lqrdob_casadi.tuning.rule.tune`); the config's DOB-LQR as designed and, on the paper's
axis, the paper's printed gains are added untuned, and the spectrum DOB-LQR
(:func:`~lqrdob_casadi.spectral.search.design_spectrum_dob`) co-designed. Each is simulated by
:func:`~lqrdob_casadi.analysis.simulate.simulate` with its own step on the same realization of the
scenario (same seeds), and the residual is measured after ``settle`` seconds.

The limit (:func:`~lqrdob_casadi.limits.limit.convex_limit`: the least record residual any
stabilising linear controller leaves within the same targets, at the scenario's ``line_drift``) is
computed on the same scenario and each row's residual is reported as a ratio to its ``achieved``.
The augmented LQG of :func:`~lqrdob_casadi.tuning.limit.jitter_limit` (the vibration-model LQG of
adaptive optics, its lines settling in ``[observer] line_settling``) is a row of its own,
``lqg-augmented``.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from .._json import OMIT_NONE
from ..controllers.base import Controller
from ..controllers.position import from_loop
from ..errors import ConfigError, ScenarioError
from ..limits.limit import ConvexLimit, convex_limit
from ..loop.targets import Targets
from ..model.config import Config, load_preset
from ..model.scenario import Scenario
from ..modes import Family
from ..spectral.search import SpectrumDesign, design_spectrum_dob, search_line_settling
from ..synthesis.matching import match_reference
from ..synthesis.pipeline import design
from ..tuning.limit import jitter_limit
from ..tuning.protocol import jitter_scenario, simulate_record
from ..tuning.registry import FAMILIES, family_of
from ..tuning.rule import Tuned, evaluate, tune
from ..tuning.two_knobs import tune_two_knobs

__all__ = ["DEFAULT_SETTLE", "JitterComparison", "JitterRow", "JitterRun", "compare_jitter", "jitter_scenario"]

DEFAULT_SETTLE = 2.0  # s discarded before the rms: the slowest closed-loop mode here has tau = 0.32 s

# Runs that are no tuning of a family: the config's DOB-LQR as designed, the paper's printed
# gains, the DOB-LQR on the spectrum's observer (co-designed, family dob-lqr) and the augmented
# LQG (the vibration-model LQG, a family of its own in the JSON).
DESIGNED, PRINTED, SPECTRUM, AUGMENTED = "designed", "printed", "spectrum", "lqg-augmented"


@dataclass(frozen=True, eq=False)
class JitterRun:
    """One controller of the comparison, tuned, analysed and simulated.

    Attributes
    ----------
    name, family : str
        ``family`` is a key of :data:`FAMILIES` for a tuned run, ``"designed"`` or ``"printed"``.
    tuned : Tuned
        Controller, margins on the full analysis grid, predicted jitter, verdict on the targets.
    t, z, u : arrays
        Sample times, position (rad) and computed control (V) after the settling time.
    residual_rms, u_rms, u_peak : float
        Simulated: rms of ``z`` (rad), rms and peak of ``u`` (V), after settling.
    """

    name: str
    family: Family | str
    tuned: Tuned
    t: np.ndarray
    z: np.ndarray
    u: np.ndarray
    residual_rms: float
    u_rms: float
    u_peak: float
    second: tuple[str, float | None] | None = None  # (name, value) of a two-knob row's second knob

    @property
    def json_family(self) -> str:
        """The JSON's family: the tuned family's, DOB-LQR's for the design, ``"printed"`` for the paper's
        gains, ``"lqg-augmented"`` for the augmented LQG."""
        if isinstance(self.family, Family):
            return self.family.value
        if self.family == AUGMENTED:
            return AUGMENTED
        return Family.DOB_LQR.value if self.family in (DESIGNED, SPECTRUM) else PRINTED

    @property
    def knob(self) -> float | None:
        return self.tuned.controller.knob

    def row(self, limit: float | None = None) -> JitterRow:
        """The JSON row; with ``limit`` (rad) its ``ratio_to_limit``, the simulated residual over it."""
        an, pred, c = self.tuned.analysis, self.tuned.prediction, self.tuned.controller
        return JitterRow(
            name=self.name,
            family=self.json_family,
            knob=c.knob,
            knob_name=c.knob_name,
            residual_rms=self.residual_rms,
            predicted_residual_rms=pred.residual_rms,
            predicted_parts=dict(pred.residual_parts),
            u_rms=self.u_rms,
            u_peak=self.u_peak,
            peak_sensitivity_db=an.peak_sensitivity_db,
            delay_margin_samples=an.delay_margin_samples,
            crossover_hz=an.crossover_hz,
            meets_targets=self.tuned.feasible,
            violations=self.tuned.violations,
            ratio_to_limit=None if limit is None else self.residual_rms / limit,
            knob2_name=None if self.second is None else self.second[0],
            knob2=None if self.second is None else self.second[1],
            predicted_record_rms=pred.record_rms,
        )


@dataclass(frozen=True)
class JitterRow:
    """A row of ``lqrdob jitter --json``: residuals in rad, controls in V, margins (a non-finite figure: null).

    ``family`` is the command-line name (``"pid"``, ``"dob-lqr"``), ``"printed"`` or ``"lqg-augmented"``;
    ``ratio_to_limit`` (left out without a limit) is the simulated residual over the limit's ``achieved``;
    ``knob2_name`` and ``knob2`` (left out of a one-knob row; ``knob2`` also when that knob is as designed)
    the second knob of a two-knob row; ``predicted_record_rms`` (left out where not computed) the
    protocol's record from rest predicted exactly, what the searched spectrum row is chosen by.
    """

    name: str
    family: str
    knob: float | None
    knob_name: str
    residual_rms: float
    predicted_residual_rms: float
    predicted_parts: dict
    u_rms: float
    u_peak: float
    peak_sensitivity_db: float
    delay_margin_samples: float
    crossover_hz: float | None
    meets_targets: bool
    violations: tuple[str, ...]
    ratio_to_limit: float | None = field(default=None, metadata=OMIT_NONE)
    knob2_name: str | None = field(default=None, metadata=OMIT_NONE)
    knob2: float | None = field(default=None, metadata=OMIT_NONE)
    predicted_record_rms: float | None = field(default=None, metadata=OMIT_NONE)


@dataclass(frozen=True, eq=False)
class JitterComparison:
    """Every run, the scenario they shared, the targets, the limit (or None) and the time it all took (s)."""

    runs: tuple[JitterRun, ...]
    scenario: Scenario
    targets: Targets
    settle: float
    wall_s: float
    limit: ConvexLimit | None = None
    limit_note: str | None = None  # why there is no limit, when there is none
    augmented_note: str | None = None  # why there is no augmented-LQG row, when there is none
    spectrum_note: str | None = None  # why there is no spectrum DOB-LQR row, when there is none
    spectrum: SpectrumDesign | None = None  # how the spectrum DOB-LQR row was designed

    def rows(self) -> list[JitterRow]:
        """Every run's JSON row, with its ratio to the limit when there is one."""
        lim = None if self.limit is None else self.limit.residual_rms
        return [r.row(lim) for r in self.runs]

    def best_tuned(self) -> JitterRun:
        """The tuned run with the least simulated residual among those that meet the targets."""
        ok = [r for r in self.runs if isinstance(r.family, Family) and r.tuned.feasible]
        return min(ok or self.runs, key=lambda r: r.residual_rms)


def _printed(config: Config):
    """The paper's printed K and L on this config's loop, or None when the axis is not the paper's."""
    pp = load_preset("paper-printed")
    same = all(np.array_equal(getattr(pp.axis, m), getattr(config.axis, m)) for m in ("A1", "B1"))
    if not same:
        return None
    K1, K2 = match_reference(config.axis, config.ref)
    ctrl = from_loop(config.axis, config.ref, K1, K2, pp.lqr.K, pp.observer.L, config.loop)
    return ctrl.named("DOB-LQR (printed gains)", None)


def compare_jitter(
    config: Config,
    *,
    duration: float | None = None,
    seed: int | None = None,
    settle: float = DEFAULT_SETTLE,
    targets: Targets | None = None,
    families: tuple[Family, ...] = tuple(FAMILIES),
    limit: bool = True,
    two_knobs: bool = False,
    progress=None,
) -> JitterComparison:
    """Tune every family, add the designed (and printed) DOB-LQR, simulate all, measure the residual.

    With ``limit`` the convex limit (:mod:`~lqrdob_casadi.limits`) and the augmented-LQG row
    (:mod:`~lqrdob_casadi.tuning.limit`) are computed too;
    with ``two_knobs`` each family is tuned again over its two natural knobs
    (:mod:`~lqrdob_casadi.tuning.two_knobs`), a row ``"<family> (2 knobs)"`` after the one-knob rows.
    ``progress``, if given, is called as ``progress(done, total)`` after each family is tuned, each
    controller simulated and the limit computed (``total`` counts them all).
    """
    t0 = time.perf_counter()
    if config.loop.fraction:  # the limit and the noise model hold whole samples: refuse before any tuning
        raise ConfigError(
            f"[loop] delay must be 0 or 1 (whole samples) for the jitter comparison; got {config.loop.latency:g}"
        )
    targets = Targets() if targets is None else targets
    scenario = jitter_scenario(config, duration=duration, seed=seed)
    d = design(config)
    printed = _printed(config)
    total = 2 * len(families) * (1 + two_knobs) + 4 + (printed is not None) + 3 * bool(limit)
    step = 0

    def advance():
        nonlocal step
        step += 1
        if progress is not None:
            progress(step, total)

    entries: list[tuple[str, Family | str, Controller, tuple[str, float | None] | None]] = []
    for fam in map(family_of, families):
        tuned = tune(fam, config, K=d.K, L=d.L, scenario=scenario, targets=targets)
        entries.append((f"{fam.label} (tuned)", fam, tuned.controller, None))
        advance()
    for fam in map(family_of, families if two_knobs else ()):
        two = tune_two_knobs(fam, config, K=d.K, L=d.L, scenario=scenario, targets=targets)
        entries.append((f"{fam.label} (2 knobs)", fam, two.tuned.controller, (two.knob2_name, two.knob2)))
        advance()
    # As designed: with [lqr] targets the design chose its own R scale (synthesis/targets.py), else 1.
    rho = float(d.weighting.rho) if d.weighting is not None else 1.0
    entries.append(("DOB-LQR (as designed)", DESIGNED, d.controller.named("DOB-LQR (as designed)", rho), None))
    if printed is not None:
        entries.append((printed.name, PRINTED, printed, None))
    # The paper's structure on the spectrum's observer, co-designed by the limit's own search.
    spectrum_note, spec = None, None
    try:
        spec = design_spectrum_dob(config, scenario, targets)
        entries.append((spec.controller.name, SPECTRUM, spec.controller, None))
        # Its line width searched by the protocol (and the drift): the structure at the limit.
        searched, _ = search_line_settling(config, scenario, targets, settle=settle, drift=scenario.line_drift)
        label = f"DOB-LQR (spectrum, line_settling {_settling_text(searched.model)} s)"
        entries.append((label, SPECTRUM, dataclasses.replace(searched.controller, name=label), None))
    except (ScenarioError, np.linalg.LinAlgError) as e:  # a scenario it does not model (no noise): the rest stands
        spectrum_note = str(e)
        total -= 2 if spec is None else 1
    advance()
    augmented_note = None if limit else "not asked for"
    if limit:  # the vibration-model LQG of adaptive optics, searched by the same rule
        try:
            aug = jitter_limit(config, scenario, targets)
            label = f"LQG, augmented (lines settle in {aug.model.settling:g} s)"
            entries.append((label, AUGMENTED, dataclasses.replace(aug.controller, name=label), None))
        except (ScenarioError, np.linalg.LinAlgError) as e:  # a floor it does not model: the rest stands
            augmented_note = str(e)
            total -= 1
        advance()
    runs = []
    for name, kind, ctrl, second in entries:
        # The reported margins on the analysis' full grid (as `lqrdob analyze` reports them).
        full = evaluate(config.axis, ctrl, scenario, targets, frequencies=_full_grid(ctrl.Ts))
        t, z, u = simulate_record(config, ctrl, scenario, settle)
        runs.append(
            JitterRun(
                name,
                kind,
                full,
                t,
                z,
                u,
                float(np.sqrt(np.mean(z**2))),
                float(np.sqrt(np.mean(u**2))),
                float(np.max(np.abs(u))),
                second,
            )
        )
        advance()
    lim: ConvexLimit | None = None
    note = None if limit else "not asked for"
    if limit:
        try:
            lim = convex_limit(config, scenario, targets, settle=settle, drift=scenario.line_drift)
        except (ScenarioError, np.linalg.LinAlgError) as e:  # a scenario the limit does not model: the table stands
            note = str(e)
    if lim is not None:
        # Simulated on the same realization as the rows, so its prediction is checked like theirs.
        _, z, _ = simulate_record(config, lim.controller, scenario, settle)
        lim = dataclasses.replace(lim, simulated_residual_rms=float(np.sqrt(np.mean(z**2))), simulated_z=z)
    if limit:
        advance()
    return JitterComparison(
        tuple(runs),
        scenario,
        targets,
        float(settle),
        time.perf_counter() - t0,
        lim,
        note,
        augmented_note,
        spectrum_note,
        spec,
    )


def _settling_text(model) -> str:
    """The searched line width: one ``line_settling``, or each line's.

    ``1e+06/30/1e+06`` without a drift, ``8.8/0.91/0.51`` with one.
    """
    if model.damping is None and len(set(model.line_settlings)) <= 1:
        return f"{model.settling:g}"
    return "/".join(f"{t:.2g}" for t in model.line_settlings)


def _full_grid(Ts: float) -> np.ndarray:
    from ..loop.frequency import default_frequencies

    return default_frequencies(Ts)
