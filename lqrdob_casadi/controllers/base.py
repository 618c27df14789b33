"""The Controller protocol: the step the simulator runs and the C generator generates, the state space
the frequency analysis uses, and the loop settings every controller shares.

A controller is defined once, by its CasADi step ``(x, r, s) -> (u, s_next, d_hat, u_raw)`` (the
signature of :func:`lqrdob_casadi.symbolic.controller_step`). Its state space is *derived* from that
step, as the Jacobians of the step without saturation at ``r = 0``, so the loop that is analysed is
the loop that is simulated and there is no second transcription to drift:

    c+ = Ac c + Bc x,   u = Cc c + Dc x      (u: the control that reaches the plant over the sample)

With ``delay = 1`` the last entry of ``s`` is ``u_prev``, the control being applied now: then
``u = u_prev`` (``Cc`` picks it, ``Dc = 0``), as :mod:`lqrdob_casadi.loop.closed`, which builds every
loop from it, expects.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import ClassVar, NamedTuple

import casadi as ca
import numpy as np

from ..modes import Family

__all__ = ["CDoc", "Controller", "Setpoint", "saturate"]


def saturate(u_raw, u_max, enabled: bool = True):
    """``min(max(u_raw, -u_max), u_max)`` with comparisons (no libm in generated C); identity if disabled.

    ``u_max`` a number (infinite: no limit) or an expression (a parametric step's, always applied)."""
    if not enabled or (isinstance(u_max, (int, float)) and not math.isfinite(u_max)):
        return u_raw
    return ca.if_else(u_raw > u_max, u_max, ca.if_else(u_raw < -u_max, -u_max, u_raw))


class CDoc(NamedTuple):
    """What the C generator prints about a step (:mod:`lqrdob_casadi.ccode.target`).

    ``state``: ``(macro, size, doc, unit kind[, symbol])`` per block of ``s`` (kinds ``"u"``, ``"y"``,
    ``"y/s"``, ``"y/s^2"``, ``"x"``; the symbol is the block's name in the law, default the macro in
    lower case); ``law``: the step's equations, a line each, ``{sat}`` for the limit's line;
    ``constants``: ``(name, rows, cols, doc)`` of the numbers folded into the code (or, for a
    parametric step, of its parameter vector); ``notes``: more lines for the source's comment.
    """

    state: tuple[tuple, ...]
    law: tuple[str, ...]
    constants: tuple[tuple[str, int, int, str], ...]
    notes: tuple[str, ...] = ()


U_PREV = ("U_PREV", 1, "the control computed last sample, applied over this one", "u")
U_PREV_LAW = "u_prev' = u                                    (the caller applies u at the next interrupt)"


@dataclass(frozen=True, eq=False)
class Controller:
    """Base of every controller: DOB-LQR (:class:`~.doblqr.DobLqr`) and the families it is compared with.

    Subclasses are frozen dataclasses that define the law (``_step``), its state's size (``nc``),
    their :attr:`family` and how the generated C describes them (``_c_doc``); everything else (the
    step Function, the state space, the setpoint they follow) is derived here, once for all.

    Attributes
    ----------
    name : str
        Label in tables and figures.
    Ts : float
        Sample period, s.
    u_max : float
        Actuator limit, ``|u| <= u_max`` (``inf``: none).
    delay : int
        Whole samples from reading ``x`` to applying ``u`` the step holds in its state, 0 or 1 (the
        whole part of ``[loop] delay``).
    nx : int
        Plant states (the step reads the whole measured ``x``; a PID uses only ``C1 x``).
    knob : float or None
        The one tuning parameter's value (None for a controller that is not tuned).
    knob_name : str
        What the knob is, with its unit.
    reference : (Phi_r, Gamma_r) or None
        The config's reference model sampled at ``Ts`` (keyword only; :func:`build` sets it): not
        part of the law, it is what a run's tracking is measured against, as for DOB-LQR.
    fraction : float
        The rest of ``[loop] delay`` (keyword only, ``[0, 1]``): the output is written ``fraction * Ts``
        after the sample that ``delay`` says. Not part of the step (the firmware's timing, not its
        law): every loop built from the controller (:mod:`lqrdob_casadi.loop.closed`) and the simulator
        put it in the plant's hold (:func:`~lqrdob_casadi.model.sampling.zoh_late`).
    """

    name: str
    Ts: float
    u_max: float
    delay: int
    nx: int
    knob: float | None
    knob_name: str
    reference: tuple[np.ndarray, np.ndarray] | None = field(default=None, kw_only=True, repr=False)
    fraction: float = field(default=0.0, kw_only=True)
    family: ClassVar[Family]

    @property
    def latency(self) -> int | float:
        """Samples from reading ``x`` to applying ``u``: ``delay + fraction`` (an ``int`` when whole)."""
        return self.delay if self.fraction == 0.0 else self.delay + self.fraction

    def parameters(self) -> np.ndarray | None:
        """The numbers a parametric step takes as data (``step_function(parametric=True)``), or None.

        None: the gains are folded into the step's expressions (every family but DOB-LQR).
        """
        return None

    def bumpless_start(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(g, L)`` of a bumpless (re)start of the estimator from a running plant, or None.

        The generated C's ``rearm`` starts the estimate where the plant is held at ``x`` under the
        applied control (:meth:`DobLqr.bumpless_start`); a family without one restarts from rest.
        """
        return None

    @property
    def nu(self) -> int:
        """Inputs the step drives (``u``, ``r``, ``d_hat`` and ``u_raw`` have as many entries): 1, or 2
        for both axes of a tip-tilt mirror in one step."""
        return 1

    @property
    def ny(self) -> int:
        """Entries of the step's input: the plant's first ``ny`` states, as measured (``nx``: the whole
        state; 1 for a DOB-LQR that reads the position alone, ``[loop] sensors = "position"``)."""
        return self.nx

    @property
    def nc(self) -> int:
        """The controller's own state without ``u_prev``."""
        raise NotImplementedError

    @property
    def ns(self) -> int:
        """Size of the step's state ``s`` (``nc``, plus ``u_prev`` with a delay)."""
        return self.nc + self.delay * self.nu

    def _step(self, x, r, s, *, sat: bool):
        """``(u, s_next, d_hat, u_raw)`` as CasADi expressions; subclasses define the law."""
        raise NotImplementedError

    def c_doc(self) -> CDoc:
        """The step in words for the generated C: the family's own blocks and law, with ``u_prev``."""
        doc = self._c_doc()
        if self.delay:
            u_prev = (U_PREV[0], self.nu, *U_PREV[2:])
            return doc._replace(state=(*doc.state, u_prev), law=(*doc.law, U_PREV_LAW))
        return doc

    def _c_doc(self) -> CDoc:
        raise NotImplementedError

    def step_function(
        self, *, saturated: bool = True, name: str | None = None, parametric: bool = False
    ) -> ca.Function:
        """The controller step ``step(x, r, s) -> (u, s_next, d_hat, u_raw)`` (gains folded in).

        ``parametric`` (only where :meth:`parameters` is not None) adds the input ``p``.
        """
        if parametric:
            raise TypeError(f"{type(self).__name__} folds its gains into its step; it has no parametric form")
        x, r, s = ca.SX.sym("x", self.nx), ca.SX.sym("r", self.nu), ca.SX.sym("s", self.ns)
        u, s_next, d_hat, u_raw = self._step(x, r, s, sat=saturated)
        fname = name or f"{type(self).__name__.lower()}_step"
        return ca.Function(
            fname, [x, r, s], [u, s_next, d_hat, u_raw], ["x", "r", "s"], ["u", "s_next", "d_hat", "u_raw"]
        )

    def state_space(self, *, reference: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(Ac, Bc, Cc, Dc)`` from the measured ``x`` to the control at the plant input (``r = 0``, linear).

        The Jacobians of the step without saturation. The states that only the reference drives
        (DOB-LQR's reference model and ``r_prev``: reached from ``r``, not from ``x``) are autonomous
        at ``r = 0`` and drop out of every transfer function; they are left out unless ``reference``
        (the loop whose every pole a certificate must see keeps them, in the step's order).
        """
        Ac, Bc, Cu, Du, Br = self._jacobians()
        nu = self.nu
        if self.delay:  # u_prev, the last nu entries of s, is what reaches the plant
            Cu = np.zeros((nu, self.ns))
            Cu[:, self.ns - nu :] = np.eye(nu)
            Du = np.zeros((nu, self.ny))
        Cu, Du = Cu.reshape(nu, -1), Du.reshape(nu, -1)
        if reference:
            return Ac, Bc, Cu, Du
        keep = np.flatnonzero(~(_reached(Ac, Br) & ~_reached(Ac, Bc)))
        return Ac[np.ix_(keep, keep)], Bc[keep], Cu[:, keep], Du

    def _jacobians(self) -> tuple[np.ndarray, ...]:
        """``d s_next / d (s, x)``, ``d u / d (s, x)`` and ``d s_next / d r`` of the unsaturated step at rest."""
        x, r, s = ca.SX.sym("x", self.nx), ca.SX.sym("r", self.nu), ca.SX.sym("s", self.ns)
        u, s_next, _, _ = self._step(x, r, s, sat=False)
        jac = ca.Function("linearized", [x, r, s], _jacobian_outputs(x, r, s, u, s_next))
        return tuple(np.array(m, dtype=float) for m in jac(np.zeros(self.nx), np.zeros(self.nu), np.zeros(self.ns)))

    def reference_sees_no_plant(self) -> bool:
        """Whether the record's ``xr`` (:meth:`split_state`) is the same on every plant the step runs on.

        True when every state ``xr`` is read from is out of the plant's reach in the step that runs
        (saturated): no path from ``x`` by the *structure* of its CasADi graph, where a structural
        zero is an exact one. Then ``xr`` is computed from ``r`` alone by the same operations on every
        plant: the same bits (DOB-LQR's reference model; a competitor's is its setpoint, outside it).
        ``split_state``'s ``xr`` is read as a linear map of ``s``, as every controller's is.
        """
        if self.ns == 0:
            return True
        x, r, s = ca.SX.sym("x", self.nx), ca.SX.sym("r", self.nu), ca.SX.sym("s", self.ns)
        _, s_next, _, _ = self._step(x, r, s, sat=True)

        def structure(f, v) -> np.ndarray:
            return np.array(ca.DM(ca.jacobian(f, v).sparsity(), 1), dtype=float)

        reached = _reached(structure(s_next, s), structure(s_next, x))
        zero = self.split_state(np.zeros(self.ns))[0]
        read = [np.any(self.split_state(e)[0] != zero) for e in np.eye(self.ns)]
        return not np.any(reached & np.array(read, dtype=bool))

    def split_state(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(xr, sigma)`` for the simulator's record: no reference model (zeros), and the first state."""
        s = np.asarray(s, dtype=float)
        return np.zeros((*s.shape[:-1], self.nx)), s[..., 0]

    def follow(self, scenario):
        """``scenario`` with ``r`` replaced by the :class:`Setpoint` this controller follows.

        DOB-LQR follows its reference model inside its step (``K1 xr + K2 r``); a competitor tracks
        its setpoint directly, so it is given the same reference model's output, computed in front
        of it as a trajectory generator would be. A scenario whose ``r`` is zero is returned as it is.
        """
        from ..model.scenario import Step, Zero

        r = scenario.r
        if self.reference is None or isinstance(r, Zero) or (isinstance(r, Step) and r.amplitude == 0):
            return scenario
        return dataclasses.replace(scenario, r=Setpoint.of(r, *self.reference, self.Ts))


def _jacobian_outputs(x, r, s, u, s_next) -> list:
    """The Jacobians :meth:`Controller.state_space` reads, in its order."""
    return [
        ca.jacobian(s_next, s),
        ca.jacobian(s_next, x),
        ca.jacobian(u, s),
        ca.jacobian(u, x),
        ca.jacobian(s_next, r),
    ]


def _reached(Ac: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Which states an input through ``B`` reaches, by the structure of ``(Ac, B)`` (a boolean mask)."""
    reached = np.any(B != 0.0, axis=1)
    while True:
        grown = reached | np.any(Ac[:, reached] != 0.0, axis=1)
        if np.array_equal(grown, reached):
            return reached
        reached = grown


@dataclass(frozen=True)
class Setpoint:
    """The sampled reference model ``xr+ = Phi_r xr + Gamma_r r_k`` from rest, its position ``xr[0]`` held
    over each sample: the setpoint a competitor follows (:meth:`Controller.follow`).

    ``states(t)`` is the whole ``xr`` at the samples: what DOB-LQR's own reference state is.
    """

    r: Callable[[np.ndarray], np.ndarray]
    Ts: float
    b: tuple = field(repr=False)
    a: tuple = field(repr=False)
    kind: ClassVar[str] = "setpoint"

    @classmethod
    def of(cls, r, Phi_r: np.ndarray, Gamma_r: np.ndarray, Ts: float) -> Setpoint:
        from scipy.signal import ss2tf  # scipy.signal costs ~0.2 s to import: only when a run needs it

        n = Phi_r.shape[0]
        num, den = ss2tf(Phi_r, Gamma_r, np.eye(n), np.zeros((n, 1)))
        return cls(r, float(Ts), tuple(map(tuple, np.asarray(num, float))), tuple(np.asarray(den, float)))

    def states(self, t) -> np.ndarray:
        """``xr`` at the sample instants ``t`` (``(len(t), nx)``)."""
        from scipy.signal import lfilter

        t = np.asarray(t, dtype=float)
        k = np.floor(t / self.Ts + 1e-6).astype(int)
        rk = self.r(np.arange(int(k.max(initial=0)) + 1) * self.Ts)
        xr = np.column_stack([lfilter(b, self.a, rk) for b in self.b])
        return xr[k]

    def __call__(self, t):
        return self.states(np.atleast_1d(t))[:, 0].reshape(np.shape(t))
