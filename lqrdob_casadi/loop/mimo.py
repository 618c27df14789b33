"""The sampled loop with several inputs (two-axis tip-tilt, cross-coupled), in the frequency domain.

The conventions are :mod:`.frequency`'s, with matrices for scalars. The plant is the ZOH
``x+ = Phi x + Gamma u_in`` of ``x' = A x + B1 u_in`` (``Gamma`` is ``nx x nu``), the controller is
discrete, ``c+ = Ac c + Bc x``, ``u = Cc c + Dc x`` (with one sample of delay its ``Cc`` picks
``u_prev`` and ``Dc = 0``: nothing here needs to know). The loop is broken at the plant inputs:

    L(z) = -C(z) P(z)  (nu x nu),     S_i = (I + L)^-1,     T_i = L (I + L)^-1 = I - S_i

at ``z = exp(j 2 pi f Ts)``. The positions are ``Cz x`` (one per axis), and the input disturbances
``d`` (one per input, in units of ``u``) are continuous signals entering with ``u_in`` through
``B1``: their per-sample effect is :func:`.frequency.continuous_input`, exact at the samples.

Margins of a loop with two inputs come in two kinds (Seiler, Packard and Gahinet, "An Introduction
to Disk Margins", IEEE Control Systems Magazine 40(5), 2020):

- **loop at a time** (:func:`loop_at_a_time`): the loop broken at one input, the other(s) closed,
  analysed as a single-input loop by :func:`.margins.analyze_loop` (gain, phase, delay and disk);
- **multiloop** (:func:`multiloop_disk_margin`): independent, simultaneous gain and phase changes at
  every input, ``u_in,i = f(delta_i) u_i`` with ``f(delta) = (1 + delta / 2) / (1 - delta / 2)`` and
  ``|delta_i| <= alpha``: the largest such ``alpha`` is ``1 / max_w mu(S_i - I / 2)``, ``mu`` for
  the diagonal complex ``Delta = diag(delta_1, delta_2)``. It is never more than the smallest
  loop-at-a-time disk margin (those perturb one input only).

Every figure assumes a stable nominal loop (:attr:`MimoLoop.stable`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import as_matrix, as_positive
from ..model.sampling import zoh
from .closed import structure
from .frequency import SampledLoop, continuous_input, default_frequencies
from .margins import DiskMargin, _db, _refine_peak, analyze_loop

__all__ = [
    "CLAMP_DB",
    "MimoLoop",
    "mimo_loop",
    "LoopMargins",
    "loop_at_a_time",
    "MultiloopDiskMargin",
    "structured_singular_value",
    "multiloop_disk_margin",
    "Sigma",
    "sigma",
    "CrossAxis",
    "cross_axis",
]

CLAMP_DB = -300.0
"""The floor of :class:`CrossAxis` ratios, dB: a path that is exactly zero (no coupling) reads this, not -inf."""


@dataclass(frozen=True, eq=False)
class MimoLoop:
    """The sampled loop with ``nu`` inputs: plant ZOH, controller, and the loop broken at the plant inputs.

    Attributes
    ----------
    Ts : float
        Sample period, s.
    A, B1, Cz : arrays
        The continuous plant (``nx x nx``), its inputs (``nx x nu``, coupling included) and positions (``nu x nx``).
    Phi, Gamma : arrays
        The ZOH of ``(A, B1)``.
    Ac, Bc, Cc, Dc : arrays
        The discrete controller, measured ``x`` in, ``u`` out (``nc`` may be 0: a static gain ``Dc``).
    A_ol, B_ol, C_ol : arrays
        The open loop from the plant inputs to the controller outputs, state ``(x, c)``.
    A_cl : array
        The closed loop ``A_ol + B_ol C_ol``.
    """

    Ts: float
    A: np.ndarray
    B1: np.ndarray
    Cz: np.ndarray
    Phi: np.ndarray
    Gamma: np.ndarray
    Ac: np.ndarray
    Bc: np.ndarray
    Cc: np.ndarray
    Dc: np.ndarray
    A_ol: np.ndarray
    B_ol: np.ndarray
    C_ol: np.ndarray
    A_cl: np.ndarray

    @property
    def nx(self) -> int:
        return self.Phi.shape[0]

    @property
    def nu(self) -> int:
        return self.Gamma.shape[1]

    @property
    def spectral_radius(self) -> float:
        """Largest ``|z|`` of the closed loop."""
        return float(np.max(np.abs(np.linalg.eigvals(self.A_cl))))

    @property
    def stable(self) -> bool:
        """Whether the closed loop's spectral radius is below 1 (the margins mean what they say only then)."""
        return self.spectral_radius < 1.0

    def _resolvent(self, M: np.ndarray, f, rhs: np.ndarray) -> np.ndarray:
        """``(z I - M)^-1 rhs`` at ``z = exp(j 2 pi f Ts)``; ``rhs`` is ``(n, k)`` or ``(N, n, k)``."""
        z = np.exp(2j * np.pi * np.atleast_1d(np.asarray(f, dtype=float)) * self.Ts)
        Z = z[:, None, None] * np.eye(M.shape[0]) - M
        if rhs.ndim == 2:
            rhs = np.broadcast_to(rhs.astype(complex), (z.size, *rhs.shape))
        return np.linalg.solve(Z, rhs)

    def loop_gain(self, f) -> np.ndarray:
        """``L = -C(z) P(z)`` at the frequencies ``f`` (Hz), ``(N, nu, nu)``: ``u = -L u_in`` around the loop."""
        return -(self.C_ol @ self._resolvent(self.A_ol, f, self.B_ol))

    def sensitivity(self, f) -> np.ndarray:
        """``S_i = (I + L)^-1`` at the plant inputs, ``(N, nu, nu)``."""
        Lg = self.loop_gain(f)
        eye = np.broadcast_to(np.eye(self.nu, dtype=complex), Lg.shape)
        return np.linalg.solve(eye + Lg, eye)

    def complementary(self, f) -> np.ndarray:
        """``T_i = L (I + L)^-1 = I - S_i`` at the plant inputs, ``(N, nu, nu)``."""
        return np.eye(self.nu) - self.sensitivity(f)

    def d_to_position(self, f) -> np.ndarray:
        """Continuous input disturbance to position at the samples, ``(N, nu, nu)``.

        Entry ``[:, i, j]`` is the position ``Cz[i] x`` of axis ``i`` per unit of a sine
        ``exp(j w t)`` at input ``j`` (in units of ``u``, entering with ``u_in`` through ``B1``),
        exact at the samples like :attr:`.frequency.FrequencyResponse.d_to_error`.
        """
        G = continuous_input(self.A, self.Phi, self.B1, self.Ts, f)
        nc = self.Ac.shape[0]
        rhs = np.concatenate([G, np.zeros((G.shape[0], nc, self.nu))], axis=1)
        pos = np.hstack([self.Cz, np.zeros((self.nu, nc))])
        return pos @ self._resolvent(self.A_cl, f, rhs)

    def broken_at(self, i: int) -> SampledLoop:
        """The single-input loop seen at input ``i`` (0-based) with every other input's loop closed.

        The state is ``(x, c)`` throughout: the other inputs are wired ``u_in,j = u_j``
        (``A_ol + B_ol[:, j] C_ol[j]``), input ``i`` is driven from outside and the loop's output is
        the controller's ``u_i``. It is returned as a :class:`.frequency.SampledLoop` whose "plant"
        is that system and whose controller is the static row ``C_ol[i]``, so that
        :func:`.margins.analyze_loop` (``transfers=False``) reads its margins; it has no continuous
        plant (``A`` is NaN), so its disturbance transfers (``response``) are not defined.
        """
        others = [j for j in range(self.nu) if j != i]
        Ai = self.A_ol + self.B_ol[:, others] @ self.C_ol[others, :]
        Bi, Ci = self.B_ol[:, [i]], self.C_ol[[i], :]
        n = Ai.shape[0]
        z = np.zeros  # the "controller" has no state: its matrices are empty but for Dc = C_ol[i]
        return SampledLoop(  # fields: Ts, delay, A, Phi, Gamma, Bin, C1, Ac, Bc, Cc, Dc, A_ol, B_ol, C_ol, A_cl
            *(self.Ts, 0, np.full((n, n), np.nan), Ai, Bi, z((n, 0)), z((1, n))),
            *(z((0, 0)), z((0, n)), z((1, 0)), Ci, Ai, Bi, Ci, Ai + Bi @ Ci),
        )


def _matrix(name: str, value, shape: tuple[int | None, int | None]) -> np.ndarray:
    """``value`` as a float matrix of ``shape``; empty is accepted where ``shape`` has a 0 (no controller state)."""
    if 0 in shape and np.size(value) == 0:
        return np.zeros(tuple(0 if s is None else s for s in shape))
    return as_matrix(name, value, shape)


def mimo_loop(A, B1, Cz, Ac, Bc, Cc, Dc, Ts: float) -> MimoLoop:
    """The loop of a discrete controller around the ZOH of a continuous plant with ``nu`` inputs.

    Parameters
    ----------
    A : (nx, nx) array_like
        The continuous plant.
    B1 : (nx, nu) array_like
        Its inputs, the coupling between axes included (e.g. ``blockdiag(B1, B1) @ M``); the input
        disturbances enter here too.
    Cz : (nu, nx) array_like
        The positions, one per axis.
    Ac, Bc, Cc, Dc : array_like
        The controller, ``(nc, nc)``, ``(nc, nx)``, ``(nu, nc)``, ``(nu, nx)``; ``nc = 0`` (empty
        ``Ac``, ``Bc``, ``Cc``) is a static state feedback ``u = Dc x``.
    Ts : float
        Sample period, s.

    Returns
    -------
    MimoLoop

    Raises
    ------
    ModelError
        A matrix that is not finite or not of its shape.
    """
    Ts = as_positive("Ts", Ts)
    A = as_matrix("A", A)
    nx = A.shape[0]
    A = as_matrix("A", A, (nx, nx))
    B1 = as_matrix("B1", B1, (nx, None))
    nu = B1.shape[1]
    Cz = as_matrix("Cz", Cz, (nu, nx))
    nc = 0 if np.size(Ac) == 0 else as_matrix("Ac", Ac).shape[0]
    Ac = _matrix("Ac", Ac, (nc, nc))
    Bc = _matrix("Bc", Bc, (nc, nx))
    Cc = _matrix("Cc", Cc, (nu, nc))
    Dc = as_matrix("Dc", Dc, (nu, nx))
    Phi, Gamma = zoh(A, B1, Ts)
    loop = structure(Ac, Bc, Cc, Dc, nx)
    A_ol, B_ol, C_ol = loop.open_loop(Phi, Gamma)
    return MimoLoop(Ts, A, B1, Cz, Phi, Gamma, Ac, Bc, Cc, Dc, A_ol, B_ol, C_ol, loop.close(Phi, Gamma))


def _grid(loop: MimoLoop, f) -> np.ndarray:
    return default_frequencies(loop.Ts) if f is None else np.sort(np.asarray(f, dtype=float))


@dataclass(frozen=True)
class LoopMargins:
    """The margins at one input with the other loop(s) closed (``input`` is 1-based).

    ``gain_margin_db`` is None when the broken loop never crosses the negative real axis; the
    delay margin is in samples of the loop (added at this input only); ``disk_alpha`` is the
    balanced disk margin of this single-input loop. Conventions: :mod:`.margins`.
    """

    input: int
    gain_margin_db: float | None
    phase_margin_deg: float
    delay_margin_samples: float
    disk_alpha: float


def loop_at_a_time(loop: MimoLoop, f=None) -> tuple[LoopMargins, ...]:
    """The single-input margins at each input in turn, the other loop(s) closed.

    Parameters
    ----------
    loop : MimoLoop
    f : array_like, optional
        The grid (Hz) on which crossings are bracketed and peaks sought; default
        :func:`.frequency.default_frequencies`.

    Returns
    -------
    tuple of LoopMargins
        One per input, in order.
    """
    out = []
    for i in range(loop.nu):
        a = analyze_loop(loop.broken_at(i), f, transfers=False)
        out.append(LoopMargins(i + 1, a.gain_margin_db, a.phase_margin_deg, a.delay_margin_samples, a.disk.alpha))
    return tuple(out)


@dataclass(frozen=True)
class MultiloopDiskMargin:
    """The balanced multiloop disk margin ``alpha``, the gain (dB, ``[low, high]``) and phase (deg) it
    guarantees at every input at once, and the frequency (Hz) of the worst ``mu``."""

    alpha: float
    gain_margin_db: tuple[float, float]
    phase_margin_deg: float
    frequency_hz: float


def structured_singular_value(M: np.ndarray) -> np.ndarray:
    """``mu`` of each ``(nu, nu)`` matrix of ``M`` (``nu <= 2``) for a diagonal complex ``Delta``.

    For two complex scalar blocks ``mu`` equals its D-scaled bound ``inf_{d > 0} sigma_max(D M
    D^-1)``, ``D = diag(d, 1)`` (Doyle 1982). That infimum is reached in closed form, so no search
    over ``d`` is needed: ``X = D M D^-1`` keeps ``det X = det M`` for every ``d``, and ``sigma_max(X)^2
    = (|X|_F^2 + sqrt(|X|_F^4 - 4 |det M|^2)) / 2`` grows with ``|X|_F^2 = |m11|^2 + |m22|^2 + d^2
    |m12|^2 + |m21|^2 / d^2``, least at ``d^2 = |m21| / |m12|``, where both off-diagonal entries have
    magnitude ``sqrt(|m12 m21|)``. The singular value is taken by SVD of that balanced matrix (the
    formula above cancels when the two singular values are close); with ``m12`` or ``m21`` zero the
    infimum is the limit ``d -> 0`` or ``inf``: the diagonal alone.

    Parameters
    ----------
    M : (..., nu, nu) complex array

    Returns
    -------
    (...) array
    """
    M = np.asarray(M, dtype=complex)
    if M.shape[-1] == 1:
        return np.abs(M[..., 0, 0])
    if M.shape[-2:] != (2, 2):
        raise ValueError(f"mu is computed for one or two inputs; got {M.shape[-2]}x{M.shape[-1]} matrices")
    b, c = M[..., 0, 1], M[..., 1, 0]
    r = np.sqrt(np.abs(b) * np.abs(c))
    with np.errstate(invalid="ignore", divide="ignore"):  # b or c zero: r = 0, and the phase does not matter
        pb = np.where(b != 0, b / np.abs(b), 0.0)
        pc = np.where(c != 0, c / np.abs(c), 0.0)
    X = M.copy()
    X[..., 0, 1], X[..., 1, 0] = r * pb, r * pc
    return np.linalg.svd(X, compute_uv=False)[..., 0]


def multiloop_disk_margin(loop: MimoLoop, f=None) -> MultiloopDiskMargin:
    """The balanced (skew 0) disk margin for independent, simultaneous perturbations at every input.

    ``alpha = 1 / max_w mu(S_i - I / 2)`` over ``Delta = diag(delta_1, delta_2)`` complex: the
    loop stays stable for every ``u_in,i = (1 + delta_i / 2) / (1 - delta_i / 2) u_i`` with
    ``|delta_i| < alpha``. The peak of ``mu`` is sought on the grid and refined around its best point.

    Parameters
    ----------
    loop : MimoLoop
        With one or two inputs.
    f : array_like, optional
        The grid (Hz); default :func:`.frequency.default_frequencies`.

    Returns
    -------
    MultiloopDiskMargin
        Gains and phase as :meth:`.margins.DiskMargin.from_alpha` reads them off ``alpha``.
    """
    eye = np.eye(loop.nu) / 2

    def mu(x):
        return structured_singular_value(loop.sensitivity(x) - eye)

    grid = _grid(loop, f)
    fd, peak = _refine_peak(mu, grid, mu(grid))
    disk = DiskMargin.from_alpha(1.0 / peak if peak > 0 else np.inf, fd)
    return MultiloopDiskMargin(disk.alpha, disk.gain_margin_db, disk.phase_margin_deg, fd)


@dataclass(frozen=True, eq=False)
class Sigma:
    """Singular values of ``S_i`` and ``T_i`` (largest first, ``(N, nu)`` each) at ``f`` (Hz), and the
    peak of ``sigma_max(S_i)`` (dB) with its frequency (Hz), refined off the grid."""

    f: np.ndarray
    sensitivity: np.ndarray
    complementary: np.ndarray
    peak_sigma_sensitivity_db: float
    peak_sigma_sensitivity_hz: float


def sigma(loop: MimoLoop, f=None) -> Sigma:
    """The singular values of ``S_i`` and ``T_i`` on ``f`` (Hz; default :func:`.frequency.default_frequencies`),
    and the peak of ``sigma_max(S_i)``: the multi-input ``|S|`` peak, the largest gain over input directions."""
    grid = _grid(loop, f)
    S = loop.sensitivity(grid)
    sv_s = np.linalg.svd(S, compute_uv=False)
    sv_t = np.linalg.svd(np.eye(loop.nu) - S, compute_uv=False)
    fs, peak = _refine_peak(lambda x: np.linalg.svd(loop.sensitivity(x), compute_uv=False)[:, 0], grid, sv_s[:, 0])
    return Sigma(grid, sv_s, sv_t, float(_db(peak)), fs)


@dataclass(frozen=True)
class CrossAxis:
    """How much of one axis's input disturbance reaches the other axis's position, at one frequency (Hz).

    ``db_12 = 20 log10 (|z_1 <- d_2| / |z_2 <- d_2|)``: the position of axis 1 per unit of an input
    disturbance on axis 2, relative to what the same disturbance does to axis 2's own position;
    ``db_21`` likewise with the axes swapped. 0 dB is "as much as on its own axis"; a path that is
    exactly zero (a decoupled loop) reads :data:`CLAMP_DB` instead of -inf.
    """

    frequency_hz: float
    db_12: float
    db_21: float


def cross_axis(loop: MimoLoop, frequencies_hz) -> tuple[CrossAxis, ...]:
    """The cross-axis ratios of a two-input loop at each frequency of ``frequencies_hz`` (Hz).

    Parameters
    ----------
    loop : MimoLoop
        With two inputs (axes).
    frequencies_hz : array_like
        E.g. the vibration lines.

    Returns
    -------
    tuple of CrossAxis
        In the order given; each ratio at least :data:`CLAMP_DB` (NaN if a disturbance does not move
        its own axis either).
    """
    if loop.nu != 2:
        raise ValueError(f"cross_axis compares two axes; the loop has {loop.nu} inputs")
    f = np.atleast_1d(np.asarray(frequencies_hz, dtype=float))
    G = loop.d_to_position(f)
    with np.errstate(invalid="ignore"):  # 0 / 0 (no path at all) stays NaN: there is no ratio to report
        db12 = np.maximum(_db(G[:, 0, 1]) - _db(G[:, 1, 1]), CLAMP_DB)
        db21 = np.maximum(_db(G[:, 1, 0]) - _db(G[:, 0, 0]), CLAMP_DB)
    return tuple(CrossAxis(float(x), float(a), float(b)) for x, a, b in zip(f, db12, db21))
