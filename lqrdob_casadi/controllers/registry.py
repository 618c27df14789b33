"""The controller families, their knobs, and the one constructor of a controller from a config.

Every controller is a :class:`~lqrdob_casadi.controllers.base.Controller`, built from a config by
:func:`build` with the config's ``[loop] Ts``, ``u_max`` and ``delay``. Each family has one knob
(:data:`FAMILIES`), which :mod:`lqrdob_casadi.tuning.rule` tunes by one rule for all.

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
from ..errors import ConfigError
from ..model.config import Config
from ..model.sampling import zoh
from ..modes import Family
from .adrc import Adrc
from .base import Controller
from .doblqr import DobLqr, discretize
from .lqg import Lqg
from .pid import Pid

__all__ = ["FAMILIES", "FamilyEntry", "build", "dob_lqr", "family_of"]


def dob_lqr(config: Config, r_scale: float, L: np.ndarray, *, name: str = "DOB-LQR") -> DobLqr:
    """DOB-LQR with ``K`` from the sampled Riccati equation for ``(Q, r_scale R)`` and the observer ``L``."""
    ax, lc, loop = config.axis, config.lqr, config.loop
    K1, K2 = match_reference(ax, config.ref)
    K, _ = riccati_gain(ax.A1, ax.B1, lc.Q, np.atleast_2d(lc.R) * r_scale, Ts=loop.Ts)
    ctrl = discretize(ax, config.ref, K1, K2, K, L, loop.Ts, u_max=loop.u_max, delay=loop.delay)
    return ctrl.named(name, float(r_scale))


@dataclass(frozen=True)
class FamilyEntry:
    """A controller family's knob (what it is, with its unit; its search range, log-spaced) and constructor.

    ``make(config, knob, K, L, noise_std)`` builds the controller; ``K`` and ``L`` are the config's
    designed LQR and observer gains (LQG shares ``K``, DOB-LQR keeps ``L``).
    """

    family: Family
    knob_name: str
    lo: float
    hi: float
    make: Callable[..., Controller]

    @property
    def name(self) -> str:
        """The family's label: ``"PID"``, ``"DOB-LQR"``, ..."""
        return self.family.label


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
    Family.PID: FamilyEntry(Family.PID, "crossover (Hz)", 1.0, 1000.0, _pid),
    Family.ADRC: FamilyEntry(Family.ADRC, "wc (rad/s)", 5.0, 5000.0, _adrc),
    Family.LQG: FamilyEntry(Family.LQG, "q (V^2/sample)", 1e-16, 1e-2, _lqg),
    Family.DOB_LQR: FamilyEntry(Family.DOB_LQR, "R scale", 1e-3, 1e6, _dob),
}


def family_of(family: Family | str, *, what: str = "controller family") -> Family:
    """``family`` as a :class:`~lqrdob_casadi.modes.Family` (``"pid"`` or ``"PID"`` alike), or a clear error."""
    try:
        return Family(family)
    except ValueError:
        raise ConfigError(f"{what} must be one of {[f.value for f in Family]}; got {family!r}") from None


def build(family: Family | str, config: Config, knob: float, *, K=None, L=None, noise_std=None) -> Controller:
    """The controller of ``family`` at ``knob`` for ``config``.

    The one constructor: ``[loop] Ts``, ``u_max`` and ``delay`` from the config, and the config's
    reference model (sampled at ``Ts``) as what a run's tracking is measured against (DOB-LQR
    follows its own).
    """
    c = FAMILIES[family_of(family)].make(config, knob, K, L, noise_std)
    if isinstance(c, DobLqr):
        return c  # its reference model is its own
    Phi_r, Gamma_r = zoh(config.ref.Ar, config.ref.Br, config.loop.Ts)
    return dataclasses.replace(c, reference=(Phi_r, Gamma_r))
