"""The one build cache (ccode.build) and the simulator's size at slow sample rates (issue 9, defect 3)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import casadi as ca
import numpy as np
import pytest

from lqrdob_casadi._build import build_library, c_compiler, compile_function
from lqrdob_casadi.analysis.simulate import UNROLL_MAX, default_substeps, rk4_function, sample_function
from lqrdob_casadi.model.config import load_preset
from lqrdob_casadi.symbolic import controller_parameters, controller_step
from lqrdob_casadi.synthesis.pipeline import design

needs_cc = pytest.mark.skipif(c_compiler() is None, reason="no C compiler")


def _c_size(f: ca.Function) -> int:
    gen = ca.CodeGenerator("f.c", {"with_header": False})
    gen.add(f)
    return len(gen.dump())


def test_the_generated_simulator_does_not_grow_with_the_substep_count():
    d = design(load_preset("paper"))
    # Ts = 0.5 s on the paper's axis asks for 849 sub-steps (the 45.8 MB unrolled file).
    assert default_substeps(d.axis, 0.5) == 849
    step = controller_step(d.controller, parametric=True)
    n_p = controller_parameters(d.controller).size
    sizes = {
        n: _c_size(sample_function(d.axis, step, 0.5, substeps=n, delay=0, noise=False, n_p=n_p))
        for n in (UNROLL_MAX + 1, 849, 100_000)
    }
    # CasADi folds in nested groups of ten calls (its mapaccum base), so the text grows with the
    # number of digits of the count, not the count: 100,000 sub-steps fit in twice the text of 17
    # (unrolled, 849 were 45.8 MB).
    assert sizes[100_000] < 2 * sizes[UNROLL_MAX + 1], sizes
    assert sizes[849] < 100_000, sizes


def test_the_folded_rk4_is_the_same_integrator_as_the_exact_solution():
    # The plant with u, d, w, F constant: x(Ts) = expm(A Ts) x0 + int expm(A s) ds B1 u, to RK4's accuracy.
    import scipy.linalg as sla

    ax = load_preset("paper").axis
    Ts, n = 0.5, 849
    S = 2 * n + 1
    x0, u = np.array([1.0, -2.0]), 0.3
    got = np.array(rk4_function(ax, Ts, n)(x0, u, np.zeros(S), np.zeros(ax.nw * S), np.zeros(S))).ravel()
    M = sla.expm(np.block([[ax.A1, ax.B1], [np.zeros((1, 3))]]) * Ts)
    want = M[:2, :2] @ x0 + M[:2, 2] * u
    # RK4 at h |lambda| = 0.02 over 849 steps: a relative error of about 2e-7 (the (h lambda)^4 law).
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-12)


@needs_cc
def test_the_simulator_and_the_sil_share_one_cache_folder(tmp_path, monkeypatch):
    monkeypatch.setenv("LQRDOB_CACHE_DIR", str(tmp_path))
    x = ca.SX.sym("x")
    built = compile_function(ca.Function("twice", [x], [2 * x]))
    assert built.path.parent.parent == tmp_path and float(built.function(3.0)) == 6.0
    assert compile_function(ca.Function("twice", [x], [2 * x])).cached


@needs_cc
def test_a_killed_build_leaves_no_cache_entry_and_the_next_build_sweeps_it(tmp_path):
    slow_cc = tmp_path / "slowcc"
    slow_cc.write_text("#!/bin/sh\nsleep 60\n")
    slow_cc.chmod(0o755)
    cache = tmp_path / "cache"
    script = textwrap.dedent(f"""
        from lqrdob_casadi._build import build_library
        build_library({{"a.c": "int a(void) {{ return 1; }}"}}, name="a", cc={str(slow_cc)!r}, cache_dir={str(cache)!r})
    """)
    proc = subprocess.Popen([sys.executable, "-c", script])
    deadline = time.monotonic() + 60
    while not any(cache.glob(".partial-*")) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert any(cache.glob(".partial-*")), "the build never started"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert [p.name for p in cache.iterdir() if not p.name.startswith(".partial-")] == []
    lib, cached = build_library({"a.c": "int a(void) { return 1; }"}, name="a", cache_dir=cache)
    assert not cached and lib.is_file()
    assert sorted(p.name for p in cache.iterdir()) == [lib.parent.name]  # the partial one is gone
    assert os.listdir(lib.parent) == [lib.name] or lib.name in os.listdir(lib.parent)


def test_a_run_in_chunks_is_the_run_in_one_piece(monkeypatch):
    # The chunked evaluation carries (x, s, u_prev, p) from chunk to chunk: the same numbers, bit for bit.
    from lqrdob_casadi.analysis import simulate as sim
    from lqrdob_casadi.model.scenario import paper_scenario

    d = design(load_preset("paper"))
    scenario = paper_scenario(duration=0.5)  # 2,501 samples: 101 blocks
    whole = sim.simulate(d.axis, d.controller, scenario, compiled=False)
    monkeypatch.setattr(sim, "CHUNK_BLOCKS", 7)  # 15 chunks, the last one partly past the end
    sim.LOOPS.clear()
    chunked = sim.simulate(d.axis, d.controller, scenario, compiled=False)
    sim.LOOPS.clear()
    np.testing.assert_array_equal(chunked.x, whole.x)
    np.testing.assert_array_equal(chunked.u, whole.u)
    np.testing.assert_array_equal(chunked.s, whole.s)
