"""The tip-tilt config of a two-axis fit: the coupling, each axis's single-axis ``[axis]`` table, the shared sections.

The shape (defined for the tip-tilt parser)::

    name = "..."
    [axis]
    model = "tip_tilt"
    coupling = [[1.0, m12], [m21, 1.0]]
    coupling_uncertainty = h        # the larger 95 % half-width of m12, m21: +- on each off-diagonal entry
    [axis.tip]                      # what the single-axis fit writes in its [axis] for axis 1
    [axis.tilt]                     # the same for axis 2
    [reference], [loop], [lqr], [observer], [scenario]   # the single-axis config's, of the tip axis

Each axis's table with the shared sections is a single-axis config (:func:`single_axis`). The
shared sections are the tip's; where the tilt axis's own config differs (a ``tf3`` axis: its
reference model is matched through its own lag, :func:`.core.config_text`, and its ``Q`` has a lag
state), its keys are written as ``[reference.tilt]`` / ``[lqr.tilt]`` overrides, which the tip-tilt
parser reads for that axis alone. The text is parsed by the tip-tilt parser before it is returned.
"""

from __future__ import annotations

import json
import tomllib

from ...errors import DataError
from ..tiptilt_config import PER_AXIS
from .core import config_text, sections
from .coupled import IDENTIFIED, CoupledFit
from .measured2 import AXES

__all__ = ["TIP_TILT_KEYS", "coupling_uncertainty", "single_axis", "tip_tilt_config_text"]

TIP_TILT_KEYS = ("model", "coupling", "coupling_uncertainty", *AXES)  # the [axis] keys only the tip-tilt parser reads


def coupling_uncertainty(result: CoupledFit) -> float:
    """The larger half-width, about the estimate, of the 95 % intervals of ``m12`` and ``m21``."""
    h = 0.0
    for k, m in zip(("m12", "m21"), result.m):
        lo, hi = result.ci95[k]
        h = max(h, hi - m, m - lo)
    return float(h)


def single_axis(data: dict, axis: str) -> dict:
    """A parsed tip-tilt config as the single-axis config of ``axis`` (``"tip"`` or ``"tilt"``):
    ``[axis]`` replaced by ``[axis.<axis>]``, the tip-tilt keys gone, every other section kept."""
    out = {k: v for k, v in data.items() if k != "axis"}
    out["axis"] = dict(data["axis"][axis])
    return out


def _shared(text: str) -> dict:
    return {k: v for k, v in tomllib.loads(text).items() if k not in ("name", "axis")}


def tip_tilt_config_text(result: CoupledFit, *, name: str = "fitted-tip-tilt", preset: str = "paper") -> str:
    """The tip-tilt config of ``result`` (the shape in the module docstring).

    Raises
    ------
    DataError
        When an axis's own single-axis config needs sections other than the tip axis's (a ``tf3``
        axis: its reference model and ``Q`` are its own), so the shared sections cannot serve it.
    """
    from ..tiptilt_config import parse_tip_tilt

    texts = {a: config_text(result.axis_result(a), name=f"{name}-{a}", preset=preset) for a in AXES}
    tip = _shared(texts["tip"])
    overrides: list[str] = []
    for a in AXES[1:]:
        own = _shared(texts[a])
        diff = [k for k in sorted(set(own) | set(tip)) if own.get(k) != tip.get(k)]
        shared_only = [k for k in diff if k not in PER_AXIS or not isinstance(own.get(k), dict)]
        if shared_only:
            models = ", ".join(f"{x} {result.axes[x].model}" for x in AXES)
            raise DataError(
                f"{result.data.source}: the {a} axis needs its own [{'], ['.join(shared_only)}] ({models}), which a "
                "tip-tilt config shares between the axes. Not written; the fit stands"
            )
        for k in diff:  # e.g. a tf3 axis's reference model (matched through its own lag) and its 3x3 Q
            keys = [key for key in own[k] if own[k][key] != tip.get(k, {}).get(key)]
            overrides += ["", f"[{k}.{a}]   # this axis's own keys (a {result.axes[a].model} axis)"]
            overrides += [f"{key} = {_toml(own[k][key])}" for key in keys]
    m12, m21 = (float(v) for v in result.m)
    ci = "; ".join(f"{k} in [{lo:.6g}, {hi:.6g}]" for k, (lo, hi) in ((k, result.ci95[k]) for k in ("m12", "m21")))
    head = [
        f"# Written by `lqrdob fit {result.data.source}`: the two-axis mirror from {result.data.n_points} "
        f"{result.kind} points,",
        f"# {IDENTIFIED}.",
        f"# Coupling 95 % intervals (jacobian, joint fit): {ci}.",
        f"# Sections after [axis.tilt] come from the {preset!r} preset, as the single-axis fit writes them.",
        f'name = "{name}"',
        "",
        "[axis]",
        'model = "tip_tilt"',
        f"coupling = [[1.0, {m12!r}], [{m21!r}, 1.0]]   # the inputs as each axis feels them: y_i = G_i(s) (M u)_i",
        f"coupling_uncertainty = {coupling_uncertainty(result)!r}   # +- on each off-diagonal entry "
        "(the larger 95 % half-width of m12, m21)",
        "",
    ]
    body: list[str] = []
    for a in AXES:
        sec = sections(texts[a])
        body += [f"[axis.{a}]", *(ln for ln in sec[""] if ln.startswith("#") and "Sections after" not in ln)]
        body += [ln for ln in sec["axis"] if not ln.startswith("[axis]")]
    for key, lines in sections(texts["tip"]).items():
        if key not in ("", "axis"):
            body += lines
    text = "\n".join(head + body + overrides) + "\n"
    parse_tip_tilt(tomllib.loads(text), name=name)  # never write a config the tip-tilt parser refuses
    return text


def _toml(v) -> str:
    """A TOML value: a number, a string, a (nested) list or an inline table."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml(x)}" for k, x in v.items()) + " }"
    return "[" + ", ".join(_toml(x) for x in v) + "]"
