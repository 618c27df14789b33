"""The observer's gain of the bandwidth rule, the check that its sampled pole is where it belongs, and the
warnings of a certified loop sampled too slowly for its plant, reference model or observer.

``L = wo B1^+`` (the least-norm gain with ``L B1 = wo``) puts the continuous observer's pole at
``-wo``; sampled at ``Ts`` the pole is ``1 - L Gamma``, which must lie in ``(0, 1)``. Both the
pipeline and the R search of the targets (:mod:`.targets`) choose ``L`` so and check it here.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..model.axis import Axis
from ..model.sections import Config
from .certify import DobCertificate, SampledLoopCertificate
from .lqr import LqrDesign, source_warnings

__all__ = [
    "OBSERVER_FRACTION",
    "SAMPLES_PER_PERIOD",
    "bandwidth_gain",
    "check_observer_pole",
    "design_warnings",
    "fastest_oscillation",
    "fitness_warnings",
]

# A plant mode must be sampled at least this many times a period for the ZOH's input gain to keep
# B1's direction (the observer's gain per sample L Gamma positive).
SAMPLES_PER_PERIOD = 20


def bandwidth_gain(axis: Axis, bandwidth: float) -> np.ndarray:
    """The least-norm observer gain with ``L B1 = bandwidth`` (rad/s).

    See Also
    --------
    dob_lmi : certifies the gain.
    lqrdob_casadi.synthesis.hinf.hinf_dob : the baseline's gain for the same bandwidth cap.
    """
    B1 = axis.B1
    return bandwidth * B1.T / (B1.T @ B1)[0, 0]


def check_observer_pole(axis: Axis, bandwidth: float, L: np.ndarray, Gamma: np.ndarray, Ts: float) -> None:
    """Raise :class:`ConfigError` unless the sampled observer pole ``1 - L Gamma`` lies in ``(0, 1)``.

    ``L`` is the bandwidth gain (:func:`bandwidth_gain`) of ``bandwidth`` rad/s and ``Gamma`` the
    ZOH input matrix at ``Ts``; the message says which of ``Ts`` and the bandwidth to change.
    """
    ax = axis
    # L Gamma < 1 keeps the discrete observer pole 1 - L Gamma inside (0, 1): no ringing.
    LG = float((L @ Gamma)[0, 0])
    if LG <= 0:
        # The sampled input gain Gamma has turned against B1: the plant's own modes swing through
        # more than half a period within one sample, and no observer bandwidth mends that.
        fast = float(np.max(np.abs(np.linalg.eigvals(ax.A1))))
        raise ConfigError(
            f"[loop] Ts = {Ts:g} s is too slow for the plant: the observer's sampled gain L Gamma = {LG:.3g} "
            f"is not positive, because the plant's fastest mode ({fast:.4g} rad/s) turns {Ts * fast:.3g} rad "
            f"within one sample; sample at least {SAMPLES_PER_PERIOD} times that mode's frequency "
            f"(Ts <= {2 * np.pi / SAMPLES_PER_PERIOD / fast:.3g} s)"
        )
    if LG >= 1:
        raise ConfigError(
            f"[observer] bandwidth = {bandwidth:g} rad/s is too fast for Ts = {Ts:g} s: the discrete "
            f"observer pole 1 - L Gamma = {1 - LG:.3g} must lie in (0, 1); keep the bandwidth well below "
            f"1/Ts = {1 / Ts:g} rad/s (default {2 * np.pi / Ts / 50:.4g})"
        )


# Sample at least 20 times the frequency of the fastest mode of the plant and the reference model:
# Ts * |lambda| <= 2 pi / 20. Keep the observer bandwidth below a tenth of the sampling frequency:
# (L B1) Ts <= 2 pi / 10. Slower sampling or a faster observer is certified but leaves the ZOH's
# half-sample delay and the discrete observer's own lag in the loop's response.
OBSERVER_FRACTION = 10


def fastest_oscillation(M: np.ndarray) -> float:
    """``|lambda|`` (rad/s) of the fastest oscillatory mode of ``M``: 0 when every mode is real.

    A real mode has no period for the sample rate to resolve: the ZOH samples it exactly, and one
    faster than the rate has decayed within a sample. The driver lag's pole ``-1/T`` is such a mode,
    and so is the reference model's copy of it, which Assumption 2 makes it keep: asking for a
    faster ``Ts`` on their account would ask the user to change what neither the user nor the rate
    can, so the rate rule reads the oscillatory modes alone.
    """
    lam = np.linalg.eigvals(M)
    osc = lam[np.abs(lam.imag) > 1e-9 * np.maximum(1.0, np.abs(lam))]
    return float(np.max(np.abs(osc))) if osc.size else 0.0


def _slow_loop_remedy(config: Config) -> str:
    """What changes a loop slower than its reference model: the weights, unless the targets choose ``R``."""
    if config.lqr.targets:
        # The targets' search rescales R until they bind: a Q raised against R is scaled back.
        return (
            "[lqr] targets choose R, so a Q raised relative to R is scaled back by them: slow the reference "
            "model ([reference] wn or Ar) to the loop's pace, or relax the target that binds"
        )
    return "raise Q relative to R or shorten Ts"


def fitness_warnings(config: Config, L: np.ndarray, sampled: SampledLoopCertificate) -> tuple[str, ...]:
    """Reasons a certified loop may still not do its job, each with its rule and its numbers.

    - the sample rate is too slow for an oscillatory mode of the reference model or the plant:
      ``Ts |lambda| > 2 pi / 20`` (:func:`fastest_oscillation`: real modes, such as a driver lag, are
      sampled exactly and ask nothing of the rate);
    - the feedback loop's slowest error mode is slower than the reference model's slowest mode, so
      the error outlives the transient it should track;
    - the observer bandwidth ``L B1`` is beyond what ``Ts`` supports: ``(L B1) Ts > 2 pi / 10``.
    """
    ax, ref, Ts = config.axis, config.ref, config.loop.Ts
    out = []
    limit = 2 * np.pi / SAMPLES_PER_PERIOD
    for what, M in (("reference model", ref.Ar), ("plant", ax.A1)):
        fast = fastest_oscillation(M)
        if Ts * fast > limit:
            out.append(
                f"sample rate too slow for the {what}: its fastest oscillatory mode is {fast:.4g} rad/s and "
                f"Ts * |lambda| = {Ts * fast:.3g} > 2 pi/{SAMPLES_PER_PERIOD} = {limit:.3g} (sample at least "
                f"{SAMPLES_PER_PERIOD} times the mode's frequency: Ts <= {limit / fast:.3g} s)"
            )
    ref_tau = 1.0 / float(np.min(-np.linalg.eigvals(ref.Ar).real))
    loop_tau = sampled.loop_time_constant
    if loop_tau > ref_tau:
        out.append(
            f"the feedback loop's slowest error mode (time constant {loop_tau:.4g} s, spectral radius "
            f"{sampled.loop_rho:.9f}) is slower than the reference model's ({ref_tau:.4g} s): the tracking error "
            f"outlives the transient; {_slow_loop_remedy(config)}"
        )
    wo = float(abs((L @ ax.B1)[0, 0]))
    olimit = 2 * np.pi / OBSERVER_FRACTION
    if wo * Ts > olimit:
        out.append(
            f"observer bandwidth L B1 = {wo:.4g} rad/s is beyond what Ts = {Ts:g} s supports: "
            f"(L B1) Ts = {wo * Ts:.3g} "
            f"> 2 pi/{OBSERVER_FRACTION} = {olimit:.3g} (keep it below {olimit / Ts:.4g} rad/s)"
        )
    return tuple(out)


def design_warnings(
    config: Config, L: np.ndarray, sampled: SampledLoopCertificate, lqr: LqrDesign, dob_certificate: DobCertificate
) -> tuple[str, ...]:
    """Certified but unfit (:func:`fitness_warnings`), a solver's gain, an asked level unmet."""
    # An [observer] gamma left to its default is no promise the user asked for: unmet, it is no warning.
    dob = dob_certificate.warnings() if config.observer.gamma_asked else ()
    return fitness_warnings(config, L, sampled) + source_warnings(lqr) + dob
