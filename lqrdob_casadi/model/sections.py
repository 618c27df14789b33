"""The validated sections of a config (:mod:`.config` parses them): the loop, the LQR and observer
choices, and the :class:`Config` that holds them with the axis, the reference model, the scenario
and the robustness spread."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import _validate as v
from ..errors import ConfigError
from ..modes import LqrKind, ObserverMethod
from .axis import Axis, ReferenceModel
from .scenario import Scenario
from .scenario.noise import is_position_speed
from .scenario.spread import Spread

__all__ = ["Config", "LoopConfig", "LqrConfig", "ObserverConfig", "check_sensors", "line_tracking"]


SENSORS = ("state", "position", "differenced")  # [loop] sensors


@dataclass(frozen=True)
class LoopConfig:
    """How the controller runs: period ``Ts`` (s), actuator limit ``u_max`` (``inf``: none) and
    the latency ``[loop] delay = delay + fraction`` samples between reading ``x`` and applying ``u``.

    ``delay`` is the whole part the controller holds in its state (0: ``u`` in the same interrupt;
    1: ``u`` is written at the next one, and the step predicts the state it will act on);
    ``fraction`` (``[0, 1]``, 1 only for a latency of 2) is when, into the sample, the output is
    written: the plant's hold switches to it ``fraction * Ts`` after ``t_k`` (model/sampling.py).
    """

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
    fraction: float = 0.0

    @property
    def latency(self) -> int | float:
        """``[loop] delay`` as written: ``delay + fraction`` samples (an ``int`` when whole)."""
        return self.delay if self.fraction == 0.0 else self.delay + self.fraction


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
    # Frequency-domain targets (TARGET_KEYS -> value): the design then chooses the scale on R (synthesis/targets.py).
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
    # method = spectrum: schedule the line models on each line's estimated frequency over +-line_drift.
    line_tracking: bool = False
    line_drift: float = 0.05
    # False when the config left gamma to its default: an unmet default is not a promise the user asked for.
    gamma_asked: bool = True


def line_tracking(sec: dict, method: ObserverMethod) -> tuple[bool, float]:
    """``[observer] line_tracking`` and ``line_drift`` (the range it covers), for ``method = "spectrum"`` only."""
    tracking = v.get(sec, "observer", "line_tracking", bool, False)
    drift = v.get(sec, "observer", "line_drift", float, 0.05)
    for key in ("line_tracking", "line_drift"):
        if key in sec and method is not ObserverMethod.SPECTRUM:
            raise ConfigError(f"[observer] {key} is for method = 'spectrum'; got method = {method.value!r}")
    if "line_drift" in sec and not tracking:
        raise ConfigError("[observer] line_drift is the range line_tracking covers; set line_tracking = true to use it")
    if not 0 < drift < 0.5:
        raise ConfigError(f"[observer] line_drift must be a fraction in (0, 0.5) (the tracked range); got {drift!r}")
    return tracking, drift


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

    @property
    def plant(self) -> Axis:
        """The plant the design drives: this axis (a tip-tilt config's is both axes, coupled)."""
        return self.axis

    @property
    def axes(self) -> tuple[Config]:
        """The config of each axis: this one (a tip-tilt config's are its tip and tilt configs)."""
        return (self,)


def check_sensors(loop: LoopConfig, ax: Axis, scenario: Scenario | None) -> None:
    """``[loop] sensors = "differenced"``: an axis with a speed to difference, and a scenario that agrees.

    The step differences the position, so the speed it sees carries the position's noise
    differenced, whatever the scenario says of a speed sensor; a scenario whose speed has a sensor
    of its own (``noise.speed = "independent"`` declared, or guessed from noise whose speed std is
    not the difference's) describes another loop, and every noise figure drawn from it (the jitter
    prediction, the limit, the tuning rules) would disagree with the step. Refused, naming both keys.
    """
    if loop.sensors != "differenced":
        return
    if not is_position_speed(ax.A1, ax.B1, ax.C1):
        raise ConfigError(
            f"[loop] sensors = 'differenced' feeds the step the position and its backward difference as the "
            f"speed, so it needs a position/speed axis (C1 = [1, 0], x1' = x2); this axis has {ax.nx} states "
            "(a lag state cannot be differenced from the position): use 'position', which estimates them"
        )
    if scenario is None:
        return
    noise = scenario.sensor_noise(loop.Ts, ax.A1, ax.B1, ax.C1)
    if not noise.differenced and (noise.declared or any(s > 0 for s in noise.std)):
        how = "says" if noise.declared else "is guessed from noise.std (the speed's std is not sqrt(2) std_pos / Ts):"
        raise ConfigError(
            f"[loop] sensors = 'differenced' differences the position into the speed, but [scenario] noise.speed "
            f"{how} 'independent', a speed sensor of its own: set noise.speed = 'differenced' (the speed's std is "
            "then sqrt(2) std_pos / Ts), or use [loop] sensors = 'state' for a measured speed"
        )
