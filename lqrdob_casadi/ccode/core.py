"""The CasADi-generated core: ``controller_step`` through CasADi's CodeGenerator, made embeddable.

CasADi writes a C file and header for the step. Two things in that output keep it from building
with ``-Wall -Wextra -Werror`` (and, for ``float``, with ``-Wfloat-conversion``): unused function
parameters (``iw``, ``w``, ``mem``) and floating constants written as ``double`` literals. A third
costs the 5 kHz step its time: every read and write tests its pointer (``arg[2]? arg[2][0] : 0``,
``if (res[0]!=0) ...``) because a CasADi Function may be called with outputs left out. The wrapper
always passes every pointer (the core is internal to ``<prefix>.c``), so those tests are dropped:
they were 37 of the double step's 233 instructions (``python -m benchmarks``, docs/benchmarks.md).
This module applies exactly those rewrites, each checked to have matched what it expects, and then
refuses output that would break the embedded rules (a memory object, libm calls, double literals
left in a float build). Nothing else in CasADi's output is touched.
"""

from __future__ import annotations

import re
import tempfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ..errors import CodegenError

__all__ = ["CoreSource", "generate_core", "c_literal"]

# libm functions CasADi may call for operations of the graph; the step must need none of them.
LIBM_CALLS = ("fmin", "fmax", "fabs", "sqrt", "exp", "log", "pow", "sin", "cos", "tan", "floor", "ceil", "copysign",
              "erf", "tanh", "sinh", "cosh", "atan2", "asin", "acos", "atan", "fmod", "round", "trunc", "casadi_sq")


@dataclass(frozen=True)
class CoreSource:
    """The core's C source and header, and the work sizes of its evaluation function.

    Attributes
    ----------
    name : str
        C symbol of the evaluation function (``<prefix>_core``).
    source, header : str
        File texts, without our banner.
    sz_arg, sz_res, sz_iw, sz_w : int
        Lengths of the work arrays the caller passes: what the generated ``<name>_work`` reports
        (``<name>_SZ_*`` in the header). These are the generated code's own sizes; the virtual
        machine's ``Function.sz_w()`` is larger because the generated code keeps its intermediates
        in local scalars on the stack instead.
    """

    name: str
    source: str
    header: str
    sz_arg: int
    sz_res: int
    sz_iw: int
    sz_w: int


def c_literal(v: float, real: str) -> str:
    """``v`` as a C constant of type ``real``: exact for double, correctly rounded with ``f`` for float."""
    v = float(v)
    if not np.isfinite(v):
        raise CodegenError(f"cannot write {v!r} as a C constant; only finite numbers are emitted as literals")
    if real == "double":
        text = repr(v)
    else:
        text = str(np.float32(v))
    if not any(c in text for c in ".e"):
        text += ".0"
    return text + ("f" if real == "float" else "")


_FUNC_DEF = re.compile(r"^(?:static\s+)?[A-Za-z_][\w \*]*?\b(\w+)\(([^)]*)\)\s*\{\s*$", re.M)
_CONST_ASSIGN = re.compile(r"^(\s+a\d+=)(-?\d+\.\d*(?:e[+-]\d+)?);$", re.M)
_FLOAT_TOKEN = re.compile(r"(?<![\w.])(\d+\.\d*|\.\d+|\d+(?=[eE]))([eE][+-]?\d+)?([fF]?)(?![\w.])")


def _silence_unused_parameters(src: str) -> tuple[str, int]:
    """Insert ``(void)p;`` for every named parameter a function body never mentions."""
    out, pos, count = [], 0, 0
    for m in _FUNC_DEF.finditer(src):
        end = src.find("\n}\n", m.end())
        if end < 0:
            raise CodegenError(f"unexpected CasADi output: the body of {m.group(1)}() has no closing brace")
        body = src[m.end() : end]
        unused = []
        for decl in m.group(2).split(","):
            names = re.findall(r"\w+", decl)
            if not names or names == ["void"]:
                continue
            if not re.search(rf"\b{names[-1]}\b", body):
                unused.append(names[-1])
        out.append(src[pos : m.end()])
        if unused:
            out.append("\n" + "".join(f"  (void){n};\n" for n in unused))
            out[-1] = out[-1].rstrip("\n")
            count += len(unused)
        pos = m.end()
    out.append(src[pos:])
    return "".join(out), count


def _function_bodies(src: str) -> str:
    """The indented lines (function bodies and initialisers) of a CasADi file, where code lives."""
    return "\n".join(line for line in src.splitlines() if line[:1].isspace())


_ARG_READ = re.compile(r"arg\[(\d+)\]\? (arg\[\1\]\[\d+\]) : 0")
_RES_WRITE = re.compile(r"if \(res\[(\d+)\]!=0\) (res\[\1\]\[\d+\]=)")


def _drop_pointer_tests(src: str) -> tuple[str, int]:
    """``arg[i]? arg[i][j] : 0`` -> ``arg[i][j]`` and ``if (res[i]!=0) res[i][j]=`` -> ``res[i][j]=``."""
    src, n_arg = _ARG_READ.subn(r"\2", src)
    src, n_res = _RES_WRITE.subn(r"\2", src)
    return src, n_arg + n_res


def _type_constants(src: str, real: str) -> tuple[str, int]:
    """Rewrite CasADi's constant assignments ``aN=1.5e+00;`` as constants of type ``real``."""
    return _CONST_ASSIGN.subn(lambda m: m.group(1) + c_literal(float(m.group(2)), real) + ";", src)


def _check(src: str, name: str, real: str) -> None:
    if "_alloc_mem" in src or "casadi_mem" in src:
        raise CodegenError(f"{name}: CasADi generated a memory object; the embedded core must be stateless")
    body = _function_bodies(src)
    calls = sorted({c for c in LIBM_CALLS if re.search(rf"\b{c}\s*\(", body)})
    if calls:
        raise CodegenError(f"{name}: the generated step calls {calls}; it must need no libm (write saturation with if_else)")
    if real == "float":
        loose = [m.group(0) for m in _FLOAT_TOKEN.finditer(body) if not m.group(3)]
        if loose:
            raise CodegenError(f"{name}: double literals {loose[:5]} left in the float core; they would promote to double")


def generate_core(step: ca.Function, *, real: str) -> CoreSource:
    """Generate ``step`` (its name becomes the C symbol) as a stateless, libm-free C core.

    Parameters
    ----------
    step : casadi.Function
        An SX function such as :func:`lqrdob_casadi.symbolic.controller_step`.
    real : {"double", "float"}
        ``casadi_real`` of the generated code.

    Raises
    ------
    CodegenError
        When CasADi's output needs a memory object or libm, keeps a double literal in a float
        core, or no longer has the form the rewrites expect.
    """
    name = step.name()
    opts = {
        "with_header": True,
        "casadi_real": real,
        "casadi_int": "int",
        "prefix": name,
        "verbose": False,
        "with_export": False,
        "include_math": False,
        "main": False,
        "mex": False,
    }
    cg = ca.CodeGenerator(f"{name}.c", opts)
    cg.add(step)
    with tempfile.TemporaryDirectory(prefix="lqrdob-core-") as tmp:
        cg.generate(str(Path(tmp)) + "/")
        source = Path(tmp, f"{name}.c").read_text(encoding="utf-8")
        header = Path(tmp, f"{name}.h").read_text(encoding="utf-8")
    source, n_void = _silence_unused_parameters(source)
    if n_void == 0:
        raise CodegenError(f"{name}: expected CasADi's unused work-array parameters; its output format changed")
    source, n_ptr = _drop_pointer_tests(source)
    if n_ptr == 0 or "!=0)" in _function_bodies(source) or "]? arg" in source:
        raise CodegenError(f"{name}: expected CasADi's pointer tests on arg/res; its output format changed")
    if real == "float":
        # Whatever this misses, _check finds: no double literal survives into a float core.
        source, _ = _type_constants(source, real)
    _check(source, name, real)
    sizes = {}
    for key in ("ARG", "RES", "IW", "W"):
        m = re.search(rf"^#define {name}_SZ_{key} (\d+)$", header, re.M)
        if not m:
            raise CodegenError(f"{name}: CasADi's header has no {name}_SZ_{key}; its output format changed")
        sizes[key] = int(m.group(1))
    return CoreSource(name=name, source=source, header=header,
                      sz_arg=sizes["ARG"], sz_res=sizes["RES"], sz_iw=sizes["IW"], sz_w=sizes["W"])
