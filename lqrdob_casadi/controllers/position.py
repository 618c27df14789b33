"""The paper's DOB-LQR with the position alone measured (``[loop] sensors = "position" | "differenced"``).

The paper's controller reads the whole state: ``K x`` and the disturbance observer (eq. 18, 25)
take the mirror's speed as measured. A fast steering mirror usually has a position sensor only,
and the speed the firmware feeds the law is then an estimate, a filter in the loop. This module
puts that filter where the analysis, the simulator and the C see it: a current estimator
(predictor and measurement update, Franklin, Powell and Workman, "Digital Control of Dynamic
Systems", 3rd ed., sec. 8.2) on the ZOH axis model, whose ``x_hat`` replaces ``x`` in the paper's
step, law and observer alike. With ``s = (xp, e_r, sigma, r_prev[, u_prev])``, ``y = C1 x`` read::

    x_hat = xp + M (y - C1 xp)                     measurement update with the sample just read
    (u, s_paper', d_hat) = paper step (x_hat, r, s_paper)   symbolic.controller_step, unchanged:
                                                   u = sat(K1 xr + K2 r + K (x_hat - xr) - d_hat)
    xp'   = x_hat + (Phi - I) x_hat + Gamma (u_applied + d_hat)   predictor

``u_applied`` is the control the plant gets over this sample (``u``; ``u_prev`` with
``delay = 1``). The predictor carries the observer's ``d_hat``: without it a constant disturbance
would bias the prediction, and the loop would settle with ``C1 x_hat = y`` violated, i.e. a
steady position error; with it the estimator's fixed point is ``y = C1 x_hat``.

**The gain ``M``, by a bandwidth rule.** The estimator's error poles (those of
``Phi (I - M C1)``) are the LQR's sampled closed-loop poles, ``eig(Phi + Gamma K)``, raised to
the power :data:`ESTIMATOR_SPEED`: the same poles ``ESTIMATOR_SPEED`` times faster in ``s``
(``z = exp(s Ts)``), the classical "estimator 2 to 6 times faster than the control" rule, so the
estimate settles before the feedback acts on it and the estimator follows the loop's own speed
when ``K`` changes (:meth:`PositionDobLqr.with_gains` re-places them). The estimator also feeds
the disturbance observer, whose error then obeys (separation: the loop's poles are the LQR's and
these, whatever ``K``)::

    e+  = Phi (I - M C1) e + Gamma e_d,      e_d+ = e_d - L M C1 e+

so a pole slower than the observer's own, ``1 - L Gamma``, is pulled in along its ray to
``|z| = (1 - L Gamma)**ESTIMATOR_SPEED``: on a lightly damped mirror with a soft ``K`` the LQR's
poles are nearly the mirror's, and an estimator that slow under the observer is unstable (at
``K = 0`` the stiff mirror's loop reaches ``|z| = 1.027`` without the cap). A steady-state Kalman gain
is not used: the scenario's sensor noise fixes only the measurement's variance, and a Kalman
filter also needs the process noise's, which no config key states (the LQG's ``q`` is its tuning
knob); and a controller that changed with the simulated scenario's noise would make the margins
of ``lqrdob analyze`` depend on the test run. The rule makes the design a function of the
axis, ``Ts``, ``K`` and ``L`` alone.

The position is the first state (``C1 = [1, 0, ...]``, as every model of :mod:`..model.axis` has
it): the simulator, the frequency analysis and the robustness sweep feed the step the plant's
first ``ny`` states (:attr:`~.base.Controller.ny`). Any other ``C1`` is refused.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import ClassVar

import casadi as ca
import numpy as np

from .._digits import controller_digits
from ..errors import ConfigError
from .differenced import DifferencedDobLqr, with_differenced_speed
from .doblqr import DobLqr, discretize
from .measured import MeasuredDobLqr

__all__ = [
    "ESTIMATOR_SPEED",
    "DifferencedDobLqr",
    "MeasuredDobLqr",
    "PositionDobLqr",
    "estimator_gain",
    "from_loop",
    "with_differenced_speed",
    "with_position_estimator",
]

# The estimator's poles are the LQR's closed-loop poles this many times faster (in s).
ESTIMATOR_SPEED = 3


def estimator_poles(Phi: np.ndarray, Gamma: np.ndarray, K: np.ndarray, L: np.ndarray, speed: float) -> np.ndarray:
    """The rule of the module: ``eig(Phi + Gamma K)**speed``, each pulled in to ``|z| <= (1 - L Gamma)**speed``."""
    poles = np.linalg.eigvals(Phi + Gamma @ K).astype(complex) ** speed
    cap = abs(1.0 - float((L @ Gamma)[0, 0])) ** speed
    return np.where(np.abs(poles) > cap, poles * cap / np.maximum(np.abs(poles), 1e-300), poles)


def estimator_gain(Phi, Gamma, K, L, C, speed: float = ESTIMATOR_SPEED) -> np.ndarray:
    """``M`` of the current estimator ``x_hat = xp + M (y - C xp)`` with the error poles of :func:`estimator_poles`.

    The prediction error obeys ``e+ = Phi (I - M C) e``: with the predictor gain ``Lp = Phi M``
    placed (``eig(Phi - Lp C)``, by :func:`scipy.signal.place_poles` on the dual pair),
    ``M = Phi^-1 Lp``.
    """
    from scipy.signal import place_poles

    poles = estimator_poles(Phi, Gamma, K, L, speed)
    poles = np.where(np.abs(poles.imag) < 1e-12 * np.maximum(1.0, np.abs(poles)), poles.real, poles)
    try:
        Lp = place_poles(Phi.T, C.T, poles).gain_matrix.T
    except ValueError as exc:
        raise ConfigError(
            f"[loop] sensors = 'position': the position estimator's poles {np.round(poles, 6).tolist()} "
            f"(the LQR's to the power {speed:g}) cannot be placed ({exc})"
        ) from None
    return np.linalg.solve(Phi, Lp)


@dataclass(frozen=True, eq=False)
class PositionDobLqr(MeasuredDobLqr):
    """The paper's DOB-LQR on a current estimator of the state from the position (see the module).

    Attributes
    ----------
    M : (nx, ny) array
        The current estimator's gain (:func:`estimator_gain`).
    speed : float
        The estimator's poles are the LQR's this many times faster.
    """

    M: np.ndarray
    speed: float
    sensors: ClassVar[str] = "position"

    @property
    def ne(self) -> int:
        """``xp``: the estimator's prediction of ``x``."""
        return self.nx

    def _estimate(self, y, xp):
        x_hat = xp + ca.mtimes(ca.DM(self.M), y - ca.mtimes(ca.DM(self.Cm), xp))
        PmI, Gam = ca.DM(self.Phi_minus_I), ca.DM(self.Gamma)

        def predict(x_hat, u_applied, d_hat):
            return x_hat + (ca.mtimes(PmI, x_hat) + ca.mtimes(Gam, u_applied + d_hat))

        return x_hat, predict

    def with_gains(self, *, K1=None, K2=None, K=None, L=None) -> PositionDobLqr:
        """:meth:`DobLqr.with_gains`, the estimator re-placed for the new ``K`` (its poles follow the LQR's)."""
        c = super().with_gains(K1=K1, K2=K2, K=K, L=L)
        assert isinstance(c, PositionDobLqr)
        return dataclasses.replace(c, M=_gain(c))

    def _c_estimator(self):
        xp = ("X_P", self.nx, "the estimator's prediction of x for this sample", "x", "xp")
        u_in = "u_prev" if self.delay else "u"
        before = ("x_hat   = xp + M (y - C1 xp)                 (the state estimated from the position y)",)
        after = (f"xp'     = x_hat + (Phi - I) x_hat + Gamma ({u_in} + d_hat)   (the estimator's prediction)",)
        note = f"the current estimator's gain (its poles: the LQR's to the power {self.speed:g})"
        return (xp,), before, after, (("M", self.nx, self.ny, note),)


def _gain(c: PositionDobLqr) -> np.ndarray:
    Phi = np.eye(c.nx) + np.asarray(c.Phi_minus_I, float)
    M = estimator_gain(Phi, np.asarray(c.Gamma, float), np.asarray(c.K, float), np.asarray(c.L, float), c.Cm, c.speed)
    return controller_digits(M)


def with_position_estimator(ctrl: DobLqr, C1: np.ndarray, *, speed: float = ESTIMATOR_SPEED) -> PositionDobLqr:
    """``ctrl`` reading the position ``C1 x`` alone, through the current estimator of the module.

    Raises
    ------
    ConfigError
        Naming ``[loop] sensors``, for two inputs (a tip-tilt step) or a position that is not the
        first state.
    """
    if ctrl.nu != 1:
        raise ConfigError("[loop] sensors = 'position' is for one axis; a tip-tilt mirror's step reads both states")
    C1 = np.asarray(C1, dtype=float).reshape(1, -1)
    if C1.shape[1] != ctrl.nx or not np.array_equal(C1, np.eye(1, ctrl.nx)):
        raise ConfigError(
            f"[loop] sensors = 'position' reads the first state as the position; the axis' C1 is {C1.tolist()}: "
            "order the states with the position first, or use sensors = 'state'"
        )
    fields = {f.name: getattr(ctrl, f.name) for f in dataclasses.fields(DobLqr)}
    out = PositionDobLqr(**fields, Cm=C1, M=np.zeros((ctrl.nx, 1)), speed=float(speed))
    return dataclasses.replace(out, M=_gain(out))


def from_loop(axis, ref, K1, K2, K, L, loop) -> DobLqr:
    """The DOB-LQR of these gains run as ``loop`` (a :class:`~lqrdob_casadi.model.config.LoopConfig`) says.

    The one constructor from a config: ``Ts``, ``u_max``, ``delay`` (its fraction too) and ``sensors`` all travel, so no
    caller can drop the sensors; "position" gives the :class:`PositionDobLqr` of
    :func:`~.doblqr.discretize`'s numbers, "differenced" the :class:`DifferencedDobLqr`.
    """
    fraction = getattr(loop, "fraction", 0.0)
    ctrl = discretize(axis, ref, K1, K2, K, L, loop.Ts, u_max=loop.u_max, delay=loop.delay, fraction=fraction)
    sensors = getattr(loop, "sensors", "state")
    if sensors == "state":
        return ctrl
    if sensors == "position":
        return with_position_estimator(ctrl, np.asarray(axis.C1, float))
    if sensors == "differenced":
        return with_differenced_speed(ctrl, axis)
    raise ConfigError(f"[loop] sensors must be one of ['state', 'position', 'differenced']; got {sensors!r}")
