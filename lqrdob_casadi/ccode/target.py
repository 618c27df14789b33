"""What the C generator generates: one controller of one axis, DOB-LQR or a competitor, one shape.

The generator needs, of any controller: the step Function ``(x, r, s) -> (u, s_next, d_hat,
u_raw)`` (the one the simulator runs), the loop settings (``Ts``, ``u_max``, ``delay``), what each
entry of ``s`` is, the law in words for the header, and the numbers folded into the code. A
:class:`Target` holds them; :func:`as_target` makes one of a :class:`~lqrdob_casadi.synthesis.pipeline.Design`
(the paper's controller, the only one with a ``--params`` layout) or of a competitor of the jitter
comparison (:mod:`lqrdob_casadi.controllers`), so the wrapper, its checks, its fail-safe and
its flags are the same code for every controller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..controllers.base import Controller
from ..controllers.spectrum import SpectrumDobLqr
from ..errors import CodegenError, ConfigError
from ..model.axis import Axis
from ..model.config import Config
from ..model.tiptilt import TipTilt
from ..model.tiptilt_config import TipTiltConfig

__all__ = ["StateEntry", "Target", "as_target", "target_of", "target_of_tip_tilt", "u_limit"]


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
    axis : Axis or TipTilt
        The plant (state names and units; the simulator of the golden vectors): a
        :class:`~lqrdob_casadi.model.tiptilt.TipTilt` for the two-axis step (``nu = 2``).
    controller : DobLqr or Controller
        What the simulator runs with the generated step.
    config : Config or TipTiltConfig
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
    axis: Axis | TipTilt
    controller: Controller
    config: Config | TipTiltConfig
    source: str
    state: tuple[StateEntry, ...]
    law: tuple[str, ...]
    constants: tuple[tuple[str, int, int, str], ...]
    notes: tuple[str, ...] = ()
    knob: float | None = None
    knob_name: str = ""
    tuned_by: str = ""  # how a knob not given was chosen: "jitter" (the spectrum) or "margins" (none)
    spectrum: bool = False  # the spectrum DOB-LQR: its --params layout and re-arm from ccode.spectrum

    @property
    def layout(self) -> tuple[tuple[str, int, int, str], ...]:
        """``(name, rows, cols, doc)`` of ``<prefix>_params`` in ``p`` order (the DOB-LQR's: its constants)."""
        if self.spectrum:
            from .spectrum import layout

            return layout(self.controller)
        return self.constants

    @property
    def nu(self) -> int:
        """Inputs of the step: 1, or 2 for both axes of a tip-tilt mirror (``r``, ``u`` of ``nu`` entries)."""
        return int(getattr(self.controller, "nu", 1))

    @property
    def parametric(self) -> bool:
        """Whether the step has a ``<prefix>_params`` layout (its numbers can be data: DOB-LQR's)."""
        return self.spectrum or self.controller.parameters() is not None

    def parameters(self) -> np.ndarray | None:
        """The numbers behind ``<prefix>_params_default`` (None without a layout)."""
        if self.spectrum:
            from .spectrum import values

            return values(self.controller)
        return self.controller.parameters()

    def step(self, *, parametric: bool = False, name: str | None = None) -> ca.Function:
        """The step ``(x, r, s[, p]) -> (u, s_next, d_hat, u_raw)``, named ``name``."""
        if parametric and not self.parametric and self.controller.ny != self.controller.nx:
            raise ConfigError(
                f"--params: a DOB-LQR with [loop] sensors = {getattr(self.controller, 'sensors', 'position')!r} "
                "folds its estimator into its step and has "
                "no parameter layout yet; generate it with its gains baked in, or use sensors = 'state'"
            )
        if parametric and not self.parametric:
            raise ConfigError(
                f"--params: the {self.controller.name} step has no parameter layout (only DOB-LQR's gains, the "
                "paper's or the fixed spectrum one's, can be retuned at run time); generate it with its gains baked in"
            )
        if parametric and self.spectrum:
            from .spectrum import parametric_step

            return parametric_step(self.controller, name=name)
        return self.controller.step_function(parametric=parametric, name=name)


def as_target(obj) -> Target:
    """``obj`` as a :class:`Target`: a Target, a :class:`~lqrdob_casadi.selection.select.Choice` (any
    family), a :class:`~lqrdob_casadi.synthesis.pipeline.Design` (the DOB-LQR as designed) or a
    :class:`~lqrdob_casadi.synthesis.tiptilt.TipTiltDesign` (both axes in one step)."""
    if isinstance(obj, Target):
        return obj
    if isinstance(obj, Controller):
        raise CodegenError("a controller needs its config: use ccode.target.target_of(config, controller)")
    if isinstance(obj.config, TipTiltConfig):
        return target_of_tip_tilt(obj.config, obj.controller)
    return target_of(obj.config, obj.controller, tuned_by=getattr(obj, "tuned_by", ""))


def _source(controller: Controller) -> str:
    """Where the step is defined, for the banner: the symbolic step of a parametric one, else its class."""
    cls = type(controller)
    module = cls.__module__.removeprefix("lqrdob_casadi.")
    return "symbolic.controller_step" if controller.parameters() is not None else f"{module}.{cls.__name__}"


def target_of(config, controller: Controller, *, tuned_by: str = "") -> Target:
    """The generator's view of ``controller`` (any family) on ``config``'s axis, or on both axes of a
    tip-tilt config (:func:`target_of_tip_tilt`)."""
    doc = controller.c_doc()
    two_axis = isinstance(config, TipTiltConfig)
    notes = (
        (*doc.notes, "Both axes in one step: r, u, d_hat, u_raw hold (tip, tilt); each u saturates alone.")
        if two_axis
        else doc.notes
    )
    return Target(
        name=config.name,
        family=controller.family.label,
        axis=config.plant,
        controller=controller,
        config=config,
        source=_source(controller),
        state=tuple(StateEntry(*e) for e in doc.state),
        law=doc.law,
        constants=doc.constants,
        notes=notes,
        knob=controller.knob,
        knob_name=controller.knob_name if controller.knob is not None else "",  # as designed: no knob
        tuned_by=tuned_by,
        spectrum=isinstance(controller, SpectrumDobLqr),
    )


def target_of_tip_tilt(config, ctrl: Controller) -> Target:
    """The generator's view of a two-axis controller on a tip-tilt config: one step for both axes, ``x``
    the plant's ``nx`` states, ``r`` and ``u`` one entry per axis (tip, tilt), in rad and V as the
    one-axis paper preset. The paper's two-axis DOB-LQR or the spectrum one (``[observer] method =
    "spectrum"``)."""
    if not isinstance(config, TipTiltConfig):
        raise CodegenError(f"target_of_tip_tilt needs a tip-tilt config; got a {type(config).__name__}")
    if getattr(ctrl, "nu", 1) != config.plant.nu:
        raise CodegenError(f"a two-axis target drives both axes (nu = {config.plant.nu}); got nu = {ctrl.nu}")
    return target_of(config, ctrl)


def u_limit(target: Target) -> float:
    """The actuator limit of the target's controller (``inf``: none), checked to be usable."""
    u_max = float(target.controller.u_max)
    if math.isnan(u_max) or u_max <= 0:
        raise CodegenError(f"u_max must be positive or inf; got {u_max!r}")
    return u_max
