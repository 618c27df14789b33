"""A bound on every number the generated step computes, from bounds on its inputs.

The generated core is CasADi's instruction list of the step, written out one C statement per
instruction. Following the same list with magnitudes instead of values (``|a + b| <= |a| + |b|``,
``|a b| = |a| |b|``, a selection no larger than its larger branch, a comparison 0 or 1) bounds every
intermediate and every result. That is what makes the step's recovery provable: from rest (every
controller state 0) and with every input within the plausibility bound, if the bound is finite and
well below the largest real, no statement can overflow, so the sample after a restart is accepted.

It is a bound for the straight-line, libm-free code the core generator accepts; an operation it does
not know is refused, never guessed at.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import CodegenError

__all__ = ["magnitude_bound"]

_SUM = {ca.OP_ADD, ca.OP_SUB}
_SAME = {ca.OP_ASSIGN, ca.OP_NEG}
_LOGIC = {ca.OP_LT, ca.OP_LE, ca.OP_EQ, ca.OP_NE, ca.OP_NOT, ca.OP_AND, ca.OP_OR}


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
        (``inf`` where an instruction's magnitude is not bounded, e.g. a division by a variable).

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
    work = np.zeros(f.sz_w())
    worst = 0.0
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        a = f.instruction_input(k)
        if op == ca.OP_OUTPUT:
            continue
        if op == ca.OP_INPUT:
            v = ins[a[0]][a[1]]
        elif op == ca.OP_CONST:
            v = abs(float(f.instruction_constant(k)))
        elif op in _SUM:
            v = work[a[0]] + work[a[1]]
        elif op == ca.OP_MUL:
            v = work[a[0]] * work[a[1]]
        elif op == ca.OP_DIV:
            v = _divide(f, k, work[a[0]])
        elif op in _SAME:
            v = work[a[0]]
        elif op == ca.OP_TWICE:
            v = 2.0 * work[a[0]]
        elif op == ca.OP_SQ:
            v = work[a[0]] ** 2
        elif op in _LOGIC:
            v = 1.0
        elif op == ca.OP_IF_ELSE_ZERO:
            v = work[a[1]]
        else:
            raise CodegenError(
                f"{f.name()}: instruction {k} (CasADi op {op}, {_op_name(op)}) is not covered by the magnitude bound"
            )
        work[f.instruction_output(k)[0]] = v
        worst = max(worst, v)
    return float(worst)


def _divide(f: ca.Function, k: int, numerator: float) -> float:
    """``|a / c|`` for a constant divisor ``c`` (the only division a step with folded gains has)."""
    divisor = _constant_of(f, k, f.instruction_input(k)[1])
    if divisor is None or divisor == 0.0:
        return float("inf")
    return numerator / abs(divisor)


def _constant_of(f: ca.Function, k: int, register: int) -> float | None:
    """The constant last written to ``register`` before instruction ``k``, or None if it holds a variable."""
    for j in range(k - 1, -1, -1):
        if f.instruction_output(j) and f.instruction_id(j) != ca.OP_OUTPUT and f.instruction_output(j)[0] == register:
            return float(f.instruction_constant(j)) if f.instruction_id(j) == ca.OP_CONST else None
    return None


def _op_name(op: int) -> str:
    """CasADi's name of operation ``op`` (``OP_FABS`` -> ``fabs``), for the message."""
    return next((k[3:].lower() for k in dir(ca) if k.startswith("OP_") and getattr(ca, k) == op), "unknown")
