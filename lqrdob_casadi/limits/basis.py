"""A finite basis for the Youla parameter ``Q``: FIR taps, real poles and a pole pair per line.

``Q(z) = sum_i q_i b_i(z)`` with real ``q_i``. Three kinds of stable filter, each normalised to a
gain of order one where it acts:

- FIR taps ``z^-j``, ``j = 0 .. n_fir - 1`` (``j = 0`` reads the sample just taken): they shape the
  loop around its crossover, where a few milliseconds of memory are enough;
- real poles ``(1 - a) / (1 - a z^-1)`` with their corners log-spaced from 10 mHz up to the
  loop's bandwidth: the slow shaping (integral-like action for the floor);
- per vibration line, pole pairs ``r e^(+-j theta)`` at the line's frequency with decay times
  log-spaced from 50 ms to 50 s, each giving ``(1 - r) / den`` and ``(1 - r) z^-1 / den``: an
  internal model whose width (how fast it converges, how far a drifting line can move) the
  program chooses by weighting them (Laguerre/Kautz functions with poles at the lines in the
  terms of Boyd and Barratt).

**Levels.** :func:`basis` at level ``m`` has ``8 * 2^m`` taps, ``2^(m+2) + 1`` real poles and
``2^(m+1) + 1`` pole pairs per line, and its pole sets come from dyadic grids (level ``m + 1``
holds every pole of level ``m``), so a higher level can only do better: the program's optimum at
level ``m + 1`` is a lower bound of what any controller of level ``m`` leaves.

Each function is given in ``zeta`` (positive powers), with its poles and residues, which is what the
exact record sums of :mod:`.record` need.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

__all__ = ["Basis", "basis"]

LINE_DECAY = (0.05, 50.0)  # s: the line pole pairs' decay times, log-spaced


@dataclass(frozen=True, eq=False)
class Basis:
    """The basis functions, in the order FIR taps, real poles, then two per line pole pair.

    Attributes
    ----------
    n_fir : int
    real : (nr,) array
        Real poles ``a`` in ``(0, 1)``.
    pairs : (np,) complex array
        Line poles ``p = r e^(j theta)`` (upper half-plane); each gives two functions.
    level : int
    """

    n_fir: int
    real: np.ndarray
    pairs: np.ndarray
    level: int

    @property
    def size(self) -> int:
        return self.n_fir + self.real.size + 2 * self.pairs.size

    def response(self, zeta) -> np.ndarray:
        """``(N, size)``: every function at the complex points ``zeta``."""
        z = np.atleast_1d(np.asarray(zeta, dtype=complex))[:, None]
        taps = z ** -np.arange(self.n_fir)[None, :]
        a = self.real[None, :]
        real = (1 - a) * z / (z - a)
        p = self.pairs[None, :]
        g = (1 - np.abs(p)) / ((z - p) * (z - np.conj(p)))
        pair = np.stack([g * z**2, g * z], axis=2).reshape(z.shape[0], -1)  # (z^2, z) of each pair in turn
        return np.hstack([taps, real, pair])

    def residues(self) -> list[list[tuple[complex, complex]]]:
        """Per function, its ``(pole, residue)`` pairs away from the origin (the taps have none)."""
        out: list[list[tuple[complex, complex]]] = [[] for _ in range(self.n_fir)]
        out += [[(complex(a), complex((1 - a) * a))] for a in self.real]
        for p in self.pairs:
            pc, c = np.conj(p), 1 - abs(p)
            for m in (2, 1):  # (1 - r) zeta^m / ((zeta - p)(zeta - p*)): simple poles at p and p*
                out.append([(complex(p), complex(c * p**m / (p - pc))), (complex(pc), complex(c * pc**m / (pc - p)))])
        return out

    def filter(self, x: np.ndarray) -> np.ndarray:
        """``(size, len(x))``: each function applied to the real sequence ``x`` from rest."""
        n = x.size
        rows = [np.concatenate([np.zeros(j), x[: n - j]]) for j in range(self.n_fir)]
        rows += [lfilter([1 - a], [1.0, -a], x) for a in self.real]
        for p in self.pairs:
            r, c = abs(p), 2 * p.real
            den = [1.0, -c, r * r]
            rows += [lfilter([1 - r], den, x), lfilter([0.0, 1 - r], den, x)]
        return np.array(rows)

    def realization(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(A, B, C, D)`` of every function from one input: ``C`` and ``D`` have a row per function."""
        nf = self.n_fir
        nd = max(nf - 1, 0)  # the taps' delay line
        ns = nd + self.real.size + 2 * self.pairs.size
        A, B = np.zeros((ns, ns)), np.zeros((ns, 1))
        C, D = np.zeros((self.size, ns)), np.zeros((self.size, 1))
        if nf:
            D[0, 0] = 1.0
        if nd:
            B[0, 0] = 1.0
            A[1:nd, : nd - 1] = np.eye(nd - 1)
            C[1:nf, :nd] = np.eye(nd)
        i, row = nd, nf
        for a in self.real:
            A[i, i], B[i, 0] = a, 1.0
            C[row, i], D[row, 0] = (1 - a) * a, 1 - a
            i, row = i + 1, row + 1
        for p in self.pairs:
            r, c = abs(p), 2 * p.real
            A[i : i + 2, i : i + 2] = [[c, -r * r], [1.0, 0.0]]
            B[i, 0] = 1.0
            C[row, i : i + 2], D[row, 0] = (1 - r) * np.array([c, -r * r]), 1 - r
            C[row + 1, i] = 1 - r
            i, row = i + 2, row + 2
        return A, B, C, D


def _dyadic(lo: float, hi: float, level: int) -> np.ndarray:
    """``2^level + 1`` log-spaced points from ``lo`` to ``hi``: each level's points hold the last's."""
    return np.geomspace(lo, hi, 2**level + 1)


def basis(level: int, Ts: float, lines_hz, bandwidth_hz: float) -> Basis:
    """The basis at ``level`` for lines at ``lines_hz`` and a loop near ``bandwidth_hz`` (see the module)."""
    corners = _dyadic(0.01, max(bandwidth_hz, 1.0), level + 2)
    real = np.exp(-2 * math.pi * corners * Ts)
    decays = _dyadic(*LINE_DECAY, level + 1)
    pairs = [math.exp(-Ts / tau) * np.exp(1j * 2 * math.pi * f * Ts) for f in sorted(set(lines_hz)) for tau in decays]
    return Basis(8 * 2**level, real, np.array(pairs, dtype=complex), int(level))
