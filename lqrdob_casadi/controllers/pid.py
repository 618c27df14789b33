"""PID with a filtered derivative, the default of every mirror driver, tuned by its crossover.

Parallel form on the position error ``e = r - C1 x``::

    C(s) = Kp + Ki / s + Kd s / (1 + Tf s)

One knob, the crossover ``wc = 2 pi crossover_hz``; the shape is fixed around it. The derivative
term's zero and pole sit a factor 3 below and above ``wc`` (``Tf = 1 / (3 wc)``, ``Td + Tf = 3 / wc``),
so its phase lead peaks at ``wc`` (53 deg); the integral's zero is at ``wc / 10`` (``Ki = Kp wc / 10``);
``Kp`` puts ``|L| = 1`` at ``wc`` on the exact sampled loop (ZOH plant, this discretization).

Discretization: backward Euler for the integral (``I_k = I_k-1 + Ki Ts e_k``) and Tustin for the
derivative filter (``D_k = a D_k-1 + b (e_k - e_k-1)``, ``a = (2 Tf - Ts) / (2 Tf + Ts)``,
``b = 2 Kd / (2 Tf + Ts)``). Anti-windup by back-calculation (Astrom and Hagglund, "Advanced PID
Control", 2006, sec. 3.5): the stored integral gets ``(Ts / Tt) (u - u_raw)`` with ``Tt = sqrt(Ti Td)``,
which is zero while ``|u_raw| <= u_max``. With ``delay = 1`` the computed ``u`` is applied a sample
later (the tuning sees that delay; a PID has no model to predict with).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import casadi as ca
import numpy as np

from .._digits import significant
from ..errors import ConfigError
from ..model.axis import Axis
from ..model.sampling import zoh
from ..modes import Family
from .base import CDoc, Controller, saturate

__all__ = ["INTEGRAL_RATIO", "LEAD_RATIO", "Pid", "fixed_shape", "unit_gain"]

LEAD_RATIO = 3.0  # derivative zero at wc / 3, filter pole at 3 wc
INTEGRAL_RATIO = 10.0  # integral zero at wc / 10


@dataclass(frozen=True, eq=False)
class Pid(Controller):
    """A discrete parallel PID with filtered derivative and back-calculation anti-windup.

    Attributes
    ----------
    Kp, Ki, Kd, Tf : float
        Gains (V/rad, V/(rad s), V s/rad) and derivative filter constant (s).
    C1 : (1, nx) array
        The position output the PID regulates.
    """

    family: ClassVar[Family] = Family.PID

    Kp: float
    Ki: float
    Kd: float
    Tf: float
    C1: np.ndarray

    @property
    def nc(self) -> int:
        return 3  # (I, D, e_prev)

    @property
    def Tt(self) -> float:
        """Back-calculation time constant ``sqrt(Ti Td)``, ``Ti = Kp / Ki``, ``Td = Kd / Kp``."""
        return math.sqrt((self.Kp / self.Ki) * (self.Kd / self.Kp)) if self.Ki > 0 and self.Kd > 0 else self.Ts

    def _law(self, e, I, D, e_prev, *, sat: bool):
        """``(u, I_store, D_new, u_raw, I_new)``: the PID on the error ``e`` (shared with :mod:`.resonant`)."""
        Ts = self.Ts
        a = (2 * self.Tf - Ts) / (2 * self.Tf + Ts)
        b = 2 * self.Kd / (2 * self.Tf + Ts)
        I_new = I + self.Ki * Ts * e
        D_new = a * D + b * (e - e_prev)
        u_raw = self.Kp * e + I_new + D_new
        u = saturate(u_raw, self.u_max, sat)
        I_store = I_new + (Ts / self.Tt) * (u - u_raw)  # zero unless saturated
        return u, I_store, D_new, u_raw, I_new

    def _step(self, x, r, s, *, sat: bool):
        I, D, e_prev = s[0], s[1], s[2]
        e = r - ca.mtimes(ca.DM(self.C1), x)
        u, I_store, D_new, u_raw, I_new = self._law(e, I, D, e_prev, sat=sat)
        # d_hat: the integral holds -d at rest, the PID's implicit estimate of the input disturbance.
        return u, ca.vertcat(I_store, D_new, e, *([u] if self.delay else [])), -I_new, u_raw

    def _c_doc(self) -> CDoc:
        a = (2 * self.Tf - self.Ts) / (2 * self.Tf + self.Ts)
        b = 2 * self.Kd / (2 * self.Tf + self.Ts)
        return CDoc(
            (
                ("I", 1, "the integral term, after anti-windup", "u", "I"),
                ("D", 1, "the filtered derivative term", "u", "D"),
                ("E_PREV", 1, "the position error of the previous sample", "y"),
            ),
            (
                "e       = r - C1 x                            (position error)",
                "I_new   = I + Ki Ts e                         (backward-Euler integral)",
                "D'      = a D + b (e - e_prev)                (Tustin derivative filter)",
                "u_raw   = Kp e + I_new + D'",
                "{sat}",
                "I'      = I_new + (Ts / Tt) (u - u_raw)       (back-calculation anti-windup, 0 unless limited)",
                "e_prev' = e",
                "d_hat   = -I_new                              (the integral holds -d at rest)",
            ),
            (
                ("Kp", 1, 1, f"proportional gain, {self.Kp:.6g} (units of u per unit of C1 x)"),
                ("Ki", 1, 1, f"integral gain, {self.Ki:.6g} per s"),
                ("a", 1, 1, f"derivative filter pole, (2 Tf - Ts) / (2 Tf + Ts) = {a:.6g} (Tf = {self.Tf:.6g} s)"),
                ("b", 1, 1, f"derivative gain per sample, 2 Kd / (2 Tf + Ts) = {b:.6g} (Kd = {self.Kd:.6g} s)"),
                ("Ts / Tt", 1, 1, f"anti-windup gain per sample, {self.Ts / self.Tt:.6g} (Tt = sqrt(Ti Td))"),
                ("C1", *self.C1.shape, "the regulated output, y = C1 x"),
            ),
        )

    @classmethod
    def tuned(
        cls,
        axis: Axis,
        Ts: float,
        crossover_hz: float,
        *,
        u_max: float = math.inf,
        delay: int = 0,
        integral_ratio: float = INTEGRAL_RATIO,
    ) -> Pid:
        """The PID of the fixed shape whose sampled loop crosses over at ``crossover_hz`` (Hz).

        ``integral_ratio`` puts the integral's zero at ``wc / integral_ratio`` (the second knob of
        :mod:`lqrdob_casadi.tuning.two_knobs`; default :data:`INTEGRAL_RATIO`).
        """
        wc, Td, Tf = fixed_shape(Ts, crossover_hz, integral_ratio)
        name, knob_name = "PID", "crossover (Hz)"
        unit = cls(name, Ts, u_max, delay, axis.nx, crossover_hz, knob_name, 1.0, wc / integral_ratio, Td, Tf, axis.C1)
        Kp = unit_gain(unit, axis, wc)
        # Kp * wc / ratio, in this order: the one-knob rows keep their digits (benchmarks/json_outputs.py).
        Ki = Kp * wc / integral_ratio
        return cls(name, Ts, u_max, delay, axis.nx, crossover_hz, knob_name, Kp, Ki, Kp * Td, Tf, axis.C1)


def fixed_shape(Ts: float, crossover_hz: float, integral_ratio: float) -> tuple[float, float, float]:
    """``(wc, Td, Tf)`` of the fixed shape around the crossover, the knobs checked."""
    if not 0 < crossover_hz < 0.5 / Ts:
        raise ConfigError(f"PID crossover_hz must lie in (0, {0.5 / Ts:g}) Hz (below Nyquist); got {crossover_hz!r}")
    if not (math.isfinite(integral_ratio) and integral_ratio > 0):
        raise ConfigError(f"PID integral_ratio must be a positive number; got {integral_ratio!r}")
    wc = 2 * math.pi * crossover_hz
    Tf = 1.0 / (LEAD_RATIO * wc)
    return wc, LEAD_RATIO / wc - Tf, Tf


def unit_gain(unit: Controller, axis: Axis, wc: float) -> float:
    """The ``Kp`` that puts ``|L| = 1`` at ``wc`` for a controller ``unit`` built with ``Kp = 1``.

    The controller's whole response is linear in ``Kp`` (every gain is ``Kp`` times a shape), so
    ``Kp = 1 / |C(z) P(z)|`` at ``z = exp(j wc Ts)``, the delay included, on the ZOH plant, to
    :data:`~lqrdob_casadi._digits.SIGNIFICANT` digits (:mod:`lqrdob_casadi._digits`).
    """
    Ts = unit.Ts
    Ac, Bc, Cc, Dc = unit.state_space()
    Phi, Gam = zoh(axis.A1, axis.B1, Ts)
    z = np.exp(1j * wc * Ts)
    Px = np.linalg.solve(z * np.eye(axis.nx) - Phi, Gam)  # x per unit u
    Cz = Cc @ np.linalg.solve(z * np.eye(Ac.shape[0]) - Ac, Bc) + Dc
    # The solves' last bits follow the BLAS kernel (Kp moved in its 16th digit under Prescott, and
    # the generated C with it): rounded to the controller's digits here, where Kp is made, so Ki, Kd
    # and the C's constants (scalar products of Kp, exact in IEEE arithmetic) are the same anywhere.
    return float(significant(1.0 / abs((Cz @ Px)[0, 0])))
