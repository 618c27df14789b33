"""The ``[robustness]`` of a config: how the real plant may differ from the model, and the spec.

A sample is one plant drawn from the spread. Its draw comes from its own generator,
``numpy.random.default_rng(SeedSequence(entropy=seed, spawn_key=(index,)))``, which is the
``index``-th child ``SeedSequence(seed).spawn`` would give, but made directly: any sample can be
drawn alone, in any order, on any worker, and comes out the same.

=========  ===================================================  ==================================
key        meaning                                              default
=========  ===================================================  ==================================
samples    number of plants drawn                               1000
seed       seed of the draws, an integer >= 0                   0
K, a, b    relative spread of the transfer function's gain,     ``{ rel = 0.2 }`` each
           damping and stiffness: ``{ rel = 0.2 }`` uniform     (transfer-function and motor axes)
           in ``[1 - rel, 1 + rel]``, ``dist = "normal"``:
           ``rel`` is 3 sigma (truncated there)
A1, B1     state-space axis: relative spread of each nonzero    ``{ rel = 0.2 }`` each
           entry, or of ``entries = [[i, j], ...]`` only         (state-space axes)
T          added driver lag, s: ``[lo, hi]`` uniform, a third   none
           state ``1 / (T s + 1)`` (transfer-function axes)
delay      samples of plant latency, drawn uniformly from the   ``[loop] delay``
           list, each in [0, 2]: ``[0, 1]``, ``[0.3, 1.3]``
F          gain on the scenario's ``F(t)``: ``[lo, hi]``        1 (the scenario's own)
spec       bounds each sample passes or fails, see SPEC_KEYS    none (passes = stable)
=========  ===================================================  ==================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..._validate import is_count, latency
from ...errors import ConfigError

__all__ = [
    "DEFAULT_REL",
    "DEFAULT_SAMPLES",
    "MARGIN_SPEC_KEYS",
    "SIMULATION_SPEC_KEYS",
    "SPEC_KEYS",
    "EntrySpread",
    "RangeSpread",
    "RelSpread",
    "Spec",
    "Spread",
    "parse_robustness",
    "sample_rng",
]

DEFAULT_REL = 0.2
DEFAULT_SAMPLES = 1000
DISTS = ("uniform", "normal")
# spec key -> (sense, what it bounds). "max": the sample's value must not exceed the bound.
SIMULATION_SPEC_KEYS = {
    "settling_time": ("max", "position 2 % settling time, s"),
    "rise_time": ("max", "position 10-90 % rise time, s"),
    "overshoot": ("max", "position overshoot, %"),
    "tracking_rms": ("max", "RMS of z - z_r after the reference settles, rad"),
    "tracking_max": ("max", "largest |z - z_r| after the reference settles, rad"),
    "dob_error_rms": ("max", "RMS of d - d_hat, V"),
    "u_peak": ("max", "peak applied control, V"),
    "u_rms": ("max", "RMS applied control, V"),
}
MARGIN_SPEC_KEYS = {
    "peak_sensitivity_db": ("max", "peak of |S| over frequency, dB"),
    "delay_margin_samples": ("min", "extra loop delay the loop tolerates, samples"),
}
SPEC_KEYS = {"rho": ("max", "spectral radius of the sampled loop")} | SIMULATION_SPEC_KEYS | MARGIN_SPEC_KEYS
TF_KEYS = ("K", "a", "b")
# Keys whose sign a relative draw must not flip: a gain through zero is another plant, not a spread.
GAIN_KEYS = ("K", "B1")
KEYS = {"samples", "seed", "K", "a", "b", "A1", "B1", "T", "delay", "F", "spec"}


@dataclass(frozen=True)
class RelSpread:
    """A relative spread: the value times ``1 + e``, ``e`` uniform in ``[-rel, rel]`` or normal with
    ``rel`` as 3 sigma, truncated at ``rel``."""

    rel: float
    dist: str = "uniform"

    def draw(self, rng: np.random.Generator) -> float:
        if self.rel == 0:
            return 0.0
        if self.dist == "uniform":
            return float(rng.uniform(-self.rel, self.rel))
        while True:  # the truncation keeps a gain's sign for rel < 1; 0.27 % of draws are redrawn
            e = float(rng.normal(0.0, self.rel / 3.0))
            if abs(e) <= self.rel:
                return e


@dataclass(frozen=True)
class RangeSpread:
    """A value drawn uniformly in ``[lo, hi]`` (``lo == hi``: fixed)."""

    lo: float
    hi: float

    def draw(self, rng: np.random.Generator) -> float:
        return self.lo if self.lo == self.hi else float(rng.uniform(self.lo, self.hi))


@dataclass(frozen=True)
class EntrySpread:
    """Relative spread of entries ``(i, j)`` of a state-space matrix (``A1`` or ``B1``)."""

    matrix: str
    entries: tuple[tuple[int, int], ...]
    spread: RelSpread

    def names(self) -> list[str]:
        return [f"{self.matrix}[{i},{j}]" for i, j in self.entries]


@dataclass(frozen=True)
class Spec:
    """Bounds a sample must meet: ``{key: bound}`` with the sense of :data:`SPEC_KEYS`."""

    bounds: tuple[tuple[str, float], ...] = ()

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(k for k, _ in self.bounds)

    def passes(self, row: dict, *, checked=None) -> bool:
        """Whether ``row`` meets every bound in ``checked`` (default all); a missing or nan value fails."""
        for key, bound in self.bounds:
            if checked is not None and key not in checked:
                continue
            v = row.get(key)
            if v is None or not math.isfinite(v):
                return False
            if (SPEC_KEYS[key][0] == "max" and v > bound) or (SPEC_KEYS[key][0] == "min" and v < bound):
                return False
        return True


@dataclass(frozen=True)
class Spread:
    """A validated ``[robustness]`` section.

    Attributes
    ----------
    samples, seed : int
    tf : tuple of (key, RelSpread)
        Relative spreads of ``K``, ``a``, ``b`` (transfer-function and motor axes).
    entries : tuple of EntrySpread
        Relative spreads of state-space entries.
    T : RangeSpread or None
        Added driver lag, s.
    delay : tuple of int or float
        The plant latencies drawn from, in samples, each in ``[0, 2]`` (an ``int`` when whole).
    F : RangeSpread
        Gain on the scenario's ``F(t)``.
    spec : Spec
    """

    samples: int
    seed: int
    tf: tuple[tuple[str, RelSpread], ...]
    entries: tuple[EntrySpread, ...]
    T: RangeSpread | None
    delay: tuple[int | float, ...]
    F: RangeSpread
    spec: Spec

    def parameter_names(self) -> list[str]:
        """The CSV columns of the drawn parameters, in draw order."""
        names = [k for k, _ in self.tf]
        for e in self.entries:
            names += e.names()
        if self.T is not None:
            names.append("T")
        return [*names, "delay", "F"]

    def text(self, *, plant_only: bool = False) -> str:
        """The draws in a line; ``plant_only``: the plant's, without the latency and ``F``."""
        parts = [f"{k} +-{s.rel * 100:g} % {s.dist}" for k, s in self.tf]
        parts += [
            f"{e.matrix}{list(map(list, e.entries))} +-{e.spread.rel * 100:g} % {e.spread.dist}" for e in self.entries
        ]
        if self.T is not None:
            parts.append(f"T in [{self.T.lo:g}, {self.T.hi:g}] s")
        if plant_only:
            return ", ".join(parts) or "nominal"
        parts.append(f"delay in {list(self.delay)}")
        F = self.F
        parts.append(f"F gain {F.lo:g}" if F.lo == F.hi else f"F gain in [{F.lo:g}, {F.hi:g}]")
        return ", ".join(parts)

    def draw(self, index: int, stream: int = 0) -> dict[str, float]:
        """Sample ``index``: relative deviations ``e`` of ``K, a, b`` and entries, ``T``, ``delay``, ``F``.

        The values of ``K, a, b`` and entries are the *relative* deviations (the perturbed value is
        ``nominal * (1 + e)``); :func:`lqrdob_casadi.analysis.robust.engine.perturbed_axis` applies them.
        ``stream`` > 0 draws from a generator of its own for the same index (the tilt axis of a mirror
        beside its tip axis: two axes built alike are not alike), stream 0 the one-axis study's.
        """
        rng = sample_rng(self.seed, index, stream)
        out: dict[str, float] = {}
        for key, s in self.tf:
            out[key] = s.draw(rng)
        for e in self.entries:
            for name in e.names():
                out[name] = e.spread.draw(rng)
        if self.T is not None:
            out["T"] = self.T.draw(rng)
        out["delay"] = self.delay[int(rng.integers(len(self.delay)))] if len(self.delay) > 1 else self.delay[0]
        out["F"] = self.F.draw(rng)
        return out


def sample_rng(seed: int, index: int, stream: int = 0) -> np.random.Generator:
    """The generator of sample ``index``: the ``index``-th child of ``SeedSequence(seed)``, made directly.

    ``stream`` > 0: that child's ``stream``-th child, independent of it and of every other sample's.
    """
    key = (index,) if stream == 0 else (index, stream)
    return np.random.default_rng(np.random.SeedSequence(entropy=seed, spawn_key=key))


def _fail(key: str, expected: str, got) -> ConfigError:
    text = repr(got)
    return ConfigError(f"[robustness] {key} must be {expected}; got {text if len(text) <= 60 else text[:57] + '...'}")


def _number(key: str, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _fail(key, "a finite number", v)
    try:
        f = float(v)  # a TOML integer may be beyond any double: OverflowError
    except OverflowError:
        raise _fail(key, "a finite number", v) from None
    if not math.isfinite(f):
        raise _fail(key, "a finite number", v)
    return f


def _rel(key: str, v, *, gain: bool) -> RelSpread:
    if not isinstance(v, dict):
        raise _fail(key, 'a table like { rel = 0.2 } or { rel = 0.2, dist = "normal" }', v)
    allowed = {"rel", "dist"} | ({"entries"} if key in ("A1", "B1") else set())
    bad = set(v) - allowed
    if bad:
        raise ConfigError(f"[robustness] unknown key(s) {sorted(bad)} in {key}; expected some of {sorted(allowed)}")
    if "rel" not in v:
        raise ConfigError(f"[robustness] {key}.rel is missing (the relative spread, e.g. 0.2 for +-20 %)")
    rel = _number(f"{key}.rel", v["rel"])
    if rel < 0:
        raise _fail(f"{key}.rel", "a relative spread >= 0", rel)
    if gain and rel >= 1:
        raise _fail(f"{key}.rel", f"below 1: a draw of {key} (1 - rel) would reach zero or flip the gain's sign", rel)
    dist = v.get("dist", "uniform")
    if dist not in DISTS:
        raise _fail(f"{key}.dist", f"one of {list(DISTS)}", dist)
    return RelSpread(rel, dist)


def _range(key: str, v, *, positive: bool = False) -> RangeSpread:
    if not isinstance(v, list):
        v = [v, v]
    if len(v) != 2:
        raise _fail(key, "a number or a range [lo, hi]", v)
    lo, hi = (_number(key, x) for x in v)
    if lo > hi:
        raise _fail(key, "a range [lo, hi] with lo <= hi", v)
    if positive and lo <= 0:
        raise _fail(key, "a range of positive time constants in seconds", v)
    return RangeSpread(lo, hi)


def _entries(key: str, v, A: np.ndarray) -> tuple[tuple[int, int], ...]:
    if "entries" not in v:
        return tuple((int(i), int(j)) for i, j in zip(*np.nonzero(A)))
    ent = v["entries"]
    ok = (
        isinstance(ent, list)
        and ent
        and all(
            isinstance(e, list) and len(e) == 2 and all(isinstance(k, int) and not isinstance(k, bool) for k in e)
            for e in ent
        )
    )
    if not ok:
        raise _fail(f"{key}.entries", "a list of [row, column] index pairs, e.g. [[1, 0], [1, 1]]", ent)
    out = []
    for i, j in ent:
        if not (0 <= i < A.shape[0] and 0 <= j < A.shape[1]):
            raise _fail(f"{key}.entries", f"indices inside the {A.shape[0]}x{A.shape[1]} matrix {key}", [i, j])
        if A[i, j] == 0:
            raise _fail(f"{key}.entries", f"nonzero entries (a relative spread of 0 is 0); {key}[{i},{j}] = 0", [i, j])
        out.append((i, j))
    return tuple(dict.fromkeys(out))


def _spec(v) -> Spec:
    if not isinstance(v, dict):
        raise _fail("spec", "a table like { settling_time = 3.3, tracking_rms = 1e-4 }", v)
    bad = set(v) - set(SPEC_KEYS)
    if bad:
        raise ConfigError(f"[robustness] unknown key(s) {sorted(bad)} in spec; expected some of {sorted(SPEC_KEYS)}")
    return Spec(tuple((k, _number(f"spec.{k}", v[k])) for k in SPEC_KEYS if k in v))


def parse_robustness(data: dict | None, *, axis_model: str, A1, B1, has_lag: bool, loop_delay: float) -> Spread:
    """Validate the ``[robustness]`` table of a config.

    Parameters
    ----------
    data : dict or None
        The parsed table; None gives the defaults (``K, a, b`` or ``A1, B1`` +-20 % uniform).
    axis_model : str
        ``[axis] model``: "transfer_function", "modes", "motor" or "state_space"; a "modes" axis is spread
        as a state-space one (its ``A1``, ``B1`` entries: ``K, a, b`` name one mode only).
    A1, B1 : arrays
        The nominal axis, to find the nonzero entries of a state-space spread.
    has_lag : bool
        Whether the nominal axis already has the lag state (then ``T`` cannot be added).
    loop_delay : int or float
        ``[loop] delay``, the default plant latency.

    Raises
    ------
    ConfigError
        Naming the key: an unknown key, a negative ``rel``, ``rel >= 1`` on a gain, a bad range.
    """
    data = {} if data is None else data
    if not isinstance(data, dict):
        raise ConfigError(f"[robustness] must be a table; got {type(data).__name__}")
    bad = set(data) - KEYS
    if bad:
        raise ConfigError(f"unknown key(s) {sorted(bad)} in [robustness]; expected some of {sorted(KEYS)}")
    samples = data.get("samples", DEFAULT_SAMPLES)
    if not is_count(samples, 1):
        raise _fail("samples", "an integer >= 1", samples)
    seed = data.get("seed", 0)
    if not is_count(seed, 0):
        raise _fail("seed", "an integer >= 0", seed)
    state_space = axis_model in ("state_space", "modes")
    wrong = [k for k in (("A1", "B1") if not state_space else (*TF_KEYS, "T")) if k in data]
    if wrong:
        have = "K, a, b, T" if not state_space else "A1, B1"
        raise ConfigError(
            f"[robustness] {wrong[0]} does not apply to [axis] model = {axis_model!r}; spread its {have} instead"
        )
    default = {"rel": DEFAULT_REL}
    tf: tuple[tuple[str, RelSpread], ...] = ()
    entries: tuple[EntrySpread, ...] = ()
    if state_space:
        mats = {"A1": np.asarray(A1, float), "B1": np.asarray(B1, float)}
        entries = tuple(
            EntrySpread(
                k, _entries(k, data.get(k, default), mats[k]), _rel(k, data.get(k, default), gain=k in GAIN_KEYS)
            )
            for k in ("A1", "B1")
        )
    else:
        tf = tuple((k, _rel(k, data.get(k, default), gain=k in GAIN_KEYS)) for k in TF_KEYS)
    T = None
    if "T" in data:
        if has_lag:
            raise ConfigError(
                "[robustness] T adds a driver lag, but [axis] already has one (T or keep_lag); remove one"
            )
        T = _range("T", data["T"], positive=True)
    delay = data.get("delay", [loop_delay])
    delay = delay if isinstance(delay, list) else [delay]
    if not delay:
        raise _fail("delay", "a list of plant latencies in samples drawn from, e.g. [0, 1] or [0.3, 1.3]", delay)
    delay = [latency(f"[robustness] delay[{i}]", x) for i, x in enumerate(delay)]
    F = _range("F", data.get("F", 1.0))
    spec = _spec(data.get("spec", {}))
    return Spread(samples, seed, tf, entries, T, tuple(sorted(set(delay))), F, spec)
