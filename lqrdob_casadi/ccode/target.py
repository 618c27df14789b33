"""What the C generator generates: one controller of one axis, DOB-LQR or a competitor, one shape.

The generator needs, of any controller: the step Function ``(x, r, s) -> (u, s_next, d_hat,
u_raw)`` (the one the simulator runs), the loop settings (``Ts``, ``u_max``, ``delay``), what each
entry of ``s`` is, the law in words for the header, and the numbers folded into the code. A
:class:`Target` holds them; :func:`as_target` makes one of a :class:`~lqrdob_casadi.design.pipeline.Design`
(the paper's controller, the only one with a ``--params`` layout) or of a competitor of the jitter
comparison (:mod:`lqrdob_casadi.controllers`), so the wrapper, its checks, its fail-safe and
its flags are the same code for every controller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from ..controllers.base import U_PREV, U_PREV_LAW, Competitor
from ..controllers.discrete import DiscreteController
from ..controllers.doblqr import DobLqr
from ..errors import CodegenError, ConfigError, ScenarioError
from ..model.axis import Axis
from ..model.config import Config
from ..symbolic import controller_parameters, controller_step, parameter_layout
from .options import CONTROLLERS

__all__ = ["CONTROLLERS", "StateEntry", "Target", "as_target", "competitor_target", "controller_target"]


@dataclass(frozen=True)
class StateEntry:
    """A named block of the step's state ``s``: macro, size, what it is, its unit kind, its symbol.

    ``unit`` is ``"u"`` (units of the control), ``"y"``, ``"y/s"``, ``"y/s^2"`` (of the regulated
    position and its derivatives) or ``"x"`` (of the plant state). ``symbol`` is its name in the
    law (default: the macro in lower case).
    """

    macro: str
    size: int
    doc: str
    unit: str
    symbol: str = ""

    @property
    def name(self) -> str:
        return self.symbol or self.macro.lower()


@dataclass(frozen=True, eq=False)
class Target:
    """One controller to generate.

    Attributes
    ----------
    name : str
        The config's name (banner, vectors).
    family : str
        ``"DOB-LQR"``, ``"PID"``, ``"ADRC"`` or ``"LQG"``.
    axis : Axis
        The plant (state names and units; the simulator of the golden vectors).
    controller : DiscreteController or Competitor
        What the simulator runs with the generated step.
    config : Config
        The scenario of the golden vectors.
    source : str
        Where the step is defined, for the banner.
    state : tuple of StateEntry
    law : tuple of str
        The step's equations, one line each, for the header (``{sat}`` stands for the limit's line).
    constants : tuple of (name, rows, cols, doc)
        The numbers folded into the code, for the source's comment.
    notes : tuple of str
        More lines for that comment.
    knob : float or None
        The tuned knob of a competitor, with ``knob_name``.
    tuned_by : str
        ``""`` (the knob was given, or DOB-LQR as designed), ``"jitter"`` (tuned on the scenario's
        spectrum) or ``"margins"`` (no spectrum: :mod:`lqrdob_casadi.tuning.knob_default`).
    """

    name: str
    family: str
    axis: Axis
    controller: DiscreteController | Competitor
    config: Config
    source: str
    state: tuple[StateEntry, ...]
    law: tuple[str, ...]
    constants: tuple[tuple[str, int, int, str], ...]
    notes: tuple[str, ...] = ()
    knob: float | None = None
    knob_name: str = ""
    tuned_by: str = ""  # how a knob not given was chosen: "jitter" (the spectrum) or "margins" (none)

    @property
    def parametric(self) -> bool:
        """Whether the step has a ``<prefix>_params`` layout (the DOB-LQR's ``parameter_layout``)."""
        return isinstance(self.controller, DiscreteController)

    def parameters(self) -> np.ndarray | None:
        """The numbers behind ``<prefix>_params_default`` (None without a layout)."""
        return controller_parameters(self.controller) if isinstance(self.controller, DiscreteController) else None

    def step(self, *, parametric: bool = False, name: str | None = None) -> ca.Function:
        """The step ``(x, r, s[, p]) -> (u, s_next, d_hat, u_raw)``, named ``name``."""
        c = self.controller
        if isinstance(c, DiscreteController):
            return controller_step(c, parametric=parametric, name=name or "lqrdob_step")
        if parametric:
            raise ConfigError(
                f"--params: the {self.family} step has no parameter layout (only DOB-LQR's gains can be "
                "retuned at run time); generate it with its gains baked in"
            )
        return c.step_function(name=name)


def as_target(obj) -> Target:
    """``obj`` as a :class:`Target`: a Target, a Design (DOB-LQR as designed) or a DobLqr competitor."""
    if isinstance(obj, Target):
        return obj
    if isinstance(obj, Competitor):
        raise CodegenError("a competitor needs its config: use ccode.target.competitor_target(config, controller)")
    return _dob_target(obj.config, obj.axis, obj.controller)


def competitor_target(config, controller: Competitor) -> Target:
    """The generator's view of a competitor (``design.competitors.build``) for ``config``'s axis."""
    if isinstance(controller, DobLqr):
        t = _dob_target(config, config.axis, controller.controller)
        return replace(t, knob=controller.knob, knob_name=controller.knob_name)
    doc = controller.c_doc()
    return Target(
        name=config.name,
        family=controller.name,
        axis=config.axis,
        controller=controller,
        config=config,
        source=f"design.competitors.{type(controller).__name__}",
        state=tuple(StateEntry(*e) for e in doc.state),
        law=doc.law,
        constants=doc.constants,
        knob=controller.knob,
        knob_name=controller.knob_name,
    )


def controller_target(config, controller: str = "dob-lqr", *, knob: float | None = None, design=None) -> Target:
    """The controller ``lqrdob codegen --controller NAME [--knob V]`` generates for ``config``.

    Parameters
    ----------
    config : Config
    controller : str
        A key of :data:`CONTROLLERS`.
    knob : float, optional
        The family's one knob (:data:`lqrdob_casadi.controllers.registry.FAMILIES`). Without it a
        competitor is tuned by the jitter comparison's rule on the config's spectral scenario
        (:func:`lqrdob_casadi.analysis.jitter.tune`), or, when the scenario has no spectrum, is the
        most aggressive knob that keeps peak |S| <= 6 dB and a delay margin >= 1 sample
        (:func:`lqrdob_casadi.tuning.knob_default.tune_for_margins`); DOB-LQR is the config's own design.
    design : Design, optional
        ``design(config)``, if already made (its ``K`` and ``L`` are what LQG and DOB-LQR share).
    """
    from ..controllers.registry import build
    from ..design.pipeline import design as make_design

    if controller not in CONTROLLERS:
        raise ConfigError(f"--controller must be one of {sorted(CONTROLLERS)}; got {controller!r}")
    if knob is not None and (isinstance(knob, bool) or not (math.isfinite(knob) and knob > 0)):
        raise ConfigError(f"--knob must be a positive finite number (the family's knob); got {knob!r}")
    family = CONTROLLERS[controller]
    d = make_design(config) if design is None else design
    if family == "DOB-LQR" and knob is None:
        return as_target(d)
    if knob is None:
        from ..analysis.jitter import tune
        from ..tuning.jitter import jitter_scenario

        try:
            scenario = jitter_scenario(config)
        except ScenarioError:
            scenario = None  # no spectrum to tune on (the paper's d = sin t): the margin rule instead
        import warnings

        if scenario is None:
            from ..tuning.knob_default import tune_for_margins

            by_margins = tune_for_margins(family, config, K=d.K, L=d.L)
            if not by_margins.feasible:
                warnings.warn(
                    f"no {family} knob meets peak |S| <= 6 dB and delay margin >= 1 sample; taking the nearest",
                    stacklevel=2,
                )
            return replace(competitor_target(config, by_margins.controller), tuned_by="margins")
        tuned = tune(family, config, K=d.K, L=d.L, scenario=scenario)
        if not tuned.feasible:
            warnings.warn(
                f"no {family} knob meets the jitter targets; generating the nearest ({'; '.join(tuned.violations)})",
                stacklevel=2,
            )
        return replace(competitor_target(config, tuned.controller), tuned_by="jitter")
    from ..tuning.knob_default import filter_noise

    c = build(family, config, float(knob), K=d.K, L=d.L, noise_std=filter_noise(config, family))
    return competitor_target(config, c)


# What each entry of symbolic.parameter_layout is (the comments of <prefix>_params and of the core).
PARAMETER_DOCS = {
    "K1": "model-matching gain on the reference state xr (Assumption 2)",
    "K2": "model-matching gain on the reference r",
    "K": "LQR gain on the tracking error x - xr",
    "L": "observer gain, d_hat = sigma + L x (eq. 25)",
    "Phi_minus_I": "Phi - I: the plant's ZOH over Ts less the identity, the per-sample increment",
    "Gamma": "the plant's ZOH input matrix over Ts; L Gamma is the observer's gain per sample",
    "Phi_r_minus_I": "Phi_r - I: the reference model's ZOH over Ts less the identity",
    "M_r": "equilibrium of the sampled reference model per unit r, (I - Phi_r)^-1 Gamma_r = -Ar^-1 Br",
    "Phi_r_M_r": "Phi_r M_r, the reference model's response to a change of r",
    "u_max": "actuator limit, |u| <= u_max (units of u); REAL_MAX for none",
}

_DOB_LAW = (
    "xr      = e_r + M_r r_prev                     (reference state; e_r its deviation)",
    "d_hat   = sigma + L x                          (disturbance estimate, units of u)",
)
_DOB_LAW_NOW = (
    "u_raw   = K1 xr + K2 r + K (x - xr) - d_hat",
    "{sat}",
    "sigma'  = sigma - L (Phi - I) x - L Gamma (u + d_hat)   (the observer sees the applied u)",
    "e_r'    = e_r + (Phi_r - I) e_r + Phi_r M_r (r_prev - r)",
    "r_prev' = r",
)
_DOB_LAW_DELAYED = (
    "x_pred  = x + (Phi - I) x + Gamma (u_prev + d_hat)      (x at the next sample, when u acts)",
    "xr_next = e_r' + M_r r                                  (xr at the next sample)",
    "u_raw   = K1 xr_next + K2 r + K (x_pred - xr_next) - d_hat",
    "{sat}",
    "sigma'  = sigma - L (Phi - I) x - L Gamma (u_prev + d_hat)   (fed the control applied now)",
    "e_r'    = e_r + (Phi_r - I) e_r + Phi_r M_r (r_prev - r)",
    "r_prev' = r",
    U_PREV_LAW,
)


def _dob_target(config, axis, ctrl: DiscreteController) -> Target:
    nx = ctrl.nx
    state = [
        StateEntry("E_R", nx, "e_r[0..NX-1]: reference model state minus its equilibrium, xr = e_r + M_r r_prev", "x"),
        StateEntry("SIGMA", 1, "observer state, d_hat = sigma + L x", "u"),
        StateEntry("R_PREV", 1, "the reference of the previous sample", "y"),
    ]
    if ctrl.delay:
        state.append(StateEntry(*U_PREV))
    L = np.asarray(ctrl.L, float)
    l_gamma = float((L @ ctrl.Gamma)[0, 0])
    return Target(
        name=config.name,
        family="DOB-LQR",
        axis=axis,
        controller=ctrl,
        config=config,
        source="symbolic.controller_step",
        state=tuple(state),
        law=_DOB_LAW + (_DOB_LAW_DELAYED if ctrl.delay else _DOB_LAW_NOW),
        constants=tuple((n, r, c, PARAMETER_DOCS[n]) for n, (r, c) in parameter_layout(nx)),
        notes=(f"L (Phi - I) and L Gamma = {l_gamma:.6g} are formed once, before they meet x (they are of order Ts).",),
    )


def u_limit(target: Target) -> float:
    """The actuator limit of the target's controller (``inf``: none), checked to be usable."""
    u_max = float(target.controller.u_max)
    if math.isnan(u_max) or u_max <= 0:
        raise CodegenError(f"u_max must be positive or inf; got {u_max!r}")
    return u_max
