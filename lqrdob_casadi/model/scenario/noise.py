"""The sensor noise of a scenario: its std per state and how the speed is measured, decided once.

``[scenario] noise = { std = [...], speed = "differenced" | "independent", seed = 0 }``.

- ``"independent"``: a sensor of its own on every state (a gyro or rate sensor on the speed), white
  at the samples, ``n_k ~ N(0, diag(std^2))``.
- ``"differenced"``: the speed of a position-sensed mirror, ``(y_k - y_k-1) / Ts`` of the noisy
  position samples. Its noise is ``(n_k - n_k-1) / Ts`` of the position's: a moving average of
  variance ``2 std_pos^2 / Ts^2`` (so the speed's std is ``sqrt(2) std_pos / Ts``), lag-1
  autocorrelation ``-1/2``, and correlated with the position noise, ``E[n_pos,k n_speed,k] =
  std_pos^2 / Ts``. It carries nothing the position samples do not.

Without ``speed`` the model is guessed from the std as it always was: ``"differenced"`` on a
position/speed axis whose speed std is within 1 % of ``sqrt(2) std_pos / Ts``, else
``"independent"``. :func:`sensor_noise` is the one place that rule (and the check of a declared
``speed``) lives; the simulator, the jitter prediction, the limit, the spectrum DOB-LQR, the LQG
and the tuning rules all read the :class:`SensorNoise` it returns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...errors import ScenarioError
from ...modes import SpeedSensor

__all__ = ["DIFFERENCED_RTOL", "SensorNoise", "is_position_speed", "sensor_noise"]

DIFFERENCED_RTOL = 0.01  # a speed std this close to sqrt(2) std_pos / Ts is the difference (the guess)
KEY = "[scenario] noise.speed"


def is_position_speed(A1, B1, C1) -> bool:
    """Whether ``(A1, B1, C1)`` is a position/speed axis (``C1 = e1``, ``x1' = x2``): one whose speed can
    be differenced from its position sensor."""
    A1, B1, C1 = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (A1, B1, C1))
    return (
        A1.shape == (2, 2) and np.array_equal(C1, [[1.0, 0.0]]) and np.array_equal(A1[0], [0.0, 1.0]) and B1[0, 0] == 0
    )


@dataclass(frozen=True)
class SensorNoise:
    """The sensors' noise at the samples: ``n_k = G0 e_k + G1 e_k-1``, ``e`` unit white.

    Attributes
    ----------
    std : tuple of float
        Each state's noise std (state units); the speed's is ``sqrt(2) std_pos / Ts`` when differenced.
    speed : SpeedSensor
        ``"differenced"`` or ``"independent"``.
    Ts : float
        The sample period the speed is differenced over.
    declared : bool
        Whether the config said ``speed`` (else it was guessed from the std).
    """

    std: tuple[float, ...]
    speed: SpeedSensor
    Ts: float
    declared: bool = False

    @property
    def differenced(self) -> bool:
        return self.speed is SpeedSensor.DIFFERENCED

    @property
    def nx(self) -> int:
        return len(self.std)

    def moving_average(self) -> tuple[np.ndarray, np.ndarray]:
        """``(G0, G1)``, ``(nx, ne)`` each: ``n_k = G0 e_k + G1 e_k-1`` with ``e`` unit white."""
        s = np.asarray(self.std, dtype=float)
        if not self.differenced:
            return np.diag(s), np.zeros((s.size, s.size))
        G0 = np.array([[s[0]], [s[0] / self.Ts]])
        G1 = np.array([[0.0], [-s[0] / self.Ts]])
        return G0, G1

    def covariance(self, lag: int = 0) -> np.ndarray:
        """``E[n_k n_k-lag']``: ``G0 G0' + G1 G1'`` at lag 0, ``G1 G0'`` at lag 1, zero beyond."""
        G0, G1 = self.moving_average()
        if lag == 0:
            return G0 @ G0.T + G1 @ G1.T
        if abs(lag) == 1:
            c = G1 @ G0.T
            return c if lag == 1 else c.T
        return np.zeros((self.nx, self.nx))

    def draw(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``(n, nx)`` samples of the noise (stationary from the first: ``e_-1`` is drawn too)."""
        G0, G1 = self.moving_average()
        e = rng.standard_normal((n + 1, G0.shape[1])) if self.differenced else rng.standard_normal((n, self.nx))
        if not self.differenced:
            return e * np.asarray(self.std, dtype=float)
        return e[1:] @ G0.T + e[:-1] @ G1.T

    def measured(self, floor: float) -> tuple[np.ndarray, np.ndarray]:
        """``(select, var)``: the channels an estimator reads (the position alone for a differenced
        speed, it carries nothing more) and their noise variances, a noiseless one given ``floor`` times
        the noisiest one's."""
        s = np.asarray(self.std, dtype=float)
        select = np.eye(s.size)[:1] if self.differenced else np.eye(s.size)
        var = np.where(select @ s > 0, (select @ s) ** 2, floor * float(np.max(s**2)))
        return select, var


def _guess(std: np.ndarray, Ts: float, position_speed: bool) -> SpeedSensor:
    if not position_speed or std.size != 2 or not std[0] > 0:
        return SpeedSensor.INDEPENDENT
    differenced = math.sqrt(2.0) * std[0] / Ts
    close = abs(std[1] - differenced) <= DIFFERENCED_RTOL * differenced
    return SpeedSensor.DIFFERENCED if close else SpeedSensor.INDEPENDENT


def sensor_noise(std, speed: str | None, Ts: float, *, position_speed: bool) -> SensorNoise:
    """The :class:`SensorNoise` of ``std`` with the declared ``speed`` (None: guessed from the std).

    ``position_speed`` says whether the axis is a position/speed one (:func:`is_position_speed`).

    Raises
    ------
    ScenarioError
        A declared ``"differenced"`` speed on an axis that is not a position/speed one, without a
        positive position std, or with a speed std other than ``sqrt(2) std_pos / Ts`` (within 1 %).
    """
    s = np.asarray(std, dtype=float).reshape(-1)
    if speed is None:
        return SensorNoise(tuple(float(x) for x in s), _guess(s, Ts, position_speed), float(Ts), False)
    model = SpeedSensor(speed)
    if model is SpeedSensor.DIFFERENCED:
        if not position_speed:
            raise ScenarioError(
                f'{KEY} = "differenced" needs a position/speed axis (2 states, the position measured, x1\' = x2); '
                f"got an axis of {s.size} states"
            )
        if s.size != 2 or not s[0] > 0:
            raise ScenarioError(
                f'{KEY} = "differenced" needs noise.std = [position std > 0, speed std]; got {s.tolist()}'
            )
        expected = math.sqrt(2.0) * s[0] / Ts
        if abs(s[1] - expected) > DIFFERENCED_RTOL * expected:
            raise ScenarioError(
                f'{KEY} = "differenced": the speed std must be sqrt(2) std_pos / Ts = {expected:.6g} '
                f"(within 1 %), the difference of two position samples; got noise.std[1] = {s[1]:g}"
            )
    return SensorNoise(tuple(float(x) for x in s), model, float(Ts), True)
