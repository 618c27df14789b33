"""lqrdob-casadi: disturbance-observer-based LQR tracking control for a servo axis.

The pipeline, one folder a stage: :mod:`model` (axis, reference model, scenario, config) ->
:mod:`design` (model matching, LQR and observer LMIs, numpy-checked certificates) ->
:mod:`symbolic` (CasADi Functions) -> :mod:`analysis` (simulation, metrics, comparisons) ->
:mod:`ccode` (C code generation); :mod:`cli` is the `lqrdob` command.

The API in one import (:mod:`lqrdob_casadi.api`, ``docs/api.md``)::

    import lqrdob_casadi as lq
    cfg = lq.load_preset("paper")
    d = lq.design(cfg)
    a, run, code = lq.analyze(d), lq.simulate(d), lq.generate(d, "out")

Heavy imports (cvxpy, CasADi) happen in the modules that need them, not here.
"""

import importlib as _importlib
import sys as _sys
import types as _types

from . import errors
from ._version import __version__
from .errors import *  # noqa: F403  (the exceptions are the package's public face)

_API = ("load", "load_preset", "design", "analyze", "simulate", "generate", "competitor")
_API_TYPES = ("DesignResult", "Competitor", "Analysis", "Run", "Code", "TipTiltDesign", "TipTiltAnalysis")


class _DesignEntry:
    """``lq.design(cfg)`` is :func:`lqrdob_casadi.api.design`; ``lq.design.<name>`` the subpackage's.

    The subpackage :mod:`lqrdob_casadi.design` and the API function share the name a user guesses.
    Importing the subpackage binds it as this package's ``design`` attribute; :class:`_Package`
    keeps the function there instead, and this object forwards attribute access to the subpackage,
    so ``lqrdob_casadi.design.pipeline.Design`` and ``import lqrdob_casadi.design as m; m.design(...)`` work too.
    """

    __slots__ = ()

    def __call__(self, config, **kwargs):
        from .api import design

        return design(config, **kwargs)

    def __getattr__(self, name):
        return getattr(_importlib.import_module(f"{__name__}.design"), name)

    def __repr__(self) -> str:
        return "<function lqrdob_casadi.design(config, *, cross_check=False) -> DesignResult>"

    @property
    def __doc__(self):
        from .api import design

        return design.__doc__


design = _DesignEntry()


class _Package(_types.ModuleType):
    def __setattr__(self, name, value):
        if name == "design" and isinstance(value, _types.ModuleType):
            return  # the import system binding the subpackage: the API entry keeps the name (see above)
        super().__setattr__(name, value)


_sys.modules[__name__].__class__ = _Package


def __getattr__(name):
    # The API on first use: `import lqrdob_casadi` stays as light as the errors module.
    if name in _API or name in _API_TYPES:
        from . import api

        return getattr(api, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted([*globals(), *_API, *_API_TYPES])


__all__ = ["__version__", *errors.__all__, *_API, *_API_TYPES]
