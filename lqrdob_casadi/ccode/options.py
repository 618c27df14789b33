"""What to generate: the options of ``lqrdob codegen``, importable without CasADi."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from ..errors import ConfigError
from ..modes import Real

__all__ = [
    "REALS",
    "VECTORS",
    "INPUT_MAX",
    "FAULT_AFTER_S",
    "FAULT_UP",
    "FAULT_DOWN",
    "FAULT_AFTER_MAX",
    "ARMED_WORD",
    "X_MAX_FACTOR",
    "TARGETS",
    "Processor",
    "CodegenOptions",
]

REALS = tuple(r.value for r in Real)


@dataclass(frozen=True)
class Processor:
    """A processor ``lqrdob codegen --target`` generates for: its default real type and its flags.

    ``fpu`` names the FPU of the flags (empty for the host), for the ``#error`` message: built for
    32-bit Arm, the generated ``.c`` checks that ``__ARM_FP`` (ACLE: bit 0x4 single, 0x8 double
    precision) has the real type in hardware and stops with ``#error`` otherwise. A Cortex-M target
    checks its real type; every ``--real double`` build is checked, ``host`` included (the default
    target, cross-compiled for an M4F, would link soft-float ``__aeabi_d*`` calls); a ``host`` float
    build is not (a core without any FPU has no other choice than soft float).
    """

    name: str
    real: str
    flags: str
    fpu: str


# M4F: single-precision FPU only, so float (double would be soft-float: __aeabi_d* calls, 1,364 B and a
# 104 B stack for the paper's step, issue 21). M7: the double-precision FPU of fpv5-d16.
TARGETS = {
    "host": Processor("host", Real.DOUBLE, "", ""),
    "cortex-m4f": Processor(
        "cortex-m4f", Real.FLOAT, "-mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard", "fpv4-sp-d16"
    ),
    "cortex-m7": Processor(
        "cortex-m7", Real.DOUBLE, "-mcpu=cortex-m7 -mthumb -mfpu=fpv5-d16 -mfloat-abi=hard", "fpv5-d16"
    ),
}
VECTORS = "vectors.csv"
_PREFIX = re.compile(r"^[a-z][a-z0-9_]{0,30}$")
# Default plausibility bound on |x_i| and |r|, in the units of the state (rad, rad/s on the paper's
# axis): far beyond any tip-tilt mirror's range, far below where a float step overflows. A reading
# beyond it is a sensor or protocol fault, not a measurement, and is rejected like a NaN.
INPUT_MAX = 1e6
# Default time of consecutive rejected samples after which the step latches FAULT and outputs 0:
# 10 ms, 50 samples at 5 kHz (codegen/README.md says why).
FAULT_AFTER_S = 0.010
# The leaky bucket of the fault counter: a rejected sample adds FAULT_UP, an accepted one drains
# FAULT_DOWN, and the fault latches at FAULT_UP * fault_after. So fault_after rejections in a row
# latch from an empty bucket (10 ms by default), and over a long run the bucket fills whenever more
# than FAULT_DOWN / (FAULT_UP + FAULT_DOWN) = 1 in 9 samples is rejected: a sensor that fails that
# often is faulty even when it never fails 50 times in a row (issue 21: 49 bad + 1 good, repeated,
# was 98 % rejected and never latched when only rejections in a row counted). A full bucket drains
# in fault_after * FAULT_UP / FAULT_DOWN accepted samples (80 ms by default): that is its memory.
FAULT_UP = 8
FAULT_DOWN = 1
# fault_after * FAULT_UP must fit a uint32_t with room for one more FAULT_UP.
FAULT_AFTER_MAX = (2**32 - 1) // FAULT_UP - 1
# The default position range ([loop] position_max absent), from which ccode/plausible.py computes
# the default plausibility bound on each |x_i| (what the plant reaches from rest within it under
# |u| <= u_max): this factor times the reference model's range of C1 xr, the largest |C1 xr| any
# reference within +-max(1, max |r| of the scenario) can drive it to (the l1 norm of its sampled
# impulse response times that bound on r). The paper's axis: 2.73 rad. Without an actuator limit it
# is also the bound itself on each state (raised to the free plant's release from the position range).
X_MAX_FACTOR = 10.0
# The value of <prefix>_state.armed while the controller runs; any other value (a zeroed or
# never-initialised state, an accidental write) is a latched fault. Neither 0 nor all ones.
ARMED_WORD = 0xA5C3_3C5A


@dataclass(frozen=True)
class CodegenOptions:
    """What to generate.

    Attributes
    ----------
    prefix : str
        Lower-case C identifier that starts every exported symbol (``<prefix>_step``) and, upper-cased,
        every macro (``<PREFIX>_NX``); also the file names.
    real : {"double", "float"} or ""
        The C type of every number, ``<prefix>_real``; "" (the default): the target's (:data:`TARGETS`).
    target : {"host", "cortex-m4f", "cortex-m7"}
        The processor: its default real type, the flags written to ``<prefix>.flags`` and the
        ``#error`` of ``<prefix>.c`` built for Arm without the FPU the real type needs (a double
        build has that check whatever the target, :class:`Processor`).
    params : bool
        Gains in a ``<prefix>_params`` struct (retunable without recompiling) instead of constants.
    input_max : float
        A sample with ``|x_i|`` or ``|r|`` above this (or NaN) is rejected as implausible; ``inf``
        rejects only NaN and Inf. Units of the state.
    fault_after : int or None
        Rejected samples in a row, from an empty fault bucket, after which the step latches
        ``<PREFIX>_FLAG_FAULT`` and outputs ``safe_output`` until ``<prefix>_rearm`` or
        ``<prefix>_init``; None: ``round(FAULT_AFTER_S / Ts)``. The bucket's rates are
        :data:`FAULT_UP` and :data:`FAULT_DOWN`.
    safe_output : float
        The output while the fault is latched and after an overflow (units of u); within
        ``[-u_max, u_max]`` of a design with a limit.
    x_max : tuple of float or None
        Plausibility bound on each ``|x_i|`` (state units; ``inf``: none); None: the config's
        ``[loop] x_max``, else what the plant reaches (:func:`lqrdob_casadi.ccode.plausible.x_bounds`).
        Each is also capped by ``input_max``, which alone bounds ``r``.
    """

    prefix: str = "lqrdob"
    real: str = ""
    params: bool = False
    input_max: float = INPUT_MAX
    fault_after: int | None = None
    safe_output: float = 0.0
    x_max: tuple[float, ...] | None = None
    target: str = "host"

    def __post_init__(self):
        if not isinstance(self.prefix, str) or not _PREFIX.match(self.prefix) or self.prefix.endswith("_"):
            raise ConfigError(
                f"prefix must be a lower-case C identifier of at most 31 characters ([a-z][a-z0-9_]*, not "
                f"ending in '_'); got {self.prefix!r}"
            )
        if self.target not in TARGETS:
            raise ConfigError(f"target must be one of {list(TARGETS)}; got {self.target!r}")
        if not self.real:
            object.__setattr__(self, "real", TARGETS[self.target].real)  # frozen: set once, here
        if self.real not in REALS:
            raise ConfigError(f"real must be one of {list(REALS)}; got {self.real!r}")
        if self.target == "cortex-m4f" and self.real == Real.DOUBLE:
            raise ConfigError(
                "real = double on target cortex-m4f is software floating point (its FPU is single precision: "
                "__aeabi_d* calls, twice the code and a 104 B stack); expected real = float (--real float) "
                "or --target cortex-m7; got --real double --target cortex-m4f"
            )
        if isinstance(self.params, bool) is False:
            raise ConfigError(f"params must be True or False; got {self.params!r}")
        im = self.input_max
        if isinstance(im, bool) or not isinstance(im, (int, float)) or math.isnan(im) or im <= 0:
            raise ConfigError(f"input_max must be a positive number (units of the state) or inf; got {im!r}")
        fa = self.fault_after
        if fa is not None and (isinstance(fa, bool) or not isinstance(fa, int) or not 1 <= fa <= FAULT_AFTER_MAX):
            raise ConfigError(f"fault_after must be a whole number of samples from 1 to {FAULT_AFTER_MAX}; got {fa!r}")
        xm = self.x_max
        if xm is not None and (
            not isinstance(xm, tuple)
            or not xm
            or any(isinstance(e, bool) or not isinstance(e, (int, float)) or not e > 0 for e in xm)
        ):
            raise ConfigError(f"x_max must be a tuple of positive numbers (state units) or None; got {xm!r}")
        so = self.safe_output
        if isinstance(so, bool) or not isinstance(so, (int, float)) or not math.isfinite(so):
            raise ConfigError(f"safe_output must be a finite number (units of u); got {so!r}")

    def fault_samples(self, Ts: float) -> int:
        """``fault_after``, or the samples of ``FAULT_AFTER_S`` at ``Ts`` (at least 1)."""
        return self.fault_after if self.fault_after is not None else max(1, round(FAULT_AFTER_S / Ts))
