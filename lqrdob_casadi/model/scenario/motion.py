"""Vibration lines whose frequency moves during the run: an offset, a ramp, a bounded random walk.

``[scenario] line_motion = { kind = "ramp", rate = 1.0, start = -5.0 }`` moves every line of every
``psd`` source together, to ``f (1 + m(t))`` at time ``t`` (a cryocooler or a fan that changes speed
moves all its harmonics by the same fraction; the floor does not move). Every key is in per cent:

=========  ===================================================  ==============================
kind       law ``m(t)`` (per cent of each line's frequency)      keys (default)
=========  ===================================================  ==============================
offset     ``offset``                                           offset (required)
ramp       ``start + rate t``                                   rate (%/s, required), start (0)
walk       a random walk of ``sigma`` %/sqrt(s), reflected      sigma (required), bound
           at ``+-bound``, drawn every ``step`` s from          (required), step (0.01 s),
           ``seed``, linear between its points, held past the   seed (0)
           scenario's duration
=========  ===================================================  ==============================

**Phase-continuous.** A line's phase is the integral of its frequency, ``2 pi f (t + M(t)) + phi``
with ``M(t) = int_0^t m``, in closed form for each kind (for the walk, exact for its piecewise
linear ``m``), so the signal has no jump when the frequency changes and its instantaneous frequency
``f (1 + m(t))`` is the configured law (``tests/test_line_motion.py`` reads it back from the
analytic signal). A frequency written as ``f (1 + m(t))`` in ``sin(2 pi f (1 + m(t)) t)`` would be
wrong: its instantaneous frequency is ``f (1 + m + t m')``.

**The prediction at a frozen offset.** The stationary prediction
(:func:`~lqrdob_casadi.analysis.jitter.predict_jitter`) sees the lines at :attr:`LineMotion.frozen`
(the offset; a ramp's and a walk's value at ``t = 0``); another offset is
:func:`~lqrdob_casadi.spectral.drift.drifted`. The observers' line models are the lines as given:
a controller is not told how they move.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from ..._validate import is_count
from ...errors import ScenarioError

__all__ = ["MOTION_KEYS", "LineMotion", "parse_motion"]

# kind -> {key: default}; ``...``: required.
MOTION_KEYS: dict[str, dict] = {
    "offset": {"offset": ...},
    "ramp": {"rate": ..., "start": 0.0},
    "walk": {"sigma": ..., "bound": ..., "step": 0.01, "seed": 0},
}
EXAMPLE = '{ kind = "ramp", rate = 1.0, start = -5.0 }'
MAX_OFFSET = 50.0  # per cent: a line moved by half its frequency is another line, not a drift


@dataclass(frozen=True)
class LineMotion:
    """How every line's frequency moves: ``f (1 + m(t))`` with ``m`` of :attr:`kind` (fractions here).

    Attributes
    ----------
    kind : str
        ``"offset"``, ``"ramp"`` or ``"walk"``.
    offset : float
        The offset (``offset``), the start (``ramp``), a fraction.
    rate : float
        The ramp's rate, fraction per second.
    sigma, bound, step : float
        The walk's intensity (fraction per sqrt(s)), its reflecting bound (fraction), its time step (s).
    seed : int
        The walk's seed.
    duration : float
        The walk is drawn over ``[0, duration]`` and held after it.
    """

    kind: str
    offset: float = 0.0
    rate: float = 0.0
    sigma: float = 0.0
    bound: float = 0.0
    step: float = 0.01
    seed: int = 0
    duration: float = 0.0
    _walk: np.ndarray = field(init=False, repr=False, compare=False)
    kinds: ClassVar[tuple[str, ...]] = tuple(MOTION_KEYS)

    def __post_init__(self):
        walk = np.zeros(1)
        if self.kind == "walk":
            n = max(1, math.ceil(self.duration / self.step))
            steps = np.random.default_rng(self.seed).normal(0.0, self.sigma * math.sqrt(self.step), n)
            walk = np.zeros(n + 1)
            for k in range(n):  # reflected at +-bound, so it stays in the range it is said to cover
                v = walk[k] + steps[k]
                if v > self.bound:
                    v = 2 * self.bound - v
                elif v < -self.bound:
                    v = -2 * self.bound - v
                walk[k + 1] = min(max(v, -self.bound), self.bound)
        object.__setattr__(self, "_walk", walk)

    @property
    def frozen(self) -> float:
        """The offset the stationary prediction sees (a fraction): ``m(0)``."""
        return float(self.offset)

    def offset_at(self, t) -> np.ndarray:
        """``m(t)``, the fractional offset of every line at the times ``t`` (s)."""
        t = np.asarray(t, dtype=float)
        if self.kind == "offset":
            return np.full(t.shape, self.offset)
        if self.kind == "ramp":
            return self.offset + self.rate * t
        knots = np.arange(self._walk.size) * self.step
        return np.interp(t, knots, self._walk)

    def integral(self, t) -> np.ndarray:
        """``M(t) = int_0^t m``, in closed form: the phase is ``2 pi f (t + M(t))``."""
        t = np.asarray(t, dtype=float)
        if self.kind == "offset":
            return self.offset * t
        if self.kind == "ramp":
            return self.offset * t + 0.5 * self.rate * t**2
        w, h = self._walk, self.step
        cum = np.concatenate([[0.0], np.cumsum(0.5 * h * (w[1:] + w[:-1]))])  # at each knot
        k = np.clip(np.floor(t / h).astype(int), 0, w.size - 1)
        tau = t - k * h
        nxt = np.minimum(k + 1, w.size - 1)
        slope = np.where(k < w.size - 1, (w[nxt] - w[k]) / h, 0.0)  # held past the last knot
        return cum[k] + w[k] * tau + 0.5 * slope * tau**2


def _fail(key: str, expected: str, got) -> ScenarioError:
    text = repr(got)
    text = text if len(text) <= 60 else text[:57] + "..."
    return ScenarioError(f"[scenario] line_motion.{key} must be {expected}; got {text}")


def _pct(key: str, v, *, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise _fail(key, "a finite number (per cent)", v)
    if positive and not v > 0:
        raise _fail(key, "a positive number (per cent)", v)
    return float(v)


def parse_motion(sec, duration: float) -> LineMotion:
    """Validate ``[scenario] line_motion`` (a table with ``kind``) for a run of ``duration`` s.

    Raises
    ------
    ScenarioError
        Not a table, an unknown kind or key, a missing key, a value that is not a finite number, or
        a law that moves a line by more than 50 % within the run.
    """
    if not isinstance(sec, dict):
        raise ScenarioError(f"[scenario] line_motion must be a table like {EXAMPLE}; got {sec!r}")
    kind = sec.get("kind")
    if kind not in MOTION_KEYS:
        raise _fail("kind", f"one of {list(MOTION_KEYS)}", kind)
    allowed = MOTION_KEYS[kind]
    unknown = set(sec) - set(allowed) - {"kind"}
    if unknown:
        raise ScenarioError(
            f"[scenario] unknown key(s) {sorted(unknown)} in line_motion of kind {kind!r}; "
            f"expected some of {sorted(allowed)}"
        )
    missing = [k for k, v in allowed.items() if v is ... and k not in sec]
    if missing:
        raise ScenarioError(f"[scenario] line_motion of kind {kind!r} needs {missing} (per cent)")
    if kind == "offset":
        motion = LineMotion("offset", offset=_pct("offset", sec["offset"]) / 100)
        reach = abs(motion.offset)
    elif kind == "ramp":
        motion = LineMotion(
            "ramp", offset=_pct("start", sec.get("start", 0.0)) / 100, rate=_pct("rate", sec["rate"]) / 100
        )
        reach = max(abs(motion.offset), abs(motion.offset + motion.rate * duration))
    else:
        step = sec.get("step", 0.01)
        if isinstance(step, bool) or not isinstance(step, (int, float)) or not (0 < step <= duration):
            raise _fail("step", f"a time step in (0, duration = {duration:g}] s", step)
        seed = sec.get("seed", 0)
        if not is_count(seed, 0):
            raise _fail("seed", "an integer >= 0", seed)
        bound = _pct("bound", sec["bound"], positive=True)
        sigma = _pct("sigma", sec["sigma"], positive=True)
        motion = LineMotion(
            "walk", sigma=sigma / 100, bound=bound / 100, step=float(step), seed=int(seed), duration=duration
        )
        reach = motion.bound
    if not reach < MAX_OFFSET / 100:
        raise ScenarioError(
            f"[scenario] line_motion of kind {kind!r} moves the lines by {100 * reach:g} % within the run "
            f"({duration:g} s); it must stay under {MAX_OFFSET:g} %"
        )
    return motion
