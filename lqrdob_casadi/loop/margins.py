"""Margins, sensitivity peaks, rejection bandwidth and closed-loop poles of the sampled loop.

Every crossing is bracketed on a dense grid and refined with ``brentq`` on the exact frequency
response (:mod:`lqrdob_casadi.loop.frequency`); every peak is refined with a bounded scalar
search around the grid's best point. The conventions (python-control's ``stability_margins``):

- **gain margin**: at the crossings of the negative real axis by ``L`` (including ``z = -1``, the
  Nyquist frequency, where ``L`` is real), ``1 / |L|``; the one closest to 0 dB is reported (it is
  negative in dB when the loop tolerates only a gain *reduction* there); ``None`` without a crossing.
- **phase margin**: ``angle(L) mod 360 - 180`` at each gain crossover ``|L| = 1``; the smallest in
  magnitude is reported, with its crossover (the *worst* crossover). Every crossover is kept: a stiff,
  lightly damped mirror (resonance >= 500 Hz, damping <= 0.1) crosses 0 dB three times, once where the
  rejection ends (tens of Hz) and twice around the resonance, and the worst is then one of the latter.
- **rejection bandwidth**: the lowest frequency where ``|S|`` rises through ``-3 dB`` from below (a
  grid interval with ``|S| < -3 dB`` at its left end and ``>= -3 dB`` at its right); None without one,
  which includes a loop whose ``|S|`` never falls below -3 dB.
- **delay margin**: at each crossover the delay that rotates ``L`` clockwise onto -1,
  ``((angle(L) + 180) mod 360) / w_c``; the smallest is reported. In samples it is exact for the
  discrete loop: a delay of ``n`` whole samples multiplies ``L`` by ``z^-n = exp(-j w n Ts)``, so the
  loop with ``floor`` of it is stable and with ``ceil`` of it (a whole sample more) is not, when the
  margin is set by a single crossover.
- **disk margin** (balanced, skew 0; Seiler, Packard and Gahinet, "An Introduction to Disk Margins",
  IEEE Control Systems Magazine 40(5), 2020): ``alpha = 1 / max_w |S - 1/2| = 2 / max_w |S - T|``;
  the loop stays stable for every simultaneous gain and phase change ``f = (1 + alpha delta / 2) /
  (1 - alpha delta / 2)``, ``|delta| <= 1``: gains ``[(2 - alpha) / (2 + alpha), (2 + alpha) / (2 -
  alpha)]`` (unbounded for ``alpha >= 2``) and phase ``+- 2 atan(alpha / 2)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import brentq

from ..model.axis import Axis
from .frequency import FrequencyResponse, SampledLoop, default_frequencies, sampled_loop

if TYPE_CHECKING:
    from ..controllers.base import Controller

__all__ = [
    "REJECTION_DB",
    "Crossover",
    "DiskMargin",
    "LoopAnalysis",
    "Pole",
    "analyze_loop",
    "loop_margins",
]

# The error-rejection bandwidth: the lowest frequency where |S| rises through -3 dB.
REJECTION_DB = -3.0
# The whole-sample delay check stops here (a margin that large is not the question).
WHOLE_SAMPLE_CAP = 32
_XTOL = 1e-12  # brentq's absolute tolerance on the frequency, Hz (relative 4e-16 is its other stop)


def _db(v) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return 20 * np.log10(np.abs(v))


@dataclass(frozen=True)
class Crossover:
    """A gain crossover ``|L| = 1``: frequency (Hz), phase margin (deg) and delay margin (s) there."""

    frequency_hz: float
    phase_margin_deg: float
    delay_margin_s: float


@dataclass(frozen=True)
class DiskMargin:
    """The balanced disk margin ``alpha`` and the gain (dB, ``[low, high]``) and phase (deg) it guarantees."""

    alpha: float
    frequency_hz: float
    gain_margin_db: tuple[float, float]
    phase_margin_deg: float

    @classmethod
    def from_alpha(cls, alpha: float, frequency_hz: float) -> DiskMargin:
        if alpha >= 2:
            gains = (-math.inf, math.inf)
        else:
            g = (2 + alpha) / (2 - alpha)
            gains = (-20 * math.log10(g), 20 * math.log10(g))
        return cls(alpha, frequency_hz, gains, math.degrees(2 * math.atan(alpha / 2)))


@dataclass(frozen=True)
class Pole:
    """A closed-loop pole ``z`` and its s-plane equivalent ``s = log(z) / Ts`` (one per conjugate pair)."""

    z: complex
    z_abs: float
    freq_hz: float
    zeta: float
    tau_s: float

    @classmethod
    def from_z(cls, z: complex, Ts: float) -> Pole:
        if z == 0:
            return cls(z, 0.0, math.inf, 1.0, 0.0)  # deadbeat: gone in one sample
        s = complex(np.log(complex(z))) / Ts
        wn = abs(s)
        return cls(
            complex(z),
            abs(z),
            wn / (2 * math.pi),
            -s.real / wn if wn > 0 else 1.0,
            -1.0 / s.real if s.real != 0 else math.inf,
        )


@dataclass(frozen=True, eq=False)
class LoopAnalysis:
    """The sampled loop's frequency-domain figures (frequencies in Hz, gains in dB).

    Attributes
    ----------
    Ts, delay, F : float, int or float, float
    spectral_radius : float
        Largest ``|z|`` of the closed loop; the margins mean what they say only when it is below 1.
    crossover_hz, phase_margin_deg : float
        The worst crossover, the one with the smallest phase margin in magnitude, and its phase
        margin (NaN without a crossover).
    crossovers : tuple of Crossover
        Every gain crossover, lowest frequency first (:attr:`crossovers_hz`).
    gain_margin_db, phase_crossover_hz : float or None
        None when ``L`` never crosses the negative real axis.
    delay_margin_s, delay_margin_samples, delay_margin_hz : float
        The delay margin in seconds and samples, and the crossover that sets it: the phase-based
        figure when the whole-sample check agrees with it, else the whole-sample figure.
    delay_margin_phase_samples : float
        The phase-based delay margin, ``min((angle(L) + 180 deg) mod 360 / w_c) / Ts`` over crossovers.
    delay_margin_whole_samples : int
        Whole samples of added delay the loop tolerates, by the eigenvalues of the loop closed
        through ``z^-n`` for ``n = 1, 2, ...`` (up to :data:`WHOLE_SAMPLE_CAP`).
    disk : DiskMargin
    peak_sensitivity_db, peak_sensitivity_hz, peak_complementary_db, peak_complementary_hz : float
    rejection_bandwidth_hz : float or None
        The lowest frequency where ``|S|`` rises through -3 dB from below (None if it never does
        below Nyquist, or if ``|S|`` is never below -3 dB on the grid).
    poles : tuple of Pole
        The loop's poles (plant, observer, ``u_prev``), slowest first.
    response : FrequencyResponse
        Every transfer function on the analysis grid.
    loop : SampledLoop
    """

    Ts: float
    delay: int | float
    F: float
    spectral_radius: float
    crossover_hz: float
    phase_margin_deg: float
    crossovers: tuple[Crossover, ...]
    gain_margin_db: float | None
    phase_crossover_hz: float | None
    delay_margin_s: float
    delay_margin_samples: float
    delay_margin_hz: float
    delay_margin_phase_samples: float
    delay_margin_whole_samples: int
    disk: DiskMargin
    peak_sensitivity_db: float
    peak_sensitivity_hz: float
    peak_complementary_db: float
    peak_complementary_hz: float
    rejection_bandwidth_hz: float | None
    poles: tuple[Pole, ...]
    response: FrequencyResponse
    loop: SampledLoop

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0

    @property
    def crossovers_hz(self) -> tuple[float, ...]:
        """The frequency (Hz) of every gain crossover ``|L| = 1``, lowest first."""
        return tuple(c.frequency_hz for c in self.crossovers)

    def at(self, frequencies_hz) -> FrequencyResponse:
        """The transfer functions at other frequencies (Hz), e.g. the vibration lines."""
        return self.loop.response(frequencies_hz)

    def lines(self, frequencies_hz) -> list[dict]:
        """``{frequency_hz, sensitivity_db, w_to_error_db, d_to_error_db}`` at each line (Hz)."""
        fr = self.at(frequencies_hz)
        w = np.linalg.norm(fr.w_to_error, axis=1)  # the largest gain over unit w directions
        return [
            {
                "frequency_hz": float(f),
                "sensitivity_db": float(_db(s)),
                "w_to_error_db": float(_db(wi)),
                "d_to_error_db": float(_db(de)),
            }
            for f, s, wi, de in zip(fr.f, fr.S, w, fr.d_to_error)
        ]


def _refine_roots(fun, f: np.ndarray, g: np.ndarray) -> list[float]:
    """Roots of ``fun`` bracketed by sign changes of its grid values ``g`` on ``f``."""
    out = []
    idx = np.flatnonzero(np.sign(g[:-1]) * np.sign(g[1:]) <= 0)
    for i in idx:
        if g[i] == 0:
            out.append(float(f[i]))
        elif g[i + 1] != 0:
            out.append(brentq(fun, f[i], f[i + 1], xtol=_XTOL))
    return sorted(set(out))


def _refine_peak(fun, f: np.ndarray, v: np.ndarray, *, passes: int = 3, n: int = 33) -> tuple[float, float]:
    """``(argmax, max)`` of ``fun`` (vectorised over frequencies) near the grid's best point.

    Each pass evaluates ``n`` points across the two grid intervals around the best point so far, in
    one batched call: three passes narrow the grid's spacing by ``(n - 1)^3 / 8``, and the peak value,
    flat at its maximum, is then exact to far below print (its error is quadratic in the frequency's).
    """
    i = int(np.argmax(v))
    best_f, best_v = float(f[i]), float(v[i])
    lo, hi = f[max(i - 1, 0)], f[min(i + 1, f.size - 1)]
    for _ in range(passes):
        if not hi > lo:
            break
        x = np.geomspace(lo, hi, n)
        y = fun(x)
        k = int(np.argmax(y))
        if y[k] > best_v:
            best_f, best_v = float(x[k]), float(y[k])
        lo, hi = x[max(k - 1, 0)], x[min(k + 1, n - 1)]
    return best_f, best_v


def _spectral_radius_with_delay(loop: SampledLoop, n: int) -> float:
    """The loop closed through ``n`` more samples of delay at the plant input: ``u_in = z^-n u``."""
    m = loop.A_ol.shape[0]
    M = np.zeros((m + n, m + n))
    M[:m, :m] = loop.A_ol
    M[:m, m + n - 1 : m + n] = loop.B_ol  # the plant gets the oldest of the held controls
    M[m : m + 1, :m] = loop.C_ol  # the newest is the controller's output
    M[m + 1 :, m : m + n - 1] = np.eye(n - 1)
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def _whole_samples(loop: SampledLoop, upto: int, rho0: float) -> int:
    """The largest ``n <= upto`` such that the loop is stable with every added delay ``1 .. n`` samples.

    ``rho0`` is the undelayed loop's spectral radius: a mode at exactly ``|z| = 1`` that no delay
    moves (the dead observer state of an ``L = 0`` controller) does not count as the delay's doing.
    """
    for n in range(1, upto + 1):
        r = _spectral_radius_with_delay(loop, n)
        if r >= 1 and r > rho0 + 1e-9:
            return n - 1
    return upto


def _poles(A_cl: np.ndarray, Ts: float) -> tuple[Pole, ...]:
    z = np.linalg.eigvals(A_cl)
    keep = z[z.imag >= -1e-12 * np.maximum(np.abs(z), 1e-300)]
    return tuple(
        sorted(
            (Pole.from_z(complex(v.real, max(v.imag, 0.0)), Ts) for v in keep),
            key=lambda p: -p.z_abs,
        )
    )


def analyze_loop(loop: SampledLoop, frequencies=None, *, F: float = 0.0, transfers: bool = True) -> LoopAnalysis:
    """Every figure of :class:`LoopAnalysis` for a built :class:`SampledLoop` on the grid ``frequencies`` (Hz)."""
    Ts = loop.Ts
    f_nyq = 0.5 / Ts
    f = default_frequencies(Ts) if frequencies is None else np.sort(np.asarray(frequencies, dtype=float))
    fr = loop.response(f) if transfers else loop.loop_response(f)

    def L1(x):
        return loop.loop_gain(x)[0]

    # Gain crossovers |L| = 1.
    with np.errstate(divide="ignore"):  # L = 0 (no feedback at all) is log 0 = -inf: no crossover, no warning
        logL = np.log(np.abs(fr.L))
    wc = _refine_roots(lambda x: math.log(abs(L1(x))), f, logL)
    crossovers = []
    for fc in wc:
        ang = math.degrees(np.angle(L1(fc)))
        pm = (ang % 360.0) - 180.0
        dm = ((ang + 180.0) % 360.0) / 360.0 / fc
        crossovers.append(Crossover(fc, pm, dm))
    if crossovers:
        worst = min(crossovers, key=lambda c: abs(c.phase_margin_deg))
        crossover_hz, pm = worst.frequency_hz, worst.phase_margin_deg
        dmin = min(crossovers, key=lambda c: c.delay_margin_s)
        dm_s, dm_hz = dmin.delay_margin_s, dmin.frequency_hz
    else:
        crossover_hz = pm = dm_hz = math.nan
        dm_s = math.inf

    # Crossings of the negative real axis: Im L = 0 with Re L < 0; z = -1 (Nyquist) is one when L(-1) < 0.
    inner = f < f_nyq * (1 - 1e-12)
    w180 = [x for x in _refine_roots(lambda x: L1(x).imag, f[inner], fr.L.imag[inner]) if L1(x).real < 0]
    if not inner.all() and L1(f_nyq).real < 0:
        w180.append(f_nyq)
    gm_db = gm_hz = None
    if w180:
        gms = [-20 * math.log10(abs(L1(x))) for x in w180]
        k = int(np.argmin(np.abs(gms)))
        gm_db, gm_hz = gms[k], w180[k]

    # Peaks: |S|, |T|, and |S - T| for the disk margin.
    def mag(fun):
        return lambda x: np.abs(fun(loop.loop_gain(x)))

    fs, s_pk = _refine_peak(mag(lambda Lv: 1 / (1 + Lv)), f, np.abs(fr.S))
    ft, t_pk = _refine_peak(mag(lambda Lv: Lv / (1 + Lv)), f, np.abs(fr.T))
    fd, st_pk = _refine_peak(mag(lambda Lv: (1 - Lv) / (1 + Lv)), f, np.abs(fr.S - fr.T))

    # Rejection bandwidth: the first frequency where |S| rises through -3 dB from below. Only an
    # upward crossing counts: |S| already above -3 dB at the grid's lowest frequency (a loop without
    # integral action that rejects nothing there) is no bandwidth at that frequency.
    level = REJECTION_DB
    sdb = _db(fr.S) - level
    rises = np.flatnonzero((sdb[:-1] < 0) & (sdb[1:] >= 0))
    bw = None
    if rises.size:
        i = int(rises[0])
        bw = brentq(lambda x: float(_db(1 / (1 + L1(x)))) - level, f[i], f[i + 1], xtol=_XTOL)

    rho = float(np.max(np.abs(np.linalg.eigvals(loop.A_cl))))
    # The phase-based margin assumes the Nyquist curve can only cross -1 at a crossover. A delay of
    # a fraction of a sample leaves a gap in the curve at z = -1, through which the encirclement can
    # change when |L| >= 1 near the Nyquist frequency: whole samples are then checked directly.
    dm_phase = dm_s / Ts
    cap = WHOLE_SAMPLE_CAP if not math.isfinite(dm_phase) else min(WHOLE_SAMPLE_CAP, math.floor(dm_phase) + 1)
    whole = _whole_samples(loop, cap, rho) if rho <= 1 + 1e-12 else 0
    if whole < (WHOLE_SAMPLE_CAP if not math.isfinite(dm_phase) else min(math.floor(dm_phase), WHOLE_SAMPLE_CAP)):
        dm_s = whole * Ts
    return LoopAnalysis(
        Ts=Ts,
        delay=loop.delay + loop.fraction if loop.fraction else loop.delay,  # [loop] delay, its fraction too
        F=float(F),
        spectral_radius=rho,
        crossover_hz=crossover_hz,
        phase_margin_deg=pm,
        crossovers=tuple(crossovers),
        gain_margin_db=gm_db,
        phase_crossover_hz=gm_hz,
        delay_margin_s=dm_s,
        delay_margin_samples=dm_s / Ts,
        delay_margin_hz=dm_hz,
        delay_margin_phase_samples=dm_phase,
        delay_margin_whole_samples=whole,
        disk=DiskMargin.from_alpha(2.0 / st_pk, fd),
        peak_sensitivity_db=float(_db(s_pk)),
        peak_sensitivity_hz=fs,
        peak_complementary_db=float(_db(t_pk)),
        peak_complementary_hz=ft,
        rejection_bandwidth_hz=bw,
        poles=_poles(loop.A_cl, Ts),
        response=fr,
        loop=loop,
    )


def loop_margins(
    axis: Axis, controller: Controller, *, F: float = 0.0, frequencies=None, transfers: bool = True
) -> LoopAnalysis:
    """The frequency-domain analysis of ``controller`` on the ZOH of ``axis`` at uncertainty ``F``.

    Parameters
    ----------
    axis : Axis
        The plant; a perturbed axis analyses a perturbed plant with the same controller.
    controller : Controller
        As designed (``design(config).controller``); its ``delay`` is part of the loop.
    F : float
        Uncertainty value of ``A1 + D2 F E1`` (the controller keeps its nominal model).
    frequencies : array_like, optional
        The grid (Hz) on which crossings are bracketed and peaks sought, up to ``1 / (2 Ts)``;
        default 1,000 log-spaced points over the six decades below the Nyquist frequency.
    transfers : bool
        Also compute ``d``, ``w`` and noise transfer functions on the grid (``response``); False keeps
        ``L``, ``S``, ``T`` only, for searches and sweeps that need the margins alone.

    Returns
    -------
    LoopAnalysis
    """
    return analyze_loop(sampled_loop(axis, controller, F=F), frequencies, F=F, transfers=transfers)
