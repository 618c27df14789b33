"""PID with a peak filter at each vibration line: what a firmware engineer adds when lines dominate.

The PID of :mod:`.pid` on a shaped error: for each line ``f_i`` of the scenario's spectrum a
resonant *peak filter* ``g_i B_i(z)`` is added to the error, in series before the PID::

    e_bar = e + sum_i g_i B_i(z) e,         u = PID(e_bar),    so   C(z) = C_pid(z) (1 + sum_i g_i B_i(z))

``B_i`` is the second-order band-pass ``2 zeta w s / (s^2 + 2 zeta w s + w^2)`` at ``w = 2 pi f_i``,
discretized by Tustin prewarped at ``w``: at the line its gain is exactly 1 and its phase exactly 0,
so the loop gain there is multiplied by ``1 + g_i`` without a phase change, and ``|S|`` has a notch
(a deep minimum, about ``|S_pid| / (1 + g_i)``) at each line. Its width is the resonator's settling
time ``tau`` (``zeta = 1 / (w tau)``, the half-power width ``1 / (pi tau)`` Hz): the same width as
the line models of the limit and of the spectrum DOB-LQR (``[observer] line_settling``, default
0.5 s). The filter, with ``alpha = 1 / tan(w Ts / 2)`` and ``a0 = alpha^2 + 2 zeta alpha + 1``::

    B_i(z) = b0 (1 - z^-2) / (1 + a1 z^-1 + a2 z^-2),   b0 = 2 zeta alpha / a0,
    a1 = 2 (1 - alpha^2) / a0,   a2 = (alpha^2 - 2 zeta alpha + 1) / a0

runs in transposed direct form II (two states per line): ``y = b0 e + w1``, ``w1' = w2 - a1 y``,
``w2' = -b0 e - a2 y``.

**Anti-windup of the peak filters.** Under saturation the filters advance on ``e_aw = e + (u -
u_raw) / Kp``, the error whose proportional action is the output applied (``e`` itself while
``|u_raw| <= u_max``, so the unsaturated step is unchanged to the bit): a filter's input is then
about ``-sum_i g_i y_i``, its own output fed back, and it unwinds. Fed the raw error instead, a
saturated start (0.2 rad and more on ``paper-jitter`` at 300 Hz) locked the loop at +-u_max in a
limit cycle at the 29 Hz line, 0.055 rad and 9.2 rad/s at 14 s (issue 32): the raised loop gain at
a line is what a saturated loop cannot deliver, and the filter, like an integrator, winds up.

**The gain rule.** Far above the line ``B_i`` is a lag of magnitude ``~ 2 zeta w_i / w``: a
large ``g_i`` eats phase at the crossover. So the peak filters together may add a share ``eps``
(:data:`PEAK_SHARE`, 5 %, about 3 deg of phase) of the PID's gain at the crossover, split equally:
``g_i = (eps / n) / |B_i(exp(j wc Ts))|``. ``eps`` is the family's second knob
(:mod:`lqrdob_casadi.tuning.two_knobs`); the first, the crossover, is the PID's, and ``Kp`` puts
``|L| = 1`` at it with the filters included.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import casadi as ca
import numpy as np

from ..errors import ConfigError
from ..model.axis import Axis
from ..modes import Family
from .base import CDoc
from .pid import INTEGRAL_RATIO, Pid, fixed_shape, unit_gain

__all__ = ["PEAK_SHARE", "PidResonant", "peak_filter"]

PEAK_SHARE = 0.05  # the peak filters' share of the PID's gain at the crossover, all lines together


def peak_filter(f_hz: float, Ts: float, tau: float) -> tuple[float, float, float]:
    """``(b0, a1, a2)`` of the prewarped Tustin band-pass at ``f_hz`` settling in ``tau`` s (module docstring)."""
    w = 2 * math.pi * f_hz
    alpha = 1.0 / math.tan(w * Ts / 2)
    zeta = 1.0 / (w * tau)
    a0 = alpha**2 + 2 * zeta * alpha + 1
    return 2 * zeta * alpha / a0, 2 * (1 - alpha**2) / a0, (alpha**2 - 2 * zeta * alpha + 1) / a0


def _response(coeffs, z: complex) -> complex:
    b0, a1, a2 = coeffs
    return b0 * (1 - z**-2) / (1 + a1 / z + a2 / z**2)


@dataclass(frozen=True, eq=False)
class PidResonant(Pid):
    """The PID of :class:`~.pid.Pid` on the error shaped by a peak filter per vibration line.

    Attributes
    ----------
    lines_hz : tuple of float
        The line frequencies, Hz (the filters' order in the state).
    gains : tuple of float
        ``g_i``, each filter's gain at its line.
    coeffs : tuple of (b0, a1, a2)
        Each filter's coefficients (:func:`peak_filter`).
    share : float
        ``eps``, the filters' share of the PID's gain at the crossover.
    """

    family: ClassVar[Family] = Family.PID_RESONANT

    lines_hz: tuple[float, ...]
    gains: tuple[float, ...]
    coeffs: tuple[tuple[float, float, float], ...]
    share: float

    @property
    def nc(self) -> int:
        return 3 + 2 * len(self.lines_hz)  # (I, D, e_bar_prev, then (w1, w2) per line)

    def _step(self, x, r, s, *, sat: bool):
        I, D, e_prev = s[0], s[1], s[2]
        e = r - ca.mtimes(ca.DM(self.C1), x)
        e_bar = e
        for i, (g, (b0, _, _)) in enumerate(zip(self.gains, self.coeffs)):
            e_bar = e_bar + g * (b0 * e + s[3 + 2 * i])
        u, I_store, D_new, u_raw, I_new = self._law(e_bar, I, D, e_prev, sat=sat)
        # Anti-windup of the resonators: they advance on the error the applied output answers, e +
        # (u - u_raw) / Kp (e itself unless limited). Fed the raw error under saturation, the line's
        # resonator keeps the loop at +-u_max in a limit cycle at its line (issue 32).
        e_aw = e + (u - u_raw) * (1.0 / self.Kp)  # a product: no division in the C step
        peaks = []
        for i, (b0, a1, a2) in enumerate(self.coeffs):
            y = b0 * e_aw + s[3 + 2 * i]
            peaks += [s[4 + 2 * i] - a1 * y, -b0 * e_aw - a2 * y]
        return u, ca.vertcat(I_store, D_new, e_bar, *peaks, *([u] if self.delay else [])), -I_new, u_raw

    def _c_doc(self) -> CDoc:
        doc = super()._c_doc()
        n = len(self.lines_hz)
        lines = ", ".join(f"{f:g}" for f in self.lines_hz)
        law = (
            "e       = r - C1 x                            (position error)",
            "y_i     = b0_i e + w1_i                       (peak filter i, transposed direct form II)",
            "e_bar   = e + sum_i g_i y_i                   (the error with the lines' loop gain raised)",
            "I_new   = I + Ki Ts e_bar                     (backward-Euler integral)",
            "D'      = a D + b (e_bar - e_prev)            (Tustin derivative filter)",
            "u_raw   = Kp e_bar + I_new + D'",
            "{sat}",
            "I'      = I_new + (Ts / Tt) (u - u_raw)       (back-calculation anti-windup, 0 unless limited)",
            "e_aw    = e + (u - u_raw) / Kp                (the peak filters' anti-windup: e unless limited)",
            "w1_i'   = w2_i - a1_i (b0_i e_aw + w1_i)",
            "w2_i'   = -b0_i e_aw - a2_i (b0_i e_aw + w1_i)",
            "e_prev' = e_bar",
            "d_hat   = -I_new                              (the integral holds -d at rest)",
        )
        peak = ("PEAK", 2 * n, f"the peak filters' states (w1, w2) at {lines} Hz", "y", "w")
        coeffs = ("b0, a1, a2, g", n, 4, f"each peak filter's coefficients and gain (lines {lines} Hz)")
        state = (*doc.state[:2], ("E_PREV", 1, "the shaped position error of the previous sample", "y"), peak)
        return CDoc(state, law, (*doc.constants, coeffs))

    @classmethod
    def tuned(  # type: ignore[override]
        cls,
        axis: Axis,
        Ts: float,
        crossover_hz: float,
        lines_hz,
        *,
        tau: float = 0.5,
        share: float = PEAK_SHARE,
        u_max: float = math.inf,
        delay: int = 0,
        integral_ratio: float = INTEGRAL_RATIO,
    ) -> PidResonant:
        """The resonant PID crossing over at ``crossover_hz`` with a peak filter at each of ``lines_hz``.

        Lines at or above Nyquist are left out (a sampled filter cannot sit there).
        """
        if not (math.isfinite(share) and share > 0):
            raise ConfigError(f"the peak filters' share must be a positive number; got {share!r}")
        if not (math.isfinite(tau) and tau > 0):
            raise ConfigError(f"the peak filters' settling time must be a positive number of seconds; got {tau!r}")
        wc, Td, Tf = fixed_shape(Ts, crossover_hz, integral_ratio)
        lines = tuple(sorted({float(f) for f in lines_hz if 0 < f < 0.5 / Ts}))
        coeffs = tuple(peak_filter(f, Ts, tau) for f in lines)
        zc = np.exp(1j * wc * Ts)
        gains = tuple(share / len(lines) / abs(_response(c, zc)) for c in coeffs)

        def make(Kp: float) -> PidResonant:
            return cls(
                "PID-RESONANT",
                Ts,
                u_max,
                delay,
                axis.nx,
                crossover_hz,
                "crossover (Hz)",
                Kp,
                Kp * wc / integral_ratio,
                Kp * Td,
                Tf,
                axis.C1,
                lines,
                gains,
                coeffs,
                float(share),
            )

        return make(unit_gain(make(1.0), axis, wc))
