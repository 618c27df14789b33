"""A controller from a config and a family: what ``--controller NAME [--knob V]`` runs.

One constructor for every command (``simulate``, ``analyze``, ``robust``, ``codegen``) and for the
API's ``competitor``: the family's :func:`~lqrdob_casadi.tuning.registry.build` with the
config's loop, its knob given or tuned by the rule, DOB-LQR without a knob the config's own design.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

from ..controllers.base import Controller
from ..errors import ConfigError, ScenarioError
from ..model.axis import Axis
from ..model.config import Config
from ..modes import Family
from ..synthesis.pipeline import Design
from ..synthesis.pipeline import design as make_design
from ..tuning.knob_default import filter_noise, tune_for_margins
from ..tuning.registry import build, family_of
from ..tuning.rule import tune
from .jitter import jitter_scenario
from .runs import Designed, designed

__all__ = ["Choice", "choose"]


@dataclass(frozen=True, eq=False)
class Choice:
    """A controller chosen for a config, and how its knob was chosen.

    Attributes
    ----------
    config : Config
    controller : Controller
    tuned_by : str
        ``""`` (the knob was given, or DOB-LQR as designed), ``"jitter"`` (tuned on the scenario's
        spectrum), ``"margins"`` (no spectrum: :mod:`lqrdob_casadi.tuning.knob_default`) or
        ``"spectrum"`` (the spectrum DOB-LQR of ``[observer] method = "spectrum"``, co-designed).
    designed : Designed or None
        What the config designs, when ``controller`` is what it runs (DOB-LQR without a knob).
    """

    config: Config
    controller: Controller
    tuned_by: str = ""
    designed: Designed | None = None

    @property
    def name(self) -> str:
        return self.config.name

    @property
    def axis(self) -> Axis:
        return self.config.axis

    @property
    def family(self) -> str:
        """The family's label: ``"DOB-LQR"``, ``"PID"``, ``"ADRC"`` or ``"LQG"``."""
        return self.controller.family.label

    @property
    def knob(self) -> float | None:
        return self.controller.knob

    @property
    def knob_name(self) -> str:
        return self.controller.knob_name


def choose(
    config: Config, family: Family | str = Family.DOB_LQR, *, knob: float | None = None, design: Design | None = None
) -> Choice:
    """The controller of ``family`` for ``config``: ``lqrdob <command> --controller NAME [--knob V]``.

    Parameters
    ----------
    config : Config
    family : Family or str
        ``"dob-lqr"`` (default), ``"pid"``, ``"adrc"`` or ``"lqg"`` (or the label, ``"PID"``).
    knob : float, optional
        The family's one knob (:data:`lqrdob_casadi.tuning.registry.FAMILIES`). Without it a
        competitor is tuned by the jitter comparison's rule on the config's spectral scenario
        (:func:`lqrdob_casadi.tuning.rule.tune`), or, when the scenario has no spectrum, is the
        most aggressive knob that keeps peak |S| <= 6 dB and a delay margin >= 1 sample
        (:func:`lqrdob_casadi.tuning.knob_default.tune_for_margins`); DOB-LQR is the config's own design
        (with ``[observer] method = "spectrum"`` the spectrum DOB-LQR, co-designed on the scenario).
    design : Design, optional
        ``design(config)``, if already made (its ``K`` and ``L`` are what LQG and DOB-LQR share).

    Raises
    ------
    ConfigError
        For an unknown family or a knob that is not a positive finite number.
    """
    fam = family_of(family, what="--controller")
    if knob is not None and (isinstance(knob, bool) or not (math.isfinite(knob) and knob > 0)):
        raise ConfigError(f"--knob must be a positive finite number (the family's knob); got {knob!r}")
    d = make_design(config) if design is None else design
    if knob is not None:
        return Choice(config, build(fam, config, float(knob), K=d.K, L=d.L, noise_std=filter_noise(config, fam)))
    if fam is Family.DOB_LQR:  # what the config's [observer] method names, as every path runs it
        runs = designed(config, design=d)
        return Choice(config, runs.controller, runs.tuned_by, runs)
    try:
        scenario = jitter_scenario(config)
    except ScenarioError:
        scenario = None  # no spectrum to tune on (the paper's d = sin t): the margin rule instead
    if scenario is None:
        by_margins = tune_for_margins(fam, config, K=d.K, L=d.L)
        if not by_margins.feasible:
            warnings.warn(
                f"no {fam.label} knob meets peak |S| <= 6 dB and delay margin >= 1 sample; taking the nearest",
                stacklevel=2,
            )
        return Choice(config, by_margins.controller, "margins")
    tuned = tune(fam, config, K=d.K, L=d.L, scenario=scenario)
    if not tuned.feasible:
        warnings.warn(
            f"no {fam.label} knob meets the jitter targets; generating the nearest ({'; '.join(tuned.violations)})",
            stacklevel=2,
        )
    return Choice(config, tuned.controller, "jitter")
