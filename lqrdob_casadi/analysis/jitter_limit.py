"""The limit: the least residual a linear controller can leave within the tuning rule's targets.

A second method, independent of the families in the table: an LQG on an *augmented* model of this
plant, spectrum and sensor noise (the vibration-model LQG of adaptive-optics tip-tilt control, e.g.
Petit, Kulcsar, Conan et al.), whose weights are searched until the sampled loop meets the rule's
targets.

**The model** (continuous, sampled exactly by the ZOH of ``u``; ``d`` is a state, so its effect
between samples is exact too):

- the axis ``x' = A1 x + B1 (u + d) + Dw w``;
- per vibration line ``(f, rms)`` of a ``psd`` source, a resonator ``eta'' + 2 zeta w eta' + w^2 eta =
  white``, output ``rms sqrt(4 zeta w) eta'`` (variance ``rms^2``), with ``zeta = 1 / (w tau)``:
  its free response decays in ``tau`` = :data:`LINE_SETTLING`. The scenario's lines are pure
  sinusoids, and a narrower model would reject them better, but its estimate would settle more
  slowly than a few seconds of record can show (issue 20 asks the same 0.5 s of the DOB's lines);
- for the ``1/f^2`` floor on ``[f_min, f_max]``, a first-order lag with its corner at ``f_min`` and
  the level ``floor`` at 1 Hz, times a first-order lag at ``f_max`` for the band's end;
- the process noise of all of them sampled by Van Loan's integral.

**The sensor noise as it is.** A rate sensor is a measurement of its own, independent of the
position's (``V = diag(std^2)``). A speed *differenced* from the position sensor is ``(y_k - y_k-1)
/ Ts``: a function of the position samples, so it carries nothing they do not, and the estimator
reads the position alone. Which one the config has is read from its noise: a speed std within 1 %
of ``sqrt(2) std_position / Ts`` is the difference (:func:`speed_sensor`).

**The controller**: the current estimator (the sample just read is used) with the regulator gain
for ``E[p^2] + rho E[u^2]``, ``p`` the sampled position; with ``delay = 1`` it predicts one sample,
as the table's LQG does. Two weights are searched: ``rho``, and ``s``, the scale of the measurement
noise the filter assumes (``s V``; above 1 the filter trusts the sensors less, slower and with more
margin). For each ``s`` the ``rho`` of least predicted residual within the targets is found by
:func:`~lqrdob_casadi.analysis.knob_search.bracket_and_refine`, and ``s`` by the same over its own
range. The residual is :func:`~lqrdob_casadi.analysis.jitter.predict_jitter` on the scenario's own
spectrum (the metric of every row), the margins those of ``analyze_loop``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.linalg as sla

from ..design.competitors import Competitor, saturate
from ..design.competitors._base import CDoc
from ..errors import ScenarioError
from ..model.axis import Axis
from ..model.config import Config
from ..model.scenario import Scenario
from ..model.spectrum import Spectrum
from .frequency import default_frequencies
from .jitter import Targets, Tuned, _sources, check_spectral, evaluate
from .knob_search import bracket_and_refine

__all__ = [
    "LINE_SETTLING",
    "AugmentedModel",
    "Limit",
    "LimitLqg",
    "augmented_model",
    "filter_gain",
    "jitter_limit",
    "limit_controller",
    "regulator_gain",
    "search_weights",
    "speed_sensor",
]

LINE_SETTLING = 0.5  # s: each line's resonator decays with this time constant, zeta = 1 / (w tau)
RHO_RANGE, RHO_POINTS = (1e-20, 1e-6), 8  # rad^2 per V^2: from cheap control to a loop that barely acts
SCALE_RANGE, SCALE_POINTS = (1e-1, 1e4), 5  # the measurement-noise scale the filter assumes
NOISE_FLOOR = 1e-6  # a noiseless channel gets this fraction of the noisiest one's variance (as LQG)
DIFFERENCED_RTOL = 0.01


def speed_sensor(axis: Axis, noise_std, Ts: float) -> str:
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
        return "independent"
    differenced = math.sqrt(2.0) * std[0] / Ts
    return "differenced" if abs(std[1] - differenced) <= DIFFERENCED_RTOL * differenced else "independent"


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
    sensor : str
        ``"differenced"`` or ``"independent"``.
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
        for spec, weights in _sources(scenario, nw, which):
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
    Gamma = _zoh_input(A, Bu, Ts)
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
    return AugmentedModel(Phi, Gamma, W, Cm, V, select, Cp, Cd, sensor)


def _zoh_input(A: np.ndarray, B: np.ndarray, Ts: float) -> np.ndarray:
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n:] = A, B
    return sla.expm(M * Ts)[:n, n:]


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


@dataclass(frozen=True, eq=False)
class LimitLqg(Competitor):
    """The augmented LQG as a controller of the comparison: ``u = K xf``, ``xf`` the filtered estimate.

    Attributes
    ----------
    K : (1, na) array
    M : (na, ny) array
    Phi, Gamma, Cm, select : arrays
        The augmented model and what is measured (:class:`AugmentedModel`).
    Cd : (1, na) array
        The disturbance estimate's row (the step's ``d_hat``).
    rho, scale : float
        The weights.
    """

    K: np.ndarray
    M: np.ndarray
    Phi: np.ndarray
    Gamma: np.ndarray
    Cm: np.ndarray
    select: np.ndarray
    Cd: np.ndarray
    rho: float
    scale: float

    @property
    def nc(self) -> int:
        return self.Phi.shape[0]

    def _step(self, x, r, s, *, sat: bool):
        na = self.nc
        Phi, Gam, M, K = ca.DM(self.Phi), ca.DM(self.Gamma), ca.DM(self.M), ca.DM(self.K)
        xp = s[:na]
        y = ca.mtimes(ca.DM(self.select), x)
        xf = xp + ca.mtimes(M, y - ca.mtimes(ca.DM(self.Cm), xp))
        e1 = ca.DM.eye(na)[:, 0]
        d_hat = ca.mtimes(ca.DM(self.Cd), xf)
        if self.delay:
            xn = ca.mtimes(Phi, xf) + Gam * s[na]  # the estimate at the sample where u will act
            u_raw = ca.mtimes(K, xn - r * e1)
            u = saturate(u_raw, self.u_max, sat)
            return u, ca.vertcat(xn, u), d_hat, u_raw
        u_raw = ca.mtimes(K, xf - r * e1)
        u = saturate(u_raw, self.u_max, sat)
        return u, ca.mtimes(Phi, xf) + Gam * u, d_hat, u_raw

    def _c_doc(self) -> CDoc:
        raise NotImplementedError("the jitter limit is a yardstick, not generated as C")


def limit_controller(config: Config, model: AugmentedModel, rho: float, scale: float, *, K=None, M=None) -> LimitLqg:
    """The :class:`LimitLqg` of ``model`` at the weights ``(rho, scale)``, on ``config``'s loop.

    ``K`` and ``M``, if given, are :func:`regulator_gain` at ``rho`` and :func:`filter_gain` at
    ``scale`` (a search reuses each across the other weight).
    """
    lp = config.loop
    return LimitLqg(
        "limit (augmented LQG)",
        lp.Ts,
        lp.u_max,
        lp.delay,
        config.axis.nx,
        float(rho),
        "rho (rad^2/V^2)",
        regulator_gain(model, rho) if K is None else K,
        filter_gain(model, scale) if M is None else M,
        model.Phi,
        model.Gamma,
        model.Cm,
        model.select,
        model.Cd,
        float(rho),
        float(scale),
    )


@dataclass(frozen=True, eq=False)
class Limit:
    """The margin-constrained optimum and how it was found.

    Attributes
    ----------
    tuned : Tuned
        The limit controller with its margins (full analysis grid) and predicted jitter.
    model : AugmentedModel
    evaluations : int
        Controllers analysed by the search.
    simulated_residual_rms : float or None
        The limit controller's residual in the comparison's simulation, rad (None until simulated).
    """

    tuned: Tuned
    model: AugmentedModel
    evaluations: int
    simulated_residual_rms: float | None = None

    @property
    def controller(self) -> LimitLqg:
        assert isinstance(self.tuned.controller, LimitLqg)
        return self.tuned.controller

    @property
    def residual_rms(self) -> float:
        return self.tuned.prediction.residual_rms

    def method(self) -> str:
        c = self.controller
        return (
            f"augmented LQG (ZOH plant + a resonator per line settling in {LINE_SETTLING:g} s + the 1/f^2 floor's "
            f"filter; {self.model.sensor} speed sensor), rho = {c.rho:.4g} rad^2/V^2 and noise scale "
            f"{c.scale:.4g} searched for the least predicted residual within the targets"
        )

    def as_dict(self) -> dict:
        """The JSON ``limit``: residual and control rms, margins, method (and the weights)."""
        an, pred = self.tuned.analysis, self.tuned.prediction
        return {
            "residual_rms": pred.residual_rms,
            "simulated_residual_rms": self.simulated_residual_rms,
            "u_rms": pred.u_rms,
            "peak_sensitivity_db": an.peak_sensitivity_db,
            "delay_margin_samples": an.delay_margin_samples,
            "method": self.method(),
            "meets_targets": self.tuned.feasible,
            "rho": self.controller.rho,
            "noise_scale": self.controller.scale,
            "speed_sensor": self.model.sensor,
        }


def search_weights(
    config: Config,
    scenario: Scenario,
    targets: Targets,
    model: AugmentedModel,
    make: Callable[[float, float, np.ndarray, np.ndarray], Competitor],
) -> tuple[Tuned | None, int]:
    """The controller ``make(rho, scale, K, M)`` of least predicted residual within ``targets``, and the count.

    The search both weighted designs on the augmented model share (the limit here, the spectrum
    DOB-LQR of :mod:`lqrdob_casadi.design.spectrum`): for each noise scale ``s`` the best ``rho`` is
    bracketed and refined (:func:`~lqrdob_casadi.analysis.knob_search.bracket_and_refine`), and
    ``s`` by the same over the best ``rho``'s residual. ``K`` is :func:`regulator_gain` at ``rho``
    (computed once per ``rho``) and ``M`` :func:`filter_gain` at ``scale`` (once per scale). Each
    point is the H2-optimal pair for its weights; the targets are checked on the sampled loop as
    run (the delay included) by :func:`~lqrdob_casadi.analysis.jitter.evaluate`, on its search grid.

    Returns
    -------
    best : Tuned or None
        The best point that meets the targets (None if none does).
    evaluations : int
        Controllers analysed.
    """
    gains: dict[float, np.ndarray] = {}
    count = 0

    def at(rho: float, M: np.ndarray, scale: float) -> Tuned:
        nonlocal count
        count += 1
        if rho not in gains:
            gains[rho] = regulator_gain(model, rho)
        return evaluate(config.axis, make(rho, scale, gains[rho], M), scenario, targets)

    def cost(t: Tuned | None) -> float:
        return t.prediction.residual_rms if t is not None and t.feasible else math.inf

    def best_rho(scale: float) -> Tuned:
        M = filter_gain(model, scale)
        best, seen = bracket_and_refine(lambda r: at(r, M, scale), cost, *RHO_RANGE, points=RHO_POINTS, rtol=0.1)
        return best if best is not None else min(seen, key=lambda t: t.analysis.peak_sensitivity_db)

    found, _ = bracket_and_refine(best_rho, cost, SCALE_RANGE[0], SCALE_RANGE[1], points=SCALE_POINTS, rtol=0.25)
    return found, count


def jitter_limit(config: Config, scenario: Scenario, targets: Targets | None = None, **model_options) -> Limit:
    """Search the augmented LQG's ``(rho, scale)`` for the least predicted residual within ``targets``.

    The search is :func:`search_weights`; the result is analysed again on the full frequency grid.
    """
    targets = Targets() if targets is None else targets
    model = augmented_model(config.axis, scenario, config.loop.Ts, **model_options)

    def make(rho: float, scale: float, K: np.ndarray, M: np.ndarray) -> LimitLqg:
        return limit_controller(config, model, rho, scale, K=K, M=M)

    found, count = search_weights(config, scenario, targets, model, make)
    if found is None:
        raise ScenarioError("no augmented LQG meets the targets: the limit is undefined for this config")
    final = evaluate(config.axis, found.controller, scenario, targets, frequencies=default_frequencies(config.loop.Ts))
    return Limit(final, model, count)
