"""The fault latch's false-latch rate: the mean time until the leaky bucket latches under random rejections.

The generated step counts rejected samples in a leaky bucket (``<prefix>_reject`` and the accepted
branch of ``<prefix>_step``): while armed, its level ``L`` is in ``0 .. LIMIT - 1`` with ``LIMIT =
fault_after * FAULT_UP``; a rejected sample sets ``L + FAULT_UP`` and latches the fault when that
reaches ``LIMIT``; an accepted one sets ``max(L - FAULT_DOWN, 0)``. With every sample rejected on its
own with probability ``p`` (a sensor whose samples fail at random, not in bursts), ``L`` is a Markov
chain on ``LIMIT`` transient states and one absorbing state (latched), and the mean number of samples
to the latch from an empty bucket is the first entry of ``t`` in ``(I - Q) t = 1``.

The system is solved by state reduction (Grassmann, Taksar and Heyman): the states are eliminated
from the top level down, and each one's exit probability is the sum of its outflows, never ``1 -
P_ii``, so no subtraction cancels. The answer keeps its relative precision where ``I - Q`` is singular
to working precision (rates well below the bucket's threshold ``FAULT_DOWN / (FAULT_UP +
FAULT_DOWN)``: 1e79 samples at 1 %), where a plain solve returns noise (tests/test_codegen_latch.py
checks it against exact rationals there). With ``FAULT_DOWN = 1`` the reduced chain stays banded (a
level only falls one step), so the cost is ``LIMIT * FAULT_UP``.
"""

from __future__ import annotations

import math

from .options import FAULT_AFTER_MAX, FAULT_DOWN, FAULT_UP


def mean_samples_to_latch(p: float, fault_after: int, up: int = FAULT_UP, down: int = FAULT_DOWN) -> float:
    """The mean number of samples, from an empty bucket (``init`` or ``rearm``), until the fault latches
    when each sample is rejected independently with probability ``p`` (``math.inf`` for ``p = 0``).

    ``fault_after`` is ``<PREFIX>_FAULT_AFTER`` (the rejections in a row that latch from empty); ``up``
    and ``down`` are ``<PREFIX>_FAULT_UP`` and ``_FAULT_DOWN`` (8 and 1 in every generated step; only
    ``down = 1`` is solved here). Multiply by ``Ts`` for seconds.
    """
    if not (isinstance(p, (int, float)) and 0.0 <= p <= 1.0):
        raise ValueError(f"p (the probability that a sample is rejected) must be in [0, 1]; got {p!r}")
    if not (isinstance(fault_after, int) and 1 <= fault_after <= FAULT_AFTER_MAX):
        raise ValueError(f"fault_after must be an integer in [1, {FAULT_AFTER_MAX}]; got {fault_after!r}")
    if not (isinstance(up, int) and up >= 1):
        raise ValueError(f"up (FAULT_UP) must be a positive integer; got {up!r}")
    if down != 1:
        raise ValueError(f"down (FAULT_DOWN) = {down!r}: only the generated step's 1 is solved")
    if p == 0.0:
        return math.inf
    limit = fault_after * up
    q = 1.0 - p
    # Level k's row, over the states not yet eliminated (all below k once the levels above are gone:
    # a level falls by one, so what a higher level passes on lands on k - 1 or k itself):
    #   absorb[k]: probability of latching from k;  down_to[k]: of moving to k - 1;  the rest stays at k.
    #   time[k]: expected samples spent per entry into k before leaving it (1 per sample, before reduction).
    # up_to[i] maps level i to the probability of jumping from i to each higher level j > i not yet
    # eliminated: j = i + up at the start; eliminating k moves i's jump to k onto k - 1, so every jump
    # stays within i + 1 .. i + up.
    absorb = [p if k + up >= limit else 0.0 for k in range(limit)]
    down_to = [q if k > 0 else 0.0 for k in range(limit)]
    time = [1.0] * limit
    up_to: list[dict[int, float]] = [{k + up: p} if k + up < limit else {} for k in range(limit)]
    for k in range(limit - 1, 0, -1):
        # Every level above k is gone, and with it every jump from k (they were to k + 1 .. k + up).
        exit_k = absorb[k] + down_to[k]  # the one other state left (k - 1) and the latch: no 1 - P_kk
        f_abs, f_down, f_time = absorb[k] / exit_k, down_to[k] / exit_k, time[k] / exit_k
        for i in range(max(0, k - up), k):  # the levels that can jump to k
            w = up_to[i].pop(k, 0.0)
            if w == 0.0:
                continue
            absorb[i] += w * f_abs
            time[i] += w * f_time
            # Through k and its step down to k - 1: a jump up for i < k - 1; for i = k - 1 a return to
            # i itself, a self-loop, which the exit sum leaves out.
            if i != k - 1:
                up_to[i][k - 1] = up_to[i].get(k - 1, 0.0) + w * f_down
    # Level 0 is left: it stays (accepted at an empty bucket, or a round trip) or it latches.
    return time[0] / absorb[0]
