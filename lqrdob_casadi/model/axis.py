"""The servo axis (eq. 1-6), its uncertainty ``dA1 = D2 F(t) E1`` and the reference model (eq. 7).

An axis has one control input ``u`` (motor voltage), an input disturbance ``d`` that enters with
it, an exogenous disturbance ``w`` through ``Dw`` and a scalar uncertainty ``|F(t)| <= 1``:

    x' = (A1 + D2 F(t) E1) x + B1 (u + d) + Dw w,    z = C1 x.

The paper writes ``D1`` for both the feedthrough of eq. (5) and the input of ``w`` in eq. (6); here
the latter is ``Dw`` and the uncertainty's left factor ``D2`` is a separate parameter.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .._validate import as_finite, as_matrix, as_positive
from ..errors import ModelError

__all__ = [
    "Axis",
    "ReferenceModel",
    "from_state_space",
    "from_transfer_function",
    "from_motor_constants",
    "controllability_rank",
]


@dataclass(frozen=True, eq=False)
class Axis:
    """A single-input servo axis with norm-bounded uncertainty (eq. 6).

    Attributes
    ----------
    A1 : (nx, nx) array
    B1 : (nx, 1) array
        Input matrix of ``u + d``.
    C1 : (1, nx) array
        Controlled output (position).
    D2 : (nx, 1) array
        Left factor of the uncertainty ``dA1 = D2 F(t) E1``.
    E1 : (1, nx) array
        Right factor of the uncertainty.
    Dw : (nx, nw) array
        Input matrix of the exogenous disturbance ``w``.
    state_names : tuple of str
    """

    A1: np.ndarray
    B1: np.ndarray
    C1: np.ndarray
    D2: np.ndarray
    E1: np.ndarray
    Dw: np.ndarray
    state_names: tuple[str, ...]

    @property
    def nx(self) -> int:
        return self.A1.shape[0]

    @property
    def nw(self) -> int:
        return self.Dw.shape[1]

    @property
    def nu(self) -> int:
        """Control inputs: 1 (a two-axis mirror is :class:`~lqrdob_casadi.model.tiptilt.TipTilt`)."""
        return self.B1.shape[1]

    @property
    def axes(self) -> tuple[Axis]:
        """The axes the plant is made of: this one (a :class:`~lqrdob_casadi.model.tiptilt.TipTilt`'s are
        tip and tilt), so that code over a plant's axes serves one axis and a mirror alike."""
        return (self,)

    def noise_per_axis(self, noise_std) -> tuple[np.ndarray]:
        """The sensor-noise std of each axis of the plant: this axis's ``nx`` entries (as
        :meth:`TipTilt.noise_per_axis <lqrdob_casadi.model.tiptilt.TipTilt.noise_per_axis>` splits a mirror's)."""
        std = np.asarray(noise_std, dtype=float).reshape(-1)
        if std.size != self.nx:
            raise ModelError(f"[scenario] noise has {std.size} std(s); the axis has {self.nx} states")
        return (std,)

    # The value of F of the nominal plant, as :meth:`vertices` spells the uncertainty's values.
    nominal: ClassVar[float] = 0.0

    def A(self, F: float) -> np.ndarray:
        """The system matrix ``A1 + D2 F E1`` at uncertainty value ``F``."""
        return self.A1 + F * (self.D2 @ self.E1)

    def B(self, F: float) -> np.ndarray:
        """The input matrix at uncertainty value ``F``: ``B1`` (the uncertainty is in ``A`` alone)."""
        return self.B1

    @property
    def is_uncertain(self) -> bool:
        """``D2 E1`` is nonzero: the axis has an uncertainty for the designs and checks to cover."""
        return bool(np.any(self.D2) and np.any(self.E1))

    def vertices(self, *, nominal: bool = False) -> tuple[float, ...]:
        """The values of ``F`` at which a check covers ``|F| <= 1``.

        ``(-1, +1)`` for an uncertain axis (the LMIs and the Lyapunov decrease are affine in ``F``,
        so the two vertices cover the interval), with ``nominal=True`` also ``0`` between them
        (a spectral radius is not convex in ``F``: the nominal loop is checked as well);
        ``(0,)`` for an axis without uncertainty.

        See Also
        --------
        A : the system matrix at one of these values.
        """
        if not self.is_uncertain:
            return (0.0,)
        return (-1.0, 0.0, 1.0) if nominal else (-1.0, 1.0)


@dataclass(frozen=True, eq=False)
class ReferenceModel:
    """The reference model ``xr' = Ar xr + Br r`` of eq. (7); ``Ar`` is Hurwitz; ``r`` has ``nu`` entries."""

    Ar: np.ndarray
    Br: np.ndarray

    def __init__(self, Ar, Br, *, nx: int | None = None, nu: int = 1):
        Ar = as_matrix("Ar", Ar, (nx, nx))
        if Ar.shape[0] != Ar.shape[1]:
            raise ModelError(f"Ar must be square; got {Ar.shape[0]}x{Ar.shape[1]}")
        Br = as_matrix("Br", Br, (Ar.shape[0], nu))
        eig = np.linalg.eigvals(Ar)
        worst = eig[np.argmax(eig.real)]
        if worst.real >= 0:
            raise ModelError(
                f"Ar has eigenvalue {worst:.6g} with real part >= 0; the reference model must be "
                "Hurwitz (all eigenvalues in the open left half-plane)"
            )
        object.__setattr__(self, "Ar", Ar)
        object.__setattr__(self, "Br", Br)


def controllability_rank(A: np.ndarray, B: np.ndarray) -> tuple[int, float]:
    """Rank of ``[B, AB, ..., A^(n-1) B]`` and its smallest singular value relative to the largest.

    The columns are scaled to unit norm first so that a plant whose states have very different
    units (position in rad, speed in rad/s) is not mistaken for an uncontrollable one.
    """
    n = A.shape[0]
    cols = [B]
    for _ in range(n - 1):
        cols.append(A @ cols[-1])
    ctrb = np.hstack(cols)
    norms = np.linalg.norm(ctrb, axis=0)
    norms[norms == 0] = 1.0
    s = np.linalg.svd(ctrb / norms, compute_uv=False)
    rel = s[-1] / s[0] if s[0] > 0 else 0.0
    return int(np.sum(s > 1e-9 * max(s[0], 1e-300))), float(rel)


def from_state_space(A1, B1, C1=None, *, D2=None, E1=None, Dw=None, state_names=None) -> Axis:
    """Build an axis from a state-space model with one input.

    Parameters
    ----------
    A1 : (nx, nx) array_like
    B1 : (nx, 1) array_like
    C1 : (1, nx) array_like, optional
        Defaults to the first state, ``[1, 0, ...]``.
    D2, E1 : array_like, optional
        Uncertainty factors, ``(nx, 1)`` and ``(1, nx)``; default zero (no uncertainty).
    Dw : (nx, nw) array_like, optional
        Default: no exogenous disturbance (a zero column).
    state_names : sequence of str, optional

    Raises
    ------
    ModelError
        For wrong shapes, non-finite entries or an uncontrollable ``(A1, B1)`` (Assumption 1).
    """
    A1 = as_matrix("A1", A1)
    nx = A1.shape[0]
    if A1.shape != (nx, nx):
        raise ModelError(f"A1 must be square; got {A1.shape[0]}x{A1.shape[1]}")
    B1 = as_matrix("B1", B1, (nx, 1))
    C1 = np.eye(1, nx) if C1 is None else as_matrix("C1", C1, (1, nx))
    D2 = np.zeros((nx, 1)) if D2 is None else as_matrix("D2", D2, (nx, 1))
    E1 = np.zeros((1, nx)) if E1 is None else as_matrix("E1", E1, (1, nx))
    Dw = np.zeros((nx, 1)) if Dw is None else as_matrix("Dw", Dw, (nx, None))
    names = tuple(state_names) if state_names is not None else tuple(f"x{i + 1}" for i in range(nx))
    if len(names) != nx:
        raise ModelError(f"state_names must name {nx} states; got {len(names)}")
    rank, rel = controllability_rank(A1, B1)
    if rank < nx:
        raise ModelError(
            f"(A1, B1) is not controllable: the controllability matrix has rank {rank} < {nx} "
            f"(smallest relative singular value {rel:.3g}); Assumption 1 of the method fails"
        )
    return Axis(A1, B1, C1, D2, E1, Dw, names)


def from_transfer_function(K, a, b, *, T=None, D2=None, E1=None, Dw=None) -> Axis:
    """The axis ``G(s) = K / (s^2 + a s + b)`` of eq. (4), or eq. (3) with the lag ``1/(T s + 1)``.

    States are position and speed (eq. 5); with ``T`` a third state, the lagged input, is added, and
    ``u + d`` enters through the lag.

    Parameters
    ----------
    K : float
        Open-loop gain (rad/s^2 per V), nonzero.
    a, b : float
        ``a = 2 zeta wn``, ``b = wn^2`` of the open-loop resonance. Any sign: unstable axes are allowed.
    T : float, optional
        Parasitic time constant in seconds, > 0.
    """
    K = as_finite("K", K)
    if K == 0:
        raise ModelError(f"K must be a finite nonzero gain; got {K!r}")
    a = as_matrix("a", a, (1, 1))[0, 0]
    b = as_matrix("b", b, (1, 1))[0, 0]
    if T is None:
        A1 = [[0.0, 1.0], [-b, -a]]
        B1 = [[0.0], [K]]
        names: tuple[str, ...] = ("position", "speed")
    else:
        T = as_positive("T", T)
        A1 = [[0.0, 1.0, 0.0], [-b, -a, K], [0.0, 0.0, -1.0 / T]]
        B1 = [[0.0], [0.0], [1.0 / T]]
        names = ("position", "speed", "lag")
    return from_state_space(A1, B1, D2=D2, E1=E1, Dw=Dw, state_names=names)


def from_motor_constants(
    Ra, La, Kb, Cm, fm, Km, JL, *, reduction: str = "exact", keep_lag: bool = False, D2=None, E1=None, Dw=None
) -> Axis:
    """The axis from the motor constants of eq. (1)-(2).

    ``G(s) = Cm / ((JL s^2 + fm s + Km)(La s + Ra) + Kb Cm s)`` is reduced to eq. (3)/(4):

    - ``reduction="exact"``: the fast real root ``-1/T`` of the cubic is factored out exactly, leaving
      ``K / ((s^2 + a s + b)(T s + 1))`` with ``K = Cm T / (JL La)``;
    - ``reduction="La0"``: the ``La -> 0`` limit, ``K = Cm/(JL Ra)``, ``a = (fm Ra + Kb Cm)/(JL Ra)``,
      ``b = Km/JL`` (and ``T = La/Ra``).

    With ``keep_lag=True`` the lag stays as a third state (eq. 3); otherwise it is dropped (eq. 4),
    which is sound when ``1/T`` lies well above the loop bandwidth.

    Parameters
    ----------
    Ra : float
        Armature resistance, Ohm, > 0.
    La : float
        Armature inductance, H, >= 0 (0 forces ``reduction="La0"``).
    Kb : float
        Back-EMF constant, V s/rad, >= 0.
    Cm : float
        Torque constant, N m/A, > 0.
    fm : float
        Viscous friction, N m s/rad, >= 0.
    Km : float
        Spring stiffness, N m/rad, >= 0.
    JL : float
        Load inertia, kg m^2, > 0.
    """
    Ra, Cm, JL = (as_positive(n, v) for n, v in (("Ra", Ra), ("Cm", Cm), ("JL", JL)))
    La, Kb, fm, Km = (as_finite(n, v) for n, v in (("La", La), ("Kb", Kb), ("fm", fm), ("Km", Km)))
    for name, v in (("La", La), ("Kb", Kb), ("fm", fm), ("Km", Km)):
        if v < 0:
            raise ModelError(f"{name} must be a finite number >= 0; got {v!r}")
    if reduction not in ("exact", "La0"):
        raise ModelError(f"reduction must be 'exact' or 'La0'; got {reduction!r}")
    if reduction == "La0" or La == 0.0:
        K, a, b = Cm / (JL * Ra), (fm * Ra + Kb * Cm) / (JL * Ra), Km / JL
        T = La / Ra
    else:
        c = np.array([JL * Ra + fm * La, fm * Ra + Km * La + Kb * Cm, Km * Ra]) / (JL * La)  # monic cubic
        roots = np.roots(np.r_[1.0, c])
        real = roots[np.abs(roots.imag) <= 1e-9 * np.abs(roots)].real
        fast = real.min()
        for _ in range(3):  # Newton polish: np.roots loses digits on the widely spread roots of small La
            fast -= np.polyval(np.r_[1.0, c], fast) / np.polyval([3.0, 2 * c[0], c[1]], fast)
        if fast >= 0:
            raise ModelError(f"the electrical pole of the motor is not stable (root {fast:.6g}); check La, Ra")
        T = -1.0 / fast
        # (s - p)(s^2 + a s + b) = s^3 + c0 s^2 + c1 s + c2: b = -c2/p and a = (b - c1)/p divide by the
        # large p instead of subtracting large numbers (a = c0 + p would cancel as La -> 0).
        b = -c[2] / fast
        a = (b - c[1]) / fast
        K = Cm * T / (JL * La)
    return from_transfer_function(K, a, b, T=T if keep_lag and T > 0 else None, D2=D2, E1=E1, Dw=Dw)
