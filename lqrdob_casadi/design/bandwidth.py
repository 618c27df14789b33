"""The observer's gain of the bandwidth rule, and the check that its sampled pole is where it belongs.

``L = wo B1^+`` (the least-norm gain with ``L B1 = wo``) puts the continuous observer's pole at
``-wo``; sampled at ``Ts`` the pole is ``1 - L Gamma``, which must lie in ``(0, 1)``. Both the
pipeline and the R search of the targets (:mod:`.targets`) choose ``L`` so and check it here.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..model.axis import Axis

__all__ = ["SAMPLES_PER_PERIOD", "bandwidth_gain", "check_observer_pole"]

# A plant mode must be sampled at least this many times a period for the ZOH's input gain to keep
# B1's direction (the observer's gain per sample L Gamma positive).
SAMPLES_PER_PERIOD = 20


def bandwidth_gain(axis: Axis, bandwidth: float) -> np.ndarray:
    """The least-norm observer gain with ``L B1 = bandwidth`` (rad/s).

    See Also
    --------
    dob_lmi : certifies the gain.
    lqrdob_casadi.design.hinf.hinf_dob : the baseline's gain for the same bandwidth cap.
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
