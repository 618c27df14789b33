"""One TOML file per axis: the plant, its reference model, the design choices and the scenario.

Everything is validated here, once, and every error names the key, what was expected and what came.
Nothing from a config is ever evaluated as code. Built-in presets live in ``presets/``.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from . import axis as axis_mod
from .axis import Axis, ReferenceModel
from ..errors import ConfigError, ModelError
from .scenario import Scenario, parse_scenario
from .spread import Spread, parse_robustness

__all__ = ["Config", "LoopConfig", "LqrConfig", "ObserverConfig", "load", "load_preset", "parse", "PRESETS", "DEFAULT_PRESET"]

PRESETS = ("paper", "paper-printed")
DEFAULT_PRESET = "paper"
LQR_METHODS = ("sampled", "continuous", "given")
OBSERVER_METHODS = ("bandwidth", "given")
# Default observer bandwidth as a fraction of the sampling frequency 2 pi / Ts (rad/s): 1/50 puts
# the discrete observer pole at 1 - L Gamma ~ 0.87, well inside the unit circle and a decade below
# the Nyquist frequency, so its phase lag at the loop's crossover stays small (docs/design.md).
DEFAULT_BANDWIDTH_FRACTION = 1 / 50
# [lqr] targets: key -> (meaning, unit); every value a positive number (see design/targets.py).
TARGET_KEYS = {
    "peak_sensitivity_db": ("largest |S| at the plant input", "dB"),
    "delay_margin_samples": ("smallest delay margin", "samples"),
    "disk_alpha": ("smallest balanced disk margin alpha", ""),
    "crossover_hz_max": ("highest gain crossover", "Hz"),
}


@dataclass(frozen=True)
class LoopConfig:
    """How the controller runs: period ``Ts`` (s), actuator limit ``u_max`` (``inf``: none) and
    ``delay``, the samples between reading ``x`` and applying ``u`` (0: in the same interrupt;
    1: ``u`` is written at the next one, and the step predicts the state it will act on)."""

    Ts: float
    u_max: float = math.inf
    delay: int = 0


@dataclass(frozen=True, eq=False)
class LqrConfig:
    """Step 2-3 choices: weights, the cost level ``gamma``, the LMI kind or a given gain."""

    method: str
    Q: np.ndarray
    R: np.ndarray
    gamma: float
    initial_error: object = "identity"
    K: np.ndarray | None = None
    robust: bool = True
    # Frequency-domain targets (TARGET_KEYS -> value): the design then chooses the scale on R (design/targets.py).
    targets: dict | None = None


@dataclass(frozen=True, eq=False)
class ObserverConfig:
    """Step 4 choices: bandwidth ``L B1`` (rad/s) or a given ``L``; ``gamma`` of eq. (37)."""

    method: str
    bandwidth: float
    gamma: float
    L: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class Config:
    """A validated configuration."""

    name: str
    axis: Axis
    ref: ReferenceModel
    loop: LoopConfig
    lqr: LqrConfig
    observer: ObserverConfig
    solver: str | None = None
    scenario: Scenario | None = None
    robustness: Spread | None = None


def _section(data: dict, key: str, allowed: set[str], *, required: bool = True) -> dict:
    if key not in data:
        if required:
            raise ConfigError(f"[{key}] is missing; the config must have sections {sorted(SECTIONS)}")
        return {}
    sec = data[key]
    if not isinstance(sec, dict):
        raise ConfigError(f"[{key}] must be a table; got {type(sec).__name__}")
    unknown = set(sec) - allowed
    if unknown:
        raise ConfigError(f"unknown key(s) {sorted(unknown)} in [{key}]; expected some of {sorted(allowed)}")
    return sec


def _get(sec: dict, section: str, key: str, kind=float, default=...):
    if key not in sec:
        if default is ...:
            raise ConfigError(f"[{section}] {key} is missing")
        return default
    v = sec[key]
    if kind is float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"[{section}] {key} must be a number; got {v!r}")
        v = float(v)
        if math.isnan(v):
            raise ConfigError(f"[{section}] {key} must be a number; got nan")
        return v
    if kind is str:
        if not isinstance(v, str):
            raise ConfigError(f"[{section}] {key} must be a string; got {v!r}")
        return v
    if kind is bool:
        if not isinstance(v, bool):
            raise ConfigError(f"[{section}] {key} must be true or false; got {v!r}")
        return v
    return v


def _choice(sec, section, key, choices, default=...):
    v = _get(sec, section, key, str, default)
    if v not in choices:
        raise ConfigError(f"[{section}] {key} must be one of {list(choices)}; got {v!r}")
    return v


def _model(call, section: str):
    """Run a model constructor and prefix its error with the config section."""
    try:
        return call()
    except ModelError as exc:
        raise type(exc)(f"[{section}] {exc}") from None


AXIS_KEYS = {
    "transfer_function": {"K", "a", "b", "T"},
    "motor": {"Ra", "La", "Kb", "Cm", "fm", "Km", "JL", "reduction", "keep_lag"},
    "state_space": {"A1", "B1", "C1", "state_names"},
}
SECTIONS = {"name", "axis", "reference", "loop", "lqr", "observer", "solver", "scenario", "robustness"}


def _axis(sec: dict) -> Axis:
    model = _choice(sec, "axis", "model", tuple(AXIS_KEYS))
    allowed = AXIS_KEYS[model] | {"model", "D2", "E1", "Dw"}
    unknown = set(sec) - allowed
    if unknown:
        raise ConfigError(f"unknown key(s) {sorted(unknown)} in [axis] for model = {model!r}; expected some of {sorted(allowed)}")
    unc = {k: sec[k] for k in ("D2", "E1", "Dw") if k in sec}
    if model == "transfer_function":
        T = _get(sec, "axis", "T", float, None)
        args = [_get(sec, "axis", k) for k in ("K", "a", "b")]
        return _model(lambda: axis_mod.from_transfer_function(*args, T=T, **unc), "axis")
    if model == "motor":
        args = [_get(sec, "axis", k) for k in ("Ra", "La", "Kb", "Cm", "fm", "Km", "JL")]
        red = _choice(sec, "axis", "reduction", ("exact", "La0"), "exact")
        lag = _get(sec, "axis", "keep_lag", bool, False)
        return _model(lambda: axis_mod.from_motor_constants(*args, reduction=red, keep_lag=lag, **unc), "axis")
    for k in ("A1", "B1"):
        if k not in sec:
            raise ConfigError(f"[axis] {k} is missing (model = 'state_space')")
    return _model(
        lambda: axis_mod.from_state_space(sec["A1"], sec["B1"], sec.get("C1"), state_names=sec.get("state_names"), **unc),
        "axis",
    )


def _matrix(sec, section, key, shape, default=...):
    from .._validate import as_matrix

    if key not in sec:
        if default is ...:
            raise ConfigError(f"[{section}] {key} is missing")
        return default
    try:
        return as_matrix(f"[{section}] {key}", sec[key], shape)
    except ModelError as exc:
        raise ConfigError(str(exc)) from None


def _targets(qsec: dict, method: str) -> dict | None:
    """``[lqr] targets = { peak_sensitivity_db = 6.0, ... }``: a table of positive numbers, or None."""
    if "targets" not in qsec:
        return None
    t = qsec["targets"]
    if not isinstance(t, dict) or not t:
        raise ConfigError(f"[lqr] targets must be a non-empty table of some of {sorted(TARGET_KEYS)}; got {t!r}")
    unknown = set(t) - set(TARGET_KEYS)
    if unknown:
        raise ConfigError(f"unknown key(s) {sorted(unknown)} in [lqr] targets; expected some of {sorted(TARGET_KEYS)}")
    out = {k: _get(t, "lqr", k) for k in t}
    for k, v in out.items():
        if not (0 < v < math.inf):
            raise ConfigError(f"[lqr] targets.{k} must be a positive finite number ({TARGET_KEYS[k][1] or 'ratio'}); got {v!r}")
    if method != "sampled":
        raise ConfigError(
            f"[lqr] targets need method = 'sampled' (the gain the sampled loop runs); got method = {method!r}"
        )
    return out


def parse(data: dict, *, name: str = "config") -> Config:
    """Validate a parsed TOML document and build the :class:`Config`.

    Raises
    ------
    ConfigError
        For a missing, unknown or malformed key.
    ModelError
        When the axis or reference model breaks an assumption (e.g. Ar not Hurwitz).
    """
    if not isinstance(data, dict):
        raise ConfigError(f"a config must be a TOML table; got {type(data).__name__}")
    unknown = set(data) - SECTIONS
    if unknown:
        raise ConfigError(f"unknown section(s) {sorted(unknown)}; expected some of {sorted(SECTIONS)}")
    ax = _axis(_section(data, "axis", set().union(*AXIS_KEYS.values()) | {"model", "D2", "E1", "Dw"}))
    nx = ax.nx
    rsec = _section(data, "reference", {"Ar", "Br"})
    Ar = _matrix(rsec, "reference", "Ar", (nx, nx))
    Br = _matrix(rsec, "reference", "Br", (nx, 1))
    ref = _model(lambda: ReferenceModel(Ar, Br), "reference")

    lsec = _section(data, "loop", {"Ts", "u_max", "delay"})
    Ts = _get(lsec, "loop", "Ts")
    if not (0 < Ts < math.inf):
        raise ConfigError(f"[loop] Ts must be a positive sample period in seconds; got {Ts!r}")
    u_max = _get(lsec, "loop", "u_max", float, math.inf)
    if not u_max > 0:
        raise ConfigError(f"[loop] u_max must be a positive actuator limit (or absent for none); got {u_max!r}")
    delay = lsec.get("delay", 0)
    if isinstance(delay, bool) or delay not in (0, 1):
        raise ConfigError(f"[loop] delay must be 0 or 1 (samples from reading x to applying u); got {delay!r}")
    loop = LoopConfig(Ts, u_max, int(delay))

    qsec = _section(data, "lqr", {"method", "Q", "R", "gamma", "initial_error", "K", "robust", "targets"})
    method = _choice(qsec, "lqr", "method", LQR_METHODS, "sampled")
    Q = _matrix(qsec, "lqr", "Q", (nx, nx))
    if not np.allclose(Q, Q.T) or np.linalg.eigvalsh((Q + Q.T) / 2).min() < -1e-12 * max(np.abs(Q).max(), 1):
        raise ConfigError(f"[lqr] Q must be symmetric positive semidefinite; got eigenvalues {np.linalg.eigvals(Q)}")
    R = _matrix(qsec, "lqr", "R", (1, 1))
    if R[0, 0] <= 0:
        raise ConfigError(f"[lqr] R must be positive; got {R[0, 0]!r}")
    gamma = _get(qsec, "lqr", "gamma", float, math.inf)
    if not gamma > 0:
        raise ConfigError(f"[lqr] gamma must be a positive cost level; got {gamma!r}")
    init = qsec.get("initial_error", "identity")
    if isinstance(init, str):
        if init != "identity":
            raise ConfigError(f"[lqr] initial_error must be 'identity' or a vector of {nx} numbers; got {init!r}")
    else:
        init = _matrix(qsec, "lqr", "initial_error", (nx, 1)).ravel()
        if not np.any(init):
            raise ConfigError("[lqr] initial_error must not be zero: with x0 = 0 every stabilising gain is optimal")
    K = _matrix(qsec, "lqr", "K", (1, nx), None)
    if method == "given" and K is None:
        raise ConfigError("[lqr] K is missing: method = 'given' needs the gain")
    if method != "given" and K is not None:
        raise ConfigError(f"[lqr] K is given but method = {method!r}; set method = 'given' to use it")
    robust = _get(qsec, "lqr", "robust", bool, True)
    targets = _targets(qsec, method)
    lqr = LqrConfig(method, Q, R, gamma, init, K, robust, targets)

    osec = _section(data, "observer", {"method", "bandwidth", "gamma", "L"})
    omethod = _choice(osec, "observer", "method", OBSERVER_METHODS, "bandwidth")
    bw = _get(osec, "observer", "bandwidth", float, DEFAULT_BANDWIDTH_FRACTION * 2 * math.pi / Ts)
    if not (0 < bw < math.inf):
        raise ConfigError(f"[observer] bandwidth must be a positive number of rad/s; got {bw!r}")
    L = _matrix(osec, "observer", "L", (1, nx), None)
    if omethod == "given" and L is None:
        raise ConfigError("[observer] L is missing: method = 'given' needs the gain")
    if omethod != "given" and L is not None:
        raise ConfigError(f"[observer] L is given but method = {omethod!r}; set method = 'given' to use it")
    ogamma = _get(osec, "observer", "gamma", float, 10.0)
    if not (0 < ogamma < math.inf):
        raise ConfigError(f"[observer] gamma must be a positive finite L2-Linf level; got {ogamma!r}")
    obs = ObserverConfig(omethod, bw, ogamma, L)

    solver = data.get("solver")
    if solver is not None and not isinstance(solver, str):
        raise ConfigError(f"solver must be a solver name such as 'CLARABEL'; got {solver!r}")
    scenario = parse_scenario(data.get("scenario"), nx=nx, nw=ax.nw, default_delay=loop.delay)
    cname = data.get("name", name)
    if not isinstance(cname, str):
        raise ConfigError(f"name must be a string; got {cname!r}")
    model = data["axis"]["model"]
    spread = parse_robustness(
        data.get("robustness"), axis_model=model, A1=ax.A1, B1=ax.B1, has_lag=ax.nx == 3 and model != "state_space",
        loop_delay=loop.delay,
    )
    return Config(cname, ax, ref, loop, lqr, obs, solver, scenario, spread)


def load(path: str | Path) -> Config:
    """Read and validate a TOML config file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read config {str(p)!r}: {exc.strerror}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    return parse(data, name=p.stem)


def load_preset(name: str = DEFAULT_PRESET) -> Config:
    """A built-in configuration: ``"paper"`` or ``"paper-printed"``."""
    return parse(tomllib.loads(preset_text(name)), name=name)


def preset_text(name: str) -> str:
    """The TOML text of a preset, to start a config of one's own from."""
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; the built-in presets are {list(PRESETS)}")
    return resources.files("lqrdob_casadi.model.presets").joinpath(f"{name}.toml").read_text(encoding="utf-8")
