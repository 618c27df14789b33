"""A stationary random disturbance given by its spectrum: vibration lines on a power-law floor.

``d = { kind = "psd", lines = [[29.0, 0.02], ...], floor = 1e-8, slope = 2.0, f_min = 0.1, f_max = 10.0,
resolution = 0.1, seed = 0 }``: each line is a frequency (Hz) and an rms amplitude (signal units);
the floor is the one-sided power spectral density ``S(f) = floor f^-slope`` (units^2/Hz, ``f`` in Hz,
so ``floor`` is its level at 1 Hz) on the band ``[f_min, f_max]``.

Synthesis: a sum of sinusoids with random phases (Shinozuka's spectral representation),

    s(t) = sum_k a_k sin(2 pi f_k t + phi_k),    phi_k ~ U[0, 2 pi) from ``seed``,

with ``a_k = sqrt(2) rms`` for a line and ``a_k = sqrt(2 S(f_k) df)`` at the midpoints ``f_k`` of a
grid of spacing ``df = resolution`` over the floor's band. This one is chosen over filtered white noise
because its spectrum is *exact*: the amplitudes are deterministic, so every realization puts exactly
the power ``a_k^2 / 2`` at ``f_k`` and nothing anywhere else, and the residual a linear loop leaves is
``sum_k a_k^2 / 2 |H(f_k)|^2`` with no estimation error (``predicted_variance``); only the phases are
random. (Filtered white noise has the target spectrum only on average over realizations, and only
for rational spectra: a line would be a resonance of some width.) The floor's variance is the
midpoint rule of ``int S df`` on the grid, which is what the process has. The signal is a function of
continuous time, so the simulator's integrator sees it between samples as it is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from ..._validate import is_count
from ...errors import ScenarioError
from .motion import LineMotion
from .signals import Scenario, Signal, Zero

__all__ = ["PSD_KEYS", "Spectrum", "check_spectral", "parse_psd", "spectral_lines", "spectral_sources"]

# key -> default (``...``: required). Lines and floor both default to none: the empty spectrum is zero.
PSD_KEYS = {
    "lines": (),
    "floor": 0.0,
    "slope": 2.0,
    "f_min": 0.1,
    "f_max": 10.0,
    "resolution": 0.1,
    "seed": 0,
}
_CHUNK = 1 << 16  # time points per pass, so a 5-component-by-55,000-sample evaluation stays in cache


@dataclass(frozen=True)
class Spectrum(Signal):
    """A sum of sinusoids with random phases whose power at each frequency is the target's, exactly.

    Attributes
    ----------
    lines : tuple of (float, float)
        ``(frequency_hz, rms)`` of each vibration line.
    floor : float
        One-sided PSD of the floor at 1 Hz, units^2/Hz; 0 for none.
    slope : float
        The floor is ``floor * f**-slope`` (2: the 1/f^2 of wind shake).
    f_min, f_max : float
        Band of the floor, Hz.
    resolution : float
        Grid spacing of the floor's sinusoids, Hz; the realization repeats every ``1 / resolution`` s
        (apart from the lines).
    seed : int
        Seed of the phases.
    motion : LineMotion or None
        How the lines' frequency moves during the run (:mod:`.motion`; the floor stays): the signal is
        phase-continuous and :attr:`frequencies` puts the lines at the motion's frozen offset.
    """

    lines: tuple[tuple[float, float], ...] = ()
    floor: float = 0.0
    slope: float = 2.0
    f_min: float = 0.1
    f_max: float = 10.0
    resolution: float = 0.1
    seed: int = 0
    motion: LineMotion | None = None
    frequencies: np.ndarray = field(init=False, repr=False, compare=False)
    amplitudes: np.ndarray = field(init=False, repr=False, compare=False)
    phases: np.ndarray = field(init=False, repr=False, compare=False)
    # The last few evaluations by their time grid: a comparison simulates one scenario once per
    # controller, and 100 sinusoids on 300,000 stage times cost more than the rest of the input data.
    _memo: dict = field(init=False, repr=False, compare=False, default_factory=dict)
    kind: ClassVar[str] = "psd"
    n_lines: int = field(init=False, repr=False, compare=False, default=0)

    def __post_init__(self):
        f_line = np.array([f for f, _ in self.lines], dtype=float)
        a_line = math.sqrt(2.0) * np.array([a for _, a in self.lines], dtype=float)
        f_grid = self.grid()
        a_grid = np.sqrt(2.0 * self.psd(f_grid) * self.resolution)
        f = np.concatenate([f_line, f_grid])
        a = np.concatenate([a_line, a_grid])
        keep = a > 0
        # The lines come first: the ones kept are the components the motion moves.
        object.__setattr__(self, "n_lines", int(np.count_nonzero(keep[: f_line.size])))
        if self.motion is not None:
            f = np.concatenate([f_line * (1.0 + self.motion.frozen), f_grid])
        # One generator for every component, lines first, so adding a floor keeps the lines' phases.
        phi = np.random.default_rng(self.seed).uniform(0.0, 2.0 * np.pi, f.size)
        object.__setattr__(self, "frequencies", f[keep])
        object.__setattr__(self, "amplitudes", a[keep])
        object.__setattr__(self, "phases", phi[keep])

    def grid(self) -> np.ndarray:
        """Midpoints of the floor's grid, Hz (empty without a floor)."""
        if self.floor <= 0:
            return np.zeros(0)
        n = max(1, round((self.f_max - self.f_min) / self.resolution))
        return self.f_min + (np.arange(n) + 0.5) * self.resolution

    def psd(self, f) -> np.ndarray:
        """The floor's one-sided PSD at ``f`` (Hz), units^2/Hz; zero outside ``[f_min, f_max]``."""
        f = np.asarray(f, dtype=float)
        inside = (f >= self.f_min) & (f <= self.f_max)
        with np.errstate(divide="ignore"):
            return np.where(inside, self.floor * np.abs(f) ** -self.slope, 0.0)

    @property
    def power(self) -> np.ndarray:
        """Power ``a_k^2 / 2`` of each component (units^2), aligned with :attr:`frequencies`."""
        return 0.5 * self.amplitudes**2

    @property
    def variance(self) -> float:
        """The process variance, units^2 (lines and floor)."""
        return float(self.power.sum())

    def predicted_variance(self, H) -> float:
        """``sum_k P_k |H(f_k)|^2``: the variance of the output of a linear system ``H`` (a function of Hz)."""
        if self.frequencies.size == 0:
            return 0.0
        return float(np.sum(self.power * np.abs(np.asarray(H(self.frequencies))) ** 2))

    def __call__(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        key = (t.shape, hash(t.tobytes()))
        if key in self._memo:
            return self._memo[key].copy()
        out = self._evaluate(t)
        if t.size > 1000:
            if len(self._memo) >= 4:
                self._memo.pop(next(iter(self._memo)))
            self._memo[key] = out.copy()
        return out

    def _evaluate(self, t: np.ndarray) -> np.ndarray:
        flat = t.reshape(-1)
        out = np.zeros(flat.size)
        w = 2.0 * np.pi * self.frequencies
        moving = self.motion is not None and self.n_lines > 0
        if moving:
            assert self.motion is not None
            # Phase-continuous: a line's phase is 2 pi f0 (t + M(t)), M the integral of the offset.
            w = w.copy()
            w[: self.n_lines] = 2.0 * np.pi * np.array([f for f, a in self.lines if a > 0])
        for i in range(0, flat.size, _CHUNK):
            tc = flat[i : i + _CHUNK]
            acc = out[i : i + _CHUNK]
            tl = tc + self.motion.integral(tc) if moving else tc  # type: ignore[union-attr]
            for k, (a, wk, p) in enumerate(zip(self.amplitudes, w, self.phases)):
                acc += a * np.sin(wk * (tl if k < self.n_lines else tc) + p)
        return out.reshape(t.shape)


def _fail(key: str, expected: str, got) -> ScenarioError:
    text = repr(got)
    text = text if len(text) <= 60 else text[:57] + "..."
    return ScenarioError(f"[scenario] {key} must be {expected}; got {text}")


def _finite(key: str, v, *, positive: bool = False, nonneg: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise _fail(key, "a finite number", v)
    if positive and not v > 0:
        raise _fail(key, "a positive number", v)
    if nonneg and v < 0:
        raise _fail(key, "a number >= 0", v)
    return float(v)


def parse_psd(key: str, sec: dict) -> Spectrum:
    """Validate ``{ kind = "psd", ... }`` (the table under ``key``, e.g. ``"d"``) into a :class:`Spectrum`."""
    unknown = set(sec) - set(PSD_KEYS) - {"kind"}
    if unknown:
        raise ScenarioError(
            f"[scenario] unknown key(s) {sorted(unknown)} in {key} of kind 'psd'; expected some of {sorted(PSD_KEYS)}"
        )
    raw = sec.get("lines", ())
    if not isinstance(raw, (list, tuple)):
        raise _fail(f"{key}.lines", "a list of [frequency_hz, rms] pairs", raw)
    lines = []
    for i, ln in enumerate(raw):
        if not isinstance(ln, (list, tuple)) or len(ln) != 2:
            raise _fail(f"{key}.lines[{i}]", "a pair [frequency_hz, rms]", ln)
        lines.append(
            (_finite(f"{key}.lines[{i}][0]", ln[0], positive=True), _finite(f"{key}.lines[{i}][1]", ln[1], nonneg=True))
        )
    opts = {
        k: _finite(f"{key}.{k}", sec.get(k, PSD_KEYS[k])) for k in ("floor", "slope", "f_min", "f_max", "resolution")
    }
    if opts["floor"] < 0:
        raise _fail(f"{key}.floor", "a PSD level >= 0 (units^2/Hz at 1 Hz)", opts["floor"])
    if not opts["f_min"] > 0:
        raise _fail(f"{key}.f_min", "a positive frequency (Hz): a power law diverges at 0", opts["f_min"])
    if not opts["f_max"] > opts["f_min"]:
        raise _fail(f"{key}.f_max", f"a frequency above f_min = {opts['f_min']:g} Hz", opts["f_max"])
    if not 0 < opts["resolution"] <= opts["f_max"] - opts["f_min"]:
        raise _fail(
            f"{key}.resolution",
            f"a spacing in (0, f_max - f_min = {opts['f_max'] - opts['f_min']:g}] Hz",
            opts["resolution"],
        )
    seed = sec.get("seed", 0)
    if not is_count(seed, 0):
        raise _fail(f"{key}.seed", "an integer >= 0", seed)
    o = opts
    return Spectrum(tuple(lines), o["floor"], o["slope"], o["f_min"], o["f_max"], o["resolution"], seed)


def check_spectral(scenario: Scenario) -> None:
    """Raise unless every disturbance is of kind ``psd`` or ``zero`` (what the prediction covers)."""
    for key, sig in [("d", scenario.d)] + [(f"w[{i}]", s) for i, s in enumerate(scenario.w)]:
        if not isinstance(sig, (Spectrum, Zero)):
            raise ScenarioError(
                f"[scenario] {key} must be of kind 'psd' (or 'zero') for the jitter comparison; got kind {sig.kind!r}"
            )


def spectral_sources(scenario: Scenario, nw: int, which: str):
    """The spectra of ``d`` or ``w`` with the input columns they drive; one object on several channels is one source."""
    out = []
    if which == "d":
        if isinstance(scenario.d, Spectrum):
            out.append((scenario.d, np.eye(1 + nw)[:, 0]))
        return out
    groups: dict[int, tuple[Spectrum, np.ndarray]] = {}
    for i, sig in enumerate(scenario.w):
        if isinstance(sig, Spectrum):
            spec, wts = groups.get(id(sig), (sig, np.zeros(1 + nw)))
            wts = wts.copy()
            wts[1 + i] = 1.0  # the same realization on every channel it drives: their responses add
            groups[id(sig)] = (spec, wts)
    return list(groups.values())


def spectral_lines(scenario: Scenario) -> list[float]:
    """The frequencies (Hz) of every line of power in ``d`` and ``w``, ascending, each once."""
    return sorted({f for s in (scenario.d, *scenario.w) if isinstance(s, Spectrum) for f, a in s.lines if a > 0})
