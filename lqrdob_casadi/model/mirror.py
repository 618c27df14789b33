"""A fast steering mirror axis from its physical parameters, weighted by one rule.

``Mirror(f0=100, zeta=0.05, dc_gain=5e-3, fs=5000)`` is one tip-tilt axis: a resonance at ``f0`` Hz
with damping ``zeta``, a static gain ``dc_gain`` rad/V, an optional first-order driver lag ``T`` s,
run at ``fs`` Hz with ``delay`` samples of latency and a drive limit ``u_max`` V. :func:`config_text`
writes the complete TOML config the weighting rule gives it (docs/design.md, "How to weight a
mirror", says why each number is what it is) and :func:`mirror_config` parses that text, so the
:class:`~.config.Config` a program designs and the file ``lqrdob design`` reads are the same.

SI units throughout: rad, V, s (and Hz for the two frequencies one quotes a mirror by).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass

import numpy as np

from .. import _validate as v
from ..errors import ConfigError, ModelError
from .config import DEFAULT_BANDWIDTH_FRACTION, Config, parse

__all__ = ["Mirror", "Weighting", "weighting", "loop_rate", "config_text", "mirror_config", "TARGETS"]

# The loop's targets (synthesis/targets.py): 6 dB of peak sensitivity is the usual robustness bound
# (a gain margin of at least 2 and a phase margin of at least 29 deg follow from it), and one sample
# of delay margin keeps the loop stable if the controller's output slips by one interrupt.
TARGETS = {"peak_sensitivity_db": 6.0, "delay_margin_samples": 1.0}
# The reference model's bandwidth is kept this far below the sampling frequency 2 pi fs. Not faster:
# under the targets (one sample of delay margin) the feedback loop's slowest error mode of a lag-free
# mirror runs at about 2 pi fs / 47 (1320 rad/s for a 300 Hz mirror at 10 kHz: `lqrdob init --mirror
# --f0 300 --zeta 0.05 --dc-gain 1e-3 --fs 10e3 --u-max 10 -o m.toml` at the old cap 2 pi fs / 25,
# then `lqrdob design m.toml`), and a reference model whose slowest mode, zeta wn, outran it left the
# tracking error to outlive the transient (the design's warning). At 1/40 that mode is 2 pi fs / 57;
# the design's rate rule, Ts |lambda| <= 2 pi / 20, holds with room; the 10-90 % rise of the step,
# 2.2/wn at zeta = 0.707, spans 14 samples.
REFERENCE_FRACTION = 1 / 40
REFERENCE_ZETA = 0.707  # Butterworth: maximally flat, 4 % overshoot, the paper's choice (eq. 40)
# The observer bandwidth L B1 as a fraction of 2 pi fs: the config's own default (1/50, config.py),
# written out so that the file shows it.
OBSERVER_FRACTION = DEFAULT_BANDWIDTH_FRACTION
STEP_FRACTION = 0.1  # the scenario's reference step, as a fraction of the range: small-signal, unsaturated
# The loop rate for a mirror known only by its model (`lqrdob fit`), the larger of two (loop_rate):
# 40 f0, where the reference model's cap 2 pi fs / 40 reaches the resonance (wn = w0, the fastest the
# rule allows) and the mode lies well inside the design's rate rule Ts |lambda| <= 2 pi / 20; and
# 5 corners of the lag, 5 / (2 pi T), where the hold's half sample of delay costs 36 deg of phase at
# the corner, less than the lag's own 45.
RATE_PER_MODE = 40.0
RATE_PER_LAG_CORNER = 5.0
NICE_RATES = (1.0, 2.0, 5.0)  # loop rates are rounded up to 1, 2 or 5 times a power of ten (Hz)


@dataclass(frozen=True)
class Mirror:
    """One fast-steering-mirror axis, ``G(s) = dc_gain w0^2 / (s^2 + 2 zeta w0 s + w0^2)``, times ``1/(T s + 1)``.

    Attributes
    ----------
    f0 : float
        Resonance frequency, Hz (``w0 = 2 pi f0``).
    zeta : float
        Damping ratio of the resonance, > 0.
    dc_gain : float
        Static gain, rad/V: the deflection per volt at rest.
    fs : float
        Loop rate, Hz (``Ts = 1/fs``).
    T : float
        Time constant of the driver/amplifier lag, s; 0 for none (two states instead of three).
    delay : int or float
        Samples between reading the position and applying the voltage, in ``[0, 2]`` (``[loop] delay``).
    u_max : float
        Drive limit, V: ``|u| <= u_max``.
    name : str or None
        Name of the config; default one that spells the parameters.
    """

    f0: float
    zeta: float
    dc_gain: float
    fs: float
    T: float = 0.0
    delay: int | float = 0
    u_max: float = 10.0
    name: str | None = None

    def __post_init__(self):
        for key in ("f0", "zeta", "dc_gain", "fs", "u_max"):
            v.number(key, getattr(self, key), error=ModelError, positive=True)
        v.number("T", self.T, error=ModelError, nonneg=True)
        object.__setattr__(self, "delay", v.latency("delay", self.delay, error=ModelError))  # int when whole
        if self.name is not None:
            try:
                v.safe_name("name", self.name)
            except ConfigError as exc:  # a Mirror is a model: its bad parameters are ModelErrors
                raise ModelError(str(exc)) from None

    @classmethod
    def from_transfer_function(
        cls, K: float, a: float, b: float, T: float | None = None, *, fs: float | None = None, **kwargs
    ) -> Mirror:
        """The mirror of ``K / (s^2 + a s + b)``, times ``1/(T s + 1)``: what ``lqrdob fit`` found.

        ``f0 = sqrt(b) / 2 pi``, ``zeta = a / (2 sqrt(b))``, ``dc_gain = K / b``; ``fs`` defaults to
        :func:`loop_rate`. ``kwargs`` are the other fields (``delay``, ``u_max``, ``name``).

        Raises
        ------
        ModelError
            When the axis is no damped resonance with a positive static gain (``b <= 0``, ``a <= 0``
            or ``K / b <= 0``): the rule has no range and no resonance to scale by.
        """
        for key, x in (("K", K), ("a", a), ("b", b)):
            v.number(key, x, error=ModelError)
        if not (b > 0 and a > 0 and K / b > 0):
            raise ModelError(
                "the mirror rule needs a damped resonance with a positive static gain (b > 0, a > 0, K / b > 0); "
                f"got K = {K:g}, a = {a:g}, b = {b:g}"
            )
        w0 = math.sqrt(b)
        f0, lag = w0 / (2 * math.pi), float(T or 0.0)
        return cls(f0, a / (2 * w0), K / b, loop_rate(f0, lag) if fs is None else fs, lag, **kwargs)

    @property
    def w0(self) -> float:
        """Resonance, rad/s."""
        return 2 * math.pi * self.f0

    @property
    def Ts(self) -> float:
        """Sample period, s."""
        return 1.0 / self.fs

    @property
    def range(self) -> float:
        """The largest static deflection, rad: ``dc_gain u_max``."""
        return self.dc_gain * self.u_max

    @property
    def tf(self) -> tuple[float, float, float]:
        """``(K, a, b)`` of ``K / (s^2 + a s + b)``: ``K = dc_gain w0^2``, ``a = 2 zeta w0``, ``b = w0^2``."""
        w0 = self.w0
        return self.dc_gain * w0**2, 2 * self.zeta * w0, w0**2

    @property
    def label(self) -> str:
        """The config's name: the given one, or the parameters spelled out."""
        if self.name is not None:
            return self.name
        lag = f"T{self.T * 1e3:g}ms"
        return f"mirror-f{self.f0:g}-z{self.zeta:g}-g{self.dc_gain:g}-{lag}-fs{self.fs / 1e3:g}k-d{self.delay}"


@dataclass(frozen=True)
class Weighting:
    """The numbers the rule gives a mirror (docs/design.md, "How to weight a mirror").

    Attributes
    ----------
    x_max : (nx,) array
        Bryson's scale of each state: position ``range``, speed ``range wn``, and (with a lag) the
        lagged voltage ``u_max``, which is not weighted (``Q`` is 0 there).
    Q : (nx, nx) array
        ``diag(1/range^2, 1/(range wn)^2[, 0])``.
    R : float
        ``1/u_max^2``.
    wn : float
        Reference model's natural frequency, rad/s: ``min(w0, 2 pi fs / 40)``.
    zeta : float
        Reference model's damping, 0.707.
    observer_bandwidth : float
        ``L B1``, rad/s: ``2 pi fs / 50``.
    """

    x_max: np.ndarray
    Q: np.ndarray
    R: float
    wn: float
    zeta: float
    observer_bandwidth: float


def weighting(m: Mirror) -> Weighting:
    """The weighting rule for mirrors: Bryson's ``Q``, ``R`` and the reference and observer bandwidths.

    Parameters
    ----------
    m : Mirror

    Returns
    -------
    Weighting
    """
    ws = 2 * math.pi * m.fs
    # Above w0 a full-range step asks the feedforward for (wn/w0)^2 times u_max at once, so the
    # reference model goes no faster than the mirror's resonance, nor than the sampled loop resolves.
    wn = min(m.w0, REFERENCE_FRACTION * ws)
    x_max = [m.range, m.range * wn] + ([m.u_max] if m.T > 0 else [])
    q = [1 / x**2 for x in x_max[:2]] + ([0.0] if m.T > 0 else [])
    return Weighting(np.array(x_max), np.diag(q), 1 / m.u_max**2, wn, REFERENCE_ZETA, OBSERVER_FRACTION * ws)


def loop_rate(f0: float, T: float = 0.0) -> float:
    """The loop rate (Hz) the rule gives a mirror: ``max(40 f0, 5 / (2 pi T))`` rounded up to 1, 2 or 5 x 10^k.

    Parameters
    ----------
    f0 : float
        Resonance, Hz.
    T : float
        Driver lag, s (0: none).

    Returns
    -------
    float
    """
    v.number("f0", f0, error=ModelError, positive=True)
    v.number("T", T, error=ModelError, nonneg=True)
    need = max(RATE_PER_MODE * f0, RATE_PER_LAG_CORNER / (2 * math.pi * T) if T > 0 else 0.0)
    decade = 10.0 ** math.floor(math.log10(need))
    # 1e-9 of slack: 40 x 25 Hz is 1000 Hz, not the 2000 Hz a rounding of log10 would make it.
    return next(k * decade for k in (*NICE_RATES, 10.0) if k * decade >= need * (1 - 1e-9))


def _num(x: float) -> str:
    return repr(float(x))  # repr round-trips a double exactly: the file designs what the program designs


def _vec(x) -> str:
    return "[" + ", ".join(_num(e) for e in np.ravel(x)) + "]"


def _mat(M) -> str:
    return "[" + ", ".join(_vec(r) for r in np.atleast_2d(M)) + "]"


def _reference_lines(m: Mirror, w: Weighting) -> list[str]:
    if m.T == 0:
        return [f"wn = {_num(w.wn)}", f"zeta = {_num(w.zeta)}"]
    # Three states: the reference model must differ from the plant only in the row the input drives
    # (Assumption 2), so it keeps the plant's two rows and puts its poles at the second-order model's
    # and the lag's own -1/T, as `lqrdob fit` does for a lag axis (model/fit.py).
    from .fit.core import _lag_reference

    K, a, b = m.tf
    Ar2 = np.array([[0.0, 1.0], [-(w.wn**2), -2 * w.zeta * w.wn]])
    Ar, Br = _lag_reference({"K": K, "a": a, "b": b, "T": m.T}, Ar2, np.array([0.0, w.wn**2]))
    return [
        f"# poles of wn = {w.wn:.6g} rad/s, zeta = {w.zeta:g} and the lag's -1/T",
        f"Ar = {_mat(Ar)}",
        f"Br = {_vec(Br)}",
    ]


def config_text(
    m: Mirror,
    *,
    uncertainty: tuple[np.ndarray, np.ndarray] | None = None,
    header: list[str] | None = None,
    u_max_comment: str | None = None,
    targets: dict | None = None,
) -> str:
    """The TOML config of a mirror with the rule's weights: ``lqrdob design`` reads it as it is.

    Parameters
    ----------
    m : Mirror
    uncertainty : (D2, E1), optional
        ``dA1 = D2 F E1`` of the axis (``lqrdob fit``: the 95 % intervals of ``a`` and ``b``); none
        by default, the rule's (a spread belongs in ``[robustness]``).
    header : list of str, optional
        The comment lines at the top, each starting with ``#``; default: the mirror's parameters.
    u_max_comment : str, optional
        A comment on the ``[loop] u_max`` line (``lqrdob fit`` without ``--u-max``: a placeholder).
    targets : dict, optional
        ``[lqr] targets``; default :data:`TARGETS`. A rejection target (``rejection_bandwidth_hz``,
        ``sensitivity_at = {"hz": [...], "db": ...}``) makes the design search the observer and the
        speed weight too (synthesis/reach.py).

    Returns
    -------
    str
        A complete config (it is parsed before it is returned, so it always loads).
    """
    w = weighting(m)
    K, a, b = m.tf
    targets_line = ", ".join(f"{k} = {_target(x)}" for k, x in (TARGETS if targets is None else targets).items())
    if header is None:
        header = [
            "# A fast steering mirror axis (lqrdob_casadi.model.mirror), weighted by the rule of docs/design.md,",
            f"# 'How to weight a mirror': f0 = {m.f0:g} Hz, zeta = {m.zeta:g}, dc_gain = {m.dc_gain:g} rad/V, "
            f"T = {m.T:g} s, fs = {m.fs:g} Hz, delay = {m.delay}, u_max = {m.u_max:g} V.",
        ]
    du = []
    if uncertainty is not None:
        D2, E1 = uncertainty
        du = [f"D2 = {_vec(D2)}", f"E1 = {_vec(E1)}"]
    lines = [
        *header,
        f'name = "{m.label}"',
        "",
        "[axis]",
        'model = "transfer_function"   # K / (s^2 + a s + b), times 1/(T s + 1) with T',
        f"K = {_num(K)}",
        f"a = {_num(a)}",
        f"b = {_num(b)}",
        *([f"T = {_num(m.T)}"] if m.T > 0 else []),
        *du,
        "",
        "[reference]",
        *_reference_lines(m, w),
        "",
        "[loop]",
        f"Ts = {_num(m.Ts)}",
        f"u_max = {_num(m.u_max)}" + (f"   # {u_max_comment}" if u_max_comment else ""),
        f"delay = {m.delay}",
        "",
        "[lqr]",
        'method = "sampled"',
        f"Q = {_mat(w.Q)}   # Bryson: 1/range^2, 1/(range wn)^2" + (", 0 on the lag" if m.T > 0 else ""),
        f"R = {_num(w.R)}   # Bryson: 1/u_max^2; the targets then scale it",
        f"targets = {{ {targets_line} }}",
        "",
        "[observer]",
        'method = "bandwidth"',
        f"bandwidth = {_num(w.observer_bandwidth)}   # rad/s, 2 pi fs / 50",
        "",
        "[scenario]",
        f"duration = {_num(_duration(w))}",
        f'r = {{ kind = "step", amplitude = {_num(STEP_FRACTION * m.range)} }}',
        "",
    ]
    text = "\n".join(lines)
    parse(tomllib.loads(text), name=m.label)  # never hand out a config that does not load
    return text


def _target(x) -> str:
    """A target's TOML: a number, or ``sensitivity_at``'s inline table."""
    if isinstance(x, dict):
        return f"{{ hz = {_vec(x['hz'])}, db = {_num(x['db'])} }}"
    return _num(x)


def _duration(w: Weighting) -> float:
    # Ten settling times of the reference model (4/(zeta wn) each), so the step's tail is in the run.
    return float(f"{40 / (w.zeta * w.wn):.3g}")


def mirror_config(m: Mirror, *, targets: dict | None = None) -> Config:
    """The :class:`~.config.Config` of :func:`config_text`, parsed from that text.

    Parameters
    ----------
    m : Mirror
    targets : dict, optional
        ``[lqr] targets`` (:func:`config_text`); default :data:`TARGETS`.

    Returns
    -------
    Config
    """
    return parse(tomllib.loads(config_text(m, targets=targets)), name=m.label)
