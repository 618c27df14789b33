"""A bound on every number the generated step computes, from bounds on its inputs.

The generated core is CasADi's instruction list of the step, written out one C statement per
instruction. Following the same list with intervals instead of values (``[a] + [b]``, the products of
the ends, a comparison decided where the intervals do not overlap and ``[0, 1]`` where they do, a
selection whose condition is decided taking its one branch and otherwise the hull of both, ``fmin``
and ``fmax`` as C has them, NaN included) bounds every intermediate and every result. That is what makes
the step's recovery provable: from rest (every controller state 0) and with every input within the
plausibility bound, if the bound is finite and well below the largest real, no statement can
overflow, so the sample after a restart is accepted.

Deciding a comparison is what lets a guarded division through: ``c / (D > 0 ? D : 1)`` at rest has
``D = [0, 0]``, so the guard is decided false, the divisor is ``[1, 1]`` and the quotient is bounded;
an undecided guard leaves a divisor whose interval holds 0, and the quotient is unbounded.

It is a bound for the straight-line, libm-free code the core generator accepts; an operation it does
not know is refused, never guessed at.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..errors import CodegenError

__all__ = ["magnitude_bound"]

_ANY = (-math.inf, math.inf, True)  # an interval and whether the value may be NaN


def _interval(lo: float, hi: float, nan: bool = False) -> tuple[float, float, bool]:
    """``[lo, hi]`` (NaN ends, from inf - inf or 0 inf, widen it to everything, NaN included)."""
    if math.isnan(lo) or math.isnan(hi):
        return _ANY
    return (lo, hi, nan)


def _ends(op, a, b) -> tuple[float, float, bool]:
    with np.errstate(invalid="ignore", over="ignore"):
        v = [op(x, y) for x in (a[0], a[1]) for y in (b[0], b[1])]
    if any(math.isnan(x) for x in v):
        return _ANY
    return (min(v), max(v), a[2] or b[2])


def _divide(a, b):
    if b[2] or (b[0] <= 0.0 <= b[1]):
        return _ANY  # a divisor that may be 0 (or NaN): nothing bounds the quotient
    return _ends(lambda x, y: x / y, a, b)


def _compare(op: int, a, b):
    """A comparison: decided (``[0, 0]`` or ``[1, 1]``) where the intervals settle it, else ``[0, 1]``."""
    if a[2] or b[2]:
        return (0.0, 1.0, False)  # NaN compares false: never decided true
    lo_a, hi_a, lo_b, hi_b = a[0], a[1], b[0], b[1]
    always = {
        ca.OP_LT: hi_a < lo_b,
        ca.OP_LE: hi_a <= lo_b,
        ca.OP_EQ: lo_a == hi_a == lo_b == hi_b,
        ca.OP_NE: hi_a < lo_b or hi_b < lo_a,
    }[op]
    never = {
        ca.OP_LT: lo_a >= hi_b,
        ca.OP_LE: lo_a > hi_b,
        ca.OP_EQ: hi_a < lo_b or hi_b < lo_a,
        ca.OP_NE: lo_a == hi_a == lo_b == hi_b,
    }[op]
    return (1.0, 1.0, False) if always else (0.0, 0.0, False) if never else (0.0, 1.0, False)


def _truth(a) -> bool | None:
    """A condition's value where its interval decides it: True (0 excluded), False (exactly 0), else None."""
    if a[2]:
        return None
    if a[0] > 0.0 or a[1] < 0.0:
        return True
    return False if a[0] == a[1] == 0.0 else None


def _logic(op: int, a, b):
    ta, tb = _truth(a), (_truth(b) if b is not None else None)
    if op == ca.OP_NOT:
        v = None if ta is None else not ta
    elif op == ca.OP_AND:
        v = False if (ta is False or tb is False) else (True if (ta and tb) else None)
    else:  # OP_OR
        v = True if (ta is True or tb is True) else (False if (ta is False and tb is False) else None)
    return (0.0, 1.0, False) if v is None else (float(v), float(v), False)


def _hull(a, b):
    return (min(a[0], b[0]), max(a[1], b[1]), a[2] or b[2])


def _c_extreme(pick):
    """C's ``fmax`` (``pick = max``) or ``fmin``: the extreme of the two, or the other operand where one is
    NaN, so the result is NaN only if both may be."""

    def f(a, b):
        out = (pick(a[0], b[0]), pick(a[1], b[1]), False)
        if a[2]:
            out = _hull(out, (b[0], b[1], False))
        if b[2]:
            out = _hull(out, (a[0], a[1], False))
        return (out[0], out[1], a[2] and b[2])

    return f


_fmax, _fmin = _c_extreme(max), _c_extreme(min)


def _fabs(a):
    lo, hi = abs(a[0]), abs(a[1])
    return (0.0 if a[0] <= 0.0 <= a[1] else min(lo, hi), max(lo, hi), a[2])


def _select(c, x):
    """``c ? x : 0`` (CasADi's if_else_zero): the branch the condition decides, else the hull with 0."""
    t = _truth(c)
    if t is False:
        return (0.0, 0.0, False)
    if t is True:
        return x
    return _hull(x, (0.0, 0.0, False))


def _square(a):
    lo = 0.0 if a[0] <= 0.0 <= a[1] else min(a[0] ** 2, a[1] ** 2)
    return _interval(lo, max(a[0] ** 2, a[1] ** 2), a[2])


_BINARY = {
    ca.OP_ADD: lambda a, b: _interval(a[0] + b[0], a[1] + b[1], a[2] or b[2]),
    ca.OP_SUB: lambda a, b: _interval(a[0] - b[1], a[1] - b[0], a[2] or b[2]),
    ca.OP_MUL: lambda a, b: _ends(lambda x, y: x * y, a, b),
    ca.OP_DIV: _divide,
    ca.OP_FMAX: _fmax,
    ca.OP_FMIN: _fmin,
    ca.OP_IF_ELSE_ZERO: _select,
}
_UNARY = {
    ca.OP_ASSIGN: lambda a: a,
    ca.OP_NEG: lambda a: (-a[1], -a[0], a[2]),
    ca.OP_TWICE: lambda a: _interval(2.0 * a[0], 2.0 * a[1], a[2]),
    ca.OP_SQ: _square,
    ca.OP_FABS: _fabs,
}
_COMPARE = {ca.OP_LT, ca.OP_LE, ca.OP_EQ, ca.OP_NE}
_LOGIC = {ca.OP_NOT, ca.OP_AND, ca.OP_OR}


def magnitude_bound(f: ca.Function, bounds) -> float:
    """The largest magnitude any instruction of ``f`` can produce when ``|input i| <= bounds[i]``.

    Parameters
    ----------
    f : casadi.Function
        An SX Function (the core as it is generated).
    bounds : sequence
        One entry per input of ``f``: a number for all of its entries, or an array of its size.

    Returns
    -------
    float
        An upper bound on ``|v|`` over every intermediate and result ``v`` of one evaluation
        (``inf`` where an instruction's value is not bounded, or may be NaN: a division by a
        variable whose interval holds 0, say).

    Raises
    ------
    CodegenError
        For an operation this bound does not cover.
    """
    if not f.is_a("SXFunction"):
        raise CodegenError(f"{f.name()}: the magnitude bound follows SX instructions; got a {f.class_name()}")
    ins = [np.broadcast_to(np.abs(np.asarray(b, dtype=float)), (f.nnz_in(i),)) for i, b in enumerate(bounds)]
    if len(ins) != f.n_in():
        raise CodegenError(f"{f.name()}: {f.n_in()} inputs, {len(ins)} bounds")
    work: list[tuple[float, float, bool]] = [(0.0, 0.0, False)] * f.sz_w()
    worst = 0.0
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        a = f.instruction_input(k)
        if op == ca.OP_OUTPUT:
            continue
        if op == ca.OP_INPUT:
            m = float(ins[a[0]][a[1]])
            v = (-m, m, False)
        elif op == ca.OP_CONST:
            c = float(f.instruction_constant(k))
            v = (c, c, math.isnan(c))
        elif op in _BINARY:
            v = _BINARY[op](work[a[0]], work[a[1]])
        elif op in _UNARY:
            v = _UNARY[op](work[a[0]])
        elif op in _COMPARE:
            v = _compare(op, work[a[0]], work[a[1]])
        elif op in _LOGIC:
            v = _logic(op, work[a[0]], work[a[1]] if op != ca.OP_NOT else None)
        else:
            raise CodegenError(
                f"{f.name()}: instruction {k} (CasADi op {op}, {_op_name(op)}) is not covered by the magnitude bound"
            )
        work[f.instruction_output(k)[0]] = v
        worst = max(worst, math.inf if v[2] else max(abs(v[0]), abs(v[1])))
    return float(worst)


def _op_name(op: int) -> str:
    """CasADi's name of operation ``op`` (``OP_FABS`` -> ``fabs``), for the message."""
    return next((k[3:].lower() for k in dir(ca) if k.startswith("OP_") and getattr(ca, k) == op), "unknown")
