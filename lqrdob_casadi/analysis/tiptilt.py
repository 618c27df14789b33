"""Both axes judged: the two-input loop's margins, its cross-axis leakage, its jitter and its step cross-talk.

:func:`analyze_tip_tilt` is what ``lqrdob analyze`` gives for a tip-tilt config: loop-at-a-time
margins (each input broken with the other loop closed), the delay margin with both inputs delayed
together (:mod:`lqrdob_casadi.loop.common_delay`), the multiloop disk margin (both inputs
perturbed at once), the peak of ``sigma_max(S)``, the cross-axis ratios at the vibration lines and
the jitter of each axis and their vector sum, all from :mod:`lqrdob_casadi.loop.mimo` on the
exact sampled loop.

**Jitter.** Each axis suffers the scenario's input-disturbance spectrum, independently of the other
(two uncorrelated realisations of the same spectrum), and the sensor noise of its states. Axis
``i``'s variance is ``sum_j sum_k P_k |H_ij(f_k)|^2`` over the spectrum's lines and floor
(:mod:`lqrdob_casadi.model.scenario.spectrum`) with ``H = d_to_position``, plus the noise part from
the discrete Lyapunov equation of the closed loop, as :mod:`.jitter` does for one axis. The
line-of-sight error of the mirror is the vector sum ``sqrt(rms_1^2 + rms_2^2)``. :func:`jitter_spectrum`
spreads the same variances over frequency (the figure of ``analyze --plot``).

**Step cross-talk.** :func:`step_runs` steps each axis's reference in turn through the one simulator
(:func:`lqrdob_casadi.analysis.simulate.simulate`, the mirror as a plant of two inputs);
:func:`step_cross_talk` measures how far the other axis moves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from .._cache import Cache
from ..controllers.base import Controller
from ..loop.common_delay import common_delay_margin
from ..loop.frequency import continuous_input
from ..loop.margins import LoopAnalysis, analyze_loop
from ..loop.mimo import (
    CrossAxis,
    LoopMargins,
    MultiloopDiskMargin,
    cross_axis,
    loop_at_a_time,
    multiloop_disk_margin,
    sigma,
)
from ..loop.targets import Targets
from ..model.scenario.spectrum import Spectrum
from ..synthesis.tiptilt_targets import loop_of, misses
from .jitter import noise_covariance

__all__ = [
    "Jitter",
    "JitterSpectrum",
    "CoupledLoopAnalysis",
    "TipTiltPrediction",
    "analyze_tip_tilt",
    "contract",
    "cross_talk_of",
    "step_cross_talk",
    "step_runs",
    "jitter_spectrum",
    "loops_at_a_time",
    "meets_targets",
    "predict_tip_tilt",
]


@dataclass(frozen=True)
class Jitter:
    """Predicted stationary rms of each axis's position (rad) and of the line of sight (their vector sum)."""

    per_axis_rad: tuple[float, float]
    vector_sum_rad: float


@dataclass(frozen=True)
class CoupledLoopAnalysis:
    """The two-input loop analysed (see the module's docstring); ``analyze --json`` walks it.

    ``peak_sigma_sensitivity_db`` is the largest singular value of ``S`` at the plant inputs over
    frequency (the worst input direction); ``common_delay_margin_samples`` the delay on both inputs at
    once the loop tolerates, set by an eigenvalue locus crossing the unit circle at
    ``common_delay_margin_hz`` (NaN when a whole-sample check sets it); ``jitter`` is None for a
    scenario without a spectrum.
    """

    controller: str
    stable: bool
    spectral_radius: float
    loop_at_a_time: tuple[LoopMargins, ...]
    common_delay_margin_samples: float
    common_delay_margin_hz: float
    multiloop_disk_margin: MultiloopDiskMargin
    peak_sigma_sensitivity_db: float
    peak_sigma_sensitivity_hz: float
    cross_axis: tuple[CrossAxis, ...]
    jitter: Jitter | None


@dataclass(frozen=True)
class TipTiltPrediction:
    """The two-axis stationary prediction: each axis's position (and the line of sight's) and each input's rms (V)."""

    jitter: Jitter
    u_rms: tuple[float, float]


INPUTS: Cache[np.ndarray] = Cache("disturbance inputs of the sampled two-axis plants", 16)


def _d_responses(loop, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(position, control)`` per unit continuous ``d_j``, ``(N, 2, 2)`` each (``[:, i, j]``: axis/input ``i``).

    The plant's part (:func:`~lqrdob_casadi.loop.frequency.continuous_input`, an exponential per
    frequency) is kept by plant and grid: a search analyses dozens of controllers on one plant.
    """
    key = (loop.A.tobytes(), loop.B1.tobytes(), loop.Ts, f.tobytes())
    G = INPUTS.get(key, lambda: continuous_input(loop.A, loop.Phi, loop.B1, loop.Ts, f))
    nc = loop.Ac.shape[0]
    X = loop._resolvent(loop.A_cl, f, np.concatenate([G, np.zeros((G.shape[0], nc, loop.nu))], axis=1))
    return np.hstack([loop.Cz, np.zeros((loop.nu, nc))]) @ X, loop.C_ol @ X


def _axis_noise(plant, scenario, Ts: float):
    """``(G0, G1)`` of each axis's sensor noise (:meth:`~lqrdob_casadi.model.scenario.Scenario.sensor_noises`,
    the model the simulator draws from)."""
    return [model.moving_average() for model in scenario.sensor_noises(Ts, plant)]


def _noise_map(loop, plant, scenario) -> tuple[np.ndarray, ...]:
    """``(Bn, Cp, G0, G1)``: the noise ``n_k = G0 e_k + G1 e_k-1`` (``e`` unit white) reaches the loop's
    state through ``Bn`` and the positions are ``Cp`` of it."""
    # Each axis's sensors as the one-axis rule says (a differenced speed a moving average), side by side.
    G0, G1 = (sla.block_diag(*m) for m in zip(*_axis_noise(plant, scenario, loop.Ts)))
    # u = Cc c + Dc (x + n): the noise reaches the plant through Gamma Dc and the controller through Bc.
    Bn = np.vstack([loop.Gamma @ loop.Dc, loop.Bc])
    Cp = np.hstack([plant.C1, np.zeros((2, loop.A_cl.shape[0] - plant.nx))])
    return Bn, Cp, G0, G1


def _parts(loop, plant, scenario) -> tuple[np.ndarray, ...]:
    """``(pz, pu, nz, nu)``: each spectral component's variance of each axis's position and input,
    ``(K, 2)`` in the order of ``scenario.d.frequencies``, and the sensor noise's, ``(2,)``."""
    spec = scenario.d
    pz = pu = np.zeros((spec.frequencies.size, 2))
    if spec.frequencies.size:
        Hz, Hu = _d_responses(loop, spec.frequencies)  # position i (input i) per unit d_j
        pz = np.einsum("k,kij->ki", spec.power, np.abs(Hz) ** 2)
        pu = np.einsum("k,kij->ki", spec.power, np.abs(Hu) ** 2)
    nz, nu = np.zeros(2), np.zeros(2)
    if scenario.has_noise and loop.stable:
        Bn, Cp, G0, G1 = _noise_map(loop, plant, scenario)
        Vz, Vu = noise_covariance(loop.A_cl, Bn, Cp, loop.C_ol, loop.Dc, G0, G1)
        nz, nu = np.diag(Vz).copy(), np.diag(Vu).copy()
    elif scenario.has_noise:
        nz[:] = nu[:] = math.inf
    return pz, pu, nz, nu


def _prediction(parts) -> TipTiltPrediction:
    pz, pu, nz, nu = parts
    rms, urms = np.sqrt(pz.sum(axis=0) + nz), np.sqrt(pu.sum(axis=0) + nu)
    jitter = Jitter((float(rms[0]), float(rms[1])), float(math.hypot(*rms)))
    return TipTiltPrediction(jitter, (float(urms[0]), float(urms[1])))


def predict_tip_tilt(loop, plant, scenario) -> TipTiltPrediction | None:
    """The jitter of the module's docstring and the control's rms, for the loop of :func:`loop_of`.

    The one prediction of the two-axis analysis and of the two-axis spectrum co-design
    (:mod:`lqrdob_casadi.spectral.tiptilt`); :func:`jitter_spectrum` spreads its variances
    over frequency. None for a scenario without a ``d`` spectrum; an unstable loop with sensor noise
    has infinite variances.
    """
    if scenario is None or not isinstance(scenario.d, Spectrum):
        return None
    return _prediction(_parts(loop, plant, scenario))


@dataclass(frozen=True)
class JitterSpectrum:
    """Where in frequency each axis's predicted jitter lies: what ``analyze --plot`` draws.

    Attributes
    ----------
    f_hz : ndarray
        Centres of ``N`` bins of width ``df_hz`` tiling ``[0, 1 / (2 Ts)]``.
    df_hz : float
        The bins' width, Hz.
    psd : ndarray
        ``(N, 2)``: each axis's one-sided PSD of its position, rad^2/Hz, constant on a bin: the sensor
        noise's at the bin's centre plus the variance of each spectral component in the bin over
        its width (a line is a bin high).
    lines_hz : tuple of float
        The spectrum's vibration lines.
    prediction : TipTiltPrediction
        :func:`predict_tip_tilt`'s, from the same component variances; ``psd.sum(0) * df_hz`` is
        its per-axis variance up to the noise part's quadrature.
    """

    f_hz: np.ndarray
    df_hz: float
    psd: np.ndarray
    lines_hz: tuple[float, ...]
    prediction: TipTiltPrediction


MAX_BINS = 50_000  # of a JitterSpectrum: 25,000 of the spectrum's 0.1 Hz at 5 kHz, about a second's work
CHUNK = 2_048  # frequencies solved at once: (N, n, n) complex of a 24-state loop is 19 MB, not 230


def _noise_psd(loop, noise_map, f: np.ndarray) -> np.ndarray:
    """Each axis's one-sided PSD of the position from the sensor noise, ``(N, 2)`` rad^2/Hz at ``f``.

    ``2 Ts sum_m |H_im|^2`` with ``H = Cp (z I - A_cl)^-1 Bn (G0 + G1 / z)``: the Lyapunov variance of
    :func:`~lqrdob_casadi.analysis.jitter.noise_covariance` is its integral from 0 to Nyquist.
    """
    Bn, Cp, G0, G1 = noise_map
    out = np.empty((f.size, Cp.shape[0]))
    for lo in range(0, f.size, CHUNK):
        fc = f[lo : lo + CHUNK]
        zinv = np.exp(-2j * np.pi * fc * loop.Ts)[:, None, None]
        H = Cp @ loop._resolvent(loop.A_cl, fc, Bn) @ (G0 + zinv * G1)
        out[lo : lo + CHUNK] = 2 * loop.Ts * np.sum(np.abs(H) ** 2, axis=2)
    return out


def jitter_spectrum(plant, controller: Controller, scenario, F=None) -> JitterSpectrum | None:
    """:func:`predict_tip_tilt`'s per-axis variance spread over frequency (see :class:`JitterSpectrum`).

    The bins are the spectrum's ``resolution`` wide (its floor's grid), or wider to keep to
    :data:`MAX_BINS`, and tile ``[0, Nyquist]`` exactly: mirrored, their centres are a uniform grid
    over a whole period of the sampled noise spectrum, on which the midpoint rule converges
    geometrically (1e-8 of the Lyapunov variance at 0.1 Hz on the presets). A component above Nyquist
    is drawn where the samples see it, at its alias.

    Parameters
    ----------
    plant : TipTilt
    controller : Controller
        Two inputs.
    scenario : Scenario
        The config's; its ``d`` spectrum and sensor noise.
    F : vertex, optional
        The plant's uncertainty value (default nominal).

    Returns
    -------
    JitterSpectrum or None
        None where there is nothing to spread: no ``d`` spectrum, or an unstable loop.
    """
    loop = loop_of(plant, controller, F)
    if scenario is None or not isinstance(scenario.d, Spectrum) or not loop.stable:
        return None
    spec, parts = scenario.d, _parts(loop, plant, scenario)
    nyquist = 0.5 / loop.Ts
    n = min(math.ceil(nyquist / spec.resolution - 1e-9), MAX_BINS)
    df = nyquist / n
    f = (np.arange(n) + 0.5) * df
    psd = _noise_psd(loop, _noise_map(loop, plant, scenario), f) if scenario.has_noise else np.zeros((n, 2))
    alias = np.abs((spec.frequencies + nyquist) % (2 * nyquist) - nyquist)
    np.add.at(psd, np.minimum((alias / df).astype(int), n - 1), parts[0] / df)
    lines = tuple(float(v) for v in spec.frequencies[: spec.n_lines])
    return JitterSpectrum(f, df, psd, lines, _prediction(parts))


def analyze_tip_tilt(plant, controller: Controller, *, scenario=None, lines_hz=(1.0, 10.0, 29.0, 100.0), F=None):
    """The two-input loop of ``controller`` on ``plant`` analysed.

    Parameters
    ----------
    plant : TipTilt
        The plant as it is (its coupling may differ from the one ``controller`` was designed for).
    controller : Controller
        Two inputs: the two-axis DOB-LQR, or :class:`~lqrdob_casadi.controllers.pair.AxisPair`.
    scenario : Scenario, optional
        Its ``d`` spectrum and sensor noise give the jitter (the config's ``[scenario]``).
    lines_hz : sequence of float
        Where the cross-axis ratios are reported.
    F : vertex, optional
        The plant's uncertainty value (default nominal).
    """
    loop = loop_of(plant, controller, F)
    sg = sigma(loop)
    cd = common_delay_margin(loop)
    pred = predict_tip_tilt(loop, plant, scenario)
    return CoupledLoopAnalysis(
        controller=controller.name,
        stable=loop.stable,
        spectral_radius=loop.spectral_radius,
        loop_at_a_time=loop_at_a_time(loop),
        common_delay_margin_samples=cd.samples,
        common_delay_margin_hz=cd.frequency_hz,
        multiloop_disk_margin=multiloop_disk_margin(loop),
        peak_sigma_sensitivity_db=sg.peak_sigma_sensitivity_db,
        peak_sigma_sensitivity_hz=sg.peak_sigma_sensitivity_hz,
        cross_axis=cross_axis(loop, lines_hz),
        jitter=None if pred is None else pred.jitter,
    )


def contract(a: CoupledLoopAnalysis) -> dict:
    """``a`` as ``lqrdob analyze --json`` and the API's ``to_json`` give it: the issue's contract, the
    multiloop ``gain_margin_db`` as its upper (the symmetric) bound."""
    from .._json import to_jsonable

    out = to_jsonable(a)
    out["multiloop_disk_margin"]["gain_margin_db"] = out["multiloop_disk_margin"]["gain_margin_db"][1]
    return out


def meets_targets(plant, controller: Controller, targets: Targets, F=None) -> bool:
    """Whether the loop meets the one-axis targets as the two-axis design holds them.

    See :mod:`lqrdob_casadi.synthesis.tiptilt_targets`.
    """
    return not misses(loop_of(plant, controller, F), targets)


def loops_at_a_time(plant, controller: Controller, F=None) -> tuple[LoopAnalysis, ...]:
    """Each input's single-input loop, the other closed, analysed whole: what ``analyze --plot`` draws.

    The same loops and grid as :func:`~lqrdob_casadi.loop.mimo.loop_at_a_time`, whose margins the
    report prints; here with their responses ``L``, ``S``, ``T`` kept for the figures.

    Parameters
    ----------
    plant : TipTilt
    controller : Controller
        Two inputs.
    F : vertex, optional
        The plant's uncertainty value (default nominal).

    Returns
    -------
    tuple of LoopAnalysis
        One per input, in order (``response`` holds ``L``, ``S``, ``T`` only).
    """
    loop = loop_of(plant, controller, F)
    return tuple(analyze_loop(loop.broken_at(i), transfers=False) for i in range(loop.nu))


def step_runs(plant, controller: Controller, *, duration: float = 2.0, amplitude: float = 1.0) -> tuple:
    """A step of ``amplitude`` on each axis's reference in turn, from rest: the two runs, tip's first.

    What :func:`step_cross_talk` measures and ``lqrdob simulate --plot`` draws, run once for both, by
    the one simulator (:func:`lqrdob_casadi.analysis.simulate.simulate`) without disturbance or noise.

    Parameters
    ----------
    plant : TipTilt
    controller : Controller
        Of two inputs.
    duration : float
        Of each run, s.
    amplitude : float
        Of the step.

    Returns
    -------
    (SimResult, SimResult)
        ``(N, 2)`` signals; ``z_r`` is the controller's reference model's position (zeros for a
        controller without one).
    """
    from ..model.scenario import PerInput, Scenario, Step, Zero
    from .simulate import simulate

    runs = []
    for i in (0, 1):
        r = PerInput(tuple(Step(amplitude) if j == i else Zero() for j in (0, 1)))
        sc = Scenario(duration, r, Zero(), (Zero(),) * plant.nw, Zero(), (), 0, (0.0,) * plant.nx, controller.delay)
        # The VM: two short runs, not worth a compiler's seconds for a controller seen once (a pair, a sweep).
        runs.append(simulate(plant, controller, sc, compiled=False))
    return tuple(runs)


def cross_talk_of(runs) -> list[dict]:
    """The measures of :func:`step_cross_talk` from its runs (run ``i`` steps axis ``i``).

    Returns
    -------
    list of dict
        As :func:`step_cross_talk`.
    """
    out = []
    for i, run in enumerate(runs):
        final, other = float(run.z[-1, i]), float(np.max(np.abs(run.z[:, 1 - i])))
        out.append({"driven": i + 1, "final": final, "peak_other": other, "cross_talk": other / abs(final)})
    return out


def step_cross_talk(plant, controller: Controller, *, duration: float = 2.0, amplitude: float = 1.0) -> list[dict]:
    """A step on each axis's reference in turn: how far the other axis moves.

    Returns, per driven axis, ``{"driven", "final", "peak_other", "cross_talk"}``: the driven axis's
    final position, the other axis's largest excursion, and their ratio (0 for a decoupled loop).
    """
    return cross_talk_of(step_runs(plant, controller, duration=duration, amplitude=amplitude))
