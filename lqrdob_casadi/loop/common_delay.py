"""The delay margin of a loop with several inputs when every input is delayed together.

One interrupt runs both axes of a tip-tilt mirror, so a late sample delays both inputs at once.
The loop-at-a-time delay margin (:func:`.mimo.loop_at_a_time`: one input delayed, the other loop
closed) does not bound that: the two loops' phase losses add through the coupling. Here the
controller's outputs all reach the plant ``tau`` samples late, ``u_in = z^-tau u``; the loop
closes where ``det(I + z^-tau L(z)) = 0`` on the unit circle, i.e. where an eigenvalue ``lambda``
of ``L(e^jw)`` (``w = 2 pi f Ts``, rad per sample) has ``|lambda| = 1`` and ``lambda e^-jw tau =
-1``. So the margin is, over every frequency at which an eigenvalue's locus crosses the unit circle,
the least ``tau = ((arg lambda + pi) mod 2 pi) / w``: the characteristic-loci form of the one-input
phase-based delay margin (:func:`.margins.analyze_loop`), exact on the sampled loop (``L`` is the
ZOH loop's, no approximation of the delay). A fractional ``tau`` is the delay in this frequency-domain
sense, a factor ``e^-jw tau``; at whole samples it is the physical one.

Crossings are bracketed on the grid on the sorted eigenvalue moduli (continuous in frequency,
whatever order the solver returns the eigenvalues in) and refined by Brent's method. As for one
input, a fractional delay leaves a gap in the loci at Nyquist through which stability can be lost
with ``|lambda| >= 1`` there and no crossing: whole samples are therefore also checked directly, by
the spectral radius of the loop closed through ``n`` samples of delay on every input, and the
margin is cut to the last whole sample that is stable when that comes first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from .frequency import default_frequencies
from .margins import _XTOL, WHOLE_SAMPLE_CAP
from .mimo import MimoLoop

__all__ = ["CommonDelayMargin", "common_delay_margin", "spectral_radius_with_common_delay"]

UNIT_TOL = 1e-6  # |log |lambda|| below this at a refined crossing: that eigenvalue is on the unit circle


@dataclass(frozen=True)
class CommonDelayMargin:
    """The largest delay (samples) on every input at once before the loop loses stability.

    Attributes
    ----------
    samples : float
        The margin (``inf``: no eigenvalue locus crosses the unit circle and no whole sample destabilises).
    frequency_hz : float
        Where the locus that sets it crosses ``|lambda| = 1`` (NaN when no crossing sets it).
    phase_samples : float
        The margin from the loci's phase alone, before the whole-sample check.
    whole_samples : int
        The largest ``n`` (at most :data:`.margins.WHOLE_SAMPLE_CAP`) with the loop stable under every
        common delay ``1 .. n`` samples.
    """

    samples: float
    frequency_hz: float
    phase_samples: float
    whole_samples: int


def _sorted_moduli(loop: MimoLoop, f) -> np.ndarray:
    """``|lambda_k(L(e^jw))|`` at the frequencies ``f`` (Hz), ascending along the last axis."""
    return np.sort(np.abs(np.linalg.eigvals(loop.loop_gain(f))), axis=-1)


def spectral_radius_with_common_delay(loop: MimoLoop, n: int) -> float:
    """The spectral radius of the loop closed through ``n >= 1`` more samples of delay on every input.

    The state is ``(x, c, u_{k-1}, ..., u_{k-n})``: the plant gets the oldest held control vector,
    the newest is the controller's output.
    """
    m, nu = loop.A_ol.shape[0], loop.nu
    size = m + n * nu
    M = np.zeros((size, size))
    M[:m, :m] = loop.A_ol
    M[:m, size - nu :] = loop.B_ol
    M[m : m + nu, :m] = loop.C_ol
    M[m + nu :, m : size - nu] = np.eye((n - 1) * nu)
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def _whole_samples(loop: MimoLoop, upto: int, rho0: float) -> int:
    """The largest ``n <= upto`` with the loop stable under every common delay ``1 .. n`` samples.

    A mode at ``|z| = 1`` that no delay moves (``rho0``, the undelayed loop's) is not the delay's doing.
    """
    for n in range(1, upto + 1):
        r = spectral_radius_with_common_delay(loop, n)
        if r >= 1 and r > rho0 + 1e-9:
            return n - 1
    return upto


def _crossings(loop: MimoLoop, f: np.ndarray) -> list[tuple[float, float]]:
    """``(tau, frequency)`` of every crossing of the unit circle by an eigenvalue locus on ``f``."""
    Ts = loop.Ts
    with np.errstate(divide="ignore"):  # an eigenvalue exactly 0 (a loop broken in one direction): no crossing
        logm = np.log(_sorted_moduli(loop, f))
    out = []
    for k in range(loop.nu):
        g = logm[:, k]
        ok = np.isfinite(g)
        fk, gk = f[ok], g[ok]
        idx = np.flatnonzero(np.sign(gk[:-1]) * np.sign(gk[1:]) <= 0)
        for i in idx:
            if gk[i] == 0:
                fc = float(fk[i])
            elif gk[i + 1] == 0:
                continue  # found as the next interval's left end
            else:
                fc = brentq(lambda x, k=k: float(np.log(_sorted_moduli(loop, x)[0, k])), fk[i], fk[i + 1], xtol=_XTOL)
            lam = np.linalg.eigvals(loop.loop_gain(fc)[0])
            dev = np.abs(np.log(np.abs(lam)))
            on = lam[dev <= max(UNIT_TOL, float(dev.min()))]  # the locus (or loci) on the circle here
            w = 2 * math.pi * fc * Ts
            for v in on:
                out.append((((float(np.angle(v)) + math.pi) % (2 * math.pi)) / w, fc))
    return out


def common_delay_margin(loop: MimoLoop, f=None) -> CommonDelayMargin:
    """The delay margin with every input delayed together (the module's docstring).

    Parameters
    ----------
    loop : MimoLoop
        A stable loop (an unstable one has no margin: 0 is returned).
    f : array_like, optional
        The grid (Hz) on which the crossings are bracketed; default :func:`.frequency.default_frequencies`.

    Returns
    -------
    CommonDelayMargin
    """
    grid = default_frequencies(loop.Ts) if f is None else np.sort(np.asarray(f, dtype=float))
    rho = loop.spectral_radius
    if not rho < 1.0:
        return CommonDelayMargin(0.0, math.nan, 0.0, 0)
    cross = _crossings(loop, grid)
    tau, fc = min(cross) if cross else (math.inf, math.nan)
    cap = WHOLE_SAMPLE_CAP if not math.isfinite(tau) else min(WHOLE_SAMPLE_CAP, math.floor(tau) + 1)
    whole = _whole_samples(loop, cap, rho)
    margin = tau
    if whole < (WHOLE_SAMPLE_CAP if not math.isfinite(tau) else min(math.floor(tau), WHOLE_SAMPLE_CAP)):
        margin, fc = float(whole), math.nan
    return CommonDelayMargin(float(margin), float(fc), float(tau), int(whole))
