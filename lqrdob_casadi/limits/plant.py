"""The sampled plant as a controller sees it, and every stabilising controller of it (Youla-Kucera).

**The plant.** The ZOH axis at the samples, with the loop's computation delay as a state of its own::

    xp+ = Phi x + Gamma u_applied + (disturbance over the sample)      u_applied = u_prev (delay 1) or u
    y   = S x + n                                                       S: the channels measured

``xp = (x[, u_prev])``. What is measured is the sensors as they are: the position alone for a speed
differenced from the position sensor (the difference carries nothing the samples do not), both
states with a rate sensor (the scenario's ``noise.speed``, :mod:`lqrdob_casadi.model.scenario.noise`).

**Every stabilising controller.** Around an observer-based controller with a stabilising state
feedback ``F`` and predictor gain ``H`` (``A + B F`` and ``A + H C`` Schur)::

    xh+ = A xh + B u + H (C xh - y),    u = F xh + v,    v = Q(z) e,    e = y - C xh

every controller that stabilises the loop is this one with some stable ``Q`` (Youla-Kucera; Boyd
and Barratt, *Linear Controller Design: Limits of Performance*, 1991, ch. 7), and every closed-loop
map is affine in ``Q``: ``T = T1 + T2 Q T3``, with ``T3`` from the loop's inputs to the innovation
``e`` (which no ``Q`` changes: ``e = C (x - xh) + n``), ``T2`` from ``v`` to the outputs and ``T1``
the centre's own map. The centre is an LQG of the plant: any stabilising one will do, since the
search is over ``Q``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..errors import ScenarioError
from ..loop.frequency import continuous_input
from ..model.augmented import NOISE_FLOOR, speed_sensor
from ..model.axis import Axis
from ..model.sampling import zoh

__all__ = ["MeasuredPlant", "Centre", "measured_plant", "centre"]


@dataclass(frozen=True, eq=False)
class MeasuredPlant:
    """The sampled plant from the computed control to the measurements, with its delay state.

    Attributes
    ----------
    A, B, C : arrays
        ``xp+ = A xp + B u``, ``y = C xp``; ``xp = (x[, u_prev])``.
    select : (ny, nx) array
        The measured channels of the axis's ``x`` (``C = [select, 0]``).
    noise_var : (ny,) array
        The sensors' noise variances.
    Cz : (1, n) array
        The sampled position, the residual's metric.
    Ts : float
    delay : int
    axis : Axis
    sensor : str
        ``"differenced"`` or ``"independent"``.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    select: np.ndarray
    noise_var: np.ndarray
    Cz: np.ndarray
    Ts: float
    delay: int
    axis: Axis
    sensor: str

    @property
    def n(self) -> int:
        return self.A.shape[0]

    @property
    def ny(self) -> int:
        return self.C.shape[0]

    @property
    def b_in(self) -> np.ndarray:
        """``(n, 1)``: where a disturbance added to the applied control enters (the loop's break point)."""
        nx = self.axis.nx
        out = np.zeros((self.n, 1))
        out[:nx] = self.B[:nx] if not self.delay else self.A[:nx, nx:]
        return out

    @property
    def u_applied(self) -> tuple[np.ndarray, float]:
        """``(row, direct)``: the applied control is ``row xp + direct u`` (``u_prev`` with a delay)."""
        row = np.zeros((1, self.n))
        if self.delay:
            row[0, -1] = 1.0
            return row, 0.0
        return row, 1.0

    def continuous(self, f: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """``(N, n)``: the per-sample effect on ``xp`` of ``exp(j w t)`` entering through ``[B1, Dw] weights``."""
        ax = self.axis
        Phi, _ = zoh(ax.A1, ax.B1, self.Ts)
        G = continuous_input(ax.A1, Phi, np.hstack([ax.B1, ax.Dw]) @ weights[:, None], self.Ts, f)[:, :, 0]
        out = np.zeros((G.shape[0], self.n), dtype=complex)
        out[:, : ax.nx] = G
        return out


def measured_plant(
    axis: Axis, Ts: float, delay: int, noise_std, sensor: str | None = None, *, speed: str | None = None
) -> MeasuredPlant:
    """The :class:`MeasuredPlant` of ``axis`` at ``Ts`` with ``delay`` samples and the scenario's sensors:
    ``speed`` is its declared ``noise.speed`` (None: read from the std), ``sensor`` an override of both."""
    std = np.asarray(noise_std, dtype=float).reshape(-1)
    if std.size != axis.nx or not np.any(std > 0):
        raise ScenarioError(f"[scenario] noise must give one std per state, some positive; got {std.tolist()}")
    sensor = str(speed_sensor(axis, std, Ts, speed)) if sensor is None else str(sensor)
    select = axis.C1 if sensor == "differenced" else np.eye(axis.nx)
    # A noiseless channel gets a hair of the noisiest one's variance, as the augmented model does.
    var = np.where(select @ std > 0, (select @ std) ** 2, NOISE_FLOOR * float(np.max(std**2)))
    Phi, Gam = zoh(axis.A1, axis.B1, Ts)
    nx = axis.nx
    if delay:
        A = np.block([[Phi, Gam], [np.zeros((1, nx + 1))]])
        B = np.vstack([np.zeros((nx, 1)), [[1.0]]])
    else:
        A, B = np.array(Phi), np.array(Gam)
    n = A.shape[0]
    C = np.hstack([select, np.zeros((select.shape[0], n - nx))])
    Cz = np.hstack([axis.C1, np.zeros((1, n - nx))])
    return MeasuredPlant(A, B, C, select, var, Cz, float(Ts), int(delay), axis, sensor)


@dataclass(frozen=True, eq=False)
class Centre:
    """The observer-based controller the parameterisation is built around: ``F`` and ``H``."""

    plant: MeasuredPlant
    F: np.ndarray
    H: np.ndarray

    @property
    def Ar(self) -> np.ndarray:
        """``A + B F``: the regulator's loop (what ``v`` sees)."""
        return self.plant.A + self.plant.B @ self.F

    @property
    def Ae(self) -> np.ndarray:
        """``A + H C``: the estimation error's loop (what drives the innovation)."""
        return self.plant.A + self.H @ self.plant.C


def centre(plant: MeasuredPlant, bandwidth_hz: float) -> Centre:
    """An LQG of ``plant`` whose regulator and predictor act at about ``bandwidth_hz``: the search's origin.

    ``F`` weighs the position against the control so that the cheap-control corner lands near the
    bandwidth; ``H`` assumes a disturbance at the input of the same bandwidth against the real sensor
    noise. Either only has to stabilise: the optimum is searched over ``Q``.
    """
    A, B, C = plant.A, plant.B, plant.C
    w = 2 * math.pi * bandwidth_hz
    g = abs(float((plant.Cz @ B)[0, 0])) if plant.delay == 0 else abs(float((plant.Cz @ A @ B)[0, 0]))
    # Position weight 1, control weight so that |F| ~ the gain that closes the loop at w.
    rho = (g / (w * plant.Ts) ** 2) ** 2 if g > 0 else 1.0
    Q = plant.Cz.T @ plant.Cz + 1e-12 * np.eye(plant.n)
    P = sla.solve_discrete_are(A, B, Q, np.array([[rho]]))
    F = -np.linalg.solve(rho + B.T @ P @ B, B.T @ P @ A)
    V = np.diag(plant.noise_var)
    W = (B @ B.T) * (float(np.max(plant.noise_var)) / max(g, 1e-300) ** 2) * (w * plant.Ts) ** 4
    W = W + 1e-9 * np.max(np.abs(W)) * np.eye(plant.n)
    Pe = sla.solve_discrete_are(A.T, C.T, W, V)
    H = -A @ Pe @ C.T @ np.linalg.inv(C @ Pe @ C.T + V)
    out = Centre(plant, F, H)
    for name, M in (("regulator", out.Ar), ("estimator", out.Ae)):
        if np.max(np.abs(np.linalg.eigvals(M))) >= 1:
            raise ScenarioError(f"the limit's centre {name} is not stable: the plant is not stabilisable from u")
    return out
