"""The axis with its disturbances' shaping filters and its sensors as measured, and its H2-optimal gains.

What an estimator that knows the spectrum it faces is built on (the jitter limit,
:mod:`lqrdob_casadi.tuning.limit`, and the spectrum DOB-LQR): continuous, sampled exactly by the
ZOH of ``u``; ``d`` is a state, so its effect between samples is exact too.

- the axis ``x' = A1 x + B1 (u + d) + Dw w``;
- per vibration line ``(f, rms)`` of a ``psd`` source, a resonator ``eta'' + 2 zeta w eta' + w^2 eta =
  white``, output ``rms sqrt(4 zeta w) eta'`` (variance ``rms^2``), with ``zeta = 1 / (w tau)``:
  its free response decays in ``tau`` = :data:`LINE_SETTLING`. The scenario's lines are pure
  sinusoids, and a narrower model would reject them better, but its estimate would settle more
  slowly than a few seconds of record can show;
- for the ``1/f^2`` floor on ``[f_min, f_max]``, a first-order lag with its corner at ``f_min`` and
  the level ``floor`` at 1 Hz, times a first-order lag at ``f_max`` for the band's end;
- the process noise of all of them sampled by Van Loan's integral.

**The sensor noise as it is.** A rate sensor is a measurement of its own, independent of the
position's (``V = diag(std^2)``). A speed *differenced* from the position sensor is ``(y_k - y_k-1)
/ Ts``: a function of the position samples, so it carries nothing they do not, and the estimator
reads the position alone. Which one the config has is read from its noise: a speed std within 1 %
of ``sqrt(2) std_position / Ts`` is the difference (:func:`speed_sensor`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..errors import ScenarioError
from ..model.axis import Axis
from ..model.sampling import zoh
from ..model.scenario import Scenario
from ..model.scenario.spectrum import Spectrum, check_spectral, spectral_sources
from ..modes import SpeedSensor

__all__ = ["LINE_SETTLING", "AugmentedModel", "augmented_model", "filter_gain", "regulator_gain", "speed_sensor"]

LINE_SETTLING = 0.5  # s: each line's resonator decays with this time constant, zeta = 1 / (w tau)
NOISE_FLOOR = 1e-6  # a noiseless channel gets this fraction of the noisiest one's variance (as LQG)
DIFFERENCED_RTOL = 0.01


def speed_sensor(axis: Axis, noise_std, Ts: float) -> SpeedSensor:
    """``"differenced"`` if the speed's noise is the position sensor's differenced at ``Ts``, else ``"independent"``.

    Only a position/speed axis (``C1 = e1``, ``x1' = x2``) can have a differenced speed; its noise
    std is then ``sqrt(2) std_position / Ts``.
    """
    std = np.asarray(noise_std, dtype=float).reshape(-1)
    pos_speed = (
        axis.nx == 2
        and np.array_equal(axis.C1, [[1.0, 0.0]])
        and np.array_equal(axis.A1[0], [0.0, 1.0])
        and axis.B1[0, 0] == 0
    )
    if not pos_speed or std.size != 2 or not std[0] > 0:
        return SpeedSensor.INDEPENDENT
    differenced = math.sqrt(2.0) * std[0] / Ts
    close = abs(std[1] - differenced) <= DIFFERENCED_RTOL * differenced
    return SpeedSensor.DIFFERENCED if close else SpeedSensor.INDEPENDENT


def _line_filter(f_hz: float, rms: float, zeta: float):
    """``(A, B, C)`` of a resonator at ``f_hz`` whose output has variance ``rms^2`` for unit white input."""
    w = 2 * math.pi * f_hz
    A = np.array([[0.0, 1.0], [-(w**2), -2 * zeta * w]])
    B = np.array([[0.0], [1.0]])
    # var(eta') = 1 / (4 zeta w) for eta'' + 2 zeta w eta' + w^2 eta = unit white noise.
    C = np.array([[0.0, rms * math.sqrt(4 * zeta * w)]])
    return A, B, C


def _floor_filter(spec: Spectrum):
    """``(A, B, C)`` whose output's one-sided PSD is ``floor f^-2`` inside the band, rolling off at its ends."""
    if spec.slope != 2.0:
        raise ScenarioError(f"the jitter limit models a 1/f^2 floor only; the spectrum has slope {spec.slope:g}")
    w0, w1 = 2 * math.pi * spec.f_min, 2 * math.pi * spec.f_max
    # One-sided PSD of c eta, eta' = -w0 eta + white: 2 c^2 / (w^2 + w0^2) = floor f^-2 for w >> w0.
    c = 2 * math.pi * math.sqrt(spec.floor / 2.0)
    # eta1' = -w0 eta1 + white; eta2' = w1 (eta1 - eta2): the band's end as a first-order lag.
    A = np.array([[-w0, 0.0], [w1, -w1]])
    B = np.array([[1.0], [0.0]])
    C = np.array([[0.0, c]])
    return A, B, C


@dataclass(frozen=True)
class AugmentedModel:
    """The ZOH model of the axis with its disturbances' shaping filters and the sensors as measured.

    Attributes
    ----------
    Phi, Gamma : arrays
        ``xa+ = Phi xa + Gamma u + noise``, ``xa = (x, filter states)``.
    W : array
        Covariance of the sampled process noise.
    Cm : (ny, na) array
        What the controller measures: ``y = Cm xa + v``, ``E v v' = V``.
    V : (ny, ny) array
    select : (ny, nx) array
        The measured channels of the plant's ``x`` (the position alone for a differenced speed).
    Cp : (1, na) array
        The sampled position, the residual's metric.
    Cd : (1, na) array
        The input-referred disturbance ``d`` (what the controller cancels).
    sensor : SpeedSensor
        ``"differenced"`` or ``"independent"``.
    settling : float
        Each line resonator's decay time constant, s.
    """

    Phi: np.ndarray
    Gamma: np.ndarray
    W: np.ndarray
    Cm: np.ndarray
    V: np.ndarray
    select: np.ndarray
    Cp: np.ndarray
    Cd: np.ndarray
    sensor: str
    settling: float = LINE_SETTLING

    @property
    def nx(self) -> int:
        return self.select.shape[1]


def augmented_model(
    axis: Axis, scenario: Scenario, Ts: float, *, settling: float = LINE_SETTLING, sensor: str | None = None
) -> AugmentedModel:
    """The :class:`AugmentedModel` of ``axis`` under ``scenario``'s spectra and sensor noise at ``Ts``.

    ``sensor`` (``"differenced"`` or ``"independent"``) overrides what :func:`speed_sensor` reads
    from the noise; ``settling`` is each line resonator's decay time constant, s.
    """
    check_spectral(scenario)
    nx, nw = axis.nx, axis.nw
    Bin = np.hstack([axis.B1, axis.Dw])
    blocks = []  # (A, B, C, input direction of the plant)
    for which in ("d", "w"):
        for spec, weights in spectral_sources(scenario, nw, which):
            direction = Bin @ weights[:, None]
            for f, rms in spec.lines:
                if rms > 0:  # zeta = 1 / (w tau): the resonator's free response decays as exp(-t / tau)
                    blocks.append((*_line_filter(f, rms, 1.0 / (2 * math.pi * f * settling)), direction))
            if spec.floor > 0:
                blocks.append((*_floor_filter(spec), direction))
    nf = sum(b[0].shape[0] for b in blocks)
    na = nx + nf
    A = np.zeros((na, na))
    A[:nx, :nx] = axis.A1
    Bu = np.vstack([axis.B1, np.zeros((nf, 1))])
    Bw = np.zeros((na, len(blocks)))
    Cd = np.zeros((1, na))
    i = nx
    for j, (Af, Bf, Cf, direction) in enumerate(blocks):
        n = Af.shape[0]
        A[i : i + n, i : i + n] = Af
        A[:nx, i : i + n] = direction @ Cf
        Bw[i : i + n, j : j + 1] = Bf
        if np.allclose(direction, axis.B1):
            Cd[0, i : i + n] = Cf[0]
        i += n
    # Van Loan: [[-A, Bw Bw'], [0, A']] Ts exponentiated gives Phi and the sampled noise covariance.
    M = np.zeros((2 * na, 2 * na))
    M[:na, :na], M[:na, na:], M[na:, na:] = -A, Bw @ Bw.T, A.T
    E = sla.expm(M * Ts)
    Phi = E[na:, na:].T
    W = Phi @ E[:na, na:]
    W = (W + W.T) / 2
    Gamma = zoh(A, Bu, Ts)[1]
    if not scenario.has_noise:
        # Noiseless sensors make the limit zero (a deadbeat estimate of every state): nothing to measure against.
        raise ScenarioError("the jitter limit needs sensor noise ([scenario] noise); the scenario has none")
    std = np.asarray(scenario.noise_std, dtype=float)
    var = np.where(std > 0, std**2, NOISE_FLOOR * float(np.max(std**2)))
    sensor = speed_sensor(axis, std, Ts) if sensor is None else sensor
    # A differenced speed is a function of the position samples: the position alone is the measurement.
    select = axis.C1 if sensor == "differenced" else np.eye(nx)
    V = select @ np.diag(var) @ select.T
    Cm = np.hstack([select, np.zeros((select.shape[0], nf))])
    Cp = np.hstack([axis.C1, np.zeros((1, nf))])
    return AugmentedModel(Phi, Gamma, W, Cm, V, select, Cp, Cd, sensor, float(settling))


def regulator_gain(model: AugmentedModel, rho: float) -> np.ndarray:
    """``K`` of ``u = K xa`` minimising ``E[p^2] + rho E[u^2]`` on the augmented model.

    The filter states are uncontrollable, with poles a hair inside the unit circle, which puts
    eigenvalue pairs ``lambda, 1/lambda`` of the full Riccati pencil next to each other. So the
    plant's block comes from the plant's own Riccati equation, and the filters' feedforward from
    its Stein equation ``P12 = Acl' (P11 G + P12 Ad)``, the (1, 2) block of the same equation,
    which needs no ordering of the pencil (where the full solve succeeds they agree,
    ``tests/test_jitter_limit.py``).
    """
    nx = model.nx
    Phi, Gam = model.Phi[:nx, :nx], model.Gamma[:nx]
    Q = model.Cp[:, :nx].T @ model.Cp[:, :nx]
    P11 = sla.solve_discrete_are(Phi, Gam, Q, np.array([[rho]]))
    Rt = rho + float((Gam.T @ P11 @ Gam)[0, 0])
    Kx = -(Gam.T @ P11 @ Phi) / Rt
    G, Ad = model.Phi[:nx, nx:], model.Phi[nx:, nx:]
    if Ad.size == 0:
        return Kx
    Acl = Phi + Gam @ Kx
    nf = Ad.shape[0]
    # vec(Acl' P12 Ad) = (Ad' kron Acl') vec(P12), column-major vec.
    lhs = np.eye(nx * nf) - np.kron(Ad.T, Acl.T)
    P12 = np.linalg.solve(lhs, (Acl.T @ P11 @ G).reshape(-1, order="F")).reshape(nx, nf, order="F")
    Kd = -(Gam.T @ (P11 @ G + P12 @ Ad)) / Rt
    return np.hstack([Kx, Kd])


def filter_gain(model: AugmentedModel, scale: float) -> np.ndarray:
    """The current estimator's gain ``M`` for measurement noise ``scale V``."""
    V = scale * model.V
    P = sla.solve_discrete_are(model.Phi.T, model.Cm.T, model.W, V)
    return P @ model.Cm.T @ np.linalg.inv(model.Cm @ P @ model.Cm.T + V)
