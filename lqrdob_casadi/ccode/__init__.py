"""C code generation for the sampled loop, and the generated code back in the loop (SIL).

``generate(design, dir)`` writes ``<prefix>.h/.c``: the wrapper with, as a ``static`` function of
the same file, CasADi's code of :func:`lqrdob_casadi.symbolic.controller_step` (or of a jitter
competitor's step: ``generate(as_target(choose(config, "pid")), dir)``), rendered by Jinja2
from ``templates/controller.in.c|h`` and one context (:func:`context`), plus the golden vectors (the project's
simulator on the config's scenario); :func:`sil.compiled_step` compiles the same sources and returns
them as a ``casadi.Function`` with the signature of the step.
"""

from .generate import REALS, CodegenOptions, GeneratedCode, context, design_hash, generate, render
from .target import Target, as_target, target_of

__all__ = [
    "REALS",
    "CodegenOptions",
    "GeneratedCode",
    "Target",
    "compiled_step",
    "context",
    "as_target",
    "target_of",
    "design_hash",
    "generate",
    "render",
]


def compiled_step(design, *, real: str = "double", **kwargs):
    """See :func:`lqrdob_casadi.ccode.sil.compiled_step` (imported on first use)."""
    from .sil import compiled_step as _compiled_step

    return _compiled_step(design, real=real, **kwargs)
