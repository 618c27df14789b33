"""The ``[lqr] targets`` table of a config: which targets there are, and their values checked.

Two kinds (:mod:`lqrdob_casadi.synthesis.targets` searches for them): the loop's robustness
(``peak_sensitivity_db``, the delay and disk margins, ``crossover_hz_max``), which bound how far
``R`` may fall, and the rejection a mirror engineer states (``rejection_bandwidth_hz``,
``sensitivity_at``), which the design reaches only if the sample rate, the delay and the mode allow.
"""

from __future__ import annotations

import math

from .. import _validate as v
from ..errors import ConfigError
from ..modes import LqrKind

__all__ = ["TARGET_KEYS", "PERFORMANCE_KEYS", "parse_targets"]

# key -> (meaning, unit); every value a positive number but sensitivity_at, a table of its own.
TARGET_KEYS = {
    "peak_sensitivity_db": ("largest |S| at the plant input", "dB"),
    "delay_margin_samples": ("smallest delay margin", "samples"),
    # Every input delayed at once (one interrupt runs them; default delay_margin_samples; one input: the same).
    "common_delay_margin_samples": ("smallest delay margin with every input delayed together", "samples"),
    "disk_alpha": ("smallest balanced disk margin alpha", ""),
    "crossover_hz_max": ("highest gain crossover", "Hz"),
    "rejection_bandwidth_hz": ("|S| <= -3 dB from 0 up to this frequency", "Hz"),
    "sensitivity_at": ("|S| <= db at each of the lines hz: { hz = [...], db = ... }", "dB"),
}
# The targets of rejection: they do not bound R, they ask the search to reach them (synthesis/targets.py).
PERFORMANCE_KEYS = ("rejection_bandwidth_hz", "sensitivity_at")


def _lines(t) -> dict:
    """``sensitivity_at = { hz = [50.0, 120.0], db = -20.0 }``: positive lines, one level in dB."""
    where = "[lqr] targets.sensitivity_at"
    if not isinstance(t, dict) or set(t) != {"hz", "db"}:
        raise ConfigError(f"{where} must be a table {{ hz = [...], db = ... }} (lines in Hz, a level in dB); got {t!r}")
    hz = t["hz"] if isinstance(t["hz"], list) else [t["hz"]]
    if not hz:
        raise ConfigError(f"{where}.hz must list at least one line (Hz); got []")
    lines = tuple(
        sorted(v.number(f"{where}.hz", x, positive=True, expected="a positive finite frequency (Hz)") for x in hz)
    )
    db = v.number(f"{where}.db", t["db"], expected="a finite level in dB (|S| at the lines at most this)")
    return {"hz": lines, "db": db}


def parse_targets(qsec: dict, method: LqrKind) -> dict | None:
    """``[lqr] targets = { peak_sensitivity_db = 6.0, ... }``: the checked table, or None when absent.

    Raises
    ------
    ConfigError
        Naming the key: not a table, an unknown key, a value that is not a positive finite number
        (``sensitivity_at``: not ``{ hz = [...], db = ... }``), or a method other than ``sampled``.
    """
    if "targets" not in qsec:
        return None
    t = qsec["targets"]
    if not isinstance(t, dict) or not t:
        raise ConfigError(f"[lqr] targets must be a non-empty table of some of {sorted(TARGET_KEYS)}; got {t!r}")
    unknown = set(t) - set(TARGET_KEYS)
    if unknown:
        raise ConfigError(f"unknown key(s) {sorted(unknown)} in [lqr] targets; expected some of {sorted(TARGET_KEYS)}")
    out: dict = {}
    for k, val in t.items():
        if k == "sensitivity_at":
            out[k] = _lines(val)
            continue
        num = v.number(
            f"[lqr] targets.{k}",
            val,
            finite=False,
            expected=f"a positive finite number ({TARGET_KEYS[k][1] or 'ratio'})",
        )
        if not (0 < num < math.inf):
            raise ConfigError(
                f"[lqr] targets.{k} must be a positive finite number ({TARGET_KEYS[k][1] or 'ratio'}); got {num!r}"
            )
        out[k] = num
    if method is not LqrKind.SAMPLED:
        raise ConfigError(
            f"[lqr] targets need method = 'sampled' (the gain the sampled loop runs); got method = {method.value!r}"
        )
    return out
