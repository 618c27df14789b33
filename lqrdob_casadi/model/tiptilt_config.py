"""The config of a tip-tilt mirror: ``[axis] model = "tip_tilt"``, each axis a table of its own.

::

    [axis]
    model = "tip_tilt"
    coupling = [[1.0, 0.05], [0.05, 1.0]]   # M: (M u)_i is what axis i feels
    coupling_uncertainty = 0.01             # +- on m12 and m21, covered by the design
    [axis.tip]                               # a one-axis [axis] table
    model = "transfer_function"
    ...
    [axis.tilt]
    ...

Every other section (``[reference]``, ``[loop]``, ``[lqr]``, ``[observer]``, ``[scenario]``,
``[robustness]``) is the one-axis section, read for each axis by the one-axis parser
(:func:`lqrdob_casadi.model.config.parse`), so every key means what it means for one axis and is
checked by the same code. A sub-table ``[lqr.tilt]`` (likewise ``.tip``, and in ``[reference]``,
``[observer]`` and ``[scenario]``) overrides keys for that axis alone, e.g. a 3x3 ``Q`` for an axis
with a lag.
``[robustness] coupling`` is the spread of ``m12`` and ``m21`` the robustness study draws.
"""

from __future__ import annotations

import dataclasses
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path

from .. import _validate as v
from ..errors import ConfigError
from .axis import ReferenceModel
from .config import PRESETS, TIP_TILT_PRESETS, Config, parse, preset_text, read_toml
from .tiptilt import AXES, TipTilt, decoupled_reference

__all__ = [
    "PER_AXIS",
    "TIP_TILT",
    "TipTiltConfig",
    "is_tip_tilt",
    "load_any",
    "parse_any",
    "parse_tip_tilt",
    "TIP_TILT_PRESETS",
]

TIP_TILT = "tip_tilt"
_AXIS_KEYS = {"model", "coupling", "coupling_uncertainty", *AXES}
PER_AXIS = ("reference", "lqr", "observer", "scenario", "robustness")  # sections whose keys an axis may override


@dataclass(frozen=True, eq=False)
class TipTiltConfig:
    """A validated tip-tilt config: the coupled plant and each axis's one-axis config.

    Attributes
    ----------
    name : str
    plant : TipTilt
    ref : ReferenceModel
        The axes' reference models side by side (decoupled: ``r_i`` drives axis ``i`` alone).
    tip, tilt : Config
        Each axis as a one-axis config: what a single-axis design of it would use.
    coupling_spread : float
        ``[robustness] coupling``: the spread of ``m12, m21`` of the robustness study (0: none).
    """

    name: str
    plant: TipTilt
    ref: ReferenceModel
    tip: Config
    tilt: Config
    coupling_spread: float = 0.0

    @property
    def axes(self) -> tuple[Config, Config]:
        return (self.tip, self.tilt)

    @property
    def loop(self):
        """The loop settings (``Ts``, ``u_max``, ``delay``): one ``[loop]`` for both axes."""
        return self.tip.loop

    @property
    def scenario(self):
        """The tip axis's ``[scenario]`` (its signals drive both axes) with both axes' sensor noise, tip's
        states then tilt's (each axis's own: ``[scenario.tilt]`` may give the tilt its own)."""
        tip, tilt = self.tip.scenario, self.tilt.scenario
        if tip is None or tilt is None:
            return tip
        return dataclasses.replace(
            tip, noise_std=(*tip.noise_std, *tilt.noise_std) if tip.noise_std else (), x0=(*tip.x0, *tilt.x0)
        )

    @property
    def robustness(self):
        return self.tip.robustness

    @property
    def solver(self):
        return self.tip.solver


def is_tip_tilt(data) -> bool:
    """Whether a parsed TOML document is a tip-tilt config."""
    ax = data.get("axis") if isinstance(data, dict) else None
    return isinstance(ax, dict) and ax.get("model") == TIP_TILT


def _axis_document(data: dict, which: str) -> dict:
    """The one-axis document of axis ``which``: its ``[axis]`` table, the shared sections, its overrides."""
    ax = data["axis"]
    if which not in ax or not isinstance(ax[which], dict):
        raise ConfigError(
            f"[axis.{which}] is missing: a tip-tilt config needs a one-axis [axis] table for each of {AXES}"
        )
    out = {k: val for k, val in data.items() if k != "axis"}
    out["axis"] = ax[which]
    for sec in PER_AXIS:
        if isinstance(data.get(sec), dict):
            shared = {k: val for k, val in data[sec].items() if k not in AXES}
            own = data[sec].get(which, {})
            if not isinstance(own, dict):
                raise ConfigError(f"[{sec}.{which}] must be a table of [{sec}] keys for that axis; got {own!r}")
            out[sec] = shared | own
    if "robustness" in out:  # the coupling's spread is the mirror's, not an axis's
        out["robustness"].pop("coupling", None)
    return out


def parse_tip_tilt(data: dict, *, name: str = "tip-tilt") -> TipTiltConfig:
    """Validate a tip-tilt document (the module's docstring) and build the :class:`TipTiltConfig`.

    Raises
    ------
    ConfigError, ModelError
        As the one-axis parser does, the key named with its axis (``[axis.tilt] K``).
    """
    ax = data["axis"]
    unknown = set(ax) - _AXIS_KEYS
    if unknown:
        raise ConfigError(
            f"unknown key(s) {sorted(unknown)} in [axis] of a tip-tilt config; expected some of {sorted(_AXIS_KEYS)}"
        )
    cname = v.safe_name("name", data["name"]) if "name" in data else name
    configs = []
    for which in AXES:
        try:
            configs.append(parse(_axis_document(data, which), name=f"{cname}-{which}"))
        except ConfigError as exc:  # say which axis the key belongs to
            raise ConfigError(f"{which} axis: {exc}") from None
    if "coupling" not in ax:
        raise ConfigError("[axis] coupling is missing: give the 2x2 input coupling, e.g. [[1.0, 0.05], [0.05, 1.0]]")
    plant = TipTilt(configs[0].axis, configs[1].axis, ax["coupling"], ax.get("coupling_uncertainty", 0.0))
    tip, tilt = configs
    if (tip.loop.Ts, tip.loop.u_max, tip.loop.delay) != (tilt.loop.Ts, tilt.loop.u_max, tilt.loop.delay):
        raise ConfigError("[loop] must be the same for both axes (one interrupt runs them)")
    if tip.loop.fraction:  # the two-axis design and its MIMO loop hold whole samples only
        raise ConfigError(
            f"[loop] delay of a tip-tilt mirror must be 0 or 1 (whole samples); got {tip.loop.latency:g}: "
            "a fractional latency is modelled for one axis"
        )
    if tip.loop.sensors != "state":  # the coupled step reads both axes' states (synthesis/tiptilt.py)
        raise ConfigError(
            f"[loop] sensors = {tip.loop.sensors!r} is not supported for a tip-tilt mirror yet: its coupled "
            "DOB-LQR step reads every state of both axes; use sensors = 'state'"
        )
    spread = 0.0
    rob = data.get("robustness")
    if isinstance(rob, dict) and "coupling" in rob:
        spread = v.as_finite("[robustness] coupling", rob["coupling"])
        if spread < 0:
            raise ConfigError(f"[robustness] coupling must be a spread >= 0 of m12 and m21; got {spread!r}")
    return TipTiltConfig(cname, plant, decoupled_reference(tip.ref, tilt.ref), tip, tilt, spread)


def parse_any(data: dict, *, name: str = "config") -> Config | TipTiltConfig:
    """A one-axis or a tip-tilt config, as ``[axis] model`` says."""
    return parse_tip_tilt(data, name=name) if is_tip_tilt(data) else parse(data, name=name)


def load_any(path: str | Path) -> Config | TipTiltConfig:
    """Read a config file or a built-in preset name: one axis, or both axes of a tip-tilt mirror."""
    p = Path(path)
    if not p.exists() and str(path) in PRESETS:
        return load_preset_any(str(path))
    data = read_toml(p)
    return parse_any(data, name=p.stem)


def tip_tilt_preset_text(name: str) -> str:
    """The TOML text of a built-in preset, one-axis or ``"tip-tilt"`` (:func:`.config.preset_text`)."""
    return preset_text(name)


def load_preset_any(name: str) -> Config | TipTiltConfig:
    """A built-in preset: the one-axis ones and ``"tip-tilt"``."""
    return parse_any(tomllib.loads(tip_tilt_preset_text(name)), name=name)


def as_config(obj, name: str = "config", *, others: str = "") -> Config | TipTiltConfig:
    """``obj`` as a config: a Config as it is, a preset's name or a TOML file's path loaded.

    What every function of the API that takes a config takes, as ``lqrdob`` takes ``--preset NAME``
    or ``CONFIG``. ``name`` is the parameter's, and ``others`` what else it takes, for the message.

    Raises
    ------
    ConfigError
        A name that is no preset and no file, or a file that cannot be read or parsed.
    TypeError
        Anything else, naming ``name``, what it takes and what came.
    """
    if isinstance(obj, (str, os.PathLike)):
        p = Path(obj)
        if not p.exists() and str(obj) not in PRESETS and p.suffix != ".toml" and len(p.parts) == 1:
            raise ConfigError(
                f"{name}: {str(obj)!r} is neither a built-in preset ({', '.join(PRESETS)}) nor a config file"
            )
        return load_any(p)
    if isinstance(obj, (Config, TipTiltConfig)):
        return obj
    raise TypeError(
        f"{name}: expected {others}a Config (lq.load, lq.load_preset), a preset's name or a TOML file's path; "
        f"got {type(obj).__name__}"
    )
