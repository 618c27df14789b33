"""The config ``lqrdob fit -o`` writes: the fitted axis as a mirror, weighted by the mirror rule.

The fitted ``K / (s^2 + a s + b)`` (times ``1/(T s + 1)`` for ``tf3``) is the
:class:`~lqrdob_casadi.model.mirror.Mirror` of ``f0 = sqrt(b) / 2 pi``, ``zeta = a / (2 sqrt(b))``,
``dc_gain = K / b`` and the lag ``T``; :func:`lqrdob_casadi.model.mirror.config_text`, the one writer
of a mirror's config, gives it the rule's weights, reference model, targets and ``u_max``, and keeps
the fit's uncertainty ``D2 F E1`` (:func:`.core.uncertainty`: what the data says). The loop rate is
the rule's :func:`~lqrdob_casadi.model.mirror.loop_rate` unless given. The paper's sections around a
fitted axis (``lqrdob fit --preset paper``) stay :func:`.core.config_text`.
"""

from __future__ import annotations

import json
import math
import re
import tomllib

import numpy as np

from ..config import parse
from ..mirror import RATE_PER_LAG_CORNER, RATE_PER_MODE, Mirror, weighting
from ..mirror import config_text as mirror_text
from .core import CRITERION, FitResult, uncertainty
from .models import n_modes
from .write import axis_section

__all__ = ["PLACEHOLDER_U_MAX", "mirror_of", "config_text"]

# The drive limit written when the data gives none: the common +-10 V of a DAC and a mirror's driver,
# marked as a placeholder in the file and in the command's note, so the file designs and generates C
# as written but says what to set before the C drives hardware.
PLACEHOLDER_U_MAX = 10.0
PLACEHOLDER = "PLACEHOLDER: the data gives no drive limit; set the driver's range (lqrdob fit --u-max V)"


def mirror_of(result: FitResult, *, fs: float | None = None, u_max: float | None = None, name: str | None = None):
    """The :class:`~lqrdob_casadi.model.mirror.Mirror` of the chosen fit.

    Parameters
    ----------
    result : FitResult
    fs : float, optional
        Loop rate, Hz; default the rule's :func:`~lqrdob_casadi.model.mirror.loop_rate`.
    u_max : float, optional
        Drive limit, V; default :data:`PLACEHOLDER_U_MAX`.
    name : str, optional

    Raises
    ------
    ModelError
        When the fit is no damped resonance with a positive static gain (the rule needs one), or
        has several modes (the rule scales by one).
    """
    f = result.best
    p = f.params
    u_max = PLACEHOLDER_U_MAX if u_max is None else u_max
    if n_modes(f.model) == 1:
        return Mirror.from_transfer_function(p["K"], p["a"], p["b"], p.get("T"), fs=fs, u_max=u_max, name=name)
    # Several modes: the rule scales by the lowest (the suspension, where the loop crosses over) with
    # the static gain of them all; the structural modes are the estimator's, not the rule's.
    modes = f.theta[: 3 * n_modes(f.model)].reshape(-1, 3)
    _, a1, b1 = modes[0]
    dc = float(np.sum(modes[:, 0] / modes[:, 2]))
    return Mirror.from_transfer_function(dc * b1, a1, b1, p.get("T"), fs=fs, u_max=u_max, name=name)


def config_text(result: FitResult, *, name: str = "fitted", fs: float | None = None, u_max: float | None = None) -> str:
    """A complete config of the fitted axis with the mirror rule's sections and the fit's ``D2``, ``E1``.

    Parameters
    ----------
    result : FitResult
    name : str
    fs : float, optional
        Loop rate, Hz (``lqrdob fit --fs``); default the rule's.
    u_max : float, optional
        Drive limit, V (``--u-max``); default a placeholder the file marks as one.

    Returns
    -------
    str
    """
    f = result.best
    m = mirror_of(result, fs=fs, u_max=u_max, name=name)
    ci = "; ".join(f"{k} in [{lo:.6g}, {hi:.6g}]" for k, (lo, hi) in f.ci95.items())
    rms = ", ".join(f"{k} {v:.3g}" for k, v in f.fit_rms.items())
    lag = f", T = {m.T:.6g} s (lag corner {1 / (2 * math.pi * m.T):.4g} Hz)" if m.T > 0 else ""
    rate = (
        "given by --fs"
        if fs is not None
        else f"the rule's max({RATE_PER_MODE:g} f0, {RATE_PER_LAG_CORNER:g} corners of the lag) rounded up to 1, 2 "
        "or 5 x 10^k (docs/fit.md); --fs sets it"
    )
    header = [
        (
            f"# Written by `lqrdob fit {result.data.source}`: model {f.model} chosen by {CRITERION} "
            f"from {', '.join(result.candidates)} on {f.n_points} {result.kind} points."
        ),
        f"# 95 % intervals ({f.ci_method}): {ci}.",
        f"# Fit rms: {rms}.",
        f"# As a mirror: f0 = {m.f0:.6g} Hz, zeta = {m.zeta:.4g}, dc_gain = {m.dc_gain:.6g} rad/V{lag};",
        "# weighted by the mirror rule (docs/design.md, 'How to weight a mirror').",
        f"# Loop rate fs = {m.fs:g} Hz: {rate}.",
        "# [axis] D2 F E1, |F| <= 1, sweeps b and a over their 95 % intervals (docs/fit.md, 'The uncertainty').",
    ]
    one = n_modes(f.model) == 1
    text = mirror_text(
        m,
        uncertainty=uncertainty(f) if one else None,  # a modal axis' D2, E1 go in with its [axis]
        header=header,
        u_max_comment=PLACEHOLDER if u_max is None else "V, --u-max",
    )
    return text if one else _modal(text, f, m)


def _modal(text: str, f, m: Mirror) -> str:
    """The mirror's config of the lowest mode with the fitted modal axis in place of its ``[axis]``.

    ``Q`` and ``Dw`` weigh position and speed as the rule does, zero on the other modes' states and
    the lag (their states are estimated, not regulated); the reference model is the rule's ``wn``,
    ``zeta``, which the parser matches through the modal axis (docs/config.md).
    """
    cfg = tomllib.loads(text)
    D2, E1 = uncertainty(f)
    nx = D2.shape[0]
    Q, Dw = np.zeros((nx, nx)), np.zeros(nx)
    Q[:2, :2] = np.asarray(cfg["lqr"]["Q"], float)[:2, :2]
    Dw[:2] = np.ravel(parse(cfg, name=m.label).axis.Dw)[:2]
    w = weighting(m)
    out = _section(text, "axis", axis_section(f, D2, E1, Dw))
    out = _section(out, "reference", ["[reference]", f"wn = {w.wn!r}", f"zeta = {w.zeta!r}", ""])
    note = "   # Bryson on the lowest mode's position and speed, 0 on the other states"
    out = re.sub(r"^Q = .*$", lambda _: f"Q = {json.dumps(Q.tolist())}{note}", out, count=1, flags=re.M)
    parse(tomllib.loads(out), name=m.label)  # never hand out a config that does not load
    return out


def _section(text: str, name: str, lines: list[str]) -> str:
    """``text`` with its ``[name]`` section replaced by ``lines``."""
    head, rest = text.split(f"\n[{name}]\n", 1)
    tail = rest.split("\n[", 1)[1]
    return head + "\n" + "\n".join(lines).rstrip("\n") + "\n\n[" + tail
