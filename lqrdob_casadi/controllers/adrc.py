"""Linear ADRC: a second-order extended-state observer with Gao's bandwidth parametrization.

Gao, "Scaling and bandwidth-parameterization based controller tuning", ACC 2003. The axis is taken
as ``y'' = f + b0 u`` with ``b0 = C1 A1 B1`` (the high-frequency gain; ``C1 B1 = 0``) and everything
else, the plant's own stiffness and damping included, lumped into the *total disturbance* ``f``.
The ESO estimates ``z = (y, y', f)``::

    z' = A z + B b0 u + Lo (y - z1),   A = [[0,1,0],[0,0,1],[0,0,0]],  B = (0, 1, 0),
    Lo = (3 wo, 3 wo^2, wo^3)          (all three observer poles at -wo)

and the control cancels ``f`` and places a critically damped pair at ``-wc``::

    u = (kp (r - z1) - kd z2 - z3) / b0,   kp = wc^2,  kd = 2 wc.

The one knob is ``wc`` (rad/s); ``wo = k wc`` with ``k`` fixed (default 5, the middle of Gao's 3-10).
Discretized exactly: the ESO is a linear system in ``(u, y)``, both held over the sample, so its ZOH
``z_k+1 = Phi_o z_k + Gamma_u u_k + Gamma_y y_k`` is exact for that input (``Phi_o = expm((A - Lo C) Ts)``).
The control at ``t_k`` uses ``z_k``, built from data up to ``t_k-1``: the ZOH observer is a
one-step predictor. It is fed the saturated ``u``, so it does not wind up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import casadi as ca
import numpy as np

from .._digits import significant
from ..errors import ModelError
from ..model.axis import Axis
from ..model.sampling import zoh
from ..modes import Family
from .base import CDoc, Controller, saturate

__all__ = ["DEFAULT_OBSERVER_RATIO", "Adrc", "eso_matrices"]

DEFAULT_OBSERVER_RATIO = 5.0  # wo / wc


def eso_matrices(wo: float, b0: float):
    """The continuous ESO ``z' = (A - Lo C) z + [B b0, Lo] (u, y)``: returns ``(A - Lo C, [B b0, Lo])``."""
    A = np.diag([1.0, 1.0], k=1)
    Lo = np.array([[3 * wo], [3 * wo**2], [wo**3]])
    C = np.array([[1.0, 0.0, 0.0]])
    B = np.array([[0.0], [b0], [0.0]])
    return A - Lo @ C, np.hstack([B, Lo])


@dataclass(frozen=True, eq=False)
class Adrc(Controller):
    """Linear ADRC with the ZOH of its ESO.

    Attributes
    ----------
    wc, wo : float
        Controller and observer bandwidths, rad/s.
    b0 : float
        High-frequency gain of the axis, ``C1 A1 B1``.
    Phi_o, Gamma_o : arrays
        ZOH of the ESO; ``Gamma_o[:, 0]`` per unit ``u``, ``Gamma_o[:, 1]`` per unit ``y``.
    C1 : (1, nx) array
    """

    family: ClassVar[Family] = Family.ADRC

    wc: float
    wo: float
    b0: float
    Phi_o: np.ndarray
    Gamma_o: np.ndarray
    C1: np.ndarray

    @property
    def nc(self) -> int:
        return 3

    def _step(self, x, r, s, *, sat: bool):
        z = s[:3]
        y = ca.mtimes(ca.DM(self.C1), x)
        u_raw = (self.wc**2 * (r - z[0]) - 2 * self.wc * z[1] - z[2]) / self.b0
        u = saturate(u_raw, self.u_max, sat)
        u_applied = s[3] if self.delay else u
        G = ca.DM(self.Gamma_o)
        z_next = ca.mtimes(ca.DM(self.Phi_o), z) + G[:, 0] * u_applied + G[:, 1] * y
        return u, ca.vertcat(z_next, *([u] if self.delay else [])), z[2] / self.b0, u_raw

    def _c_doc(self) -> CDoc:
        applied = "u_prev" if self.delay else "u"
        return CDoc(
            (
                ("Z1", 1, "ESO estimate of the position y = C1 x", "y"),
                ("Z2", 1, "ESO estimate of its rate", "y/s"),
                ("Z3", 1, "ESO estimate of the total disturbance f (y'' = f + b0 u)", "y/s^2"),
            ),
            (
                "y       = C1 x",
                "u_raw   = (wc^2 (r - z1) - 2 wc z2 - z3) / b0",
                "{sat}",
                f"z'      = Phi_o z + Gamma_u {applied} + Gamma_y y    (the ESO's exact ZOH over Ts)",
                "d_hat   = z3 / b0                           (the total disturbance, input-referred)",
            ),
            (
                ("wc", 1, 1, f"controller bandwidth, {self.wc:.6g} rad/s"),
                ("b0", 1, 1, f"high-frequency gain C1 A1 B1, {self.b0:.6g}"),
                ("Phi_o", 3, 3, f"ZOH of the ESO over Ts (observer poles at -wo = -{self.wo:.6g} rad/s)"),
                ("Gamma_u, Gamma_y", 3, 2, "the ESO's ZOH input matrices for u and y"),
                ("C1", *self.C1.shape, "the regulated output, y = C1 x"),
            ),
        )

    @classmethod
    def tuned(
        cls,
        axis: Axis,
        Ts: float,
        wc: float,
        *,
        observer_ratio: float = DEFAULT_OBSERVER_RATIO,
        u_max: float = math.inf,
        delay: int = 0,
    ) -> Adrc:
        """The ADRC of bandwidth ``wc`` (rad/s), ``wo = observer_ratio wc``, for ``axis`` sampled at ``Ts``."""
        if not (wc > 0 and observer_ratio > 0):
            raise ModelError(
                f"ADRC wc and observer_ratio must be positive; got wc={wc!r}, observer_ratio={observer_ratio!r}"
            )
        C1, A1, B1 = axis.C1, axis.A1, axis.B1
        hf = float((C1 @ B1)[0, 0])
        b0 = float((C1 @ A1 @ B1)[0, 0])
        if abs(hf) > 1e-12 * max(1.0, abs(b0)) or b0 == 0:
            raise ModelError(
                f"second-order ADRC needs an axis of relative degree 2 (C1 B1 = 0, C1 A1 B1 != 0); got C1 B1 = {hf:g}, "
                f"C1 A1 B1 = {b0:g}"
            )
        wo = observer_ratio * wc
        Ae, Be = eso_matrices(wo, b0)
        # The ZOH's last bits follow the BLAS kernel (Phi_o and Gamma_o moved in their 16th digit under
        # Prescott, and the generated C with them): rounded to the controller's digits where they are
        # made. Significant digits alone, not controller_digits: the ESO's entries span 14 decades
        # (1e-8 to 6e5 on paper-jitter), none zero, so a share of the largest would zero true entries.
        Phi_o, Gamma_o = (significant(M) for M in zoh(Ae, Be, Ts))
        return cls("ADRC", Ts, u_max, delay, axis.nx, wc, "wc (rad/s)", wc, wo, b0, Phi_o, Gamma_o, C1)
