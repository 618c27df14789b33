"""The paper's DOB-LQR on an estimate ``x_hat`` formed from the position alone: the part both estimators share.

``[loop] sensors = "position"`` (:class:`~.position.PositionDobLqr`, a current estimator on the
model) and ``"differenced"`` (:class:`~.differenced.DifferencedDobLqr`, the backward difference)
are each a :class:`MeasuredDobLqr`: the step reads ``y = C1 x``, forms ``x_hat`` from it and the
estimator's own state ``e`` (the first block of ``s``), and runs the paper's step
(:func:`~lqrdob_casadi.symbolic.controller_step`, ``K x`` and eq. 18) on ``x_hat`` unchanged. The
estimators differ in :meth:`MeasuredDobLqr._estimate` and the C's words for it alone; the step
Function, its Jacobians (the loop that :mod:`..synthesis.certify`, :mod:`..loop.frequency` and the
robustness sweep see), the simulator's record and the C's state layout are written once, here.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import ClassVar

import casadi as ca
import numpy as np

from .base import CDoc
from .doblqr import DobLqr

__all__ = ["MeasuredDobLqr", "loop_states"]


@dataclass(frozen=True, eq=False)
class MeasuredDobLqr(DobLqr):
    """The paper's DOB-LQR on ``x_hat``, formed from the position ``y`` by an estimator (see the module).

    Every number of :class:`~.doblqr.DobLqr` (the paper's step's), and ``Cm``. The step's state is
    ``s = (e, s_paper)``: the estimator's ``ne`` entries, then the paper's. A subclass says what
    ``e`` is (:attr:`ne`), how ``x_hat`` and ``e'`` follow (:meth:`_estimate`) and how the C says it
    (:meth:`_c_estimator`); the step, its Jacobians, the state's record and the C's text are these.

    Attributes
    ----------
    Cm : (ny, nx) array
        What is measured: ``C1``, the position.
    """

    Cm: np.ndarray
    sensors: ClassVar[str] = ""

    @property
    def ny(self) -> int:
        """The step reads the position alone."""
        return int(self.Cm.shape[0])

    @property
    def ne(self) -> int:
        """Entries of the estimator's state, before the paper's."""
        raise NotImplementedError

    @property
    def nc(self) -> int:
        return self.ne + self.nx + 2 * self.nu  # e, then the paper's (e_r, sigma, r_prev)

    def paper(self) -> DobLqr:
        """The paper's controller with these numbers: the step the estimate feeds."""
        return DobLqr(**{f.name: getattr(self, f.name) for f in dataclasses.fields(DobLqr)})

    def parameters(self) -> None:
        """None: the estimator is folded into the step (no parametric form)."""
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
            raise TypeError(f"{type(self).__name__} folds its estimator into its step; it has no parametric form")
        y, r, s = ca.SX.sym("y", self.ny), ca.SX.sym("r", self.nu), ca.SX.sym("s", self.ns)
        u, s_next, d_hat, u_raw = self._step(y, r, s, sat=saturated)
        return ca.Function(
            name or "lqrdob_step",
            [y, r, s],
            [u, s_next, d_hat, u_raw],
            ["x", "r", "s"],
            ["u", "s_next", "d_hat", "u_raw"],
        )

    def _estimate(self, y, e):
        """``(x_hat, e_next_of)``: the estimate, and ``e'`` as a function of ``(u_applied, d_hat)``."""
        raise NotImplementedError

    def _step(self, y, r, s, *, sat: bool):
        ne, nu = self.ne, self.nu
        paper = self.paper()
        e, s_paper = s[:ne], s[ne:]
        x_hat, e_next_of = self._estimate(y, e)
        u, s_paper_next, d_hat, u_raw = paper.step_function(saturated=sat)(x_hat, r, s_paper)
        u_applied = s_paper[paper.nc : paper.nc + nu] if self.delay else u
        return u, ca.vertcat(e_next_of(x_hat, u_applied, d_hat), s_paper_next), d_hat, u_raw

    def operating_state(self) -> np.ndarray:
        """The ``s`` the step is linearised at: rest, or the running loop's where the estimator's differs."""
        return np.zeros(self.ns)

    def _jacobians(self) -> tuple[np.ndarray, ...]:
        from .base import _jacobian_outputs

        y, r, s = ca.SX.sym("y", self.ny), ca.SX.sym("r", self.nu), ca.SX.sym("s", self.ns)
        u, s_next, _, _ = self._step(y, r, s, sat=False)
        jac = ca.Function("linearized", [y, r, s], _jacobian_outputs(y, r, s, u, s_next))
        return tuple(
            np.array(m, dtype=float) for m in jac(np.zeros(self.ny), np.zeros(self.nu), self.operating_state())
        )

    def split_state(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(xr, sigma)`` of the paper's part of ``s``."""
        return self.paper().split_state(np.asarray(s, dtype=float)[..., self.ne :])

    def _c_estimator(self) -> tuple[tuple, tuple[str, ...], tuple[str, ...], tuple]:
        """``(blocks of e, law lines before the paper's, after, constants)`` for the generated C."""
        raise NotImplementedError

    def _c_doc(self) -> CDoc:
        doc = self.paper()._c_doc()
        blocks, before, after, constants = self._c_estimator()
        law = (
            *before,
            *(line.replace(" x ", " x_hat ").replace(" x)", " x_hat)").replace("(x ", "(x_hat ") for line in doc.law),
            *after,
        )
        # NX is the step's input here (the position): the paper's blocks of nx say their size.
        state = tuple((b[0], b[1], b[2].replace("NX-1", str(self.nx - 1)), *b[3:]) for b in doc.state)
        return CDoc((*blocks, *state), law, (*doc.constants, *constants), (*doc.notes,))


def loop_states(ctrl: MeasuredDobLqr) -> np.ndarray:
    """Indices of the certified loop's ``z = (x, e, s_paper)`` (:mod:`lqrdob_casadi.loop.closed`) but e_r, r_prev."""
    nx, nu, ne = ctrl.nx, ctrl.nu, ctrl.ne
    sigma = [*range(2 * nx + ne, 2 * nx + ne + nu)]
    u_prev = [*range(2 * nx + ne + 2 * nu, 2 * nx + ne + 3 * nu)] if ctrl.delay else []
    return np.array([*range(nx + ne), *sigma, *u_prev])
