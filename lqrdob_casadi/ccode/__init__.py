"""C code generation for the sampled loop, and the generated code back in the loop (SIL).

``generate(design, dir)`` writes ``<prefix>.h/.c`` (the wrapper, from ``templates/``) and
``<prefix>_core.c/.h`` (CasADi's code of :func:`lqrdob_casadi.symbolic.controller_step`), plus the
golden vectors; :func:`sil.compiled_step` compiles the same sources and returns them as a
``casadi.Function`` with the signature of the step.
"""

from .generate import REALS, CodegenOptions, GeneratedCode, design_hash, generate, render

__all__ = ["CodegenOptions", "GeneratedCode", "REALS", "design_hash", "generate", "render", "compiled_step"]


def compiled_step(design, *, real: str = "double", **kwargs):
    """See :func:`lqrdob_casadi.ccode.sil.compiled_step` (imported on first use)."""
    from .sil import compiled_step as _compiled_step

    return _compiled_step(design, real=real, **kwargs)
