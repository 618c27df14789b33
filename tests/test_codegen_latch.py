"""The fault latch's false-latch rate (issue 32, item 8): the Markov chain against independent sources.

``ccode.latch.mean_samples_to_latch`` solves the bucket's chain by state reduction. It is checked
against closed forms (every sample rejected; a one-rejection bucket; a bucket that rises by one, a
birth-death chain), against a plain linear solve where that is well conditioned and exact rationals
(``fractions``) where it is not, against a simulation of the bucket's rule (``codegen/latch.py``,
Lindley's recursion in numpy), and against the generated C step itself run under random rejections
(``tests/c/latch_rate.c``): the chain must be the C's behaviour, not only its own model's.
"""

from __future__ import annotations

import itertools
import math
import shutil
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from codegen_support import STRICT_C, U_MAX, design_of, run

from lqrdob_casadi.ccode import CodegenOptions, generate
from lqrdob_casadi.ccode.latch import mean_samples_to_latch

from conftest import load_script

REPO = Path(__file__).resolve().parents[1]
HARNESS = Path(__file__).parent / "c" / "latch_rate.c"


def _script():
    return load_script(REPO / "codegen" / "latch.py")


def _dense(p, fault_after, up=8):
    """(I - Q) t = 1 by numpy's LU: fine where the mean is far below 1/eps samples."""
    n = fault_after * up
    Q = np.zeros((n, n))
    for k in range(n):
        if k + up < n:
            Q[k, k + up] += p
        Q[k, max(k - 1, 0)] += 1 - p
    return float(np.linalg.solve(np.eye(n) - Q, np.ones(n))[0])


def _exact(p, fault_after, up=8):
    """(I - Q) t = 1 in exact rationals (``fractions``): Gaussian elimination on the band (a level
    falls by one and rises by ``up``, so nothing outside it fills in), then back substitution. The
    probability is the float ``p`` itself, so the only rounding is the reduction's own."""
    n, pf = fault_after * up, Fraction(p)
    w = up + 2
    A = [[Fraction(0)] * n for _ in range(n)]
    for k in range(n):
        A[k][k] += 1
        if k + up < n:
            A[k][k + up] -= pf
        A[k][max(k - 1, 0)] -= 1 - pf
    b = [Fraction(1)] * n
    for c in range(n):
        for r in range(c + 1, min(n, c + w)):
            if A[r][c]:
                f = A[r][c] / A[c][c]
                for j in range(c, min(n, c + w)):
                    A[r][j] -= f * A[c][j]
                b[r] -= f * b[c]
    x = [Fraction(0)] * n
    for c in range(n - 1, -1, -1):
        x[c] = (b[c] - sum(A[c][j] * x[j] for j in range(c + 1, min(n, c + w)))) / A[c][c]
    return x[0]


def _birth_death(p, n):
    """Up by one with p, down by one with q (0 stays), absorbed on reaching n: the time to climb from k
    to k + 1 is m_k = 1/p + (q/p) m_(k-1), m_0 = 1/p, and the mean is their sum."""
    q, m, total = 1 - p, 0.0, 0.0
    for k in range(n):
        m = 1 / p + (q / p) * m if k else 1 / p
        total += m
    return total


def test_closed_forms():
    for n in (1, 3, 50, 500):
        assert mean_samples_to_latch(1.0, n) == n  # every sample rejected: n in a row latch from empty
    for p in (1.0, 0.5, 0.1, 1e-3):
        assert mean_samples_to_latch(p, 1) == pytest.approx(1 / p, rel=1e-14)  # the first rejection latches
    for p in (0.9, 0.5, 0.3, 0.1):
        for n in (1, 2, 7, 40):
            assert mean_samples_to_latch(p, n, up=1) == pytest.approx(_birth_death(p, n), rel=1e-12), (p, n)
    assert mean_samples_to_latch(0.0, 50) == math.inf


def test_a_plain_solve_agrees_where_it_is_well_conditioned_and_the_reduction_stays_exact_below():
    for p in (0.9, 0.5, 0.3, 0.2, 0.15, 0.12, 0.11, 0.1):
        assert mean_samples_to_latch(p, 50) == pytest.approx(_dense(p, 50), rel=1e-8), p
    for p in (0.5, 0.2, 0.13):
        assert mean_samples_to_latch(p, 7) == pytest.approx(_dense(p, 7), rel=1e-12), p
    # Below 1 in 9 the mean grows about geometrically as p falls: finite, positive and monotone where
    # the plain solve has lost every digit (it returns a negative number at p = 0.05).
    means = [mean_samples_to_latch(p, 50) for p in (0.1, 0.09, 0.08, 0.05, 0.01, 1e-3)]
    assert all(math.isfinite(m) and m > 0 for m in means)
    assert all(a < b for a, b in itertools.pairwise(means))


def test_exact_rationals_agree_to_the_last_bits_where_the_plain_solve_has_lost_them():
    # Means of 7e4 to 2.5e24 samples: the plain LU solve is off by 1e-4 at p = 0.02 and by 7 orders of
    # magnitude at p = 0.01; state reduction keeps float precision.
    for p, n in ((0.05, 6), (0.02, 10), (0.01, 15), (0.1, 20)):
        exact = _exact(p, n)
        got = mean_samples_to_latch(p, n)
        assert abs(Fraction(got) - exact) <= 1e-14 * exact, (p, n, got, float(exact))
    assert abs(_dense(0.01, 15) / float(_exact(0.01, 15)) - 1) > 0.5  # so the comparison has teeth


def test_bad_arguments_are_refused_naming_them():
    for bad in (-0.1, 1.5, math.nan):
        with pytest.raises(ValueError, match=r"^p \(the probability"):
            mean_samples_to_latch(bad, 50)
    with pytest.raises(ValueError, match=r"^fault_after must be"):
        mean_samples_to_latch(0.1, 0)
    with pytest.raises(ValueError, match=r"^down \(FAULT_DOWN\)"):
        mean_samples_to_latch(0.1, 50, down=2)


@pytest.mark.parametrize("p", [0.3, 0.15, 0.12])
def test_the_simulated_bucket_rule_has_the_chains_mean(p):
    n = _script().simulate(p, 50, 400, np.random.default_rng(8), chunk=1 << 14)
    want = mean_samples_to_latch(p, 50)
    se = n.std(ddof=1) / math.sqrt(n.size)
    assert abs(n.mean() - want) < 4 * se, (n.mean(), want, se)


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is needed")
def test_the_generated_c_step_latches_after_the_chains_mean(tmp_path):
    # The default build (50 samples = 10 ms at 5 kHz), its own bucket under random NaN samples.
    gen = tmp_path / "gen"
    generate(design_of(U_MAX, 0), gen, options=CodegenOptions(), vectors=False)
    exe = tmp_path / "latch_rate"
    run(["gcc", *STRICT_C, "-I", gen, HARNESS, gen / "lqrdob.c", "-lm", "-o", exe])
    for p, trials in ((1.0, 5), (0.5, 400), (0.2, 400), (0.13, 400), (0.12, 300)):
        n = np.array([int(v) for v in run([exe, p, trials, 32], timeout=120).stdout.split()])
        assert n.size == trials and np.all(n > 0)
        want = mean_samples_to_latch(p, 50)
        if p == 1.0:
            assert np.all(n == 50)
            continue
        se = n.std(ddof=1) / math.sqrt(trials)
        assert abs(n.mean() - want) < 4 * se, (p, n.mean(), want, se)
        print(f"p = {p}: C mean {n.mean():.1f} ± {se:.1f} samples, chain {want:.1f}")
