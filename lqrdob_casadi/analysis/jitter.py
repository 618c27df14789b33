"""Residual jitter predicted from the spectrum and the sampled loop, and the one tuning rule for all.

**Prediction.** With the disturbances of kind ``psd`` (:class:`~lqrdob_casadi.model.scenario.spectrum.Spectrum`,
a sum of sinusoids ``P_k`` at ``f_k``) and white sensor noise of variance ``N = diag(std^2)`` at the
samples, the stationary variance of the position ``C1 x`` at the samples is

    var = sum_k P_k |H_d(f_k)|^2  +  (the same for w)  +  trace(Cp Sigma Cp'),
    Sigma = A_cl Sigma A_cl' + Bn N Bn'      (discrete Lyapunov: the noise part, exact, no grid)

with ``H_d`` the transfer function from the continuous ``d`` to the sampled position
(:meth:`~lqrdob_casadi.loop.frequency.SampledLoop.continuous_input`, exact over the sample),
which is ``|S|``-shaped: ``H_d = S P_d``. For the floor this is the discrete form of
``int |S|^2 |P_d|^2 PSD df``, and it is exact for the process the simulator is fed (the spectrum's
module says why). The control's variance comes the same way.

**Tuning rule** (the same for every family): over the family's one knob, minimise the predicted
residual rms subject to a stable loop, peak ``|S| <= 6 dB``, delay margin ``>= 1`` sample and the
control's predicted peak ``4 u_rms <= u_max`` (``Targets``); the margins are those of
:func:`lqrdob_casadi.loop.margins.analyze_loop`, on the loop broken at the plant input. A log
grid brackets the knob's optimum and golden-section search refines it to the constraint boundary
(:func:`~lqrdob_casadi.tuning.search.bracket_and_refine`), not to the nearest grid point.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..controllers.base import Competitor
from ..controllers.registry import FAMILIES, build
from ..errors import ScenarioError
from ..loop.frequency import SampledLoop, default_frequencies, sampled_loop
from ..loop.margins import LoopAnalysis, analyze_loop
from ..model.config import Config
from ..model.scenario import Scenario, Zero
from ..model.scenario.spectrum import Spectrum
from ..tuning.search import bracket_and_refine

__all__ = [
    "GRID_POINTS",
    "JitterPrediction",
    "Targets",
    "Tuned",
    "check_spectral",
    "evaluate",
    "predict_jitter",
    "shared_input_loop",
    "tune",
]

GRID_POINTS = 16  # log grid over each family's knob range, to bracket the optimum
# Frequency grid of the margins during the search, four decades below Nyquist: crossings and peaks
# are refined on the exact response anyway, and each point near a plant mode costs an expm.
ANALYSIS_POINTS, ANALYSIS_DECADES = 250, 4.0


@dataclass(frozen=True)
class Targets:
    """The robustness every tuned controller must meet (issue 15).

    Attributes
    ----------
    peak_sensitivity_db : float
        Largest ``|S|`` at the plant input, dB.
    delay_margin_samples : float
        Smallest delay margin, samples.
    u_peak_sigmas : float
        The control's peak is taken as this many predicted rms; it must stay within ``u_max``.
    """

    peak_sensitivity_db: float = 6.0
    delay_margin_samples: float = 1.0
    u_peak_sigmas: float = 4.0


@dataclass(frozen=True)
class JitterPrediction:
    """Predicted stationary rms of the position (rad) and the control (V), and the parts of the former.

    ``residual_parts`` maps ``"d"``, ``"w"`` and ``"noise"`` to their rms contributions (they add in
    squares).
    """

    residual_rms: float
    u_rms: float
    residual_parts: dict


def check_spectral(scenario: Scenario) -> None:
    """Raise unless every disturbance is of kind ``psd`` or ``zero`` (what the prediction covers)."""
    for key, sig in [("d", scenario.d)] + [(f"w[{i}]", s) for i, s in enumerate(scenario.w)]:
        if not isinstance(sig, (Spectrum, Zero)):
            raise ScenarioError(
                f"[scenario] {key} must be of kind 'psd' (or 'zero') for the jitter comparison; got kind {sig.kind!r}"
            )


_INPUTS: dict[tuple, np.ndarray] = {}


def _continuous_input(loop: SampledLoop, f: np.ndarray) -> np.ndarray:
    """``loop.continuous_input(f)``, kept by plant and frequencies: it does not depend on the controller.

    Near a lightly damped plant mode every frequency costs a block exponential, and a tuning
    search analyses dozens of controllers around the same plant on the same grid.
    """
    f = np.atleast_1d(np.asarray(f, dtype=float))
    key = (loop.A.tobytes(), loop.Bin.tobytes(), loop.Ts, f.tobytes())
    if key not in _INPUTS:
        if len(_INPUTS) >= 16:
            _INPUTS.pop(next(iter(_INPUTS)))
        _INPUTS[key] = SampledLoop.continuous_input(loop, f)
    return _INPUTS[key]


@dataclass(frozen=True, eq=False)
class _SharedInputLoop(SampledLoop):
    """A :class:`SampledLoop` whose plant-only ``continuous_input`` is computed once per plant and grid."""

    def continuous_input(self, f) -> np.ndarray:
        return _continuous_input(self, f)


def shared_input_loop(axis, controller) -> SampledLoop:
    """:func:`sampled_loop`, with the controller-independent input response shared between controllers."""
    loop = sampled_loop(axis, controller)
    return _SharedInputLoop(**{f.name: getattr(loop, f.name) for f in dataclasses.fields(loop)})


def _responses(loop: SampledLoop, f: np.ndarray):
    """``(position, control)`` per unit continuous input, ``(N, 1 + nw)`` each, at ``f`` (Hz)."""
    G = _continuous_input(loop, f)
    nc = loop.Ac.shape[0]
    rhs = np.concatenate([G, np.zeros((f.size, nc, G.shape[2]))], axis=1)
    X = loop._resolvent(loop.A_cl, f, rhs)
    pos = np.hstack([loop.C1, np.zeros((1, nc))])
    return (pos @ X)[:, 0, :], (loop.C_ol @ X)[:, 0, :]


def _spectral_variance(loop: SampledLoop, sources) -> tuple[float, float]:
    """Variance of position and control from ``sources``: ``(Spectrum, column weights over [d, w...])``."""
    vz = vu = 0.0
    for spec, weights in sources:
        if spec.frequencies.size == 0:
            continue
        Hz, Hu = _responses(loop, spec.frequencies)
        vz += float(np.sum(spec.power * np.abs(Hz @ weights) ** 2))
        vu += float(np.sum(spec.power * np.abs(Hu @ weights) ** 2))
    return vz, vu


def _sources(scenario: Scenario, nw: int, which: str):
    """The spectra of ``d`` or ``w`` with the input columns they drive; one object on several channels is one source."""
    out = []
    if which == "d":
        if isinstance(scenario.d, Spectrum):
            out.append((scenario.d, np.eye(1 + nw)[:, 0]))
        return out
    groups: dict[int, tuple[Spectrum, np.ndarray]] = {}
    for i, sig in enumerate(scenario.w):
        if isinstance(sig, Spectrum):
            spec, wts = groups.get(id(sig), (sig, np.zeros(1 + nw)))
            wts = wts.copy()
            wts[1 + i] = 1.0  # the same realization on every channel it drives: their responses add
            groups[id(sig)] = (spec, wts)
    return list(groups.values())


def _stationary_covariance(A: np.ndarray, W: np.ndarray) -> np.ndarray:
    """``Sigma = A Sigma A' + W`` on the balanced ``A``: the loop's states differ by orders of magnitude in
    scale (rad, V, V s), which alone makes the Kronecker system look singular to LAPACK."""
    Ab, (sc, _perm) = sla.matrix_balance(A, permute=False, separate=True)
    Tinv = 1.0 / sc
    Sb = sla.solve_discrete_lyapunov(Ab, (Tinv[:, None] * W) * Tinv[None, :])
    return (sc[:, None] * Sb) * sc[None, :]


def predict_jitter(loop: SampledLoop, scenario: Scenario) -> JitterPrediction:
    """The stationary residual and control rms of ``loop`` under ``scenario``'s spectra and noise."""
    check_spectral(scenario)
    nw = loop.Bin.shape[1] - 1
    vz_d, vu_d = _spectral_variance(loop, _sources(scenario, nw, "d"))
    vz_w, vu_w = _spectral_variance(loop, _sources(scenario, nw, "w"))
    vz_n = vu_n = 0.0
    # A closed-loop pole within 1e-9 of the unit circle makes the Lyapunov solve meaningless: call it unbounded.
    if scenario.has_noise and np.max(np.abs(np.linalg.eigvals(loop.A_cl))) < 1 - 1e-9:
        N = np.diag(np.asarray(scenario.noise_std, dtype=float) ** 2)
        # u = Cc c + Dc (x + n): the noise reaches the plant through Gamma Dc and the controller through Bc.
        Bn = np.vstack([loop.Gamma @ loop.Dc, loop.Bc])
        Sigma = _stationary_covariance(loop.A_cl, Bn @ N @ Bn.T)
        nc = loop.Ac.shape[0]
        Cp = np.hstack([loop.C1, np.zeros((1, nc))])
        vz_n = float((Cp @ Sigma @ Cp.T)[0, 0])
        # z_k depends on the noise up to k-1 only, so the direct term adds without a cross term.
        vu_n = float((loop.C_ol @ Sigma @ loop.C_ol.T + loop.Dc @ N @ loop.Dc.T)[0, 0])
    elif scenario.has_noise:
        vz_n = vu_n = math.inf
    parts = {"d": math.sqrt(vz_d), "w": math.sqrt(vz_w), "noise": math.sqrt(vz_n)}
    return JitterPrediction(math.sqrt(vz_d + vz_w + vz_n), math.sqrt(vu_d + vu_w + vu_n), parts)


@dataclass(frozen=True, eq=False)
class Tuned:
    """A controller at its knob, with its margins and predicted jitter.

    Attributes
    ----------
    controller : Competitor
    analysis : LoopAnalysis
    prediction : JitterPrediction
    feasible : bool
        Whether it meets the targets.
    violations : tuple of str
        The targets it misses (empty when feasible).
    """

    controller: Competitor
    analysis: LoopAnalysis
    prediction: JitterPrediction
    feasible: bool
    violations: tuple[str, ...]

    @property
    def name(self) -> str:
        return self.controller.name


def evaluate(axis, controller: Competitor, scenario: Scenario, targets: Targets, *, frequencies=None) -> Tuned:
    """Margins, predicted jitter and the targets' verdict for one controller."""
    loop = shared_input_loop(axis, controller)
    f = (
        default_frequencies(controller.Ts, ANALYSIS_POINTS, decades=ANALYSIS_DECADES)
        if frequencies is None
        else frequencies
    )
    an = analyze_loop(loop, f)
    pred = predict_jitter(loop, scenario)
    bad = []
    if not an.stable:
        bad.append(f"unstable (spectral radius {an.spectral_radius:.4g})")
    if an.peak_sensitivity_db > targets.peak_sensitivity_db:
        bad.append(f"peak |S| {an.peak_sensitivity_db:.2f} dB > {targets.peak_sensitivity_db:g} dB")
    if an.delay_margin_samples < targets.delay_margin_samples:
        bad.append(f"delay margin {an.delay_margin_samples:.2f} < {targets.delay_margin_samples:g} samples")
    if targets.u_peak_sigmas * pred.u_rms > controller.u_max:
        bad.append(
            f"{targets.u_peak_sigmas:g} u_rms = {targets.u_peak_sigmas * pred.u_rms:.3g} V "
            f"> u_max = {controller.u_max:g} V"
        )
    return Tuned(controller, an, pred, not bad, tuple(bad))


def tune(
    family: str,
    config: Config,
    *,
    K,
    L,
    scenario: Scenario | None = None,
    targets: Targets = Targets(),
    lo: float | None = None,
    hi: float | None = None,
) -> Tuned:
    """The controller of ``family`` whose knob gives the least predicted jitter within ``targets``.

    Parameters
    ----------
    family : str
        A key of :data:`lqrdob_casadi.controllers.registry.FAMILIES`.
    config : Config
        The axis, the loop (``Ts``, ``u_max``, ``delay``) and, unless ``scenario`` is given, the scenario.
    K, L : arrays
        The config's designed LQR and observer gains (LQG shares ``K``; DOB-LQR keeps ``L``).
    lo, hi : float, optional
        The knob's search range (default the family's).

    Returns
    -------
    Tuned
        The best feasible point; if none is feasible, the one that misses the targets least (its
        ``feasible`` is False and ``violations`` says why).
    """
    fam = FAMILIES[family]
    scenario = config.scenario if scenario is None else scenario
    if scenario is None:
        raise ScenarioError("tuning needs a scenario: the config has no [scenario] and none was given")
    check_spectral(scenario)
    lo = fam.lo if lo is None else lo
    hi = fam.hi if hi is None else hi
    noise = scenario.noise_std

    def at(knob: float) -> Tuned:
        c = build(family, config, float(knob), K=K, L=L, noise_std=noise)
        return evaluate(config.axis, c, scenario, targets)

    def cost(t: Tuned) -> float:
        return t.prediction.residual_rms if t.feasible else math.inf

    best, points = bracket_and_refine(at, cost, lo, hi, points=GRID_POINTS)
    return best if best is not None else _best(points)


def _best(points: list[Tuned]) -> Tuned:
    ok = [p for p in points if p.feasible]
    if ok:
        return min(ok, key=lambda p: p.prediction.residual_rms)
    # None meets the targets: the one with the fewest violations, then the most sensitivity headroom.
    return min(points, key=lambda p: (len(p.violations), p.analysis.peak_sensitivity_db))
