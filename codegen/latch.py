"""The fault latch's false-latch rate: mean time to latch against a random rejection rate (host tool).

    python codegen/latch.py [FAULT_AFTER] [TS]     # default 50 samples (10 ms) at Ts = 2e-4 s (5 kHz)

For each rate p (every sample rejected on its own with probability p), prints the mean time from an
empty bucket (``init`` or ``rearm``) until the generated step's leaky bucket latches the fault: from
the Markov chain (``lqrdob_casadi.ccode.latch.mean_samples_to_latch``) and, where it takes under a
minute, from a simulation of the bucket's rule (numpy, below: a second method, not the chain), with
its median, shortest and the trial count. codegen/README.md quotes the table;
tests/test_codegen_latch.py also checks the chain against the generated C step itself.
"""

from __future__ import annotations

import sys

import numpy as np

from lqrdob_casadi.ccode.latch import mean_samples_to_latch
from lqrdob_casadi.ccode.options import FAULT_DOWN, FAULT_UP

RATES = (1.0, 0.5, 0.2, 0.15, 0.125, 0.115, 1 / 9, 0.105, 0.1, 0.09, 0.08, 0.05, 0.01)


def simulate(p: float, fault_after: int, trials: int, rng: np.random.Generator, chunk: int = 1 << 20) -> np.ndarray:
    """Samples to the latch in each of ``trials`` runs of the bucket's rule, from empty.

    The level follows Lindley's recursion ``L_k = max(L_(k-1) + X_k, 0)`` with ``X_k = +FAULT_UP``
    (rejected, probability ``p``) or ``-FAULT_DOWN``; the fault latches at the first ``L_k >=
    fault_after * FAULT_UP``. Its closed form, ``L_k = S_k - min(-L_0, min_(j<=k) S_j)`` over the
    partial sums ``S`` of a chunk, gives a whole chunk of levels at once.
    """
    limit = fault_after * FAULT_UP
    out = np.empty(trials, dtype=np.int64)
    for t in range(trials):
        level, n = 0, 0
        while True:
            steps = np.where(rng.random(chunk) < p, FAULT_UP, -FAULT_DOWN).astype(np.int64)
            s = np.cumsum(steps)
            lev = s - np.minimum(np.minimum.accumulate(s), -level)
            hit = np.flatnonzero(lev >= limit)
            if hit.size:
                out[t] = n + int(hit[0]) + 1
                break
            level, n = int(lev[-1]), n + chunk
    return out


def _fmt_s(seconds: float) -> str:
    if seconds < 1e4:
        return f"{seconds:.4g} s"
    years = seconds / 3.156e7
    return f"{seconds:.3g} s ({years:.3g} years)" if years >= 1 else f"{seconds:.3g} s ({seconds / 86400:.3g} days)"


def main(argv) -> int:
    fault_after = int(argv[0]) if argv else 50
    Ts = float(argv[1]) if len(argv) > 1 else 2e-4
    rng = np.random.default_rng(32)
    print(f"fault_after = {fault_after}, FAULT_UP = {FAULT_UP}, FAULT_DOWN = {FAULT_DOWN}, Ts = {Ts:g} s")
    print("| rejected | mean time to latch (chain) | simulated mean, median, shortest (trials) |")
    print("|---|---|---|")
    for p in RATES:
        mean = mean_samples_to_latch(p, fault_after)
        sim = "(not simulated: too long)"
        trials = 1600 if mean < 1e5 else 100
        if mean * trials < 2e9:
            n = simulate(p, fault_after, trials, rng, chunk=int(min(1 << 20, max(1 << 10, 2 * mean))))
            se = n.std(ddof=1) / np.sqrt(trials) if trials > 1 else 0.0
            sim = f"{n.mean() * Ts:.4g} s ± {se * Ts:.2g}, {np.median(n) * Ts:.4g} s, {n.min() * Ts:.4g} s ({trials})"
        print(f"| {p:.4g} | {mean:.4g} samples = {_fmt_s(mean * Ts)} | {sim} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
