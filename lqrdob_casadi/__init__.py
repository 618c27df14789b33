"""lqrdob-casadi: disturbance-observer-based LQR tracking control for a servo axis.

The pipeline, one folder a stage: :mod:`model` (axis, reference model, scenario, config) ->
:mod:`design` (model matching, LQR and observer LMIs, numpy-checked certificates) ->
:mod:`symbolic` (CasADi Functions) -> :mod:`analysis` (simulation, metrics, comparisons) ->
:mod:`ccode` (C code generation); :mod:`cli` is the `lqrdob` command.

Heavy imports (cvxpy, CasADi) happen in the modules that need them, not here.
"""

from importlib import metadata as _metadata

from . import errors
from .errors import *  # noqa: F403  (the exceptions are the package's public face)

try:
    __version__ = _metadata.version("lqrdob-casadi")  # one place for the version: pyproject.toml
except _metadata.PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0+unknown"

__all__ = ["__version__", *errors.__all__]
