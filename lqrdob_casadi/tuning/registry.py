"""The controller families, their knobs, and the one constructor of a controller from a config.

Every controller is a :class:`~lqrdob_casadi.controllers.base.Controller`, built from a config by
:func:`build` with the config's ``[loop] Ts``, ``u_max`` and ``delay``. Each family has one knob
(:data:`FAMILIES`), which :mod:`lqrdob_casadi.tuning.rule` tunes by one rule for all.

=========  =====================================  ==========================  =================
family     controller                             knob                        module
=========  =====================================  ==========================  =================
PID        parallel PID, filtered derivative      crossover, Hz               ``pid``
PID-RES.   the PID, a peak filter at each line    crossover, Hz               ``resonant``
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

from ..controllers.adrc import DEFAULT_OBSERVER_RATIO, Adrc
from ..controllers.base import Controller
from ..controllers.doblqr import DobLqr
from ..controllers.lqg import Lqg
from ..controllers.pid import INTEGRAL_RATIO, Pid
from ..controllers.position import from_loop
from ..controllers.resonant import PEAK_SHARE, PidResonant
from ..errors import ConfigError
from ..model.config import Config
from ..model.sampling import zoh
from ..model.scenario.spectrum import Spectrum
from ..modes import Family, ObserverMethod
from ..synthesis.bandwidth import bandwidth_gain
from ..synthesis.lqr import riccati_gain
from ..synthesis.matching import match_reference

__all__ = ["FAMILIES", "FamilyEntry", "SecondKnob", "build", "dob_lqr", "family_of", "scenario_lines"]


def dob_lqr(config: Config, r_scale: float, L: np.ndarray, *, name: str = "DOB-LQR") -> DobLqr:
    """DOB-LQR with ``K`` from the sampled Riccati equation for ``(Q, r_scale R)`` and the observer ``L``."""
    ax, lc, loop = config.axis, config.lqr, config.loop
    K1, K2 = match_reference(ax, config.ref)
    K, _ = riccati_gain(ax.A1, ax.B1, lc.Q, np.atleast_2d(lc.R) * r_scale, Ts=loop.Ts)
    ctrl = from_loop(ax, config.ref, K1, K2, K, L, loop)
    return ctrl.named(name, float(r_scale))


@dataclass(frozen=True)
class SecondKnob:
    """A family's natural second knob, fixed at ``default`` in the one-knob rule and searched by
    :mod:`lqrdob_casadi.tuning.two_knobs`.

    ``make(config, knob, K, L, noise_std, knob2)`` builds the controller at both knobs; at
    ``knob2 = default(config)`` it is the one-knob family's controller (``None``: the value the
    config's design chose, e.g. LQG's LQR gain).
    """

    name: str
    lo: float
    hi: float
    default: Callable[[Config], float | None]
    make: Callable[..., Controller]
    first_range: tuple[float, float] | None = (
        None  # the first knob's range when this one is free (default the family's)
    )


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
    second: SecondKnob | None = None

    @property
    def name(self) -> str:
        """The family's label: ``"PID"``, ``"DOB-LQR"``, ..."""
        return self.family.label


def _pid(config, knob, K, L, noise_std, knob2=INTEGRAL_RATIO):
    lp = config.loop
    return Pid.tuned(config.axis, lp.Ts, knob, u_max=lp.u_max, delay=lp.delay, integral_ratio=knob2)


def scenario_lines(config: Config) -> tuple[float, ...]:
    """The vibration lines (Hz) of the config's spectral ``d`` and ``w``: where a resonant PID puts its filters."""
    sc = config.scenario
    if sc is None:
        return ()
    return tuple(sorted({f for s in (sc.d, *sc.w) if isinstance(s, Spectrum) for f, _ in s.lines}))


def _pid_resonant(config, knob, K, L, noise_std, knob2=PEAK_SHARE):
    lp = config.loop
    return PidResonant.tuned(
        config.axis,
        lp.Ts,
        knob,
        scenario_lines(config),
        tau=config.observer.line_settling,
        share=knob2,
        u_max=lp.u_max,
        delay=lp.delay,
    )


def _adrc(config, knob, K, L, noise_std, knob2=DEFAULT_OBSERVER_RATIO):
    lp = config.loop
    return Adrc.tuned(config.axis, lp.Ts, knob, observer_ratio=knob2, u_max=lp.u_max, delay=lp.delay)


def _lqg(config, knob, K, L, noise_std, knob2=None):
    # knob2: the R scale of the LQG's own LQR gain (sampled Riccati, (Q, knob2 R)); None: the config's K.
    # Not the measurement-noise scale: with the disturbance a random walk, the Kalman gain depends on
    # q / scale only, so that pair is one knob (tests/test_two_knobs.py checks it).
    lp = config.loop
    if knob2 is not None:
        ax, lc = config.axis, config.lqr
        K, _ = riccati_gain(ax.A1, ax.B1, lc.Q, np.atleast_2d(lc.R) * knob2, Ts=lp.Ts)
    return Lqg.tuned(config.axis, lp.Ts, K, knob, noise_std, u_max=lp.u_max, delay=lp.delay)


def _dob(config, knob, K, L, noise_std, knob2=None):
    # knob2: the observer's bandwidth L B1 (rad/s), the least-norm gain of the bandwidth rule.
    return dob_lqr(config, knob, L if knob2 is None else bandwidth_gain(config.axis, knob2))


def _dob_bandwidth(config: Config) -> float | None:
    """The DOB-LQR's second knob as designed: ``L B1`` of the config's bandwidth observer, rad/s.

    None for a given ``L``: the one-knob DOB-LQR's gain is not then the bandwidth rule's at any
    value. (With ``method = "spectrum"`` the family's DOB-LQR keeps the bandwidth observer.)
    """
    return None if config.observer.method is ObserverMethod.GIVEN else config.observer.bandwidth


# Search ranges wide enough that the optimum of the paper's axis is inside, not at an end; the second
# knobs' ranges bracket their textbook values (the one-knob rule's) with room on both sides.
FAMILIES = {
    Family.PID: FamilyEntry(
        Family.PID,
        "crossover (Hz)",
        1.0,
        1000.0,
        _pid,
        SecondKnob("integral ratio (wc / integral zero)", 1.0, 200.0, lambda c: INTEGRAL_RATIO, _pid),
    ),
    Family.PID_RESONANT: FamilyEntry(
        Family.PID_RESONANT,
        "crossover (Hz)",
        1.0,
        1000.0,
        _pid_resonant,
        SecondKnob("peak share (of |C| at crossover)", 1e-3, 1.0, lambda c: PEAK_SHARE, _pid_resonant),
    ),
    Family.ADRC: FamilyEntry(
        Family.ADRC,
        "wc (rad/s)",
        5.0,
        5000.0,
        _adrc,
        SecondKnob("wo / wc", 1.5, 50.0, lambda c: DEFAULT_OBSERVER_RATIO, _adrc),
    ),
    Family.LQG: FamilyEntry(
        Family.LQG,
        "q (V^2/sample)",
        1e-16,
        1e-2,
        _lqg,
        SecondKnob("LQR R scale", 1e-3, 1e6, lambda c: None, _lqg),
    ),
    Family.DOB_LQR: FamilyEntry(
        Family.DOB_LQR,
        "R scale",
        1e-3,
        1e6,
        _dob,
        # With a fast observer the LQR may be nearly off (u ~ -d_hat): the R scale's optimum then lies
        # beyond the one-knob range (1e7 on paper-jitter), so the two-knob search reaches 1e10.
        SecondKnob("observer bandwidth L B1 (rad/s)", 30.0, 3e4, _dob_bandwidth, _dob, (1e-3, 1e10)),
    ),
}


def family_of(family: Family | str, *, what: str = "controller family") -> Family:
    """``family`` as a :class:`~lqrdob_casadi.modes.Family` (``"pid"`` or ``"PID"`` alike), or a clear error."""
    try:
        return Family(family)
    except ValueError:
        raise ConfigError(f"{what} must be one of {[f.value for f in Family]}; got {family!r}") from None


def build(
    family: Family | str, config: Config, knob: float, *, K=None, L=None, noise_std=None, knob2: float | None = None
) -> Controller:
    """The controller of ``family`` at ``knob`` (and its second knob ``knob2``, if given) for ``config``.

    The one constructor: ``[loop] Ts``, ``u_max`` and ``delay`` from the config (its fraction, when
    the output is written, too: every loop and run of the controller see it; a competitor's tuning
    formula sees the whole part), and the config's reference model (sampled at ``Ts``) as what a
    run's tracking is measured against (DOB-LQR follows its own).
    """
    fam = FAMILIES[family_of(family)]
    if knob2 is None:
        c = fam.make(config, knob, K, L, noise_std)
    elif fam.second is None:
        raise ConfigError(f"the {fam.name} family has no second knob")
    else:
        c = fam.second.make(config, knob, K, L, noise_std, float(knob2))
    if isinstance(c, DobLqr):
        return c  # its reference model is its own; from_loop gave it the fraction
    Phi_r, Gamma_r = zoh(config.ref.Ar, config.ref.Br, config.loop.Ts)
    return dataclasses.replace(c, reference=(Phi_r, Gamma_r), fraction=config.loop.fraction)
