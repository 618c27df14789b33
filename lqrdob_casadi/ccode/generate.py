"""C code for the 5 kHz loop, from the controller's one step: the stages, in order.

0. the controller as a :class:`~.target.Target`: the DOB-LQR of a Design (``symbolic.controller_step``,
   the only step with a ``--params`` layout) or a competitor of the jitter comparison (its
   ``step_function``), with its state blocks and its law in words;
1. the target's step -> a named CasADi Function ``<prefix>_core``;
2. CasADi's CodeGenerator -> the body of ``<prefix>_core`` (:mod:`.core` makes it embeddable);
3. one context dict (:func:`context`: parameter layout, delay, state names and units, slots, real
   type, prefix, limits) -> the Jinja2 templates ``templates/controller.in.c|h`` -> ``<prefix>.h`` and
   ``<prefix>.c``: the wrapper (state, input and result checks, fail-safe, flags) with the core as a
   ``static`` function of the same translation unit, which the compiler inlines into the step;
4. the golden vectors -> ``vectors.csv``: the project's simulator on the config's scenario (:mod:`.vectors`).

Output is a pure function of the design and the options: no dates, no paths, no dictionary order,
so two runs write byte-identical files. A banner in every file names the package version and a
sha256 of the context, which says when generated code is stale.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import jinja2
import numpy as np

from .._version import __version__
from ..errors import CodegenError
from .context import context as _context
from .core import CoreSource, generate_core
from .options import REALS, VECTORS, CodegenOptions
from .target import Target, as_target

# One shared default: CodegenOptions is frozen, so sharing the instance is safe.
DEFAULT_OPTIONS = CodegenOptions()

__all__ = [
    "MAX_BANK_TRIES",
    "CodegenOptions",
    "GeneratedCode",
    "REALS",
    "core_function",
    "context",
    "design_hash",
    "render",
    "render_sil",
    "generate",
    "UnboundedOutputWarning",
]

# The most copies <PREFIX>_BANK_TRIES may ask of a retuning step: written out, not looped, so every path
# of <prefix>_step_bank has a static cycle bound (codegen/m4cycles.py). Two is the default; more only
# help against publishes faster than a copy.
MAX_BANK_TRIES = 4


@functools.lru_cache(maxsize=1)
def _environment() -> jinja2.Environment:
    # StrictUndefined: a name missing from the context is an error, never an empty string in the C.
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("lqrdob_casadi.ccode", "templates"),
        undefined=jinja2.StrictUndefined,
        autoescape=False,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
    )
    env.globals["MAX_BANK_TRIES"] = MAX_BANK_TRIES
    return env


def render_template(name: str, ctx: dict, fname: str) -> str:
    """Render ``templates/<name>`` from the context; ``fname`` is the output file's name (for its banner)."""
    return _environment().get_template(name).render(ctx, fname=fname)


class UnboundedOutputWarning(UserWarning):
    """The design has no actuator limit: the generated step's output is unbounded."""


@dataclass(frozen=True, eq=False)
class GeneratedCode:
    """The generated sources, in memory (and where they were written, if they were).

    Attributes
    ----------
    files : dict
        File name -> text, the C sources and headers (not the vectors).
    design_hash : str
        sha256 of the render context: every number and switch that changes the generated step.
    options : CodegenOptions
    core : CoreSource
    step : casadi.Function
        The Function that was generated (evaluate it to compare with the C code).
    context : dict
        What the templates were rendered from (:func:`context`).
    directory : Path or None
    vectors : Path or None
    parameters : (np,) array or None
        ``controller_parameters`` of a DOB-LQR (the values behind ``<prefix>_params_default``).
    target : Target or None
        What was generated.
    """

    files: dict
    design_hash: str
    options: CodegenOptions
    core: CoreSource
    step: ca.Function
    context: dict
    directory: Path | None = None
    vectors: Path | None = None
    parameters: np.ndarray | None = None
    target: Target | None = None

    @property
    def sources(self) -> list[str]:
        """The ``.c`` files to compile."""
        return sorted(n for n in self.files if n.endswith(".c"))


def core_function(target, options: CodegenOptions) -> ca.Function:
    """The step exactly as it is generated, named ``<prefix>_core`` (``target``: see :func:`render`)."""
    return as_target(target).step(parametric=options.params, name=f"{options.prefix}_core")


def design_hash(ctx: dict) -> str:
    """sha256 over the context (the numbers as ``float.hex`` and as written, the switches, the names).

    ``r_arg``, ``u_arg`` and ``ua_arg`` follow from ``nu`` and the prefix; ``nu = 1`` is left out, so a
    one-input step hashes as it did before the context knew ``nu`` (and ``rearm_map = None``, so does every
    step but the spectrum DOB-LQR's; and without ``output_at``, every step of a whole-sample delay)."""
    skip = {"design_hash", "version", "casadi_version", "r_arg", "u_arg", "ua_arg"}
    if ctx.get("nu", 1) == 1:
        skip.add("nu")
    if ctx.get("rearm_map") is None:  # only the spectrum step has one: every other hash is as it was
        skip.add("rearm_map")
    if ctx.get("output_at") is None:  # a whole-sample delay writes no output time: its hash is as it was
        skip |= {"output_at", "output_at_text", "latency"}
    doc = {k: v for k, v in ctx.items() if k not in skip}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode("ascii")).hexdigest()


def context(design, options: CodegenOptions = DEFAULT_OPTIONS) -> dict:
    """The one dict the templates are rendered from (JSON-able; ``design_sha256`` included)."""
    target = as_target(design)
    step = core_function(target, options)
    core = generate_core(step, real=options.real, real_type=f"{options.prefix}_real")
    return _with_hash(_context(target, options, core, step))


def _with_hash(ctx: dict) -> dict:
    ctx = dict(ctx, version=__version__, casadi_version=ca.__version__)  # type: ignore[attr-defined]  # not in casadi's stubs
    ctx["design_hash"] = design_hash(ctx)
    return ctx


def render(design, options: CodegenOptions = DEFAULT_OPTIONS) -> GeneratedCode:
    """Generate the C sources in memory.

    Parameters
    ----------
    design : Design or Target
        From :func:`lqrdob_casadi.synthesis.pipeline.design` (the DOB-LQR as designed), or a competitor through
        :func:`lqrdob_casadi.ccode.target.competitor_target`.
    options : CodegenOptions

    Returns
    -------
    GeneratedCode
        ``<prefix>.h`` and ``<prefix>.c`` (the core is a ``static`` function inside ``<prefix>.c``).
    """
    target = as_target(design)
    p = options.prefix
    step = core_function(target, options)
    core = generate_core(step, real=options.real, real_type=f"{p}_real")
    ctx = _with_hash(_context(target, options, core, step))
    files = {
        f"{p}.h": render_template("controller.in.h", ctx, f"{p}.h"),
        f"{p}.c": render_template("controller.in.c", ctx, f"{p}.c"),
    }
    if options.target != "host":
        # The target's compiler flags, one line, for a build script: $(cat <prefix>.flags).
        files[f"{p}.flags"] = ctx["target_flags"] + "\n"
    return GeneratedCode(
        files=files,
        design_hash=ctx["design_hash"],
        options=options,
        core=core,
        step=step,
        context=ctx,
        parameters=target.parameters(),
        target=target,
    )


def render_sil(design, code: GeneratedCode, name: str) -> str:
    """The CasADi-ABI shim ``name(x, r, s) -> (u, s_next, d_hat, u_raw)`` around ``<prefix>_step``.

    Its interface (inputs, outputs, their names and sizes, ``casadi_int``) is read from the
    Function it stands for, the target's step without parameters, and from CasADi's own code generator.
    """
    from .context import casadi_int_type
    from .core import slots

    ins, outs = slots(as_target(design).step())
    ctx = dict(
        code.context,
        sil=name,
        sil_int=casadi_int_type(),
        sil_inputs=[s.__dict__ for s in ins],
        sil_outputs=[s.__dict__ for s in outs],
    )
    return render_template("sil.in.c", ctx, f"{name}.c")


def _write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8", newline="\n")
    os.replace(tmp, path)


def generate(design, directory, *, options: CodegenOptions = DEFAULT_OPTIONS, vectors: bool = True) -> GeneratedCode:
    """Write the C controller (and, by default, ``vectors.csv``) into ``directory``.

    Existing files of the same names are replaced; nothing else in ``directory`` is touched.

    Warns
    -----
    UnboundedOutputWarning
        When the design has no ``[loop] u_max`` (and no ``--params``, whose ``u_max`` can be set):
        nothing then bounds the output the firmware writes to its driver.
    """
    from .vectors import golden_vectors, write_vectors

    target = as_target(design)
    code = render(target, options)
    if code.context["u_max"] is None:
        warnings.warn(UNBOUNDED_MESSAGE, UnboundedOutputWarning, stacklevel=2)
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    for name, text in code.files.items():
        _write(out / name, text)
    vec = None
    if vectors:
        r, x, u = golden_vectors(target, code.step)
        if not (np.isfinite(u).all() and np.isfinite(x).all()):
            raise CodegenError(f"the closed loop of {target.name!r} diverges in its scenario; no golden vectors")
        tmp = out / (VECTORS + ".tmp")
        write_vectors(tmp, r, x, u)
        vec = out / VECTORS
        os.replace(tmp, vec)
    return GeneratedCode(
        files=code.files,
        design_hash=code.design_hash,
        options=options,
        core=code.core,
        step=code.step,
        context=code.context,
        directory=out,
        vectors=vec,
        parameters=code.parameters,
        target=target,
    )


UNBOUNDED_MESSAGE = (
    "the design has no [loop] u_max: the generated step's output is UNBOUNDED (no <PREFIX>_U_MAX, "
    "FLAG_SATURATED never set). Set [loop] u_max to the mirror driver's range (V) before this goes to hardware."
)
