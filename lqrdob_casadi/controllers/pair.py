"""Two one-axis controllers side by side: what an engineer runs on a tip-tilt mirror without a two-axis design.

Each controller reads its own axis's states and reference and drives its own input, blind to the
coupling; together they are one controller of the coupled plant, with ``u = (u_tip, u_tilt)``,
``x = (x_tip, x_tilt)`` and ``s = (s_tip, s_tilt)``, so the two-axis analysis, simulator and
comparison run them exactly as they run the two-axis DOB-LQR.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import casadi as ca
import numpy as np
import scipy.linalg as sla

from ..modes import Family
from .base import CDoc, Controller

__all__ = ["AxisPair"]


@dataclass(frozen=True, eq=False)
class AxisPair(Controller):
    """``tip`` on the first axis, ``tilt`` on the second; build with :meth:`of`.

    Attributes
    ----------
    tip, tilt : Controller
        One-axis controllers (any family) of the same ``Ts`` and ``delay``.
    """

    tip: Controller
    tilt: Controller
    family: ClassVar[Family] = Family.DOB_LQR

    @classmethod
    def of(cls, tip: Controller, tilt: Controller, *, name: str = "two one-axis DOB-LQRs") -> AxisPair:
        if (tip.Ts, tip.delay) != (tilt.Ts, tilt.delay):
            raise ValueError(
                f"the two axes' controllers must share Ts and delay; got {tip.Ts, tip.delay} and {tilt.Ts, tilt.delay}"
            )
        return cls(
            name=name,
            Ts=tip.Ts,
            u_max=tip.u_max,
            delay=tip.delay,
            nx=tip.nx + tilt.nx,
            knob=None,
            knob_name="",
            tip=tip,
            tilt=tilt,
        )

    @property
    def nu(self) -> int:
        return 2

    @property
    def nc(self) -> int:
        return self.tip.ns + self.tilt.ns - self.delay * 2

    @property
    def ns(self) -> int:
        return self.tip.ns + self.tilt.ns

    def _step(self, x, r, s, *, sat: bool):
        n1, m1 = self.tip.nx, self.tip.ns
        a = self.tip.step_function(saturated=sat)(x[:n1], r[0], s[:m1])
        b = self.tilt.step_function(saturated=sat)(x[n1:], r[1], s[m1:])
        return tuple(ca.vertcat(p, q) for p, q in zip(a, b))

    def split_state(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(xr, sigma)`` of each axis's controller side by side (the simulator's record)."""
        s = np.asarray(s, dtype=float)
        (xa, sa), (xb, sb) = self.tip.split_state(s[..., : self.tip.ns]), self.tilt.split_state(s[..., self.tip.ns :])
        return np.concatenate([xa, xb], axis=-1), np.stack([sa, sb], axis=-1)

    def state_space(self, *, reference: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Each axis's state space (its step's Jacobian), side by side."""
        a, b = self.tip.state_space(reference=reference), self.tilt.state_space(reference=reference)
        return tuple(sla.block_diag(p, q) for p, q in zip(a, b))

    def _c_doc(self) -> CDoc:
        raise NotImplementedError("two one-axis controllers are generated one axis at a time: `lqrdob codegen` each")
