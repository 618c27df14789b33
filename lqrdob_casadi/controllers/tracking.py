"""The spectrum DOB-LQR that tracks its lines: the paper's law on an observer scheduled on each line's frequency.

The law is the spectrum DOB-LQR's (:mod:`.spectrum`), unchanged::

    u = K1 xr + K2 r + K (x_hat - xr) - d_hat

What changes is where the observer's line models sit. Every line of the scenario moves by the same
fraction ``x`` of its frequency (a machine that changes speed moves all its lines together; the
scenario's ``line_motion`` and the drift limit's drift are of that kind), and the observer's model
``Phi_a``, its gain ``M`` and its cancellation row ``Dplus = Gamma^+ G`` are a table on a grid of
``x`` over ``+-line_drift`` (designed by :mod:`lqrdob_casadi.spectral.tracking`), interpolated linearly at
the estimate ``x_hat`` inside the step (hat weights ``max(0, 1 - |x_hat - x_i| / h)``: comparisons
and products only). ``K``, ``K1``, ``K2`` and ``Gamma_a`` do not depend on the lines.

**The frequency estimate: the phase advance of the observer's own line states** (the pulse-pair, or
lag-one autocorrelation, estimator of Doppler radar: D. S. Zrnic, "Spectral moment estimates from
correlated pulse pairs", IEEE Trans. Aerospace and Electronic Systems 13(4), 1977; S. Kay, "A fast
and accurate single frequency estimator", IEEE Trans. ASSP 37(12), 1989, is its weighted form). Each
line ``l`` is one resonator of the observer, states ``(eta, eta')``; its phasor ``z = c (eta' + j w_l
(1 + x_hat) eta)`` (``c`` its output's gain, so ``|z|`` is the line's amplitude in V; at the scheduled
frequency, so that it is a circle and not an ellipse, whose lag-one angle is biased towards 0) turns
by the phase advance ``w Ts`` a sample. A part of ``z`` that does not turn is no line: a constant
input disturbance (a drive's offset) sits in the resonators as a static deflection, and counted as a
line's power at phase advance 0 it pulled the estimate to ``-1``, the range's lower edge (0.2 V on
paper-jitter: ten times the 29 Hz line's power). So the step removes ``z``'s own average ``m``
(over the same ``line_tracking_time``, a first-order high-pass on the phasor: linear and
time-invariant, it scales a turning phasor and keeps its phase advance) and keeps ``z - m`` of the
last sample and the lag-one products averaged over ``line_tracking_time`` (forgetting factor
``lambda``)::

    m_l'  = lambda m_l + (1 - lambda) z_l,k                    (two real states; z~ = z - m)
    R1_l' = lambda R1_l + (1 - lambda) z~_l,k conj(z~_l,k-1)   (two real states: Im and Re)
    R2_l' = lambda R2_l + (1 - lambda) R1_l'                   (averaged again)
    D_l + j C_l = 2 R1_l - R2_l                                (Brown's double smoothing)
    theta_l = atan(C_l / D_l)                                  (the phase advance, an odd series)
    1 + x_hat = sum D_l f_l theta_l / (2 pi Ts sum D_l f_l^2)  (least squares, each line by its power)

over the lines whose power ``D_l`` is above their floor ``D_min,l`` (a constant of the design,
:func:`lqrdob_casadi.spectral.tracking.power_floor`; with none above it the estimate is 0, the nominal
schedule), clipped to ``+-line_drift``. The floor is what keeps the high-pass's leftovers out: without
any line, the products of what it leaves of a deflection decay towards 0 but stay signals of either
sign, and counted, their angles threw the schedule between the range's edges.

One average lags a ramp by its averaging time (``1 %/s`` times ``0.1 s`` is 0.05 Hz at 52 Hz, wider
than a narrow line model); twice the average less the average of the average (R. G. Brown,
*Smoothing, Forecasting and Prediction of Discrete Time Series*, Prentice-Hall, 1963) follows a
ramp without lag, at the cost of more scatter.

Why this estimator and not an adaptive notch or a PLL: the observer
already separates the lines (each resonator's estimate is its line, filtered from the noise and the
other lines by the Kalman gain), and the estimate of an LTI filter driven by a sinusoid turns at the
sinusoid's frequency, not at the model's: the phase advance is unbiased whatever the schedule's
point (a PLL or a notch adapts a model of its own and converges only from near the truth, and would
be a second estimator of what the observer already estimates). It adds eight states a line and one, no
division by a signal that can be zero (a power at or below its floor, which is positive, leaves the
nominal schedule) and no libm call.
Its limits: the series needs a small phase advance (``w Ts <= 0.25`` rad, lines below ``fs / 25``),
and one common fraction for every line (lines of independent machines would need a table over
several fractions).

The schedule runs on ``x_hat``, the estimate slew-limited to ``max_rate`` a sample: the rate its
certificate holds for (:mod:`lqrdob_casadi.spectral.schedule`; a switched family of nearly undamped
line models has no common Lyapunov function, as a swing pumped at the right moments shows).

The state ``s = (xp, xr, z_prev (2 a line), C1, D1, C2, D2 (one each a line), x_hat, m (2 a line)[, u_prev])``;
the step without the estimate's update and at ``x_hat = 0`` is the spectrum DOB-LQR on the grid's
middle point, so the loop's linearisation at rest (:meth:`Controller.state_space`) is that loop with
the estimator's ``6 L`` forgetting poles, ``2 L`` one-sample delays and the schedule's integrator beside it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import casadi as ca
import numpy as np

from ..modes import Family
from .base import CDoc, Controller, saturate
from .spectrum import SpectrumDobLqr, current_estimate

__all__ = ["MAX_PHASE_ADVANCE", "TrackingDobLqr", "hat_weights", "phase_advance"]

MAX_PHASE_ADVANCE = 0.25  # rad a sample: the atan series below is exact to 5e-7 rad there


def phase_advance(q):
    """``atan(q)`` for ``|q| <= tan(0.25)`` by its odd series to ``q^11`` (no libm in the step)."""
    q2 = q * q
    return q * (1 + q2 * (-1 / 3 + q2 * (1 / 5 + q2 * (-1 / 7 + q2 * (1 / 9 - q2 / 11)))))


def hat_weights(x, grid: np.ndarray) -> list:
    """Linear interpolation's weights on a uniform ``grid`` at ``x`` (inside it): ``max(0, 1 - |x - x_i| / h)``."""
    h = float(grid[1] - grid[0])
    return [ca.fmax(0.0, 1.0 - ca.fabs(x - float(g)) / h) for g in grid]


@dataclass(frozen=True, eq=False)
class TrackingDobLqr(Controller):
    """The spectrum DOB-LQR with its line models scheduled on the estimated line frequency (see the module).

    Attributes
    ----------
    nominal : SpectrumDobLqr
        The design at the nominal lines (its ``K1, K2, K, Gamma, Cm, select``, the reference model
        and the weights are shared by every point of the table).
    grid : (n,) array
        The fractional offsets ``x_i`` of the table, uniform over ``+-drift``.
    Phi_table, M_table, Dplus_table : (n, ...) arrays
        ``Phi_a``, ``M`` and ``Gamma^+ G`` at each ``x_i``.
    lines : (L, 3) array
        Per line: the index of its resonator's first state in ``xa``, its nominal frequency (Hz)
        and its output's gain ``c``.
    forgetting : float
        ``lambda = exp(-Ts / line_tracking_time)`` of the lag-one products.
    power_floor : (L,) array
        A line counts in the estimate while its smoothed lag-one power ``D_l`` is above this
        (its amplitude squared, V^2; chosen where it is designed, :mod:`lqrdob_casadi.spectral.tracking`);
        with no line above its floor the estimate is 0, the nominal schedule.
    max_rate : float
        The scheduled offset moves by at most this a sample (a fraction): the rate the schedule's
        certificate holds for (``inf``: any rate, a common Lyapunov matrix).
    """

    family: ClassVar[Family] = Family.DOB_LQR

    nominal: SpectrumDobLqr
    grid: np.ndarray
    Phi_table: np.ndarray
    M_table: np.ndarray
    Dplus_table: np.ndarray
    lines: np.ndarray
    forgetting: float
    power_floor: np.ndarray
    max_rate: float = math.inf

    @property
    def drift(self) -> float:
        return float(self.grid[-1])

    @property
    def na(self) -> int:
        return self.nominal.na

    @property
    def n_lines(self) -> int:
        return int(self.lines.shape[0])

    @property
    def nc(self) -> int:
        return self.na + self.nx + 8 * self.n_lines + 1

    @property
    def ny(self) -> int:
        return self.nominal.ny

    def frozen(self, x: float) -> SpectrumDobLqr:
        """The fixed spectrum DOB-LQR the step runs while its estimate sits at ``x`` (clipped to the range)."""
        import dataclasses

        x = float(np.clip(x, self.grid[0], self.grid[-1]))
        w = np.maximum(0.0, 1.0 - np.abs(x - self.grid) / (self.grid[1] - self.grid[0]))
        return dataclasses.replace(
            self.nominal,
            Phi=np.tensordot(w, self.Phi_table, 1),
            M=np.tensordot(w, self.M_table, 1),
            Dplus=np.tensordot(w, self.Dplus_table, 1),
        )

    def _phasors(self, xf, x_hat) -> list[tuple]:
        """Each line's ``c (eta', w_l (1 + x_hat) eta)``: at the scheduled frequency, so that the
        phasor of a line tracked there is a circle (an ellipse biases the lag-one angle towards 0)."""
        out = []
        for i0, f, c in self.lines:
            i, w = int(i0), 2 * math.pi * float(f)
            out.append((float(c) * xf[i + 1], float(c) * w * (1 + x_hat) * xf[i]))
        return out

    def estimate(self, C, D):
        """``x_hat`` from the lag-one products ``C, D`` (one entry a line), clipped to the range; 0 when no
        line's power ``D`` is above its floor (the floor is positive, so no quotient's divisor is 0)."""
        num, den = 0.0, 0.0
        for k, (_, f, _) in enumerate(self.lines):
            ok = D[k] > float(self.power_floor[k])
            Dk = ca.if_else(ok, D[k], 0.0)
            theta = phase_advance(ca.if_else(ok, C[k] / ca.if_else(ok, D[k], 1.0), 0.0))
            num += Dk * float(f) * theta
            den += Dk * float(f) ** 2
        scale = 2 * math.pi * self.Ts
        x = ca.if_else(den > 0, num / (scale * ca.if_else(den > 0, den, 1.0)) - 1.0, 0.0)
        return ca.fmin(ca.fmax(x, float(self.grid[0])), float(self.grid[-1]))

    def _step(self, x, r, s, *, sat: bool):
        c, nx, na, nu, L = self.nominal, self.nx, self.na, self.nu, self.n_lines
        xp, xr = s[:na], s[na : na + nx]
        o = na + nx
        zp = s[o : o + 2 * L]
        C1, D1, C2, D2 = (s[o + (2 + i) * L : o + (3 + i) * L] for i in range(4))
        x_hat = s[o + 6 * L]  # the scheduled offset: the estimate, slew-limited to the certified rate
        zm = s[o + 6 * L + 1 : o + 8 * L + 1]  # each phasor's average: its part that does not turn
        x_est = self.estimate(2 * C1 - C2, 2 * D1 - D2)  # Brown's double smoothing: no lag in a ramp
        w = hat_weights(x_hat, self.grid)
        Phi = sum((wi * ca.DM(P) for wi, P in zip(w, self.Phi_table)), ca.DM.zeros(na, na))
        M = sum((wi * ca.DM(P) for wi, P in zip(w, self.M_table)), ca.DM.zeros(*self.M_table.shape[1:]))
        Dp = sum((wi * ca.DM(P) for wi, P in zip(w, self.Dplus_table)), ca.DM.zeros(*self.Dplus_table.shape[1:]))
        Gam, Phi_r, Gam_r = ca.DM(c.Gamma), ca.DM(c.Phi_r), ca.DM(c.Gamma_r)
        xf = current_estimate(c, x, xp, M)
        if self.delay:
            xa = ca.mtimes(Phi, xf) + ca.mtimes(Gam, s[o + 8 * L + 1 : o + 8 * L + 1 + nu])
            xr_a = ca.mtimes(Phi_r, xr) + ca.mtimes(Gam_r, r)
        else:
            xa, xr_a = xf, xr
        d_hat = ca.mtimes(Dp, xa[nx:])
        u_raw = ca.mtimes(ca.DM(c.K1), xr_a) + ca.mtimes(ca.DM(c.K2), r) + ca.mtimes(ca.DM(c.K), xa[:nx] - xr_a) - d_hat
        u = saturate(u_raw, self.u_max, sat)
        lam = self.forgetting
        z_next, C1n, D1n, C2n, D2n, m_next = [], [], [], [], [], []
        for k, (pz, qz) in enumerate(self._phasors(xf, x_hat)):
            mp, mq = zm[2 * k], zm[2 * k + 1]
            m_next += [lam * mp + (1 - lam) * pz, lam * mq + (1 - lam) * qz]
            p, q = pz - mp, qz - mq  # the phasor less what of it does not turn (a constant d's deflection)
            p0, q0 = zp[2 * k], zp[2 * k + 1]
            z_next += [p, q]
            C1n.append(lam * C1[k] + (1 - lam) * (q * p0 - p * q0))  # Im z_k conj(z_k-1)
            D1n.append(lam * D1[k] + (1 - lam) * (p * p0 + q * q0))  # Re z_k conj(z_k-1)
            C2n.append(lam * C2[k] + (1 - lam) * C1n[k])  # the average of the average
            D2n.append(lam * D2[k] + (1 - lam) * D1n[k])
        step = ca.fmin(ca.fmax(x_est - x_hat, -self.max_rate), self.max_rate)
        trk = ca.vertcat(*z_next, *C1n, *D1n, *C2n, *D2n, x_hat + step, *m_next)
        if self.delay:
            return u, ca.vertcat(xa, xr_a, trk, u), d_hat, u_raw
        s_next = ca.vertcat(ca.mtimes(Phi, xf) + ca.mtimes(Gam, u), ca.mtimes(Phi_r, xr) + ca.mtimes(Gam_r, r), trk)
        return u, s_next, d_hat, u_raw

    def offset_estimate(self, s: np.ndarray) -> np.ndarray:
        """The scheduled offset ``x_hat`` of each state row of ``s`` (the simulator's record of the step's state)."""
        return np.atleast_2d(np.asarray(s, dtype=float))[:, self.na + self.nx + 6 * self.n_lines]

    def raw_estimate(self, s: np.ndarray) -> np.ndarray:
        """The estimator's offset (before the slew limit) from the lag-one products of each row of ``s``, numpy."""
        s = np.atleast_2d(np.asarray(s, dtype=float))
        o, L = self.na + self.nx, self.n_lines
        C1, D1, C2, D2 = (s[:, o + (2 + i) * L : o + (3 + i) * L] for i in range(4))
        C, D = 2 * C1 - C2, 2 * D1 - D2
        f = self.lines[:, 1]
        ok = D > np.asarray(self.power_floor, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            q = np.where(ok, C / np.where(ok, D, 1.0), 0.0)
        q2 = q * q
        theta = q * (1 + q2 * (-1 / 3 + q2 * (1 / 5 + q2 * (-1 / 7 + q2 * (1 / 9 - q2 / 11)))))
        Dk = np.where(ok, D, 0.0)
        num, den = (Dk * f * theta).sum(axis=1), (Dk * f**2).sum(axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            x = np.where(den > 0, num / (2 * math.pi * self.Ts * np.where(den > 0, den, 1.0)) - 1.0, 0.0)
        return np.clip(x, self.grid[0], self.grid[-1])

    def split_state(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(xr, d_hat)``: the reference state, and the disturbance estimate of the predicted filter
        states through the cancellation row at the state's own frequency estimate."""
        s = np.asarray(s, dtype=float)
        nx, na = self.nx, self.na
        flat = s.reshape(-1, s.shape[-1])
        x = self.offset_estimate(flat)
        h = self.grid[1] - self.grid[0]
        w = np.maximum(0.0, 1.0 - np.abs(x[:, None] - self.grid[None, :]) / h)
        D = np.einsum("kn,nf->kf", w, self.Dplus_table[:, 0, :])
        d_hat = np.einsum("kf,kf->k", flat[:, nx:na], D).reshape(s.shape[:-1])
        return s[..., na : na + nx], d_hat

    def _c_doc(self) -> CDoc:
        doc = self.nominal._c_doc()
        L = self.n_lines
        state = (
            *doc.state,
            ("Z_PREV", 2 * L, "each line's phasor c (eta', w eta) less its average, of the last sample", "x", "z_prev"),
            ("LAG_IM", L, "each line's lag-one product, imaginary part, averaged", "x", "C1"),
            ("LAG_RE", L, "each line's lag-one product, real part, averaged", "x", "D1"),
            ("LAG_IM2", L, "the average of LAG_IM, averaged again", "x", "C2"),
            ("LAG_RE2", L, "the average of LAG_RE, averaged again", "x", "D2"),
            ("X_SCHED", 1, "the scheduled offset of the lines (a fraction)", "x", "x_hat"),
            ("Z_MEAN", 2 * L, "each line's phasor averaged: its part that does not turn", "x", "m"),
        )
        law = (
            "C, D    = 2 (C1, D1) - (C2, D2)                 (Brown's double smoothing: no lag in a ramp)",
            "x_est   = clip(sum D f atan(C/D) / (2 pi Ts sum D f^2) - 1, +-drift)   (the lines' offset)",
            "          over the lines with D > D_min (a constant a line); none: x_est = 0 (the nominal schedule)",
            "Phi_a, M, Dplus = the table interpolated at x_hat",
            *doc.law,
            "z~      = z - m,  m' = lambda m + (1 - lambda) z   (a constant d's deflection does not turn)",
            "C1', D1' = lambda (C1, D1) + (1 - lambda) (Im, Re) z~ conj(z_prev)",
            "C2', D2' = lambda (C2, D2) + (1 - lambda) (C1', D1')",
            "x_hat'  = x_hat + clip(x_est - x_hat, +-max_rate)   (the certified rate)",
        )
        return doc._replace(state=state, law=law)
