"""The paper's DOB-LQR with the position alone measured (``[loop] sensors = "position"``).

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

import casadi as ca
import numpy as np

from .._digits import controller_digits
from ..errors import ConfigError
from .base import CDoc
from .doblqr import DobLqr, discretize

__all__ = ["ESTIMATOR_SPEED", "PositionDobLqr", "estimator_gain", "from_loop", "with_position_estimator"]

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
class PositionDobLqr(DobLqr):
    """The paper's DOB-LQR on a current estimator of the state from the position (see the module).

    Every number of :class:`~.doblqr.DobLqr` (the paper's step's), and:

    Attributes
    ----------
    M : (nx, ny) array
        The current estimator's gain (:func:`estimator_gain`).
    Cm : (ny, nx) array
        What is measured: ``C1``, the position.
    speed : float
        The estimator's poles are the LQR's this many times faster.
    """

    M: np.ndarray
    Cm: np.ndarray
    speed: float

    @property
    def ny(self) -> int:
        """The step reads the position alone."""
        return int(self.Cm.shape[0])

    @property
    def nc(self) -> int:
        """``(xp, e_r, sigma, r_prev)``: the estimator's prediction before the paper's state."""
        return 2 * self.nx + 2 * self.nu

    def paper(self) -> DobLqr:
        """The paper's controller with these numbers: the step the estimate feeds."""
        return DobLqr(**{f.name: getattr(self, f.name) for f in dataclasses.fields(DobLqr)})

    def parameters(self) -> None:
        """None: the estimator's gain is folded into the step (no parametric form)."""
        return None

    def bumpless_start(self) -> None:
        """None: no re-arm from a running plant (the paper's needs the measured ``x``)."""
        return None

    def step_function(self, *, saturated: bool = True, name: str | None = None, parametric: bool = False):
        """``step(y, r, s) -> (u, s_next, d_hat, u_raw)``: ``y`` the position (``ny`` entries).

        The input keeps the name ``x`` of every step (the simulator, the C generator and the C
        API's ``x[NX]`` know the measured input by it); it holds ``y = C1 x``, ``NX = ny = 1``.
        """
        if parametric:
            raise TypeError("PositionDobLqr folds its gains into its step; it has no parametric form")
        y, r, s = ca.SX.sym("y", self.ny), ca.SX.sym("r", self.nu), ca.SX.sym("s", self.ns)
        u, s_next, d_hat, u_raw = self._step(y, r, s, sat=saturated)
        return ca.Function(
            name or "lqrdob_step",
            [y, r, s],
            [u, s_next, d_hat, u_raw],
            ["x", "r", "s"],
            ["u", "s_next", "d_hat", "u_raw"],
        )

    def _step(self, y, r, s, *, sat: bool):
        nx, nu = self.nx, self.nu
        paper = self.paper()
        xp, s_paper = s[:nx], s[nx:]
        x_hat = xp + ca.mtimes(ca.DM(self.M), y - ca.mtimes(ca.DM(self.Cm), xp))
        u, s_paper_next, d_hat, u_raw = paper.step_function(saturated=sat)(x_hat, r, s_paper)
        u_applied = s_paper[paper.nc : paper.nc + nu] if self.delay else u
        PmI, Gam = ca.DM(self.Phi_minus_I), ca.DM(self.Gamma)
        xp_next = x_hat + (ca.mtimes(PmI, x_hat) + ca.mtimes(Gam, u_applied + d_hat))
        return u, ca.vertcat(xp_next, s_paper_next), d_hat, u_raw

    def _jacobians(self) -> tuple[np.ndarray, ...]:
        from .base import _jacobian_outputs

        y, r, s = ca.SX.sym("y", self.ny), ca.SX.sym("r", self.nu), ca.SX.sym("s", self.ns)
        u, s_next, _, _ = self._step(y, r, s, sat=False)
        jac = ca.Function("linearized", [y, r, s], _jacobian_outputs(y, r, s, u, s_next))
        return tuple(np.array(m, dtype=float) for m in jac(np.zeros(self.ny), np.zeros(self.nu), np.zeros(self.ns)))

    def split_state(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(xr, sigma)`` of the paper's part of ``s``."""
        return self.paper().split_state(np.asarray(s, dtype=float)[..., self.nx :])

    def with_gains(self, *, K1=None, K2=None, K=None, L=None) -> PositionDobLqr:
        """:meth:`DobLqr.with_gains`, the estimator re-placed for the new ``K`` (its poles follow the LQR's)."""
        c = super().with_gains(K1=K1, K2=K2, K=K, L=L)
        assert isinstance(c, PositionDobLqr)
        return dataclasses.replace(c, M=_gain(c))

    def _c_doc(self) -> CDoc:
        doc = self.paper()._c_doc()
        xp = ("X_P", self.nx, "the estimator's prediction of x for this sample", "x", "xp")
        u_in = "u_prev" if self.delay else "u"
        law = (
            "x_hat   = xp + M (y - C1 xp)                 (the state estimated from the position y)",
            *(line.replace(" x ", " x_hat ").replace(" x)", " x_hat)").replace("(x ", "(x_hat ") for line in doc.law),
            f"xp'     = x_hat + (Phi - I) x_hat + Gamma ({u_in} + d_hat)   (the estimator's prediction)",
        )
        note = f"the current estimator's gain (its poles: the LQR's to the power {self.speed:g})"
        # NX is the step's input here (the position): the paper's blocks of nx say their size.
        state = tuple((b[0], b[1], b[2].replace("NX-1", str(self.nx - 1)), *b[3:]) for b in doc.state)
        return CDoc((xp, *state), law, (*doc.constants, ("M", self.nx, self.ny, note)), (*doc.notes,))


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
    out = PositionDobLqr(**fields, M=np.zeros((ctrl.nx, 1)), Cm=C1, speed=float(speed))
    return dataclasses.replace(out, M=_gain(out))


def loop_states(ctrl: PositionDobLqr) -> np.ndarray:
    """Indices of :func:`~.doblqr.closed_loop_matrix`'s ``z = (x, s)`` that are the feedback's: not ``e_r, r_prev``."""
    nx, nu = ctrl.nx, ctrl.nu
    sigma = [*range(3 * nx, 3 * nx + nu)]
    u_prev = [*range(3 * nx + 2 * nu, 3 * nx + 3 * nu)] if ctrl.delay else []
    return np.array([*range(2 * nx), *sigma, *u_prev])


def from_loop(axis, ref, K1, K2, K, L, loop) -> DobLqr:
    """The DOB-LQR of these gains run as ``loop`` (a :class:`~lqrdob_casadi.model.config.LoopConfig`) says.

    The one constructor from a config: ``Ts``, ``u_max``, ``delay`` and ``sensors`` all travel, so no
    caller can drop the sensors; "position" gives the :class:`PositionDobLqr` of
    :func:`~.doblqr.discretize`'s numbers.
    """
    ctrl = discretize(axis, ref, K1, K2, K, L, loop.Ts, u_max=loop.u_max, delay=loop.delay)
    sensors = getattr(loop, "sensors", "state")
    if sensors == "state":
        return ctrl
    if sensors != "position":
        raise ConfigError(f"[loop] sensors must be one of ['state', 'position']; got {sensors!r}")
    return with_position_estimator(ctrl, np.asarray(axis.C1, float))
