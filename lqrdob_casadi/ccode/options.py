"""What to generate: the options of ``lqrdob codegen``, importable without CasADi."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from ..errors import ConfigError

__all__ = ["CONTROLLERS", "REALS", "VECTORS", "INPUT_MAX", "FAULT_AFTER_S", "CodegenOptions"]

REALS = ("double", "float")
# The names `lqrdob codegen --controller` takes, and the family (design.competitors.FAMILIES) each is.
CONTROLLERS = {"dob-lqr": "DOB-LQR", "pid": "PID", "adrc": "ADRC", "lqg": "LQG"}
VECTORS = "vectors.csv"
_PREFIX = re.compile(r"^[a-z][a-z0-9_]{0,30}$")
# Default plausibility bound on |x_i| and |r|, in the units of the state (rad, rad/s on the paper's
# axis): far beyond any tip-tilt mirror's range, far below where a float step overflows. A reading
# beyond it is a sensor or protocol fault, not a measurement, and is rejected like a NaN.
INPUT_MAX = 1e6
# Default time of consecutive rejected samples after which the step latches FAULT and outputs 0:
# 10 ms, 50 samples at 5 kHz (codegen/README.md says why).
FAULT_AFTER_S = 0.010


@dataclass(frozen=True)
class CodegenOptions:
    """What to generate.

    Attributes
    ----------
    prefix : str
        Lower-case C identifier that starts every exported symbol (``<prefix>_step``) and, upper-cased,
        every macro (``<PREFIX>_NX``); also the file names.
    real : {"double", "float"}
        The C type of every number, ``<prefix>_real``.
    params : bool
        Gains in a ``<prefix>_params`` struct (retunable without recompiling) instead of constants.
    input_max : float
        A sample with ``|x_i|`` or ``|r|`` above this (or NaN) is rejected as implausible; ``inf``
        rejects only NaN and Inf. Units of the state.
    fault_after : int or None
        Consecutive rejected samples after which the step latches ``<PREFIX>_FLAG_FAULT`` and
        outputs 0 until ``<prefix>_init``; None: ``round(FAULT_AFTER_S / Ts)``.
    """

    prefix: str = "lqrdob"
    real: str = "double"
    params: bool = False
    input_max: float = INPUT_MAX
    fault_after: int | None = None

    def __post_init__(self):
        if not isinstance(self.prefix, str) or not _PREFIX.match(self.prefix) or self.prefix.endswith("_"):
            raise ConfigError(
                f"prefix must be a lower-case C identifier of at most 31 characters ([a-z][a-z0-9_]*, not "
                f"ending in '_'); got {self.prefix!r}"
            )
        if self.real not in REALS:
            raise ConfigError(f"real must be one of {list(REALS)}; got {self.real!r}")
        if isinstance(self.params, bool) is False:
            raise ConfigError(f"params must be True or False; got {self.params!r}")
        im = self.input_max
        if isinstance(im, bool) or not isinstance(im, (int, float)) or math.isnan(im) or im <= 0:
            raise ConfigError(f"input_max must be a positive number (units of the state) or inf; got {im!r}")
        fa = self.fault_after
        if fa is not None and (isinstance(fa, bool) or not isinstance(fa, int) or not 1 <= fa <= 2**31 - 1):
            raise ConfigError(f"fault_after must be a whole number of samples from 1 to 2**31 - 1; got {fa!r}")

    def fault_samples(self, Ts: float) -> int:
        """``fault_after``, or the samples of ``FAULT_AFTER_S`` at ``Ts`` (at least 1)."""
        return self.fault_after if self.fault_after is not None else max(1, round(FAULT_AFTER_S / Ts))
