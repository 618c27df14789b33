"""The controllers a mirror engineer would pick instead of DOB-LQR, and DOB-LQR itself, one protocol.

Every one is a :class:`Competitor`: ``Ts``, ``u_max``, ``delay``, ``ns``, ``step_function()`` (the
CasADi step the simulator runs, signature of :func:`lqrdob_casadi.symbolic.controller_step`) and
``state_space()`` (what :func:`lqrdob_casadi.loop.frequency.sampled_loop` analyses), built from a
config by one constructor per family, :func:`build`, with the config's ``[loop] Ts``, ``u_max`` and
``delay``. Each family has one knob (:data:`FAMILIES`), which :mod:`lqrdob_casadi.analysis.jitter`
tunes by one rule for all.

=========  =====================================  ==========================  =================
family     controller                             knob                        module
=========  =====================================  ==========================  =================
PID        parallel PID, filtered derivative      crossover, Hz               ``pid``
ADRC       linear ADRC, ZOH of the ESO            wc, rad/s (wo = 5 wc)       ``adrc``
LQG        LQR gain on a disturbance Kalman       disturbance intensity q     ``lqg``
DOB-LQR    the paper's controller                 R scale                     ``doblqr``
=========  =====================================  ==========================  =================
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..design.lqr import riccati_gain
from ..design.matching import match_reference
from ..model.config import Config
from ..model.sampling import zoh
from .adrc import Adrc
from .base import Competitor, saturate
from .discrete import discretize
from .doblqr import DobLqr
from .lqg import Lqg
from .pid import Pid

__all__ = ["FAMILIES", "Adrc", "Competitor", "DobLqr", "Family", "Lqg", "Pid", "build", "dob_lqr", "saturate"]


def dob_lqr(config: Config, r_scale: float, L: np.ndarray, *, name: str = "DOB-LQR") -> DobLqr:
    """DOB-LQR with ``K`` from the sampled Riccati equation for ``(Q, r_scale R)`` and the observer ``L``."""
    ax, lc, loop = config.axis, config.lqr, config.loop
    K1, K2 = match_reference(ax, config.ref)
    K, _ = riccati_gain(ax.A1, ax.B1, lc.Q, np.atleast_2d(lc.R) * r_scale, Ts=loop.Ts)
    ctrl = discretize(ax, config.ref, K1, K2, K, L, loop.Ts, u_max=loop.u_max, delay=loop.delay)
    return DobLqr.wrap(name, ctrl, float(r_scale))


@dataclass(frozen=True)
class Family:
    """A controller family: its knob (name, unit, search range, log-spaced) and its constructor.

    ``make(config, knob, K, L, noise_std)`` builds the controller; ``K`` and ``L`` are the config's
    designed LQR and observer gains (LQG shares ``K``, DOB-LQR keeps ``L``).
    """

    name: str
    knob_name: str
    lo: float
    hi: float
    make: Callable[..., Competitor]


def _pid(config, knob, K, L, noise_std):
    lp = config.loop
    return Pid.tuned(config.axis, lp.Ts, knob, u_max=lp.u_max, delay=lp.delay)


def _adrc(config, knob, K, L, noise_std):
    lp = config.loop
    return Adrc.tuned(config.axis, lp.Ts, knob, u_max=lp.u_max, delay=lp.delay)


def _lqg(config, knob, K, L, noise_std):
    lp = config.loop
    return Lqg.tuned(config.axis, lp.Ts, K, knob, noise_std, u_max=lp.u_max, delay=lp.delay)


def _dob(config, knob, K, L, noise_std):
    return dob_lqr(config, knob, L)


# Search ranges wide enough that the optimum of the paper's axis is inside, not at an end.
FAMILIES = {
    "PID": Family("PID", "crossover (Hz)", 1.0, 1000.0, _pid),
    "ADRC": Family("ADRC", "wc (rad/s)", 5.0, 5000.0, _adrc),
    "LQG": Family("LQG", "q (V^2/sample)", 1e-16, 1e-2, _lqg),
    "DOB-LQR": Family("DOB-LQR", "R scale", 1e-3, 1e6, _dob),
}


def build(family: str, config: Config, knob: float, *, K=None, L=None, noise_std=None) -> Competitor:
    """The controller of ``family`` (a key of :data:`FAMILIES`) at ``knob`` for ``config``.

    The one constructor: ``[loop] Ts``, ``u_max`` and ``delay`` from the config, and the config's
    reference model (sampled at ``Ts``) as what a run's tracking is measured against.
    """
    if family not in FAMILIES:
        from ..errors import ConfigError

        raise ConfigError(f"unknown controller family {family!r}; expected one of {list(FAMILIES)}")
    c = FAMILIES[family].make(config, knob, K, L, noise_std)
    if isinstance(c, DobLqr):
        return c  # its reference model is its own
    Phi_r, Gamma_r = zoh(config.ref.Ar, config.ref.Br, config.loop.Ts)
    return dataclasses.replace(c, reference=(Phi_r, Gamma_r))
