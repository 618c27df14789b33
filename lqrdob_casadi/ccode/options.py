"""What to generate: the options of ``lqrdob codegen``, importable without CasADi."""

from __future__ import annotations

import re
from dataclasses import dataclass

from ..errors import ConfigError

__all__ = ["REALS", "VECTORS", "CodegenOptions"]

REALS = ("double", "float")
VECTORS = "vectors.csv"
_PREFIX = re.compile(r"^[a-z][a-z0-9_]{0,30}$")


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
    """

    prefix: str = "lqrdob"
    real: str = "double"
    params: bool = False

    def __post_init__(self):
        if not isinstance(self.prefix, str) or not _PREFIX.match(self.prefix) or self.prefix.endswith("_"):
            raise ConfigError(
                f"prefix must be a lower-case C identifier of at most 31 characters ([a-z][a-z0-9_]*, not "
                f"ending in '_'); got {self.prefix!r}"
            )
        if self.real not in REALS:
            raise ConfigError(f"real must be one of {list(REALS)}; got {self.real!r}")
