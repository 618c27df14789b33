"""The ``[scenario]`` of a config: its signals, the vibration spectra and the plant's spread.

``from lqrdob_casadi.model.scenario import Scenario, parse_scenario`` reads as before the split:
this package re-exports the signals (:mod:`.signals`) and the parser (:mod:`.parse`).
"""

from .parse import DISTURBANCE_KINDS, REFERENCE_KINDS, UNCERTAINTY_KINDS, paper_scenario, parse_scenario, sine_frequency
from .signals import (
    Constant,
    Exp,
    FrequencyKeyWarning,
    PerInput,
    Ramp,
    Scenario,
    Signal,
    Sine,
    Step,
    Switching,
    Table,
    Zero,
)

__all__ = [
    "DISTURBANCE_KINDS",
    "REFERENCE_KINDS",
    "UNCERTAINTY_KINDS",
    "Constant",
    "Exp",
    "FrequencyKeyWarning",
    "PerInput",
    "Ramp",
    "Scenario",
    "Signal",
    "Sine",
    "Step",
    "Switching",
    "Table",
    "Zero",
    "paper_scenario",
    "parse_scenario",
    "sine_frequency",
]
