"""Parsing the ``[scenario]`` of a config: what the simulated axis is asked to do and what it suffers.

A scenario is validated once, here, into frozen dataclasses; every error names the key, what was
expected and what came. Signals are small tables, ``r = { kind = "step", amplitude = 1.0 }``, and
evaluate as numpy functions of time (seconds): the simulator samples them at its integrator's stage
times. Keys, kinds and defaults are listed in ``docs/simulation.md``.

=========  ==============================================  ===================================
key        meaning                                         default
=========  ==============================================  ===================================
duration   simulated time, s, > 0                          10.0
r          reference: step, sine, ramp, table              step of amplitude 1 at t = 0
d          input disturbance (enters with u): the kinds    zero
           of r plus exp and zero
w          exogenous disturbance through Dw: as d; one     zero
           table for every channel or a list of nw
F          uncertainty dA1 = D2 F(t) E1, |F| <= 1: sin,    zero
           constant, switching, zero
noise      measurement noise { std = [...], seed = 0,      none
           speed = "differenced" | "independent" }
x0         initial plant state, nx numbers                 zeros
delay      samples of computational delay, in [0, 2]       [loop] delay
line_drift how far the lines may move, a fraction            0
line_motion how the lines move during the run: offset,      none
           ramp, walk (:mod:`.motion`, per cent)
=========  ==============================================  ===================================
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from itertools import pairwise

from ..._validate import check_magnitude, is_count, latency, number
from ...errors import ScenarioError
from .motion import parse_motion
from .signals import (
    Constant,
    Exp,
    FrequencyKeyWarning,
    Ramp,
    Scenario,
    Signal,
    Sine,
    Step,
    Switching,
    Table,
    Zero,
)
from .spectrum import Spectrum, parse_psd

__all__ = [
    "DISTURBANCE_KINDS",
    "REFERENCE_KINDS",
    "UNCERTAINTY_KINDS",
    "paper_scenario",
    "parse_scenario",
    "sine_frequency",
]

SIGNAL_EXAMPLE = '{ kind = "step", amplitude = 1.0 }'

_SIGNALS: dict[str, tuple[type[Signal], dict]] = {
    "zero": (Zero, {}),
    "step": (Step, {"amplitude": 1.0, "time": 0.0}),
    "sine": (Sine, {"amplitude": 1.0, "frequency_hz": None, "omega": None, "phase": 0.0}),
    "ramp": (Ramp, {"slope": 1.0, "time": 0.0}),
    "table": (Table, {"t": ..., "value": ...}),
    "exp": (Exp, {"amplitude": 1.0, "rate": 1.0}),
}
REFERENCE_KINDS = ("step", "sine", "ramp", "table")
DISTURBANCE_KINDS = ("step", "sine", "ramp", "table", "exp", "zero", "psd")  # psd: model/spectrum.py
UNCERTAINTY_KINDS = ("sin", "constant", "switching", "zero")

SPEEDS = ("differenced", "independent")  # noise.speed: model/scenario/noise.py
KEYS = ("duration", "r", "d", "w", "F", "noise", "x0", "delay", "line_drift", "line_motion")


def _fail(key: str, expected: str, got) -> ScenarioError:
    text = repr(got)
    text = text if len(text) <= 60 else text[:57] + "..."
    return ScenarioError(f"[scenario] {key} must be {expected}; got {text}")


def _number(key: str, v, *, positive: bool = False, nonneg: bool = False, bound: float | None = None) -> float:
    expected = f"a number in [-{bound:g}, {bound:g}] (the uncertainty is norm-bounded)" if bound is not None else None
    out = number(
        f"[scenario] {key}", v, error=ScenarioError, positive=positive, nonneg=nonneg, bound=bound, expected=expected
    )
    if key != "duration":  # the duration has its own check: the samples and memory of the run
        check_magnitude(f"[scenario] {key}", out, error=ScenarioError)
    return out


def _vector(key: str, v, n: int, **kw) -> tuple[float, ...]:
    if not isinstance(v, (list, tuple)) or len(v) != n:
        raise _fail(key, f"a list of {n} numbers", v)
    return tuple(_number(f"{key}[{i}]", e, **kw) for i, e in enumerate(v))


def _table(key: str, sec: dict) -> Table:
    tk, vk = f"{key}.t", f"{key}.value"
    for k, name in (("t", tk), ("value", vk)):
        if not isinstance(sec[k], (list, tuple)) or len(sec[k]) < 1:
            raise _fail(name, "a non-empty list of numbers", sec[k])
    t = _vector(tk, sec["t"], len(sec["t"]))
    value = _vector(vk, sec["value"], len(sec["t"]))
    if any(b <= a for a, b in pairwise(t)):
        raise _fail(tk, "strictly increasing times", list(t))
    return Table(t, value)


def _kind(key: str, sec, kinds: tuple[str, ...]) -> str:
    if not isinstance(sec, dict):
        raise _fail(key, f"a table like {SIGNAL_EXAMPLE}", sec)
    kind = sec.get("kind")
    if kind not in kinds:
        raise _fail(f"{key}.kind", f"one of {list(kinds)}", kind)
    return kind


def _signal(key: str, sec, kinds: tuple[str, ...]) -> Signal:
    kind = _kind(key, sec, kinds)
    if kind == "psd":  # a random process from its spectrum: validated by its own module
        return parse_psd(key, sec)
    cls, defaults = _SIGNALS[kind]
    if kind == "sine":
        omega = sine_frequency(key, sec)
        _check_keys(key, _without_old_key(sec), defaults, kind)
        return Sine(
            _number(f"{key}.amplitude", sec.get("amplitude", 1.0)),
            omega,
            _number(f"{key}.phase", sec.get("phase", 0.0)),
        )
    _check_keys(key, sec, defaults, kind)
    if kind == "table":
        return _table(key, sec)
    return cls(**{k: _number(f"{key}.{k}", sec.get(k, v)) for k, v in defaults.items()})


def sine_frequency(key: str, sec: dict) -> float:
    """The angular frequency (rad/s) of a sine's table: ``frequency_hz`` (Hz) or ``omega`` (rad/s).

    Every frequency a user gives elsewhere (``--lines``, spectra, the reports) is in Hz, so a bare
    ``frequency`` (rad/s until now) is ambiguous: ``frequency = 10`` meant as 10 Hz runs at 1.6 Hz.
    It is still read as rad/s, with a :class:`FrequencyKeyWarning` that gives both new spellings of
    its value, so that configs written before keep working until they are rewritten (the repository's
    own ``codegen/paper-2V*.toml`` among them); then it will be refused. Neither key: 1 rad/s, the
    paper's ``sin t``.
    """
    if "frequency" in sec:
        v = sec["frequency"]
        if "frequency_hz" in sec or "omega" in sec:
            raise ScenarioError(
                f"[scenario] {key}: give frequency_hz (Hz) or omega (rad/s), not frequency as well; got {sec!r}"
            )
        omega = _number(f"{key}.frequency", v)
        warnings.warn(
            FrequencyKeyWarning(
                f"[scenario] {key}.frequency = {omega:g} is read as rad/s, as before, but the key is ambiguous "
                f"and will be refused: write omega = {omega:g} (rad/s) or frequency_hz = "
                f"{omega / (2 * math.pi):.6g} (Hz)"
            ),
            stacklevel=2,
        )
        return omega
    if "frequency_hz" in sec and "omega" in sec:
        raise ScenarioError(
            f"[scenario] {key}: give frequency_hz (Hz) or omega (rad/s), not both; got "
            f"frequency_hz = {sec['frequency_hz']!r} and omega = {sec['omega']!r}"
        )
    if "frequency_hz" in sec:
        return 2.0 * math.pi * _number(f"{key}.frequency_hz", sec["frequency_hz"])
    return _number(f"{key}.omega", sec.get("omega", 1.0))


def _without_old_key(sec: dict) -> dict:
    """``sec`` less the old ``frequency``, which :func:`sine_frequency` has read (and warned of)."""
    return {k: v for k, v in sec.items() if k != "frequency"}


def _check_keys(key: str, sec: dict, defaults: dict, kind: str) -> None:
    unknown = set(sec) - set(defaults) - {"kind"}
    if unknown:
        raise ScenarioError(
            f"[scenario] unknown key(s) {sorted(unknown)} in {key} of kind {kind!r}; "
            f"expected some of {sorted(defaults)}"
        )
    missing = [k for k, v in defaults.items() if v is ... and k not in sec]
    if missing:
        raise ScenarioError(f"[scenario] {key} of kind {kind!r} needs {missing}")


def _uncertainty(key: str, sec) -> Signal:
    kind = _kind(key, sec, UNCERTAINTY_KINDS)
    if kind == "sin":
        # The paper's F = sin t; amplitude <= 1 keeps |F| <= 1, the bound the design assumed.
        defaults = {"amplitude": 1.0, "frequency_hz": None, "omega": None, "phase": 0.0}
        freq = sine_frequency(key, sec)
        _check_keys(key, _without_old_key(sec), defaults, kind)
        amp = _number(f"{key}.amplitude", sec.get("amplitude", 1.0), bound=1.0)
        phase = _number(f"{key}.phase", sec.get("phase", 0.0))
        return Sine(amp, freq, phase)
    if kind == "constant":
        _check_keys(key, sec, {"value": ...}, kind)
        return Constant(_number(f"{key}.value", sec["value"], bound=1.0))
    if kind == "switching":
        _check_keys(key, sec, {"period": ..., "sign": 1.0}, kind)
        sign = _number(f"{key}.sign", sec.get("sign", 1.0))
        if sign not in (1.0, -1.0):
            raise _fail(f"{key}.sign", "+1 or -1", sign)
        return Switching(_number(f"{key}.period", sec["period"], positive=True), sign)
    _check_keys(key, sec, {}, kind)
    return Zero()


def parse_scenario(
    data: dict | None, *, nx: int, nw: int = 1, default_delay: float = 0, axis=None, Ts: float | None = None
) -> Scenario:
    """Validate the ``[scenario]`` table of a config.

    Parameters
    ----------
    data : dict or None
        The parsed TOML table; ``None`` or ``{}`` gives the defaults (a unit step, nothing else).
    nx : int
        Number of plant states (length of ``x0`` and ``noise.std``).
    nw : int
        Number of exogenous disturbance channels (columns of ``Dw``).
    default_delay : int or float
        ``delay`` when the table does not give it: the ``[loop] delay`` the controller is designed for.
    axis, Ts : Axis and float, optional
        The axis and sample period a declared ``noise.speed`` is checked against (:mod:`.noise`).

    Raises
    ------
    ScenarioError
        For an unknown key or kind, a value of the wrong type, a NaN or infinity, a duration that is
        not positive, ``|F| > 1``, or a list of the wrong length.
    """
    data = {} if data is None else data
    if not isinstance(data, dict):
        raise ScenarioError(f"[scenario] must be a table; got {type(data).__name__}")
    unknown = set(data) - set(KEYS)
    if unknown:
        raise ScenarioError(f"unknown key(s) {sorted(unknown)} in [scenario]; expected some of {list(KEYS)}")
    duration = _number("duration", data.get("duration", 10.0), positive=True)
    r = _signal("r", data.get("r", {"kind": "step"}), REFERENCE_KINDS)
    d = _signal("d", data.get("d", {"kind": "zero"}), DISTURBANCE_KINDS)
    w_data = data.get("w", {"kind": "zero"})
    if isinstance(w_data, list):
        if len(w_data) != nw:
            raise _fail("w", f"one table for every channel or a list of {nw} tables (Dw has {nw} columns)", w_data)
        w = tuple(_signal(f"w[{i}]", s, DISTURBANCE_KINDS) for i, s in enumerate(w_data))
    else:
        w = (_signal("w", w_data, DISTURBANCE_KINDS),) * nw
    if "line_motion" in data:
        d, w = _moved(data["line_motion"], duration, d, w)
    F = _uncertainty("F", data.get("F", {"kind": "zero"}))
    noise = data.get("noise", {})
    if not isinstance(noise, dict):
        raise _fail("noise", "a table like { std = [1e-6, 1e-4], seed = 0 }", noise)
    bad = set(noise) - {"std", "seed", "speed"}
    if bad:
        raise ScenarioError(
            f"[scenario] unknown key(s) {sorted(bad)} in noise; expected some of ['seed', 'speed', 'std']"
        )
    speed = _speed(noise, nx)
    std = noise.get("std", [0.0] * nx)
    std = (_number("noise.std", std, nonneg=True),) * nx if not isinstance(std, (list, tuple)) else std
    std = _vector("noise.std", std, nx, nonneg=True)
    seed = noise.get("seed", 0)
    if not is_count(seed, 0):
        raise _fail("noise.seed", "an integer >= 0", seed)
    x0 = _vector("x0", data.get("x0", [0.0] * nx), nx)
    delay = latency("[scenario] delay", data.get("delay", default_delay), error=ScenarioError)
    line_drift = _number("line_drift", data.get("line_drift", 0.0), nonneg=True)
    if not line_drift < 0.5:
        raise _fail("line_drift", "a fraction in [0, 0.5) (how far the lines may move, e.g. 0.05)", line_drift)
    out = Scenario(duration, r, d, w, F, std, seed, x0, delay, line_drift, speed)
    if speed is not None and axis is not None and Ts is not None:
        out.sensor_noise(Ts, axis.A1, axis.B1, axis.C1)  # a differenced speed: on a position/speed axis, its std
    return out


def _moved(sec, duration: float, d: Signal, w: tuple[Signal, ...]) -> tuple[Signal, tuple[Signal, ...]]:
    """``d`` and ``w`` with every ``psd`` source's lines moving by ``line_motion`` (:mod:`.motion`)."""
    motion = parse_motion(sec, duration)
    moved: dict[int, Signal] = {}

    def move(sig: Signal) -> Signal:
        if not isinstance(sig, Spectrum):
            return sig
        if id(sig) not in moved:  # one spectrum on several channels stays one realization
            moved[id(sig)] = dataclasses.replace(sig, motion=motion)
        return moved[id(sig)]

    if not any(isinstance(s, Spectrum) and s.lines for s in (d, *w)):
        raise ScenarioError(
            "[scenario] line_motion moves the vibration lines of d or w of kind 'psd'; the scenario has none"
        )
    return move(d), tuple(move(s) for s in w)


def _speed(noise: dict, nx: int) -> str | None:
    """``noise.speed`` as declared (None: absent, the std decides), with the std it needs."""
    if "speed" not in noise:
        return None
    speed = noise["speed"]
    if speed not in SPEEDS:
        raise _fail("noise.speed", f"one of {list(SPEEDS)} (how the speed is measured)", speed)
    std = noise.get("std")
    if nx < 2 or not isinstance(std, (list, tuple)) or len(std) != nx:
        raise _fail(
            "noise.speed",
            f"given with noise.std a list of {nx} numbers, the position's and the speed's noise "
            f"(a {nx}-state axis{'' if nx >= 2 else ', which has no speed'})",
            {"speed": speed, "std": std},
        )
    return str(speed)


def paper_scenario(*, nx: int = 2, nw: int = 1, duration: float = 40.0) -> Scenario:
    """Section 4.1: ``r = 1`` step, ``d = sin t``, ``w = exp(-5 t)``, ``F = sin t``, 40 s, no noise."""
    return parse_scenario(
        {
            "duration": duration,
            "r": {"kind": "step", "amplitude": 1.0},
            "d": {"kind": "sine", "amplitude": 1.0, "omega": 1.0},
            "w": {"kind": "exp", "amplitude": 1.0, "rate": 5.0},
            "F": {"kind": "sin"},
        },
        nx=nx,
        nw=nw,
    )
