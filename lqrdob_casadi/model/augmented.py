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
reads the position alone. Which one the config has is its ``[scenario] noise.speed``, or without
it read from its noise: a speed std within 1 % of ``sqrt(2) std_position / Ts`` is the difference
(:func:`speed_sensor`, the rule of :mod:`lqrdob_casadi.model.scenario.noise`).

**Both axes of a tip-tilt mirror** (a :class:`~lqrdob_casadi.model.tiptilt.TipTilt`): the coupled
ZOH plant, each axis's ``d`` shaped by its own copy of the filters (independent realisations,
``d_j`` entering with ``u_j`` through column ``j`` of ``B = diag(B_tip, B_tilt) M``), each axis's
sensors as :func:`speed_sensor` reads them; ``Cp`` and ``Cd`` have a row per axis and the
regulator's cost is the sum of the axes' ``E[p^2]``.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
import scipy.linalg as sla

from .._digits import dyadic, rational, rational_solve, significant
from ..errors import ModelError, ScenarioError
from ..modes import SpeedSensor
from .axis import Axis
from .sampling import zoh
from .scenario import Scenario
from .scenario.noise import is_position_speed, sensor_noise
from .scenario.spectrum import Spectrum, check_spectral, spectral_sources
from .tiptilt import TipTilt

__all__ = ["LINE_SETTLING", "AugmentedModel", "augmented_model", "filter_gain", "regulator_gain", "speed_sensor"]

SPREAD_RESONATORS = 5  # a drifting line's resonators, evenly across its spread (ends included)
LINE_SETTLING = 0.5  # s: each line's resonator decays with this time constant, zeta = 1 / (w tau)
NOISE_FLOOR = 1e-6  # a noiseless channel gets this fraction of the noisiest one's variance (as LQG)
# Newton steps on the filter's Riccati equation after the Schur solve: on docs/examples/jitter-spectrum.toml
# the third changes no bit (the first takes the Schur error, 1e-6 of P, to 1e-13, the second to rounding).
FILTER_NEWTON_STEPS = 6


def speed_sensor(axis: Axis, noise_std, Ts: float, speed: str | None = None) -> SpeedSensor:
    """``"differenced"`` or ``"independent"``: ``speed`` as declared, else read from the noise's std.

    The rule is :func:`~lqrdob_casadi.model.scenario.noise.sensor_noise`'s (a position/speed axis
    whose speed std is within 1 % of ``sqrt(2) std_position / Ts``: the difference).
    """
    return sensor_noise(noise_std, speed, Ts, position_speed=is_position_speed(axis.A1, axis.B1, axis.C1)).speed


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
        ``xa+ = Phi xa + Gamma u + noise``, ``xa = (x, filter states)``; ``Gamma`` has a column per input.
    W : array
        Covariance of the sampled process noise.
    Cm : (ny, na) array
        What the controller measures: ``y = Cm xa + v``, ``E v v' = V``.
    V : (ny, ny) array
    select : (ny, nx) array
        The measured channels of the plant's ``x`` (the position alone for a differenced speed).
    Cp : (nu, na) array
        The sampled position (of each axis), the residual's metric.
    Cd : (nu, na) array
        The input-referred disturbance ``d`` (of each input: what the controller cancels).
    sensor : str
        ``"differenced"`` or ``"independent"`` (each axis's, comma-separated, if the axes differ).
    settling : float
        Each line resonator's decay time constant, s (unless ``damping``).
    damping : float or None
        Every line resonator's damping ratio ``zeta``, if given in place of ``settling``: its
        half-power width ``2 zeta f`` in proportion to its frequency (the lines' drift, a fraction).
    line_settlings : tuple of float
        Each modelled line's decay time at its nominal frequency, s, in the scenario's order.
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
    damping: float | None = None
    line_settlings: tuple[float, ...] = ()

    @property
    def nx(self) -> int:
        return self.select.shape[1]


def _inputs(plant: Axis | TipTilt, scenario: Scenario) -> list[tuple[np.ndarray, int]]:
    """Per input ``j``: the columns ``[d_j, w...]`` drive (``d_j`` with ``u_j``) and how many ``w`` there are.

    One axis: ``[B1, Dw]``. A tip-tilt mirror: column ``j`` of ``B = diag(B_tip, B_tilt) M`` per axis,
    each axis's ``d`` its own realisation of the scenario's spectrum; its ``w`` are not modelled
    (the two-axis prediction, :mod:`lqrdob_casadi.analysis.tiptilt`, has none), so a ``w`` spectrum
    is refused rather than left out silently.
    """
    if not isinstance(plant, TipTilt):
        return [(np.hstack([plant.B1, plant.Dw]), plant.nw)]
    if spectral_sources(scenario, len(scenario.w), "w"):
        raise ScenarioError(
            "the two-axis spectrum model has each axis's d only; [scenario] w of kind 'psd' is one-axis"
        )
    return [(plant.B1[:, j : j + 1], 0) for j in range(plant.nu)]


def augmented_model(
    axis: Axis | TipTilt,
    scenario: Scenario,
    Ts: float,
    *,
    settling: float = LINE_SETTLING,
    spread: float = 0.0,
    damping: float | None = None,
    points: int = SPREAD_RESONATORS,
    sensor: str | None = None,
    line_settling: Mapping[float, float] | None = None,
) -> AugmentedModel:
    """The :class:`AugmentedModel` of ``axis`` under ``scenario``'s spectra and sensor noise at ``Ts``.

    ``axis`` may be a :class:`~lqrdob_casadi.model.tiptilt.TipTilt`: then the coupled plant with
    each axis's ``d`` shaped by its own copy of the filters (two independent realisations, ``d_j``
    entering with ``u_j`` through column ``j`` of ``B``), each axis's sensors as measured, and a row
    of ``Cp`` and ``Cd`` per axis. ``sensor`` (``"differenced"`` or ``"independent"``) overrides
    what :func:`speed_sensor` reads from the noise (on every axis); ``settling`` is each line
    resonator's decay time constant, s, or ``damping`` every resonator's damping ratio (its width
    ``2 zeta f`` Hz in proportion to its frequency, as a fractional drift moves it); ``spread`` (a
    fraction) models each line as ``points`` resonators (default five) evenly across ``(1 +- spread) f``,
    its variance shared among them: a line that may drift within that band. ``line_settling`` maps a
    line's frequency (Hz, as the scenario gives it) to a decay time of its own, in place of ``settling``.
    """
    check_spectral(scenario)
    nx, nu = axis.nx, axis.nu
    Bu0 = axis.B1
    blocks = []  # (A, B, C, input direction of the plant, input)
    settlings: list[float] = []  # each modelled line's decay time at its nominal frequency
    for j, (Bin, nw) in enumerate(_inputs(axis, scenario)):
        for which in ("d", "w"):
            for spec, weights in spectral_sources(scenario, nw, which):
                direction = Bin @ weights[:, None]
                for f0, rms0 in spec.lines:
                    if rms0 <= 0:
                        continue
                    places = tuple(np.linspace(-1.0, 1.0, points)) if spread else (0.0,)
                    w0 = 2 * math.pi * f0
                    tau = (line_settling or {}).get(f0, settling)
                    settlings.append(tau if damping is None else 1.0 / (damping * w0))
                    for f in (f0 * (1 + spread * p) for p in places):
                        # zeta = 1 / (w tau): the resonator's free response decays as exp(-t / tau)
                        rms = rms0 / math.sqrt(len(places))
                        zeta = 1.0 / (2 * math.pi * f * tau) if damping is None else damping
                        blocks.append((*_line_filter(f, rms, zeta), direction, j))
                if spec.floor > 0:
                    blocks.append((*_floor_filter(spec), direction, j))
    nf = sum(b[0].shape[0] for b in blocks)
    na = nx + nf
    A = np.zeros((na, na))
    A[:nx, :nx] = axis.A1
    Bu = np.vstack([Bu0, np.zeros((nf, nu))])
    Bw = np.zeros((na, len(blocks)))
    Cd = np.zeros((nu, na))
    i = nx
    for k, (Af, Bf, Cf, direction, j) in enumerate(blocks):
        n = Af.shape[0]
        A[i : i + n, i : i + n] = Af
        A[:nx, i : i + n] = direction @ Cf
        Bw[i : i + n, k : k + 1] = Bf
        if np.allclose(direction, Bu0[:, j : j + 1]):
            Cd[j, i : i + n] = Cf[0]
        i += n
    # Van Loan: [[-A, Bw Bw'], [0, A']] Ts exponentiated gives Phi and the sampled noise covariance.
    M = np.zeros((2 * na, 2 * na))
    M[:na, :na], M[:na, na:], M[na:, na:] = -A, Bw @ Bw.T, A.T
    E = sla.expm(M * Ts)
    Phi = E[na:, na:].T
    W = Phi @ E[:na, na:]
    # To the controller's digits where they are made (lqrdob_casadi._digits; significant digits, the
    # states being of different units), so every gain designed on the model starts from the same
    # bits on every machine; the exponential's last bits follow the BLAS kernel.
    Phi, W = significant(Phi), significant((W + W.T) / 2)
    Gamma = significant(zoh(A, Bu, Ts)[1])
    if not scenario.has_noise:
        # Noiseless sensors make the limit zero (a deadbeat estimate of every state): nothing to measure against.
        raise ScenarioError("the jitter limit needs sensor noise ([scenario] noise); the scenario has none")
    axes = axis.axes
    try:  # each axis's own sensors (a TipTiltConfig's scenario holds both)
        stds: tuple[np.ndarray, ...] = axis.noise_per_axis(scenario.noise_std)
    except ModelError as e:
        raise ScenarioError(str(e)) from None
    std = np.concatenate(stds)
    var = np.where(std > 0, std**2, NOISE_FLOOR * float(np.max(std**2)))
    # The config's noise.speed (or its guess from the std) unless overridden.
    sensors = [
        speed_sensor(ax, sd, Ts, scenario.noise_speed) if sensor is None else sensor
        for ax, sd in zip(axes, stds, strict=True)
    ]
    # A differenced speed is a function of the position samples: the position alone is the measurement.
    selects = [ax.C1 if s == "differenced" else np.eye(ax.nx) for ax, s in zip(axes, sensors, strict=True)]
    select = selects[0] if len(axes) == 1 else sla.block_diag(*selects)
    V = select @ np.diag(var) @ select.T
    Cm = np.hstack([select, np.zeros((select.shape[0], nf))])
    Cp = np.hstack([axis.C1, np.zeros((axis.C1.shape[0], nf))])
    sensor_name = sensors[0] if len(set(sensors)) == 1 else ", ".join(sensors)
    return AugmentedModel(Phi, Gamma, W, Cm, V, select, Cp, Cd, sensor_name, float(settling), damping, tuple(settlings))


def _divide(Rt: np.ndarray, X: np.ndarray) -> np.ndarray:
    """``Rt^-1 X``; for one input the division it has always been (the one-axis numbers, bit for bit)."""
    return X / Rt[0, 0] if Rt.shape == (1, 1) else np.linalg.solve(Rt, X)


def regulator_gain(model: AugmentedModel, rho: float) -> np.ndarray:
    """``K`` of ``u = K xa`` minimising ``E[|p|^2] + rho E[|u|^2]`` on the augmented model (``R = rho I``).

    The filter states are uncontrollable, with poles a hair inside the unit circle, which puts
    eigenvalue pairs ``lambda, 1/lambda`` of the full Riccati pencil next to each other. So the
    plant's block comes from the plant's own Riccati equation, and the filters' feedforward from
    its Stein equation ``P12 = Acl' (P11 G + P12 Ad)``, the (1, 2) block of the same equation,
    which needs no ordering of the pencil (where the full solve succeeds they agree,
    ``tests/test_jitter_limit.py``). With two inputs (a tip-tilt mirror) ``p`` is both axes'
    positions, ``|p|^2`` their sum of squares.
    """
    nx = model.nx
    Phi, Gam = model.Phi[:nx, :nx], model.Gamma[:nx]
    nu = Gam.shape[1]
    Q = model.Cp[:, :nx].T @ model.Cp[:, :nx]
    P11 = sla.solve_discrete_are(Phi, Gam, Q, rho * np.eye(nu))
    Rt = rho * np.eye(nu) + Gam.T @ P11 @ Gam
    Kx = -_divide(Rt, Gam.T @ P11 @ Phi)
    G, Ad = model.Phi[:nx, nx:], model.Phi[nx:, nx:]
    if Ad.size == 0:
        return Kx
    Acl = Phi + Gam @ Kx
    nf = Ad.shape[0]
    # vec(Acl' P12 Ad) = (Ad' kron Acl') vec(P12), column-major vec.
    lhs = np.eye(nx * nf) - np.kron(Ad.T, Acl.T)
    P12 = np.linalg.solve(lhs, (Acl.T @ P11 @ G).reshape(-1, order="F")).reshape(nx, nf, order="F")
    Kd = -_divide(Rt, Gam.T @ (P11 @ G + P12 @ Ad))
    return np.hstack([Kx, Kd])


def filter_gain(model: AugmentedModel, scale: float) -> np.ndarray:
    """The current estimator's gain ``M`` for measurement noise ``scale V``.

    The a-priori error covariance ``P`` is the Schur solution refined by Newton's method on the
    filter Riccati equation (:func:`_refined_covariance`), and ``M = P Cm' (Cm P Cm' + V)^-1`` is
    formed exactly and rounded once: the same bits on every BLAS kernel.
    """
    V = scale * model.V
    P = sla.solve_discrete_are(model.Phi.T, model.Cm.T, model.W, V)
    P = _refined_covariance(model.Phi, model.Cm, model.W, V, P)
    (Nq, dq), (Nc, dc) = dyadic(P), dyadic(model.Cm)
    Ni, D = _inverse(Nc @ Nq @ Nc.T, dc * dc * dq, V)
    return _ratio(Nq @ Nc.T @ Ni, D * dq * dc)


def _inverse(Ns: np.ndarray, ds: int, V: np.ndarray) -> tuple[np.ndarray, int]:
    """``(Ni, D)`` with ``(Ns / ds + V)^-1 = Ni / D`` exactly (``Ni`` integers): the innovation's inverse."""
    Nv, dv = dyadic(V)
    S = rational(np.zeros(V.shape)) + (Ns * dv + Nv * ds)  # an integer matrix over ds dv
    inv = rational_solve(S, rational(np.eye(len(V)))) * (ds * dv)
    D = math.lcm(*(x.denominator for x in inv.ravel()))
    return np.array([x.numerator * (D // x.denominator) for x in inv.ravel()], dtype=object).reshape(inv.shape), D


def _ratio(N: np.ndarray, d: int) -> np.ndarray:
    """The doubles nearest ``N / d`` (``N`` integers): each correctly rounded."""
    return np.array([float(Fraction(int(n), d)) for n in N.ravel()], dtype=float).reshape(N.shape)


def _refined_covariance(Phi, C, W, V, P: np.ndarray) -> np.ndarray:
    """``P`` of ``P = Phi P Phi' - Phi P C' (C P C' + V)^-1 C P Phi' + W``, Newton-refined from ``P``.

    The resonators' poles a hair inside the unit circle leave the Schur solution 1e-6 of ``P``
    wrong, and wrong differently on each BLAS kernel. Each Newton step solves the Stein equation
    ``Acl dP Acl' - dP + R = 0`` for the residual ``R`` at ``P`` (``Acl`` the predictor's closed
    loop). ``R`` is computed exactly from the doubles (in integers over powers of two,
    :func:`~lqrdob_casadi._digits.dyadic`), so its only error is the final rounding (a
    floating-point ``R``, the rounding of terms that cancel, left ``M`` wandering by 1e-13 from
    step to step, within reach of the 12th digit); the Stein solve, ill-conditioned (scipy warns of
    a nearly singular solve) and kernel-dependent, only has to get ``dP`` right to a fraction of
    itself for the steps to converge. They stop when a step changes no bit of ``P`` (or would leave
    it non-finite, or the loop unstable): the double nearest the exact solution, up to an ulp,
    whatever the kernel.
    """
    (Np, dp), (Nc, dc), (Nw, dw) = dyadic(Phi), dyadic(C), dyadic(W)
    for _ in range(FILTER_NEWTON_STEPS):
        P = np.triu(P) + np.triu(P, 1).T  # exactly symmetric, so the residual is too
        Nq, dq = dyadic(P)
        NqP = Nq @ Np.T  # P Phi', over dq dp
        Napc = Nc @ NqP  # C P Phi' (ny, na), over dc dq dp
        Ni, D = _inverse(Nc @ Nq @ Nc.T, dc * dc * dq, V)
        # R = Phi P Phi' - (Phi P C') S^-1 (C P Phi') + W - P, each term an integer matrix over its own d.
        terms = [(Np @ NqP, dp * dp * dq), (-(Napc.T @ Ni @ Napc), D * (dc * dq * dp) ** 2), (Nw, dw), (-Nq, dq)]
        den = math.lcm(*(d for _, d in terms))
        R = _ratio(sum(N * (den // d) for N, d in terms), den)
        Acl = Phi - _ratio(Napc.T @ Ni, D * dc * dq * dp) @ C  # the predictor's closed loop
        if np.max(np.abs(np.linalg.eigvals(Acl))) >= 1:
            break
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", sla.LinAlgWarning)
            dP = sla.solve_discrete_lyapunov(Acl, R)
        P_new = P + (dP + dP.T) / 2
        if not np.all(np.isfinite(P_new)) or np.array_equal(P_new, P):
            break
        P = P_new
    return P
