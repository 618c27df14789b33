"""The sampled loop, built once from the controller's step: ``z+ = M z`` and the loop broken at the plant input.

Every loop the package analyses is this one. The controller is its step's Jacobian
(:meth:`~lqrdob_casadi.controllers.base.Controller.state_space`, no saturation, ``r = 0``)

    c+ = Ac c + Bc y,      u = Cc c + Dc y,      y = (x_1 .. x_ny)  (the plant states the step reads)

and the plant the ZOH ``x+ = Phi x + Gamma u_in`` with ``n >= ny`` states (a driver lag the step does
not read is a state it has no column for). The state is ``z = (x, c[, u_buf])``:

- the plant has the latency the design assumed: ``u_in = u`` (with ``delay = 1`` the step's ``Cc``
  picks its ``u_prev``, the control computed a sample earlier);
- one sample more than the design assumed (``latency = +1``): ``u_buf+ = u``, ``u_in = u_buf``;
- one sample less (``latency = -1``, a ``delay = 1`` design on a plant without it): the plant gets
  ``u_prev``'s update, the control the step just computed, at once; its observer still assumes the
  previous one.

A fractional latency (``ctrl.fraction``, the rest of ``[loop] delay`` after the whole samples the
step holds) is the plant's: the hold switches to ``u_in`` that far into the sample, so the plant is
:func:`~lqrdob_casadi.model.sampling.zoh_late`'s, of state ``(x, u_old)``, and the structure is
built for its ``n + nu`` states (the step reads none of ``u_old``). :func:`plant_latency` splits a
latency into the two parts, :func:`sampled_plant` samples the plant as it runs: the one place each.

Nothing of this depends on the plant but the ``n x n`` block ``Phi`` and the ``Gamma u_in`` added to
it, so :func:`loop_structure` is computed once per controller and :meth:`LoopStructure.close` or
:meth:`LoopStructure.open_loop` is applied to one plant or to a stack of them (the robustness study's
thousands). The certificates (their spectral radius and Lyapunov function at the uncertainty's
vertices), the frequency analysis of one or two axes, the robustness study and its batched margins
are all read from it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ModelError
from ..model.sampling import split_delay, zoh_late

if TYPE_CHECKING:
    from ..controllers.base import Controller

__all__ = ["LoopStructure", "closed_loop", "loop_structure", "plant_latency", "sampled_plant", "structure"]


@dataclass(frozen=True, eq=False)
class LoopStructure:
    """The plant-independent part of the sampled loop of one controller, ``z = (x, c[, u_buf])``.

    Attributes
    ----------
    n : int
        Plant states (the first rows and columns of ``z``).
    A0 : (nz, nz) array
        The loop without the plant: zero plant rows, ``c+ = Ac c + Bc y`` and ``u_buf+ = u``.
    U_in : (nu, nz) array
        The plant's input as rows of ``z``.
    Ac, Bc, Cc, Dc : arrays
        The controller, ``Bc`` and ``Dc`` with zero columns for the plant states the step does not read.
    order : dict
        ``{"x": slice, "c": slice, "u_buf": slice}``: where each block sits in ``z`` (``u_buf`` empty
        unless the plant has a sample of latency the design did not assume).
    """

    n: int
    A0: np.ndarray
    U_in: np.ndarray
    Ac: np.ndarray
    Bc: np.ndarray
    Cc: np.ndarray
    Dc: np.ndarray
    order: dict[str, slice]

    @property
    def nu(self) -> int:
        return self.U_in.shape[0]

    def open_loop(self, Phi: np.ndarray, Gamma: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(A_ol, B_ol, C_ol)`` of the loop broken at the plant input: ``u_in`` in, ``C_ol z`` out.

        ``Phi, Gamma`` are one plant's ``(n, n), (n, nu)`` or a stack's ``(N, n, n), (N, n, nu)``;
        ``A_ol`` and ``B_ol`` have the same leading shape, ``C_ol`` is ``U_in``.
        """
        n, lead = self.n, Phi.shape[:-2]
        A = np.array(np.broadcast_to(self.A0, (*lead, *self.A0.shape)))
        A[..., :n, :n] = Phi
        B = np.zeros((*lead, self.A0.shape[0], self.nu))
        B[..., :n, :] = Gamma
        return A, B, self.U_in

    def close(self, Phi: np.ndarray, Gamma: np.ndarray) -> np.ndarray:
        """``M`` of ``z+ = M z`` for one plant ``(n, n), (n, nu)`` or a stack ``(N, n, n), (N, n, nu)``."""
        A, _, _ = self.open_loop(Phi, Gamma)
        A[..., : self.n, :] += Gamma @ self.U_in
        return A


def structure(Ac, Bc, Cc, Dc, n: int, *, latency: int = 0) -> LoopStructure:
    """The :class:`LoopStructure` of the linear controller ``(Ac, Bc, Cc, Dc)`` on a plant of ``n`` states.

    Parameters
    ----------
    Ac, Bc, Cc, Dc : arrays
        ``(nc, nc), (nc, ny), (nu, nc), (nu, ny)``; ``nc = 0`` is a static gain ``u = Dc y``. The step
        reads the plant's first ``ny <= n`` states.
    n : int
        The plant's states.
    latency : int
        The plant's latency less the design's: 0, +1 (a buffer state in front of the plant) or -1
        (the last ``nu`` states of ``c`` are the design's ``u_prev``: the plant gets their update).

    Raises
    ------
    ModelError
        A controller that reads more states than the plant has, or a latency outside ``-1, 0, 1``.
    """
    Ac, Bc, Cc, Dc = (np.asarray(m, dtype=float) for m in (Ac, Bc, Cc, Dc))
    nc, (nu, ny) = Ac.shape[0], Dc.shape
    if ny > n:
        raise ModelError(f"the controller reads {ny} plant states; the plant has {n}")
    if latency not in (-1, 0, 1) or (latency == -1 and nc < nu):
        raise ModelError(f"latency: expected 0, +1, or -1 for a controller holding u_prev, got {latency}")
    Bc = np.hstack([Bc.reshape(nc, ny), np.zeros((nc, n - ny))])
    Dc = np.hstack([Dc, np.zeros((nu, n - ny))])
    Cc = Cc.reshape(nu, nc)
    buf = nu if latency == 1 else 0
    nz = n + nc + buf
    eye = np.eye(nz)
    X, C = eye[:n], eye[n : n + nc]
    C_next = Ac @ C + Bc @ X
    U = Cc @ C + Dc @ X
    U_in = {0: U, 1: eye[nz - buf :], -1: C_next[nc - nu :]}[latency]
    A0 = np.vstack([np.zeros((n, nz)), C_next] + ([U] if buf else []))
    order = {"x": slice(0, n), "c": slice(n, n + nc), "u_buf": slice(n + nc, nz)}
    return LoopStructure(n, A0, U_in, Ac, Bc, Cc, Dc, order)


def plant_latency(ctrl: Controller, delay: float | None = None) -> tuple[int, float]:
    """``(whole, fraction)`` of the plant's latency ``delay`` (samples) as ``ctrl``'s loop sees it.

    ``whole`` is the plant's whole samples less those the step holds (``-1, 0, +1``: :func:`structure`'s
    ``latency``), ``fraction`` the rest, for the plant's hold (:func:`sampled_plant`). ``delay`` None
    is the design's, ``ctrl.delay + ctrl.fraction``.
    """
    n, f = split_delay(ctrl.latency if delay is None else delay)
    return n - ctrl.delay, f


def sampled_plant(A: np.ndarray, B: np.ndarray, ctrl: Controller, delay: float | None = None):
    """``(Phi, Gamma)`` of the plant ``(A, B)`` as ``ctrl``'s loop drives it, with the latency ``delay``.

    The ZOH at ``ctrl.Ts``; with a fractional latency the plant of state ``(x, u_old)`` whose hold
    switches that far into the sample (:func:`~lqrdob_casadi.model.sampling.zoh_late`).
    """
    return zoh_late(A, B, ctrl.Ts, plant_latency(ctrl, delay)[1])


def loop_structure(ctrl: Controller, n: int, *, delay: float | None = None, reference: bool = False) -> LoopStructure:
    """The :class:`LoopStructure` of ``ctrl``'s step on a plant of ``n`` states with latency ``delay``.

    ``delay`` None is the design's (``ctrl.delay + ctrl.fraction``); a fractional one needs ``n`` to
    count the plant's ``u_old`` too (:func:`sampled_plant`'s). ``reference`` keeps the states only the
    reference drives (DOB-LQR's ``e_r``, ``r_prev``): ``c`` is then the step's whole state ``s`` in its
    order, every pole a certificate must see; without, they drop out, as from every transfer function.
    """
    Ac, Bc, Cc, Dc = ctrl.state_space(reference=reference)
    if Bc.shape[1] != ctrl.ny:
        raise ModelError(f"the controller reads {ctrl.ny} states and its step {Bc.shape[1]}")
    return structure(Ac, Bc, Cc, Dc, n, latency=plant_latency(ctrl, delay)[0])


def closed_loop(plant: Any, ctrl: Controller, F: Any = 0.0, *, delay: float | None = None) -> np.ndarray:
    """``M`` of ``z+ = M z``, ``z = (x[, u_old], s[, u_buf])``: ``ctrl``'s step around the ZOH of ``plant`` at ``F``.

    ``plant`` is an :class:`~lqrdob_casadi.model.axis.Axis` (``A1 + D2 F E1``, ``B1``) or a
    :class:`~lqrdob_casadi.model.tiptilt.TipTilt` at a vertex ``F`` of its uncertainty; ``s`` is the
    step's whole state (DOB-LQR's ``e_r, sigma, r_prev[, u_prev]``), so every pole of the loop is
    ``M``'s. ``delay`` None is the design's latency (``u_old``: its fraction's, :func:`sampled_plant`).
    The loop the certificates check.
    """
    Phi, Gamma = sampled_plant(plant.A(F), plant.B(F), ctrl, delay)
    return loop_structure(ctrl, Phi.shape[0], delay=delay, reference=True).close(Phi, Gamma)
