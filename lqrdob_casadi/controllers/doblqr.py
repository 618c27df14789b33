"""The paper's DOB-LQR in the comparison's protocol: the project's own step and state space.

The step is :func:`lqrdob_casadi.symbolic.controller_step` and the state space
:func:`lqrdob_casadi.loop.frequency.controller_state_space`, both of the
:class:`~lqrdob_casadi.controllers.discrete.DiscreteController`; this wrapper only adds the knob. The
knob is a scale ``rho`` on the LQR weight ``R``: ``K`` from the sampled Riccati equation with
``(Q, rho R)`` (the sampled LMI's nominal optimum; the certified LMI design of the ``paper`` preset
differs from it by 0.03 %), the observer ``L`` kept as designed.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .base import Competitor
from .discrete import DiscreteController

__all__ = ["DobLqr"]


@dataclass(frozen=True, eq=False)
class DobLqr(Competitor):
    """A DOB-LQR controller (:class:`DiscreteController`) with a name and a knob."""

    controller: DiscreteController

    @property
    def nc(self) -> int:
        return self.controller.ns - self.delay

    def step_function(self, *, saturated: bool = True, name: str | None = None) -> ca.Function:
        from ..symbolic import controller_step

        ctrl = self.controller
        if not saturated:
            ctrl = _replace(ctrl, u_max=np.inf)
        return controller_step(ctrl, name=name or "lqrdob_step")

    def state_space(self):
        from ..loop.frequency import controller_state_space

        return controller_state_space(self.controller)

    def split_state(self, s):
        return self.controller.split_state(s)

    @classmethod
    def wrap(cls, name: str, controller: DiscreteController, knob: float | None = None) -> DobLqr:
        c = controller
        return cls(name, c.Ts, c.u_max, c.delay, c.nx, knob, "R scale", c)


def _replace(ctrl: DiscreteController, **kw) -> DiscreteController:
    import dataclasses

    return dataclasses.replace(ctrl, **kw)
