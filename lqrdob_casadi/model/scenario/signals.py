"""The scenario's signals and the validated :class:`Scenario`: what the simulated axis is asked to do and suffers.

Parsed from the ``[scenario]`` table by :mod:`.parse`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .noise import SensorNoise, is_position_speed, sensor_noise

__all__ = [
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
]


class Signal:
    """A scalar signal of time; subclasses are frozen dataclasses with a ``kind``."""

    kind: ClassVar[str]

    def __call__(self, t) -> np.ndarray:
        """The signal at the times ``t`` (s), an array of the same shape."""
        raise NotImplementedError


@dataclass(frozen=True)
class PerInput(Signal):
    """One signal per input of a plant with several (a tip-tilt mirror: tip's, then tilt's).

    Its values have one more axis than the times, the last, an entry per input; the simulator
    (:func:`lqrdob_casadi.analysis.sample.per_input`) reads it so, where a scalar signal drives every
    input alike. Built in code (a step on one axis), not parsed from a config.
    """

    signals: tuple[Signal, ...]
    kind: ClassVar[str] = "per_input"

    def __call__(self, t) -> np.ndarray:
        return np.stack([s(t) for s in self.signals], axis=-1)


@dataclass(frozen=True)
class Zero(Signal):
    """``0``."""

    kind: ClassVar[str] = "zero"

    def __call__(self, t):
        return np.zeros(np.shape(t))


@dataclass(frozen=True)
class Constant(Signal):
    """``value``."""

    value: float
    kind: ClassVar[str] = "constant"

    def __call__(self, t):
        return np.full(np.shape(t), self.value)


@dataclass(frozen=True)
class Step(Signal):
    """``amplitude`` for ``t >= time``, 0 before."""

    amplitude: float = 1.0
    time: float = 0.0
    kind: ClassVar[str] = "step"

    def __call__(self, t):
        return np.where(np.asarray(t) >= self.time, self.amplitude, 0.0)


class FrequencyKeyWarning(FutureWarning):
    """A sine written with the old, ambiguous ``frequency`` key (rad/s): write ``omega`` or ``frequency_hz``."""


@dataclass(frozen=True)
class Sine(Signal):
    """``amplitude sin(frequency t + phase)``; ``frequency`` in rad/s (``frequency_hz`` in Hz), phase in rad.

    A config writes ``frequency_hz`` (Hz, like every other frequency the user gives) or ``omega``
    (rad/s, for the paper's ``sin t``); :func:`sine_frequency` turns either into ``frequency``.
    """

    amplitude: float = 1.0
    frequency: float = 1.0
    phase: float = 0.0
    kind: ClassVar[str] = "sine"

    @property
    def frequency_hz(self) -> float:
        return self.frequency / (2.0 * math.pi)

    def __call__(self, t):
        return self.amplitude * np.sin(self.frequency * np.asarray(t) + self.phase)


@dataclass(frozen=True)
class Ramp(Signal):
    """``slope (t - time)`` for ``t >= time``, 0 before."""

    slope: float = 1.0
    time: float = 0.0
    kind: ClassVar[str] = "ramp"

    def __call__(self, t):
        return self.slope * np.maximum(np.asarray(t) - self.time, 0.0)


@dataclass(frozen=True)
class Table(Signal):
    """Samples ``(t, value)`` interpolated linearly; the end values hold outside ``[t[0], t[-1]]``."""

    t: tuple[float, ...]
    value: tuple[float, ...]
    kind: ClassVar[str] = "table"

    def __call__(self, t):
        return np.interp(np.asarray(t, dtype=float), self.t, self.value)


@dataclass(frozen=True)
class Exp(Signal):
    """``amplitude exp(-rate t)``, rate in 1/s."""

    amplitude: float = 1.0
    rate: float = 1.0
    kind: ClassVar[str] = "exp"

    def __call__(self, t):
        return self.amplitude * np.exp(-self.rate * np.asarray(t))


@dataclass(frozen=True)
class Switching(Signal):
    """The worst-case sign of a norm-bounded uncertainty: a square wave of ``period`` s.

    ``sign`` on the first half of every period and ``-sign`` on the second, so the sign flips every
    ``period / 2`` s.
    """

    period: float
    sign: float = 1.0
    kind: ClassVar[str] = "switching"

    def __call__(self, t):
        half = np.floor(2.0 * np.asarray(t) / self.period)
        return np.where(np.mod(half, 2.0) == 0.0, self.sign, -self.sign)


# kind -> (class, {key: default}); ``...`` marks a required key.


@dataclass(frozen=True)
class Scenario:
    """A validated simulation scenario.

    Attributes
    ----------
    duration : float
        Simulated time, s; samples run from 0 to ``duration`` inclusive.
    r : Signal
        Reference input of the reference model.
    d : Signal
        Input disturbance, entering with ``u`` through ``B1``.
    w : tuple of Signal
        Exogenous disturbance, one signal per column of ``Dw``.
    F : Signal
        Uncertainty value, ``|F(t)| <= 1``.
    noise_std : tuple of float
        Standard deviation of the measurement noise on each state (state units); zeros for none.
    noise_seed : int
        Seed of the noise generator, so that runs repeat.
    x0 : tuple of float
        Initial plant state.
    delay : int or float
        Samples, in ``[0, 2]``, from computing ``u`` at sample ``k`` to the plant's hold taking it: 0,
        1 (applied from sample ``k + 1``) or a fraction, switched within the sample
        (:mod:`lqrdob_casadi.analysis.sample`); an ``int`` when whole.
    line_drift : float
        How far (a fraction of each line's frequency, either way) the vibration lines may move: the
        jitter limit is the worst residual over that range (0: the lines as given).
    noise_speed : str or None
        ``noise.speed`` as declared, ``"differenced"`` or ``"independent"``; None: guessed from the std
        (:func:`~lqrdob_casadi.model.scenario.noise.sensor_noise`, read through :meth:`sensor_noise`).
    """

    duration: float
    r: Signal
    d: Signal
    w: tuple[Signal, ...]
    F: Signal
    noise_std: tuple[float, ...]
    noise_seed: int
    x0: tuple[float, ...]
    delay: int | float
    line_drift: float = 0.0
    noise_speed: str | None = None

    @property
    def has_noise(self) -> bool:
        return any(s > 0 for s in self.noise_std)

    def sensor_noise(self, Ts: float, A1, B1, C1) -> SensorNoise:
        """The noise model of the sensors of the axis ``(A1, B1, C1)`` sampled at ``Ts`` (the one rule)."""
        return sensor_noise(self.noise_std, self.noise_speed, Ts, position_speed=is_position_speed(A1, B1, C1))

    def sensor_noises(self, Ts: float, plant) -> tuple[SensorNoise, ...]:
        """Each axis's :meth:`sensor_noise`: one axis's, or a tip-tilt mirror's two, each with its own
        share of ``noise_std`` (``plant.noise_per_axis``) and its own axis's matrices."""
        return tuple(
            sensor_noise(std, self.noise_speed, Ts, position_speed=is_position_speed(ax.A1, ax.B1, ax.C1))
            for ax, std in zip(plant.axes, plant.noise_per_axis(self.noise_std), strict=True)
        )
