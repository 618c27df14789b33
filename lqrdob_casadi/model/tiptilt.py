"""Both axes of a tip-tilt mirror: two servo axes and the coupling of their inputs, as one plant.

Each axis is an :class:`~lqrdob_casadi.model.axis.Axis` as for one axis (transfer function with
optional lag, motor constants or state space, with its own uncertainty ``D2 F_i E1``). The axes
feel the two drive signals through the static input coupling ``M``:

    x' = A x + B (u + d),   A = diag(A_tip, A_tilt),   B = diag(B_tip, B_tilt) M,   z = diag(C_tip, C_tilt) x

``M = [[1, m12], [m21, 1]]`` in the usual case (a drive misaligned with its axis, or a coil whose
field reaches the other axis): ``u + d`` of axis ``j`` reaches axis ``i`` scaled by ``m_ij``. The
disturbance ``d`` is in units of the inputs and enters with them, so it stays matched (eq. 6) for
any invertible ``M``. The coupling is uncertain by ``+-coupling_uncertainty`` on each off-diagonal
entry: a design covers every corner of that box together with each axis's ``|F_i| <= 1``.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol

import numpy as np
import scipy.linalg as sla

from .._validate import as_matrix
from ..errors import ModelError
from .axis import Axis, ReferenceModel, controllability_rank

__all__ = ["AXES", "Plant", "TipTilt", "Vertex", "decoupled_reference"]

AXES = ("tip", "tilt")

# A value of the uncertain parameters: (F_tip, F_tilt, delta_12, delta_21), each in [-1, 1].
Vertex = tuple[float, float, float, float]


@dataclass(frozen=True, eq=False)
class TipTilt:
    """Two axes with input coupling: the plant of a tip-tilt mirror (see the module's docstring).

    Attributes
    ----------
    tip, tilt : Axis
        Each axis alone, as it would be designed for one axis.
    coupling : (2, 2) array
        ``M``: the drive signals as each axis feels them, ``(M u)_i``.
    coupling_uncertainty : float
        ``+-`` on each off-diagonal entry of ``M`` that the design covers (0: none).
    """

    tip: Axis
    tilt: Axis
    coupling: np.ndarray
    coupling_uncertainty: float = 0.0
    nominal: ClassVar[Vertex] = (0.0, 0.0, 0.0, 0.0)

    def __post_init__(self):
        M = as_matrix("[axis] coupling", self.coupling, (2, 2))
        if abs(float(np.linalg.det(M))) < 1e-6 * max(1.0, float(np.abs(M).max()) ** 2):
            raise ModelError(
                f"[axis] coupling must be an invertible 2x2 matrix (each axis must be driven); got {M.tolist()} "
                f"with determinant {np.linalg.det(M):.3g}"
            )
        object.__setattr__(self, "coupling", M)
        du = float(self.coupling_uncertainty)
        if not (np.isfinite(du) and 0.0 <= du < 1.0):
            raise ModelError(
                f"[axis] coupling_uncertainty must be a number in [0, 1); got {self.coupling_uncertainty!r}"
            )
        object.__setattr__(self, "coupling_uncertainty", du)
        rank, rel = controllability_rank(self.A1, self.B1)
        if rank < self.nx:
            raise ModelError(f"the coupled mirror is not controllable (rank {rank} < {self.nx}, {rel:.3g})")

    @property
    def axes(self) -> tuple[Axis, Axis]:
        return (self.tip, self.tilt)

    @property
    def nx(self) -> int:
        return self.tip.nx + self.tilt.nx

    @property
    def nu(self) -> int:
        return 2

    @property
    def nw(self) -> int:
        return self.tip.nw + self.tilt.nw

    @property
    def slices(self) -> tuple[slice, slice]:
        """Where each axis's states sit in ``x``."""
        return slice(0, self.tip.nx), slice(self.tip.nx, self.nx)

    @property
    def A1(self) -> np.ndarray:
        return sla.block_diag(self.tip.A1, self.tilt.A1)

    @property
    def B_axes(self) -> np.ndarray:
        """``diag(B_tip, B_tilt)``: each axis's own input, before the coupling."""
        return sla.block_diag(self.tip.B1, self.tilt.B1)

    @property
    def B1(self) -> np.ndarray:
        return self.B_axes @ self.coupling

    @property
    def C1(self) -> np.ndarray:
        return sla.block_diag(self.tip.C1, self.tilt.C1)

    @property
    def Dw(self) -> np.ndarray:
        return sla.block_diag(self.tip.Dw, self.tilt.Dw)

    @property
    def D2(self) -> np.ndarray:
        """``diag(D2_tip, D2_tilt)``: with ``E1``, ``A1 + D2 F E1 = A((F, F, 0, 0))``, one ``F`` on both axes
        (the simulator's ``[scenario] F``, the coupling at its nominal)."""
        return sla.block_diag(self.tip.D2, self.tilt.D2)

    @property
    def E1(self) -> np.ndarray:
        return sla.block_diag(self.tip.E1, self.tilt.E1)

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(f"{a}.{n}" for a, ax in zip(AXES, self.axes) for n in ax.state_names)

    @property
    def is_uncertain(self) -> bool:
        return self.tip.is_uncertain or self.tilt.is_uncertain or self.coupling_uncertainty > 0

    def A(self, F: Vertex) -> np.ndarray:
        """``diag(A_tip(F_tip), A_tilt(F_tilt))`` at the uncertainty's value ``F``."""
        return sla.block_diag(self.tip.A(F[0]), self.tilt.A(F[1]))

    def M(self, F: Vertex) -> np.ndarray:
        """The coupling at ``F``: the off-diagonal entries moved by ``F[2:]`` times the uncertainty."""
        dM = self.coupling_uncertainty * np.array([[0.0, F[2]], [F[3], 0.0]])
        return self.coupling + dM

    def B(self, F: Vertex) -> np.ndarray:
        return self.B_axes @ self.M(F)

    def vertices(self, *, nominal: bool = False) -> tuple[Vertex, ...]:
        """Every corner of the uncertainty box, with ``nominal=True`` the nominal plant too.

        Only the uncertain parameters vary (an axis without ``D2 E1`` keeps ``F_i = 0``; the coupling
        without uncertainty keeps ``delta = 0``): 2, 4, 8 or 16 corners. The checks at the corners
        cover the box where they are affine in the parameters (the LMIs); the spectral radius is not
        convex in them, so the nominal plant is checked as well.
        """
        free = [self.tip.is_uncertain, self.tilt.is_uncertain] + [self.coupling_uncertainty > 0] * 2
        if not any(free):
            return (self.nominal,)
        axes_ = [(-1.0, 1.0) if f else (0.0,) for f in free]
        corners: tuple[Vertex, ...] = tuple(
            (float(a), float(b), float(c), float(d)) for a, b, c, d in itertools.product(*axes_)
        )
        return ((self.nominal,) if nominal else ()) + corners

    def noise_per_axis(self, noise_std) -> tuple[np.ndarray, np.ndarray]:
        """Each axis's sensor-noise std from ``noise_std``: ``nx`` entries (tip's states, then tilt's), or
        one axis's that both share (two axes of one shape)."""
        std = np.asarray(noise_std, dtype=float).reshape(-1)
        if std.size == self.nx:
            return std[self.slices[0]], std[self.slices[1]]
        if std.size == self.tip.nx == self.tilt.nx:
            return std, std
        raise ModelError(
            f"[scenario] noise: {std.size} std(s) for a mirror of {self.tip.nx} + {self.tilt.nx} states; give each "
            "axis's (its own [scenario] or [scenario.tilt])"
        )

    def with_coupling(self, coupling) -> TipTilt:
        """The same axes under another coupling (the comparison's sweep, the robustness draws)."""
        return TipTilt(self.tip, self.tilt, np.asarray(coupling, float), self.coupling_uncertainty)


def decoupled_reference(tip: ReferenceModel, tilt: ReferenceModel) -> ReferenceModel:
    """The two axes' reference models side by side: ``r_i`` drives axis ``i``'s model alone."""
    return ReferenceModel(sla.block_diag(tip.Ar, tilt.Ar), sla.block_diag(tip.Br, tilt.Br), nu=2)


class Plant(Protocol):
    """What the design's steps read of a plant: one :class:`Axis`, or both axes of a :class:`TipTilt`.

    ``F`` is a value of the plant's uncertainty as :meth:`vertices` spells it (a float for one axis,
    a :data:`Vertex` for two).
    """

    @property
    def A1(self) -> np.ndarray: ...
    @property
    def B1(self) -> np.ndarray: ...
    @property
    def C1(self) -> np.ndarray: ...
    @property
    def nx(self) -> int: ...
    @property
    def nu(self) -> int: ...
    @property
    def is_uncertain(self) -> bool: ...
    @property
    def nominal(self) -> Any: ...

    def A(self, F: Any) -> np.ndarray: ...
    def B(self, F: Any) -> np.ndarray: ...
    def vertices(self, *, nominal: bool = False) -> tuple[Any, ...]: ...
