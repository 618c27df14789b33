"""A several-mode axis (``[axis] model = "modes"``) and the reference model every axis of that shape matches.

A fast steering mirror has a suspension mode and, in the kHz, structural modes. Its response is
the modal sum, the usual form for a linear structure with proportional damping (each mode a
second-order system driven by its share of the input), times the driver's lag::

    G(s) = sum_i g_i w_i^2 / (s^2 + 2 zeta_i w_i s + w_i^2)  *  1 / (T s + 1).

Each mode is kept here in its coefficient form ``K_i / (s^2 + a_i s + b_i)`` (``K_i = g_i b_i``,
``a_i = 2 zeta_i w_i``, ``b_i = w_i^2``), as the one-mode axis of eq. (4) is. The states are chosen
so that the rest of the toolkit sees what it sees on a one-mode axis: ``x = (y, y', q_2, q_2', ...,
q_m, q_m'[, lag])`` with ``y = q_1 + ... + q_m`` the measured position (``C1 = [1, 0, ...]``) and
``y'`` its speed. In them the second row of ``A1`` is ``[-b_1, -a_1, b_1 - b_2, a_1 - a_2, ...]``:
the lowest mode's ``a`` and ``b`` sit where the one-mode axis has them, and ``A1[2:, :2] = 0``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import _validate as v
from ..errors import ConfigError
from .axis import Axis, ReferenceModel, from_state_space

__all__ = ["Mode", "MODE_KEYS", "from_modes", "matched_reference", "modal_matrices", "parse_modes", "state_names"]

# A mode of the config: one of each pair (the frequency, the damping), and its static gain.
MODE_KEYS = ("f0", "b", "zeta", "a", "gain")


@dataclass(frozen=True)
class Mode:
    """One mode ``gain w0^2 / (s^2 + a s + b)``: ``b = w0^2 > 0``, ``a = 2 zeta w0``, ``gain`` rad/V at DC."""

    gain: float
    a: float
    b: float

    @property
    def K(self) -> float:
        """The numerator ``K = gain b`` of the coefficient form (rad/s^2/V), eq. (4)'s ``K``."""
        return self.gain * self.b

    @property
    def f0(self) -> float:
        """Natural frequency, Hz."""
        return math.sqrt(self.b) / (2 * math.pi)

    @property
    def zeta(self) -> float:
        """Damping ratio ``a / (2 sqrt(b))``."""
        return self.a / (2 * math.sqrt(self.b))


def parse_modes(value) -> tuple[Mode, ...]:
    """The ``[axis] modes`` list of a config: tables of ``f0`` (Hz) or ``b``, ``zeta`` or ``a``, and ``gain``.

    Raises
    ------
    ConfigError
        Naming the entry and key: not a list of tables, an unknown key, a missing or doubled pair,
        ``f0``/``b`` not > 0, a nonzero ``gain`` missing.
    """
    if not isinstance(value, list) or not value or not all(isinstance(m, dict) for m in value):
        raise ConfigError(
            "[axis] modes must be a non-empty list of tables like { f0 = 300.0, zeta = 0.05, gain = 5e-3 }; "
            f"got {v.describe(value)}"
        )
    out = []
    for i, m in enumerate(value):
        where = f"[axis] modes[{i}]"
        bad = set(m) - set(MODE_KEYS)
        if bad:
            raise ConfigError(f"unknown key(s) {sorted(bad)} in {where}; expected some of {list(MODE_KEYS)}")
        for one, other in (("f0", "b"), ("zeta", "a")):
            if (one in m) == (other in m):
                got = sorted(set(m) & {one, other})
                raise ConfigError(f"{where} needs exactly one of {one} and {other}; got {got}")
        if "gain" not in m:
            raise ConfigError(f"{where} gain is missing (the mode's static gain, rad/V)")
        num = {k: v.number(f"{where} {k}", m[k], positive=k in ("f0", "b")) for k in m}
        for k, x in num.items():
            v.check_magnitude(f"{where} {k}", x)
        if num["gain"] == 0:
            raise ConfigError(f"{where} gain must be a nonzero static gain in rad/V; got 0.0")
        b = num["b"] if "b" in num else (2 * math.pi * num["f0"]) ** 2
        a = num["a"] if "a" in num else 2 * num["zeta"] * math.sqrt(b)
        out.append(Mode(num["gain"], a, b))
    return tuple(out)


def state_names(n_modes: int, lag: bool) -> tuple[str, ...]:
    """``position, speed, mode2, mode2_speed, ...[, lag]``: the states of :func:`modal_matrices`."""
    rest = [name for i in range(2, n_modes + 1) for name in (f"mode{i}", f"mode{i}_speed")]
    return ("position", "speed", *rest, *(("lag",) if lag else ()))


def modal_matrices(K, a, b, T: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A1, B1, C1)`` of ``sum_i K_i / (s^2 + a_i s + b_i)`` (times ``1/(T s + 1)``) in the axis's states.

    Built in the modal states ``z = (q_1, q_1', ..., q_m, q_m'[, lag])``, block diagonal, then moved to
    ``x = P z`` (``x_0 = sum q_i``, ``x_1 = sum q_i'``, the other modes as they are): ``A1 = P A_z P^-1``.
    ``P`` and its inverse hold only 0 and +-1, so the change of states adds no rounding of its own.
    """
    K, a, b = (np.atleast_1d(np.asarray(x, dtype=float)) for x in (K, a, b))
    m = K.size
    n = 2 * m + (T is not None)
    Az, Bz = np.zeros((n, n)), np.zeros((n, 1))
    for i in range(m):
        Az[2 * i, 2 * i + 1] = 1.0
        Az[2 * i + 1, 2 * i : 2 * i + 2] = -b[i], -a[i]
        if T is None:
            Bz[2 * i + 1, 0] = K[i]
        else:
            Az[2 * i + 1, -1] = K[i]
    if T is not None:
        Az[-1, -1], Bz[-1, 0] = -1.0 / T, 1.0 / T
    P = np.eye(n)
    P[0, 0 : 2 * m : 2] = 1.0
    P[1, 1 : 2 * m : 2] = 1.0
    Pi = np.eye(n)  # q_1 = y - q_2 - ... - q_m, q_1' likewise
    Pi[0, 2 : 2 * m : 2] = -1.0
    Pi[1, 3 : 2 * m : 2] = -1.0
    return P @ Az @ Pi, P @ Bz, np.eye(1, n)


def from_modes(modes, *, T=None, D2=None, E1=None, Dw=None) -> Axis:
    """The axis ``sum_i gain_i w_i^2 / (s^2 + a_i s + b_i)``, times ``1/(T s + 1)`` with ``T``.

    Parameters
    ----------
    modes : sequence of Mode
        Sorted here by frequency: the first is the lowest (the suspension mode).
    T : float, optional
        The driver's lag, s, > 0: one more state, through which ``u + d`` enters.
    D2, E1, Dw : array_like, optional
        As :func:`~.axis.from_state_space`, in the states of :func:`state_names`.

    Raises
    ------
    ModelError
        Two modes with the same poles (the modal sum is then one mode: not controllable), a bad ``T``.
    """
    modes = sorted(modes, key=lambda md: md.b)
    if T is not None:
        T = v.as_positive("T", T)
    A1, B1, C1 = modal_matrices([md.K for md in modes], [md.a for md in modes], [md.b for md in modes], T)
    names = state_names(len(modes), T is not None)
    return from_state_space(A1, B1, C1, D2=D2, E1=E1, Dw=Dw, state_names=names)


def matched_reference(A1, B1, C1, wn: float, zeta: float, dc_gain: float = 1.0) -> ReferenceModel:
    """The reference model ``Ar = A1 + B1 k``, ``Br = B1 n`` of an axis whose states are position, speed, rest.

    Its poles are the second-order pair of ``wn, zeta`` and the poles of ``A1[2:, 2:]`` (the other
    modes, the lag), left where the plant has them: the feedforward reshapes the lowest mode only,
    and does not ask the actuator to move a structural mode (or the lag) it is least sure of. On a
    two-state axis this is ``[[0, 1], [-wn^2, -2 zeta wn]]``; on a ``tf3`` axis the lag reference of
    ``lqrdob fit``. ``n`` makes the position's DC gain ``dc_gain``. ``Ar - A1`` lies in the range of
    ``B1`` by construction, so the model is matched (Assumption 2).

    ``k`` solves ``nx`` linear equations: ``k v = 0`` for each kept eigenvector ``v`` of ``A1`` (then
    its pole stays) and ``k (r I - A1)^-1 B1 = 1`` at the new pole ``r`` (then ``det(rI - A1 - B1 k) =
    det(rI - A1) (1 - k (rI - A1)^-1 B1) = 0``), real and imaginary parts. Nothing of degree ``nx``
    in ``s`` is formed, so poles from 1 to 1e4 rad/s do not cost digits.

    Raises
    ------
    ConfigError
        The axis is not of that shape (``A1[0] = e_2``, ``A1[2:, :2] = 0``, ``C1 = e_1``), or the
        equations are singular (a new pole equal to a kept one).
    """
    A1, B1, C1 = (np.asarray(M, dtype=float) for M in (A1, B1, C1))
    nx = A1.shape[0]
    shaped = nx >= 2 and np.array_equal(A1[0], np.eye(1, nx, 1)[0]) and not np.any(A1[2:, :2])
    if not (shaped and np.array_equal(C1, np.eye(1, nx))):
        raise ConfigError(
            f"[reference] wn and zeta build the reference model of an axis whose states are position, speed and "
            f"states the position does not drive; this axis ({nx} states) is not: give Ar and Br"
        )
    r = complex(-zeta * wn, wn * math.sqrt(max(1.0 - zeta**2, 0.0)))
    over = math.sqrt(max(zeta**2 - 1.0, 0.0))  # zeta > 1: two real poles
    new = [r] if r.imag > 0 else [complex(-wn * (zeta - over)), complex(-wn * (zeta + over))]
    rows, rhs = [], []
    lam, U = np.linalg.eig(A1[2:, 2:]) if nx > 2 else (np.zeros(0), np.zeros((0, 0)))
    for j in range(lam.size):
        if lam[j].imag < 0:
            continue  # its conjugate gives the same two real equations
        top = np.linalg.solve(lam[j] * np.eye(2) - A1[:2, :2], A1[:2, 2:] @ U[:, j])
        vec = np.concatenate([top, U[:, j]])
        rows += [vec.real, vec.imag] if lam[j].imag > 0 else [vec.real]
        rhs += [0.0, 0.0] if lam[j].imag > 0 else [0.0]
    for p in new:
        g = np.linalg.solve(p * np.eye(nx) - A1, B1[:, 0])
        rows += [g.real, g.imag] if p.imag > 0 else [g.real]
        rhs += [1.0, 0.0] if p.imag > 0 else [1.0]
    M = np.array(rows)
    if M.shape != (nx, nx) or np.linalg.cond(M) > 1e12:
        raise ConfigError(
            f"[reference] wn = {wn:g} rad/s, zeta = {zeta:g} puts a pole on one of the axis's own other poles "
            f"({np.array2string(lam, precision=4)}); move wn or give Ar and Br"
        )
    k = np.linalg.solve(M, np.array(rhs))
    Ar = A1 + B1 @ k[None, :]
    dc = float(-(C1 @ np.linalg.solve(Ar, B1))[0, 0])
    if dc == 0:
        raise ConfigError("[reference] the matched reference model has no DC gain (the axis's own DC gain is 0)")
    return ReferenceModel(Ar, B1 * (dc_gain / dc))
