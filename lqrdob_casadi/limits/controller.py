"""A linear controller given by its matrices: the limit's controller (:mod:`lqrdob_casadi.limits`).

The observer-based form of every stabilising controller (Youla-Kucera, :mod:`lqrdob_casadi.limits.plant`)::

    e   = y - C xh                               y = S x: the channels measured
    u   = sat(F xh + Cq xi + Dq e)               Q(z) = Cq (zI - Aq)^-1 Bq + Dq, on the innovation
    xh' = A xh + B u + H (C xh - y)              the predictor, fed the control as applied
    xi' = Aq xi + Bq e

With ``delay = 1`` the plant model ``(A, B, C)`` carries the delay state, so ``xh`` predicts the
control in flight as well, and the computed ``u`` is applied at the next sample (``u_prev``). It is a
regulator about zero: the jitter comparison's reference is zero, and ``r`` is not read.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import casadi as ca
import numpy as np

from ..controllers.base import CDoc, Controller, saturate
from ..modes import Family

__all__ = ["YoulaController"]


@dataclass(frozen=True, eq=False)
class YoulaController(Controller):
    """The observer-based controller with the Youla parameter ``Q`` (see the module).

    Attributes
    ----------
    A, B, C, F, H : arrays
        The plant model (with its delay state), the state feedback and the predictor gain.
    select : (ny, nx) array
        The measured channels of ``x``.
    Aq, Bq, Cq, Dq : arrays
        ``Q`` from the innovation (``ny``) to ``u``.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    F: np.ndarray
    H: np.ndarray
    select: np.ndarray
    Aq: np.ndarray
    Bq: np.ndarray
    Cq: np.ndarray
    Dq: np.ndarray
    family: ClassVar[Family] = Family.LQG

    @property
    def nc(self) -> int:
        return self.A.shape[0] + self.Aq.shape[0]

    def _step(self, x, r, s, *, sat: bool):
        n = self.A.shape[0]
        xh, xi = s[:n], s[n : self.nc]
        y = ca.mtimes(ca.DM(self.select), x)
        e = y - ca.mtimes(ca.DM(self.C), xh)
        u_raw = ca.mtimes(ca.DM(self.F), xh) + ca.mtimes(ca.DM(self.Cq), xi) + ca.mtimes(ca.DM(self.Dq), e)
        u = saturate(u_raw, self.u_max, sat)
        xh_n = ca.mtimes(ca.DM(self.A), xh) + ca.DM(self.B) * u - ca.mtimes(ca.DM(self.H), e)
        xi_n = ca.mtimes(ca.DM(self.Aq), xi) + ca.mtimes(ca.DM(self.Bq), e)
        s_next = ca.vertcat(xh_n, xi_n, u) if self.delay else ca.vertcat(xh_n, xi_n)
        return u, s_next, ca.DM.zeros(1), u_raw

    def _c_doc(self) -> CDoc:
        raise NotImplementedError("the limit's controller is a yardstick, not generated as C")
