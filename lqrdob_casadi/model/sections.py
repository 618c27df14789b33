"""The validated sections of a config (:mod:`.config` parses them): the loop, the LQR and observer
choices, and the :class:`Config` that holds them with the axis, the reference model, the scenario
and the robustness spread."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..modes import LqrKind, ObserverMethod
from .axis import Axis, ReferenceModel
from .scenario import Scenario
from .scenario.spread import Spread

__all__ = ["Config", "LoopConfig", "LqrConfig", "ObserverConfig"]


SENSORS = ("state", "position", "differenced")  # [loop] sensors


@dataclass(frozen=True)
class LoopConfig:
    """How the controller runs: period ``Ts`` (s), actuator limit ``u_max`` (``inf``: none) and
    ``delay``, the samples between reading ``x`` and applying ``u`` (0: in the same interrupt;
    1: ``u`` is written at the next one, and the step predicts the state it will act on)."""

    Ts: float
    u_max: float = math.inf
    delay: int = 0
    x_max: tuple[float, ...] | None = None  # plausibility bound of the generated C, per state; None: the default
    # The range of the position |C1 x| (the mirror's stops) the generated C's bounds are computed from
    # (ccode/plausible.py); None: X_MAX_FACTOR times the reference model's range.
    position_max: float | None = None
    # What the controller reads: "state" (every state, the paper's assumption), "position" (C1 x
    # alone; the DOB-LQR runs a current estimator on it, lqrdob_casadi/controllers/position.py) or
    # "differenced" (C1 x alone, the speed its backward difference, controllers/differenced.py).
    sensors: str = "state"


@dataclass(frozen=True, eq=False)
class LqrConfig:
    """Step 2-3 choices: weights, the cost level ``gamma``, the LMI kind or a given gain."""

    method: LqrKind
    Q: np.ndarray
    R: np.ndarray
    gamma: float
    initial_error: object = "identity"
    K: np.ndarray | None = None
    robust: bool = True
    # Frequency-domain targets (TARGET_KEYS -> value): the design then chooses the scale on R (design/targets.py).
    targets: dict | None = None


@dataclass(frozen=True, eq=False)
class ObserverConfig:
    """Step 4 choices: bandwidth ``L B1`` (rad/s) or a given ``L``; ``gamma`` of eq. (37); with
    ``method = "spectrum"`` the spectrum DOB-LQR runs (its lines' estimates settle in ``line_settling`` s)."""

    method: ObserverMethod
    bandwidth: float
    gamma: float
    L: np.ndarray | None = None
    line_settling: float = 0.5  # s, each line resonator's decay time (method = spectrum)
    # False when the config left gamma to its default: an unmet default is not a promise the user asked for.
    gamma_asked: bool = True


@dataclass(frozen=True, eq=False)
class Config:
    """A validated configuration."""

    name: str
    axis: Axis
    ref: ReferenceModel
    loop: LoopConfig
    lqr: LqrConfig
    observer: ObserverConfig
    solver: str | None = None
    scenario: Scenario | None = None
    robustness: Spread | None = None
