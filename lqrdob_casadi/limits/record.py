"""The residual and the control as quadratic forms in ``Q``'s coefficients, computed exactly.

Every quantity is ``x' G x`` with ``x = (1, q)``: the leading entry is the centre's own map ``T1``,
entry ``1 + ch * nb + i`` the branch ``b_i T2 T3_ch`` of basis function ``i`` on measured channel ``ch``.

**The record, from rest** (what the scenario's protocol measures). A component ``P sin(w t + phi)``
of the disturbance, its phase random, switched on at ``t = 0`` with the loop at rest: its response
is ``Im(sqrt(2 P) e^(j phi) y_k)``, ``y_k`` the response to ``exp(j w t)``, and its mean square over
the phase is ``P |y_k|^2``. For a rational ``H`` and the per-sample input ``zeta_c^k`` from rest
(``zeta_c = e^(j w Ts)``), by residues, for ``k >= 1``::

    y_k = H(zeta_c) zeta_c^k + sum_pi Res_pi(H) pi^k / (pi - zeta_c)

The centre's poles have died out long before the record starts (checked), so in the record only the
steady state and the basis functions' own slow poles remain, with ``Res_pi(b_i G) = G(pi)
Res_pi(b_i)``. The record's mean square is then a sum of geometric series in closed form: no
simulation, no grid, no truncation.

**The sensor noise, stationary** (it is white: its transient is over within the centre's time
constants, long before the record). The H2 inner products of the branches' impulse responses, each
split into its slow part ``sum_pi c_pi pi^k`` (closed-form sums) and a fast remainder that dies
within the centre's time constants (summed directly).

**The control's variance, stationary**: the disturbance's lines and floor at their frequencies, and
the noise's H2 part as above.
"""

from __future__ import annotations

import math

import numpy as np

from .basis import Basis
from .maps import Maps, _resolvent

__all__ = ["geometric_sum", "noise_gram", "pole_table", "record_gram", "stationary_rows", "steady_rows"]

TAIL = 1e-12  # the centre's modes must be below this by the record's start (and the noise sums' end)


def geometric_sum(x: np.ndarray, k0: int, k1: int) -> np.ndarray:
    """``sum_{k=k0}^{k1-1} x^k`` elementwise, in closed form (``|x| <= 1``)."""
    n = k1 - k0
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        L = np.log(np.asarray(x, dtype=complex))
        near = np.abs(L) < 1e-9
        full = np.exp(k0 * L) * (-np.expm1(n * L)) / np.where(near, 1.0, -np.expm1(L))
        # |L| tiny: the sum is n x^k0 to first order (a mode on the unit circle against itself: exactly n).
        approx = np.exp(k0 * L) * n * (1 + 0.5 * (n - 1) * L)
    return np.where(near, approx, full)


def pole_table(basis: Basis) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every basis pole away from the origin, the function that owns it and its residue there."""
    res = basis.residues()
    poles = np.array([p for fn in res for p, _ in fn], dtype=complex)
    owner = np.array([i for i, fn in enumerate(res) for _ in fn], dtype=int)
    resid = np.array([r for fn in res for _, r in fn], dtype=complex)
    return poles, owner, resid


def steady_rows(maps: Maps, basis: Basis, zeta: np.ndarray, b: np.ndarray, output: int) -> np.ndarray:
    """``(N, 1 + nq)`` complex: each row's gain from the component ``b zeta^k`` to ``output`` in steady state."""
    ny, nb = maps.c.plant.ny, basis.size
    t2 = maps.t2(zeta)[:, output]
    t3 = maps.t3(zeta, b)
    bz = basis.response(zeta)
    rows = np.zeros((zeta.size, 1 + ny * nb), dtype=complex)
    rows[:, 0] = maps.t1(zeta, b)[:, output]
    for ch in range(ny):
        rows[:, 1 + ch * nb : 1 + (ch + 1) * nb] = (t2 * t3[:, ch])[:, None] * bz
    return rows


def record_gram(maps: Maps, basis: Basis, zeta: np.ndarray, b: np.ndarray, power: np.ndarray, k0: int, k1: int):
    """The record's mean square of ``z`` over ``k0 <= k < k1``, as the matrix ``G`` of ``x' G x``.

    ``zeta`` (``(N,)``) are the components' points on the unit circle, ``b`` (``(N, n)``) their
    per-sample input vectors, ``power`` their powers. Each component's response in the record is its
    steady state (``E0``, the mode ``zeta_c``) plus one transient mode per basis pole and channel
    (``Ep``); the mean square is ``sum_c power_c E_c^H K_c E_c`` with ``K_c`` the geometric sums of
    the modes' products. The pole-pole block of ``K`` is the same for every component, so the sum over
    the components is taken inside it (one matrix product, not a loop).
    """
    p = maps.c.plant
    ny, nb = p.ny, basis.size
    nq, n = ny * nb, k1 - k0
    poles, owner, resid = pole_table(basis)
    E0 = steady_rows(maps, basis, zeta, b, 0)  # (N, 1 + nq)
    G = n * np.real(E0.conj().T @ (power[:, None] * E0))
    if poles.size:
        # T3 of every component's input at every pole: (P, N, ny); the transient's coefficients (N, ny P).
        X = _resolvent(maps.c.Ae, poles, b.T.astype(complex))  # (P, n, N)
        t3p = np.einsum("yi,pic->pcy", p.C, X)
        g = maps.t2(poles)[:, 0] * resid  # (P,)
        Ep = np.concatenate([(g[:, None] * t3p[:, :, ch]).T / (poles[None, :] - zeta[:, None]) for ch in range(ny)], 1)
        mu = np.tile(poles, ny)
        S = np.zeros((1 + nq, mu.size))  # which row each transient mode belongs to
        S[np.concatenate([1 + ch * nb + owner for ch in range(ny)]), np.arange(mu.size)] = 1.0
        Kpp = geometric_sum(np.conj(mu)[:, None] * mu[None, :], k0, k1)
        W = Ep.conj().T @ (power[:, None] * Ep)
        G += S @ np.real(W * Kpp) @ S.T
        K0p = geometric_sum(np.conj(zeta)[:, None] * mu[None, :], k0, k1)  # (N, ny P)
        C = np.real(E0.conj().T @ (power[:, None] * K0p * Ep)) @ S.T
        G += C + C.T
    return G / n


def _fast_impulse(M: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, n: int) -> np.ndarray:
    """``(n, p, m)`` impulse response of ``(M, B, C, D)``."""
    out = np.empty((n, C.shape[0], B.shape[1]))
    X = B.copy()
    out[0] = D
    for k in range(1, n):
        out[k] = C @ X
        X = M @ X
    return out


def tail_length(maps: Maps) -> int:
    """Samples after which the centre's slowest mode is below :data:`TAIL`."""
    rho = max(np.max(np.abs(np.linalg.eigvals(maps.c.Ar))), np.max(np.abs(np.linalg.eigvals(maps.c.Ae))))
    return math.ceil(math.log(TAIL) / math.log(max(rho, 1e-3))) + 2


def noise_gram(maps: Maps, basis: Basis, output: int) -> np.ndarray:
    """The stationary variance of ``output`` (0: ``z``, 1: ``u``) under the sensor noise, as ``G`` of ``x' G x``."""
    c, p = maps.c, maps.c.plant
    ny, nb, n = p.ny, basis.size, p.n
    nq = ny * nb
    L = tail_length(maps)
    # The closed loop of the centre from the noise: state (xp, eps).
    Acl = np.block([[c.Ar, -p.B @ c.F], [np.zeros((n, n)), c.Ae]])
    Bn = np.vstack([np.zeros((n, ny)), c.H])
    row_z = np.hstack([p.Cz, np.zeros((1, n))])
    row_u = np.hstack([c.F, -c.F])
    Cout = row_z if output == 0 else row_u
    h1 = _fast_impulse(Acl, Bn, Cout, np.zeros((1, ny)), L)[:, 0, :]  # (L, ny)
    t2_row = p.Cz if output == 0 else c.F  # T2 from v to the output, through A + B F
    poles, owner, resid = pole_table(basis)
    d_out = 0.0 if output == 0 else 1.0
    G = np.zeros((1 + nq, 1 + nq))
    for m in range(ny):  # each sensor's noise, independent
        var = float(p.noise_var[m])
        h = np.zeros((1 + nq, L))
        slow = np.zeros((1 + nq, poles.size), dtype=complex)  # coefficients of pi^k, k >= 0
        h[0] = h1[:, m]
        for ch in range(ny):
            # g = T2_out (T3n[ch, m]): e_ch = C[ch] eps + n_ch; eps driven by H[:, m] n_m.
            Bg = np.vstack([c.H[:, m : m + 1], p.B * (1.0 if ch == m else 0.0)])
            Ag = np.block([[c.Ae, np.zeros((n, n))], [p.B @ p.C[ch : ch + 1], c.Ar]])
            Cg = np.hstack([d_out * p.C[ch : ch + 1], t2_row])
            Dg = np.array([[d_out * (1.0 if ch == m else 0.0)]])
            g = _fast_impulse(Ag, Bg, Cg, Dg, L)[:, 0, 0]
            rows = 1 + ch * nb
            h[rows : rows + nb] = basis.filter(g)
            if poles.size:
                gp = maps.t2(poles)[:, output] * maps.t3_noise(poles)[:, ch, m]
                slow[rows + owner, np.arange(poles.size)] = gp * resid / poles
        # The slow parts' own sums over k >= 0: sum_k (pi_a pi_b)^k, the signals real.
        k = np.arange(L)
        s_k = np.real(slow @ (poles[:, None] ** k[None, :])) if poles.size else np.zeros_like(h)
        f = h - s_k
        Gm = f @ f.T + f @ s_k.T + s_k @ f.T
        if poles.size:
            Kinf = 1.0 / (1.0 - poles[:, None] * poles[None, :])
            Gm += np.real(slow @ Kinf @ slow.T)
        G += var * Gm
    return G


def stationary_rows(maps: Maps, basis: Basis, zeta: np.ndarray, b: np.ndarray, power: np.ndarray, output: int):
    """``(2N, 1 + nq)`` real rows ``R`` with ``|R x|^2`` the stationary variance of ``output`` from the components."""
    rows = steady_rows(maps, basis, zeta, b, output) * np.sqrt(power)[:, None]
    return np.vstack([rows.real, rows.imag])
