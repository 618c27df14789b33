"""The CasADi-generated core: the body of ``controller_step``'s C, made embeddable.

CasADi's CodeGenerator writes the step as one static function ``casadi_f0`` wrapped in its
external-function API (``_n_in``, ``_name_in``, ``_sparsity_in``, ``_work``, reference counting,
prefix macros with ``##``). A firmware build wants none of that API, so only the body of
``casadi_f0`` is kept, and ``templates/controller.in.c`` puts it in a ``static`` function of the
wrapper's translation unit, ``<prefix>_core``, whose parameters and result fields are the Function's
own slots (:func:`slots`). The step calls it once, so the compiler inlines it: no pointer arrays,
no call, the results in registers until the wrapper's checks commit them. Five rewrites make the
body build under the strict flag set, each checked to have matched what it expects:

- the pointer tests (``arg[2]? arg[2][0] : 0``, ``if (res[0]!=0) ...``) go: the wrapper passes every
  slot;
- the slots are bound by name: ``arg[i][j]`` becomes the parameter named after input ``i``
  (``x[j]``, or ``r`` for a one-number input, passed by value), ``res[i][j]=`` the field named after
  output ``i`` of the result struct (``out->s_next[j]``, ``out->u``);
- comparisons stored in a real (``a1=(a0<a2)``) and selections on a real (``a3=(a1?a0:0)``, ``!a1``)
  become explicit ``? 1.0 : 0.0`` and ``!= 0.0`` (clang's -Wfloat-conversion, MISRA 10.3/14.4);
- constants are written in the real type (``2.0f``), so a float build has no double literal;
- ``casadi_real`` becomes ``<prefix>_real``, the wrapper's type, so both agree by construction.

Output that would break the embedded rules (work arrays, libm calls, double literals in a float
build, a construct the rewrites do not know) is refused.
"""

from __future__ import annotations

import re
import tempfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ..errors import CodegenError
from ..modes import Real

__all__ = ["CoreSource", "Slot", "generate_core", "c_literal", "slots"]

# libm functions CasADi may call for operations of the graph; the step must need none of them.
LIBM_CALLS = (
    "fmin",
    "fmax",
    "fabs",
    "sqrt",
    "exp",
    "log",
    "pow",
    "sin",
    "cos",
    "tan",
    "floor",
    "ceil",
    "copysign",
    "erf",
    "tanh",
    "sinh",
    "cosh",
    "atan2",
    "asin",
    "acos",
    "atan",
    "fmod",
    "round",
    "trunc",
    "casadi_sq",
)


@dataclass(frozen=True)
class Slot:
    """One argument or result of a CasADi Function: its index, name and number of (dense) entries."""

    index: int
    name: str
    size: int


@dataclass(frozen=True)
class CoreSource:
    """The body of the core's C function and the slots it reads and writes.

    Attributes
    ----------
    name : str
        C symbol of the evaluation function (``<prefix>_core``).
    body : str
        The statements of CasADi's ``casadi_f0``, rewritten (four-space indented): inputs read as
        ``name[j]`` (``name`` for a one-number input), results written as ``out->name[j]``
        (``out->name``).
    inputs, outputs : tuple of Slot
        From the Function's ``name_in``/``sparsity_in`` and ``name_out``/``sparsity_out``.
    sz_iw, sz_w : int
        The work arrays CasADi's code asks for (always 0: refused otherwise).
    copies : tuple of (str, str)
        Result entries the body writes as a plain copy of an input the wrapper has bounded, or of
        another result, and what they copy (``("s_next[3]", "r")``, ``("u_raw", "u")``): finite
        when that is, so the wrapper's result test need not test them again (:func:`copies`).
    """

    name: str
    body: str
    inputs: tuple[Slot, ...]
    outputs: tuple[Slot, ...]
    sz_iw: int
    sz_w: int
    copies: tuple[tuple[str, str], ...] = ()


def c_literal(v: float, real: str) -> str:
    """``v`` as a C constant of type ``real``: exact for double, correctly rounded with ``f`` for float."""
    v = float(v)
    if not np.isfinite(v):
        raise CodegenError(f"cannot write {v!r} as a C constant; only finite numbers are emitted as literals")
    text = repr(v) if real == Real.DOUBLE else str(np.float32(v))
    if not any(c in text for c in ".e"):
        text += ".0"
    return text + ("f" if real == Real.FLOAT else "")


def slots(f: ca.Function) -> tuple[tuple[Slot, ...], tuple[Slot, ...]]:
    """The Function's inputs and outputs as :class:`Slot` s; every one must be dense."""

    def one(i, name, sp):
        if sp.nnz() != sp.numel():
            raise CodegenError(
                f"{f.name()}: {name} is sparse ({sp.nnz()} of {sp.numel()}); the C API passes dense arrays"
            )
        return Slot(i, name, int(sp.nnz()))

    ins = tuple(one(i, f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in()))
    outs = tuple(one(i, f.name_out(i), f.sparsity_out(i)) for i in range(f.n_out()))
    return ins, outs


_ARG_READ = re.compile(r"arg\[(\d+)\]\? (arg\[\1\]\[\d+\]) : 0")
_RES_WRITE = re.compile(r"if \(res\[(\d+)\]!=0\) (res\[\1\]\[\d+\]=)")
_CONST_ASSIGN = re.compile(r"^(\s+a\d+=)(-?\d+\.\d*(?:e[+-]\d+)?);$", re.M)
_CMP = re.compile(r"^(\s+a\d+)=\((a\d+)(<=|<|>=|>|==|!=)(a\d+)\);$", re.M)
_SEL = re.compile(r"^(\s+a\d+)=\((a\d+)\?(a\d+):0\);$", re.M)
_NOT = re.compile(r"^(\s+a\d+)=\(!(a\d+)\);$", re.M)
# CasADi writes a square as its own inline helper, casadi_sq(a); the product is the same number (one
# rounding either way) and needs no helper. Any other use of it stays a call, which _check refuses.
_SQ = re.compile(r"^(\s+a\d+)=casadi_sq\((a\d+)\);$", re.M)
# CasADi writes 2 x as (2.*a): a double literal, which a float core must not have.
_TWICE = re.compile(r"^(\s+a\d+)=\(2\.\*(a\d+)\);$", re.M)
# CasADi's fabs, fmin and fmax helpers call libm's: written as selections with C's rules for them, NaN
# included (fmin/fmax return the other operand where one is NaN; fabs of NaN is NaN).
_FABS = re.compile(r"^(\s+a\d+)=casadi_fabs\((a\d+)\);$", re.M)
_FMINMAX = re.compile(r"^(\s+a\d+)=casadi_(fmin|fmax)\((a\d+),(a\d+)\);$", re.M)
_FLOAT_TOKEN = re.compile(r"(?<![\w.])(\d+\.\d*|\.\d+|\d+(?=[eE]))([eE][+-]?\d+)?([fF]?)(?![\w.])")


_ASSIGN = re.compile(r"^\s*(a\d+)=(.*);$")
_OUT = re.compile(r"^\s*out->(\w+(?:\[\d+\])?)=(a\d+);$")


def copies(body: str, bounded: tuple[str, ...] = ("x", "r")) -> tuple[tuple[str, str], ...]:
    """The result entries ``body`` writes as an unchanged copy of a ``bounded`` input or of an earlier result.

    Follows each local ``aNN`` through the straight-line body: it holds a copy of an input entry
    from ``aNN=x[0];`` until its next assignment, and a result's value from ``out->u=aNN;`` on. Any
    other write of a result is not a copy. Conservative: what this does not recognise is tested.
    """
    held: dict[str, str] = {}
    out = []
    ref = re.compile(rf"(?:{'|'.join(map(re.escape, bounded))})(?:\[\d+\])?")
    for ln in body.splitlines():
        m = _OUT.match(ln)
        if m:
            field, var = m.groups()
            if var in held:
                out.append((field, held[var]))
            else:
                held[var] = field
            continue
        m = _ASSIGN.match(ln)
        if m:
            var, rhs = m.groups()
            held.pop(var, None)
            if ref.fullmatch(rhs):
                held[var] = rhs
    return tuple(out)


def _body_of_f0(src: str, name: str) -> str:
    m = re.search(
        r"^static int casadi_f0\(const casadi_real\*\* arg, casadi_real\*\* res, casadi_int\* iw, "
        r"casadi_real\* w, int mem\) \{\n(.*?)\n  return 0;\n\}\n",
        src,
        re.M | re.S,
    )
    if not m:
        raise CodegenError(f"{name}: CasADi's output has no casadi_f0 of the expected form; its output format changed")
    return m.group(1)


def _bind(body: str, name: str, ins, outs) -> str:
    """``arg[i][j]`` -> the input's name, ``res[i][j]=`` -> the result field's, by the slots' names."""

    def ref(slot, j, prefix=""):
        j = int(j)
        if not 0 <= j < slot.size:
            raise CodegenError(f"{name}: entry {j} of {slot.name}[{slot.size}]; its output format changed")
        return f"{prefix}{slot.name}" if slot.size == 1 else f"{prefix}{slot.name}[{j}]"

    for s in (*ins, *outs):
        if not re.fullmatch(r"[A-Za-z_]\w*", s.name) or s.name == "out" or re.fullmatch(r"a\d+", s.name):
            raise CodegenError(f"{name}: slot name {s.name!r} cannot name a C parameter or field here")
    body = re.sub(r"\barg\[(\d+)\]\[(\d+)\]", lambda m: ref(ins[int(m.group(1))], m.group(2)), body)
    body = re.sub(r"\bres\[(\d+)\]\[(\d+)\]=", lambda m: ref(outs[int(m.group(1))], m.group(2), "out->") + "=", body)
    if re.search(r"\b(arg|res)\b", body):
        raise CodegenError(f"{name}: a use of arg/res the binding does not know; its output format changed")
    return body


def _rewrite(body: str, name: str, real: str, real_type: str, ins=(), outs=()) -> str:
    body, n_arg = _ARG_READ.subn(r"\2", body)
    body, n_res = _RES_WRITE.subn(r"\2", body)
    if n_arg + n_res == 0 or "]? arg" in body or "!=0)" in body:
        raise CodegenError(f"{name}: expected CasADi's pointer tests on arg/res; its output format changed")
    body = _bind(body, name, ins, outs)
    one, zero = c_literal(1.0, real), c_literal(0.0, real)
    body = _CMP.sub(rf"\1=((\2\3\4) ? {one} : {zero});", body)
    body = _SEL.sub(rf"\1=((\2 != {zero}) ? \3 : {zero});", body)
    body = _NOT.sub(rf"\1=((\2 == {zero}) ? {one} : {zero});", body)
    body = _SQ.sub(r"\1=(\2*\2);", body)
    body = _TWICE.sub(rf"\1=({c_literal(2.0, real)}*\2);", body)
    body = _FABS.sub(rf"\1=((\2 < {zero}) ? (-\2) : (\2+{zero}));", body)  # -0 + 0 is +0, as fabs(-0)
    body = _FMINMAX.sub(
        lambda m: (
            f"{m.group(1)}=((({m.group(3)} {'<' if m.group(2) == 'fmin' else '>'} {m.group(4)}) || "
            f"({m.group(4)} != {m.group(4)})) ? {m.group(3)} : {m.group(4)});"
        ),
        body,
    )
    body = _CONST_ASSIGN.sub(lambda m: m.group(1) + c_literal(float(m.group(2)), real) + ";", body)
    body = re.sub(r"\bcasadi_real\b", real_type, body)
    # One local per declaration: a comma-separated list is a comma in MISRA's reading (12.3).
    body = re.sub(
        rf"^  {real_type} (a\d+(?:, a\d+)*);$",
        lambda m: "\n".join(f"  {real_type} {v};" for v in m.group(1).split(", ")),
        body,
        flags=re.M,
    )
    lines = [ln for ln in body.splitlines() if not re.fullmatch(r"\s*\(void\)(iw|w|mem);", ln)]
    return "\n".join("    " + ln[2:] if ln.startswith("  ") else ln for ln in lines)


def _check(body: str, name: str, real: str) -> None:
    if re.search(r"\b(iw|w|mem)\b", body):
        raise CodegenError(
            f"{name}: the generated step uses work arrays or a memory object; the core must be stateless"
        )
    calls = sorted({c for c in LIBM_CALLS if re.search(rf"\b{c}\s*\(", body)})
    if calls:
        raise CodegenError(
            f"{name}: the generated step calls {calls}; it must need no libm (write saturation with if_else)"
        )
    for ln in body.replace("out->", "out.").splitlines():
        if ("?" in ln or "!" in ln or "<" in ln or ">" in ln) and not re.search(r"\? \S+ : \S+\);$", ln):
            raise CodegenError(f"{name}: a comparison the rewrites do not know: {ln.strip()!r}")
    if real == Real.FLOAT:
        loose = [m.group(0) for m in _FLOAT_TOKEN.finditer(body) if not m.group(3)]
        if loose:
            raise CodegenError(
                f"{name}: double literals {loose[:5]} left in the float core; they would promote to double"
            )


def generate_core(step: ca.Function, *, real: str, real_type: str) -> CoreSource:
    """Generate ``step`` (its name becomes the C symbol) as a stateless, libm-free C body.

    Parameters
    ----------
    step : casadi.Function
        An SX function such as :func:`lqrdob_casadi.symbolic.controller_step`.
    real : {"double", "float"}
        ``casadi_real`` of the generated code.
    real_type : str
        The C type name the body is written in (``<prefix>_real``).

    Raises
    ------
    CodegenError
        When CasADi's output needs work arrays, a memory object or libm, keeps a double literal in
        a float core, or no longer has the form the rewrites expect.
    """
    name = step.name()
    opts: dict[str, bool | str] = {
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
    sizes = {}
    for key in ("IW", "W"):
        m = re.search(rf"^#define {name}_SZ_{key} (\d+)$", header, re.M)
        if not m:
            raise CodegenError(f"{name}: CasADi's header has no {name}_SZ_{key}; its output format changed")
        sizes[key] = int(m.group(1))
    if sizes["IW"] or sizes["W"]:
        raise CodegenError(
            f"{name}: CasADi asks for work arrays (iw {sizes['IW']}, w {sizes['W']}); the core takes none"
        )
    ins, outs = slots(step)
    body = _rewrite(_body_of_f0(source, name), name, real, real_type, ins, outs)
    _check(body, name, real)
    return CoreSource(
        name=name, body=body, inputs=ins, outputs=outs, sz_iw=sizes["IW"], sz_w=sizes["W"], copies=copies(body)
    )
