"""One TOML file per axis: the plant, its reference model, the design choices and the scenario.

Everything is validated here, once (with the checks of :mod:`lqrdob_casadi._validate`), and every
error names the key, what was expected and what came. Nothing from a config is ever evaluated as
code. Built-in presets live in ``presets/``. :data:`~.schema.SCHEMA` is the one list of every key: the parser
takes its allowed keys and defaults from it, and ``docs/config.md`` is checked against it.
"""

from __future__ import annotations

import math
import re
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np

from .. import _validate as v
from ..errors import ConfigError, ModelError
from ..modes import LqrKind, ObserverMethod
from . import axis as axis_mod
from . import modal
from .axis import Axis, ReferenceModel
from .presets import ONE_AXIS_PRESETS, PRESETS, TIP_TILT_PRESETS
from .sampling import split_delay
from .scenario import parse_scenario
from .scenario.spread import parse_robustness
from .schema import OPTIONAL_SECTIONS, REQUIRED_SECTIONS, SCHEMA, TOP_KEYS, Key, keys
from .sections import SENSORS, Config, LoopConfig, LqrConfig, ObserverConfig, check_sensors, line_tracking
from .targets_table import parse_targets

__all__ = ["Config", "LoopConfig", "LqrConfig", "ObserverConfig", "Key", "SCHEMA", "load", "load_preset", "parse"]
__all__ += ["preset_text", "PRESETS", "ONE_AXIS_PRESETS", "TIP_TILT_PRESETS", "DEFAULT_PRESET", "SENSORS"]

DEFAULT_PRESET = "paper"
LQR_METHODS = tuple(m.value for m in LqrKind)
OBSERVER_METHODS = tuple(m.value for m in ObserverMethod)
# Default observer bandwidth as a fraction of the sampling frequency 2 pi / Ts (rad/s): 1/50 puts
# the discrete observer pole at 1 - L Gamma ~ 0.87, well inside the unit circle and a decade below
# the Nyquist frequency, so its phase lag at the loop's crossover stays small (docs/design.md).
DEFAULT_BANDWIDTH_FRACTION = 1 / 50


def _section(data: dict, key: str) -> dict:
    if key not in data:
        if key in REQUIRED_SECTIONS:
            missing = [s for s in REQUIRED_SECTIONS if s not in data]
            raise ConfigError(
                f"[{key}] is missing; a config needs the required sections {list(REQUIRED_SECTIONS)} "
                f"(missing: {missing}); optional: {list(OPTIONAL_SECTIONS)} and the keys {list(TOP_KEYS)}"
            )
        return {}
    sec = data[key]
    if not isinstance(sec, dict):
        raise ConfigError(f"[{key}] must be a table; got {type(sec).__name__}")
    allowed = keys(key)
    unknown = set(sec) - allowed
    if unknown:
        raise ConfigError(f"unknown key(s) {sorted(unknown)} in [{key}]; expected some of {sorted(allowed)}")
    return sec


def _num(sec: dict, section: str, key: str, default=..., **kw) -> float:
    """A number key, within the magnitude the LMI design can carry (infinity passes as 'none')."""
    value = v.get(sec, section, key, float, default, **kw)
    if value is not None and math.isfinite(value):
        v.check_magnitude(f"[{section}] {key}", value)
    return value


def _choice(sec, section, key, choices, default=...):
    value = v.get(sec, section, key, str, default)
    if value not in choices:
        raise ConfigError(f"[{section}] {key} must be one of {list(choices)}; got {value!r}")
    return value


def _model(call, section: str):
    """Run a model constructor and prefix its error with the config section."""
    try:
        return call()
    except ModelError as exc:
        raise type(exc)(f"[{section}] {exc}") from None


def _matrix(sec, section, key, shape, default=...):
    if key not in sec:
        if default is ...:
            raise ConfigError(f"[{section}] {key} is missing")
        return default
    where = f"[{section}] {key}"
    M = v.as_matrix(where, sec[key], shape, error=ConfigError)
    v.check_magnitude(where, M)
    return M


def _axis(sec: dict) -> Axis:
    model = _choice(sec, "axis", "model", ("transfer_function", "modes", "motor", "state_space"))
    allowed = keys("axis", model)
    unknown = set(sec) - allowed
    if unknown:
        raise ConfigError(
            f"unknown key(s) {sorted(unknown)} in [axis] for model = {model!r}; expected some of {sorted(allowed)}"
        )
    unc = {k: sec[k] for k in ("D2", "E1", "Dw") if k in sec}
    ax = _axis_of(model, sec, unc)
    for k in ("A1", "B1", "C1", "D2", "E1", "Dw"):  # given, or built from the motor constants
        if k in sec or (model == "motor" and k in ("A1", "B1")):
            v.check_magnitude(f"[axis] {k}" + (" (from the motor constants)" if k not in sec else ""), getattr(ax, k))
    return ax


def _axis_of(model: str, sec: dict, unc: dict) -> Axis:
    if model == "transfer_function":
        T = _num(sec, "axis", "T", None, positive=True)
        args = [_num(sec, "axis", k) for k in ("K", "a", "b")]
        return _model(lambda: axis_mod.from_transfer_function(*args, T=T, **unc), "axis")
    if model == "modes":
        if "modes" not in sec:
            raise ConfigError("[axis] modes is missing (model = 'modes'): a list of { f0, zeta, gain } tables")
        T, modes = _num(sec, "axis", "T", None, positive=True), modal.parse_modes(sec["modes"])
        return _model(lambda: modal.from_modes(modes, T=T, **unc), "axis")
    if model == "motor":
        args = [_num(sec, "axis", k) for k in ("Ra", "La", "Kb", "Cm", "fm", "Km", "JL")]
        red = _choice(sec, "axis", "reduction", ("exact", "La0"), "exact")
        lag = v.get(sec, "axis", "keep_lag", bool, False)
        return _model(lambda: axis_mod.from_motor_constants(*args, reduction=red, keep_lag=lag, **unc), "axis")
    for k in ("A1", "B1"):
        if k not in sec:
            raise ConfigError(f"[axis] {k} is missing (model = 'state_space')")
    return _model(
        lambda: axis_mod.from_state_space(
            sec["A1"], sec["B1"], sec.get("C1"), state_names=sec.get("state_names"), **unc
        ),
        "axis",
    )


def _reference(sec: dict, ax: Axis) -> ReferenceModel:
    """``Ar``/``Br``, or ``wn``/``zeta`` (and ``dc_gain``) of a second-order model: exactly one form.

    On more than two states ``wn``/``zeta`` give :func:`.modal.matched_reference`: that pair, and the
    axis's other poles (the other modes, the lag) kept."""
    nx = ax.nx
    matrices, numbers = {"Ar", "Br"} & set(sec), {"wn", "zeta", "dc_gain"} & set(sec)
    if matrices and numbers:
        raise ConfigError(
            f"[reference] gives both {sorted(matrices)} and {sorted(numbers)}; give either Ar and Br, "
            "or wn and zeta (and optionally dc_gain)"
        )
    if numbers:
        wn = _num(sec, "reference", "wn", positive=True)
        zeta = _num(sec, "reference", "zeta", positive=True)
        dc = _num(sec, "reference", "dc_gain", 1.0)
        if dc == 0:
            raise ConfigError("[reference] dc_gain must be nonzero; got 0.0")
        if nx != 2:
            return _model(lambda: modal.matched_reference(ax.A1, ax.B1, ax.C1, wn, zeta, dc), "reference")
        # xr'' + 2 zeta wn xr' + wn^2 xr = dc_gain wn^2 r: at rest xr = dc_gain r.
        Ar = np.array([[0.0, 1.0], [-(wn**2), -2 * zeta * wn]])
        Br = np.array([[0.0], [dc * wn**2]])
    else:
        Ar = _matrix(sec, "reference", "Ar", (nx, nx))
        Br = _matrix(sec, "reference", "Br", (nx, 1))
    return _model(lambda: ReferenceModel(Ar, Br), "reference")


def _rates(ax: Axis, ref: ReferenceModel) -> tuple[float, float]:
    """The reference model's slowest rate and the fastest of plant and reference (rad/s)."""
    slow = float(np.min(np.abs(np.linalg.eigvals(ref.Ar))))
    fast = max(float(np.max(np.abs(np.linalg.eigvals(M)))) for M in (ax.A1, ref.Ar))
    return slow, fast


def _loop(sec: dict, ax: Axis, ref: ReferenceModel) -> LoopConfig:
    Ts = v.get(sec, "loop", "Ts", float)
    if not (0 < Ts < math.inf):
        raise ConfigError(f"[loop] Ts must be a positive sample period in seconds; got {Ts!r}")
    slow, fast = _rates(ax, ref)
    v.check_sample_period(Ts, rate_slow=slow, rate_fast=fast)
    u_max = v.get(sec, "loop", "u_max", float, math.inf)
    if "u_max" in sec and math.isinf(u_max) and u_max > 0:
        # Refused rather than read as "no limit": inf is what a typo or a script's placeholder writes,
        # and an unbounded loop is a choice codegen asks for by name (--unbounded).
        raise ConfigError(
            "[loop] u_max must be a positive finite actuator limit in V; got inf: omit the key for no limit"
        )
    if not u_max > 0:
        raise ConfigError(
            f"[loop] u_max must be a positive actuator limit (or absent for none); got {v.describe(u_max)}"
        )
    # Samples from reading x to applying u: the controller holds the whole part, the plant the fraction.
    held, fraction = split_delay(v.latency("[loop] delay", sec.get("delay", 0)))
    x_max = sec.get("x_max")
    if x_max is not None:
        if not isinstance(x_max, list) or len(x_max) != ax.nx:
            raise ConfigError(f"[loop] x_max must be a list of {ax.nx} positive numbers (state units); got {x_max!r}")
        x_max = tuple(v.number(f"[loop] x_max[{i}]", e, positive=True) for i, e in enumerate(x_max))
    position_max = sec.get("position_max")
    if position_max is not None:
        position_max = v.number(
            "[loop] position_max", position_max, positive=True, expected="a positive finite number (units of C1 x)"
        )
        if x_max is not None:
            raise ConfigError(
                "[loop] position_max and [loop] x_max both given: x_max is every state's bound, position_max the "
                "range the bounds are computed from; expected one of them; got both"
            )
    sensors = _choice(sec, "loop", "sensors", SENSORS, "state")
    return LoopConfig(Ts, u_max, held, x_max, position_max, sensors, fraction)


def _lqr(sec: dict, nx: int) -> LqrConfig:
    method = LqrKind(_choice(sec, "lqr", "method", LQR_METHODS, "sampled"))
    Q = _matrix(sec, "lqr", "Q", (nx, nx))
    if not np.allclose(Q, Q.T):
        # Its eigenvalues say nothing here: [[1, 5], [0, 1]] has 1 and 1 and is no weight x' Q x names.
        i, j = np.unravel_index(np.argmax(np.abs(Q - Q.T)), Q.shape)
        raise ConfigError(
            f"[lqr] Q must be symmetric; got Q[{i}][{j}] = {v.describe(Q[i, j])} "
            f"but Q[{j}][{i}] = {v.describe(Q[j, i])}"
        )
    eig = np.linalg.eigvalsh((Q + Q.T) / 2)
    if eig.min() < -1e-12 * max(np.abs(Q).max(), 1):
        raise ConfigError(
            f"[lqr] Q must be positive semidefinite; got eigenvalues {', '.join(f'{e:.4g}' for e in eig)}"
        )
    if not np.any(Q):
        raise ConfigError("[lqr] Q must not be zero: with no state weight every stabilising gain is optimal")
    R = _matrix(sec, "lqr", "R", (1, 1))
    if R[0, 0] <= 0:
        raise ConfigError(f"[lqr] R must be positive; got {v.describe(R[0, 0])}")
    spread = float(np.abs(Q).max() / R[0, 0])
    if not 1 / v.MAX_MAGNITUDE <= spread <= v.MAX_MAGNITUDE:
        raise ConfigError(
            f"[lqr] R = {R[0, 0]:g} against max|Q| = {np.abs(Q).max():g}: their ratio {spread:.3g} is beyond the "
            f"usable range [{1 / v.MAX_MAGNITUDE:g}, {v.MAX_MAGNITUDE:g}] of the double-precision LMI design"
        )
    gamma = _num(sec, "lqr", "gamma", math.inf)
    if not gamma > 0:
        raise ConfigError(f"[lqr] gamma must be a positive cost level; got {gamma!r}")
    init = sec.get("initial_error", "identity")
    if isinstance(init, str):
        if init != "identity":
            raise ConfigError(f"[lqr] initial_error must be 'identity' or a vector of {nx} numbers; got {init!r}")
    else:
        init = _matrix(sec, "lqr", "initial_error", (nx, 1)).ravel()
        if not np.any(init):
            raise ConfigError("[lqr] initial_error must not be zero: with x0 = 0 every stabilising gain is optimal")
    K = _matrix(sec, "lqr", "K", (1, nx), None)
    if method is LqrKind.GIVEN and K is None:
        raise ConfigError("[lqr] K is missing: method = 'given' needs the gain")
    if method is not LqrKind.GIVEN and K is not None:
        raise ConfigError(f"[lqr] K is given but method = {method.value!r}; set method = 'given' to use it")
    robust = v.get(sec, "lqr", "robust", bool, True)
    return LqrConfig(method, Q, R, gamma, init, K, robust, parse_targets(sec, method))


def _observer(sec: dict, nx: int, Ts: float) -> ObserverConfig:
    method = ObserverMethod(_choice(sec, "observer", "method", OBSERVER_METHODS, "bandwidth"))
    bw = _num(sec, "observer", "bandwidth", DEFAULT_BANDWIDTH_FRACTION * 2 * math.pi / Ts)
    if not (0 < bw < math.inf):
        raise ConfigError(f"[observer] bandwidth must be a positive number of rad/s; got {bw!r}")
    L = _matrix(sec, "observer", "L", (1, nx), None)
    if method is ObserverMethod.GIVEN and L is None:
        raise ConfigError("[observer] L is missing: method = 'given' needs the gain")
    if method is not ObserverMethod.GIVEN and L is not None:
        raise ConfigError(f"[observer] L is given but method = {method.value!r}; set method = 'given' to use it")
    gamma = _num(sec, "observer", "gamma", 10.0)
    if not (0 < gamma < math.inf):
        raise ConfigError(f"[observer] gamma must be a positive finite L2-Linf level; got {gamma!r}")
    settling = _num(sec, "observer", "line_settling", 0.5)
    if not (0 < settling < math.inf):
        raise ConfigError(f"[observer] line_settling must be a positive number of seconds; got {settling!r}")
    if "line_settling" in sec and method is not ObserverMethod.SPECTRUM:
        raise ConfigError(f"[observer] line_settling is for method = 'spectrum'; got method = {method.value!r}")
    tracking, drift = line_tracking(sec or {}, method)
    return ObserverConfig(method, bw, gamma, L, settling, tracking, drift, gamma_asked="gamma" in (sec or {}))


def _default_name(stem: str) -> str:
    """A file's stem made safe for the name: characters outside the safe set become ``_``."""
    return re.sub(r"[^A-Za-z0-9_.+-]", "_", stem)[:64] or "config"


def parse(data: dict, *, name: str = "config") -> Config:
    """Validate a parsed TOML document and build the :class:`Config`.

    Raises
    ------
    ConfigError
        For a missing, unknown or malformed key, or a number beyond the range the design can carry.
    ModelError
        When the axis or reference model breaks an assumption (e.g. Ar not Hurwitz).
    """
    if not isinstance(data, dict):
        raise ConfigError(f"a config must be a TOML table; got {type(data).__name__}")
    known = (*REQUIRED_SECTIONS, *OPTIONAL_SECTIONS, *TOP_KEYS)
    unknown = set(data) - set(known)
    if unknown:
        raise ConfigError(f"unknown section(s) {sorted(unknown)}; expected some of {sorted(known)}")
    ax = _axis(_section(data, "axis"))
    ref = _reference(_section(data, "reference"), ax)
    loop = _loop(_section(data, "loop"), ax, ref)
    lqr = _lqr(_section(data, "lqr"), ax.nx)
    obs = _observer(_section(data, "observer"), ax.nx, loop.Ts)
    solver = data.get("solver")
    if solver is not None and not isinstance(solver, str):
        raise ConfigError(f"solver must be a solver name such as 'CLARABEL'; got {solver!r}")
    if "scenario" in data and not isinstance(data["scenario"], dict):
        raise ConfigError(f"[scenario] must be a table; got {type(data['scenario']).__name__}")
    scenario = parse_scenario(data.get("scenario"), nx=ax.nx, nw=ax.nw, default_delay=loop.latency, axis=ax, Ts=loop.Ts)
    check_sensors(loop, ax, scenario)
    cname = v.safe_name("name", data["name"]) if "name" in data else _default_name(name)
    model = data["axis"]["model"]
    spread = parse_robustness(
        data.get("robustness"),
        axis_model=model,
        A1=ax.A1,
        B1=ax.B1,
        has_lag=(ax.nx == 3 and model != "state_space") or (model == "modes" and "T" in data["axis"]),
        loop_delay=loop.latency,
    )
    return Config(cname, ax, ref, loop, lqr, obs, solver, scenario, spread)


def load(path: str | Path) -> Config:
    """Read and validate a TOML config file."""
    return parse(read_toml(path), name=Path(path).stem)


def read_toml(path: str | Path) -> dict:
    """A config file's TOML document; a file that cannot be read or is not TOML is a :class:`ConfigError`."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read config {str(p)!r}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"cannot read config {str(p)!r}: not UTF-8 text ({exc.reason})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    return data


def load_preset(name: str = DEFAULT_PRESET) -> Config:
    """A built-in one-axis configuration, one of :data:`ONE_AXIS_PRESETS`.

    ``"tip-tilt"`` has two axes: :func:`~lqrdob_casadi.model.tiptilt_config.load_preset_any` reads it.
    """
    if name in TIP_TILT_PRESETS:
        raise ConfigError(
            f"preset {name!r} has two axes; load it with lqrdob_casadi.load_preset (or "
            f"model.tiptilt_config.load_preset_any); the one-axis presets are {list(ONE_AXIS_PRESETS)}"
        )
    return parse(tomllib.loads(preset_text(name)), name=name)


def preset_text(name: str) -> str:
    """The TOML text of a preset (any of :data:`PRESETS`), to start a config of one's own from."""
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; the built-in presets are {list(PRESETS)}")
    return resources.files("lqrdob_casadi.model.presets").joinpath(f"{name}.toml").read_text(encoding="utf-8")
