"""The paper's DOB-LQR with the speed differenced from the position (``[loop] sensors = "differenced"``).

What firmware without a model does: the position ``y`` read, the speed its backward difference
``(y_k - y_k-1) / Ts``, and the paper's step (``K x`` and eq. 18) run on ``x_hat = (y, (y - y_prev)
/ Ts)`` unchanged. The difference is a filter in the loop, half a sample of lag in the speed term
(``(1 - z^-1) / Ts`` against ``s``), and the design, the certificate, ``lqrdob analyze``, the
simulator, the robustness sweep and the C all see it (the step is one
:class:`~.measured.MeasuredDobLqr`). Only a position/speed axis
(:func:`~lqrdob_casadi.model.scenario.noise.is_position_speed`) has a speed to difference.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import ClassVar

import casadi as ca
import numpy as np

from ..errors import ConfigError
from ..model.scenario.noise import is_position_speed
from .doblqr import DobLqr
from .measured import MeasuredDobLqr

__all__ = ["DifferencedDobLqr", "differenced_refusal", "with_differenced_speed"]


@dataclass(frozen=True, eq=False)
class DifferencedDobLqr(MeasuredDobLqr):
    """The paper's DOB-LQR on the position and its backward difference (``[loop] sensors = "differenced"``).

    ``e = (y_prev, primed)``; with ``y`` the position read::

        y_ref   = y_prev if primed else y           (at init and rearm: the first difference is 0)
        x_hat   = (y, (y - y_ref) / Ts)             the backward difference, no model
        (u, s_paper', d_hat) = paper step (x_hat, r, s_paper)
        y_prev' = y,  primed' = 1

    **The first sample.** The controller starts (the simulator's ``s = 0``, the C's ``init``) and
    restarts (``rearm``, which has no bumpless start here) at rest, ``s = 0``, and ``s`` cannot hold
    a position not yet read. With ``y_prev = 0`` alone the first difference would be ``y_0 / Ts``:
    a mirror re-armed 1 mrad off zero at 10 kHz would read 10 rad/s and the law kick ``K2 10 rad/s``.
    The flag ``primed`` (0 at rest, 1 after a sample) makes the first ``y_ref`` the first ``y``, so the
    first difference is 0, whatever the position; it is a comparison in C (no libm), and the same
    code runs in the simulator, the golden vectors and the C. The step is linearised at
    ``primed = 1`` (:meth:`operating_state`), the loop it runs after its first sample; there
    ``primed' = 1`` is a constant, a pole at 0 that neither ``y`` nor ``u`` reaches.
    """

    sensors: ClassVar[str] = "differenced"

    @property
    def ne(self) -> int:
        """``(y_prev, primed)``."""
        return 2 * self.ny

    def operating_state(self) -> np.ndarray:
        s = np.zeros(self.ns)
        s[self.ny : 2 * self.ny] = 1.0  # primed: the loop after its first sample
        return s

    def _estimate(self, y, e):
        y_prev, primed = e[: self.ny], e[self.ny :]
        y_ref = ca.if_else(primed != 0, y_prev, y)
        x_hat = ca.vertcat(y, (y - y_ref) / self.Ts)

        def shift(x_hat, u_applied, d_hat):
            return ca.vertcat(y, ca.DM.ones(self.ny))

        return x_hat, shift

    def _c_estimator(self):
        blocks = (
            ("Y_PREV", self.ny, "the position read last sample", "y", "y_prev"),
            ("PRIMED", self.ny, "1 once a sample is read; 0 at init and rearm (the first difference is 0)", "1"),
        )
        before = (
            "y_ref   = primed != 0 ? y_prev : y            (init and rearm: the first difference is 0)",
            "x_hat   = (y, (y - y_ref) / Ts)               (the speed: the backward difference of the position)",
        )
        after = ("y_prev' = y,  primed' = 1",)
        return blocks, before, after, ()


def with_differenced_speed(ctrl: DobLqr, axis) -> DifferencedDobLqr:
    """``ctrl`` reading the position ``C1 x`` alone, its speed the backward difference (:class:`DifferencedDobLqr`).

    Raises
    ------
    ConfigError
        Naming ``[loop] sensors``, for two inputs or an axis that is not position/speed (a lag state
        cannot be differenced from the position: "position" estimates it).
    """
    if ctrl.nu != 1:
        raise ConfigError("[loop] sensors = 'differenced' is for one axis; a tip-tilt mirror's step reads both states")
    if not is_position_speed(axis.A1, axis.B1, axis.C1):
        raise ConfigError(differenced_refusal(axis.nx))
    fields = {f.name: getattr(ctrl, f.name) for f in dataclasses.fields(DobLqr)}
    return DifferencedDobLqr(**fields, Cm=np.asarray(axis.C1, dtype=float).reshape(1, -1))


def differenced_refusal(nx: int) -> str:
    """Why ``[loop] sensors = "differenced"`` is refused on an axis that is not position/speed."""
    return (
        f"[loop] sensors = 'differenced' feeds the step the position and its backward difference as the speed, "
        f"so it needs a position/speed axis (C1 = [1, 0], x1' = x2); this axis has {nx} states "
        f"(a lag state cannot be differenced from the position): use 'position', which estimates them"
    )
