"""lqrdob-casadi: disturbance-observer-based LQR tracking control for a servo axis.

The pipeline, one folder a stage: :mod:`model` (axis, reference model, scenario, config) ->
:mod:`synthesis` (model matching, LQR and observer LMIs, numpy-checked certificates) ->
:mod:`symbolic` (CasADi Functions) -> :mod:`analysis` (simulation, metrics, comparisons) ->
:mod:`ccode` (C code generation); :mod:`cli` is the `lqrdob` command.

The API in one import (:mod:`lqrdob_casadi.api`, ``docs/api.md``)::

    import lqrdob_casadi as lq
    cfg = lq.load_preset("paper")
    d = lq.design(cfg)
    a, run, code = lq.analyze(d), lq.simulate(d), lq.generate(d, "out")

Heavy imports (cvxpy, CasADi) happen in the modules that need them, not here.
"""

from . import errors
from ._version import __version__
from .errors import *  # noqa: F403  (the exceptions are the package's public face)

_API = ("load", "load_preset", "design", "analyze", "simulate", "generate", "competitor")
_API_TYPES = ("DesignResult", "Competitor", "Analysis", "Run", "Code", "TipTiltAnalysis", "TipTiltRun")


def __getattr__(name):
    # The API on first use: `import lqrdob_casadi` stays as light as the errors module.
    if name in _API or name in _API_TYPES:
        from . import api

        return getattr(api, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted([*globals(), *_API, *_API_TYPES])


__all__ = ["__version__", *errors.__all__, *_API, *_API_TYPES]
