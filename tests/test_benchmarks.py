"""The benchmarks keep running, and their references stay the same step as the toolkit's.

The smoke run asserts nothing about speed (timings on a shared machine are noise): only that every
part runs and reports sane, positive, finite numbers under the expected keys. Timing targets are
reported by the full run, never enforced here.
"""

from __future__ import annotations

import ctypes
import json
import math
import os
import shutil
import subprocess
import sys
from argparse import Namespace
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
BENCH = REPO / "benchmarks"

pytestmark = pytest.mark.skipif(not (BENCH / "__main__.py").is_file(), reason="benchmarks/ is not in this checkout")


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), *filter(None, [env.get("PYTHONPATH")])])
    return env


def _positive(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    if shutil.which(os.environ.get("CC", "gcc")) is None:
        pytest.skip("no C compiler: the benchmarks build C")
    tmp = tmp_path_factory.mktemp("bench")
    out = tmp / "results.json"
    proc = subprocess.run(
        [sys.executable, "-m", "benchmarks", "--smoke", "--out", str(out), "--build", str(tmp / "build"), "--no-docs", "--json"],
        cwd=REPO, env=_env(), capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    res = json.loads(out.read_text())
    assert json.loads(proc.stdout) == res  # --json prints what it wrote
    return res


def test_smoke_c_step(smoke):
    c = smoke["c_step"]
    for v in ("generated_double", "generated_float", "hand_double", "hand_float"):
        e = c["variants"][v]
        for k in ("ns_median", "ns_p99", "ns_min", "budget_ratio"):
            assert _positive(e[k]), (v, k, e[k])
        assert e["ns_min"] <= e["ns_median"] <= e["ns_p99"]
        if "skipped" not in c["callgrind"]:
            assert _positive(e["instructions_per_step"]) and e["instructions_per_step"] < 10_000
    if shutil.which("valgrind") is None:
        assert "valgrind" in c["callgrind"]["skipped"]
    else:
        assert _positive(c["ratios"]["double"]["instructions"])
    assert "not measured" in c["worst_case"]
    # The float check must see double precision in the double build, or it checks nothing.
    assert not c["float_double_precision"]["x86_64_double_build_control"]["generated_double"]["ok"]
    assert c["float_double_precision"]["x86_64"]["generated_float"]["ok"]


def test_smoke_python_step(smoke):
    p = smoke["py_step"]
    for k in ("casadi_function", "compiled_step", "numpy"):
        assert _positive(p[k]["us_median"])
    assert p["numpy_vs_casadi_max_rel_diff"] <= 1e-12
    assert p["state_size"] == smoke["design"]["state_size"]


def test_smoke_loop(smoke):
    lp = smoke["loop"]
    for key in ("toolkit_compiled", "toolkit_vm", "hand_c", "numpy_loop", "scipy_rk45", "scipy_dop853",
                "control_one_system", "control_interconnect"):
        e = lp["methods"][key]
        if "skipped" in e:
            assert key.startswith("control") and "python-control" in e["skipped"]
            continue
        assert _positive(e["wall_s"]) and _positive(e["ratio_to_hand_c"]), (key, e)
        # Every method simulates the same loop: all agree with the reference to far below the signal.
        assert 0 <= e["max_state_deviation"] < 1e-8, (key, e["max_state_deviation"])
        assert (e["scaled_from_s"] is None) == (key in ("toolkit_compiled", "toolkit_vm", "hand_c", "toolkit_compiled_folded"))
    assert _positive(lp["methods"]["toolkit_compiled"]["compile_s"])


def test_smoke_startup_and_targets(smoke):
    s = smoke["startup"]
    assert _positive(s["design"]["design_s"]) and _positive(s["design"]["first_design_s"])
    assert _positive(s["imports"]["lqrdob_casadi"]["process_s"])
    assert s["imports"]["lqrdob_casadi"]["import_s"] >= 0
    assert _positive(s["cli_design"]["first_output_s"])
    keys = {t["key"] for t in smoke["targets"]}
    assert {"c_double_instr", "c_float_instr", "sim_vs_hand_c", "design_s", "import_s"} <= keys
    for k in ("cpu", "cores", "python", "numpy", "casadi", "gcc"):
        assert smoke["machine"][k]


def test_markdown_replaces_only_between_markers(smoke, tmp_path):
    from benchmarks.report import BEGIN, END, markdown, update_docs

    doc = tmp_path / "b.md"
    doc.write_text(f"# Title\n\nprose before\n\n{BEGIN}\nstale table\n{END}\n\nprose after\n")
    update_docs(doc, markdown(smoke))
    text = doc.read_text()
    assert text.startswith("# Title\n\nprose before\n\n") and text.endswith(f"{END}\n\nprose after\n")
    assert "stale table" not in text and "| generated, double |" in text


# --- the references are the toolkit's step -----------------------------------------------------------

@pytest.fixture(scope="module")
def design_():
    from lqrdob_casadi.model.config import load_preset
    from lqrdob_casadi.design import design

    return design(load_preset("paper"))


def test_numpy_step_matches_casadi_step(design_):
    from benchmarks.pystep import agreement
    from lqrdob_casadi.symbolic import controller_step

    assert agreement(design_.controller, controller_step(design_.controller), n=50) <= 1e-12


def test_numpy_step_matches_casadi_step_with_delay():
    import dataclasses

    from benchmarks.pystep import agreement
    from lqrdob_casadi.model.config import load_preset
    from lqrdob_casadi.design import design
    from lqrdob_casadi.symbolic import controller_step

    cfg = load_preset("paper")
    if "delay" not in {f.name for f in dataclasses.fields(cfg.loop)}:
        pytest.skip("this version has no [loop] delay")
    cfg = dataclasses.replace(cfg, loop=dataclasses.replace(cfg.loop, delay=1))
    ctrl = design(cfg).controller
    assert agreement(ctrl, controller_step(ctrl), n=50) <= 1e-12


@pytest.mark.skipif(shutil.which(os.environ.get("CC", "gcc")) is None, reason="no C compiler")
def test_hand_step_matches_casadi_step(design_, tmp_path):
    """benchmarks/c/hand_step.c with design.h computes controller_step, state and output."""
    from benchmarks.design_header import design_header
    from lqrdob_casadi.symbolic import controller_step

    (tmp_path / "design.h").write_text(design_header(design_))
    lib = tmp_path / "libhand.so"
    subprocess.run([os.environ.get("CC", "gcc"), "-std=c99", "-O2", "-shared", "-fPIC", "-DREAL=double", f"-I{tmp_path}",
                    f"-I{BENCH / 'c'}", str(BENCH / "c" / "hand_step.c"), "-o", str(lib)], check=True)
    hand = ctypes.CDLL(str(lib))
    hand.hand_step.restype = ctypes.c_double
    hand.hand_step.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_double), ctypes.c_double]
    f = controller_step(design_.controller)
    ns = f.size1_in(2)
    assert hand.hand_state_size() == ns, "the step's state changed: update benchmarks/c/hand_step.c and design_header.py"
    rng = np.random.default_rng(3)
    for _ in range(50):
        x, r, s = rng.normal(size=f.size1_in(0)), float(rng.normal()), rng.normal(size=ns)
        state = (ctypes.c_double * ns)(*s)
        xv = (ctypes.c_double * len(x))(*x)
        u_hand = hand.hand_step(ctypes.byref(state), xv, r)
        u, s_next, _, _ = (np.asarray(v, float).ravel() for v in f(x, r, s))
        assert abs(u_hand - u[0]) <= 1e-12 * max(1.0, abs(u[0]))
        np.testing.assert_allclose(np.array(state[:]), s_next, rtol=1e-12, atol=1e-12)


# --- lqrdob bench ------------------------------------------------------------------------------------

def test_lqrdob_bench_without_checkout(monkeypatch, tmp_path, capsys):
    from lqrdob_casadi.cli import bench

    monkeypatch.setattr(bench, "benchmarks_dir", lambda: tmp_path / "benchmarks")
    assert bench.run(Namespace(smoke=True, json=False, out=None)) == 2
    assert "source checkout" in capsys.readouterr().err


def test_lqrdob_bench_finds_the_checkout():
    from lqrdob_casadi.cli import bench

    assert bench.benchmarks_dir() == BENCH


def test_smoke_robust(smoke):
    r = smoke["robust"]
    for key in ("workers_1", "workers_2", "simulate_big", "no_simulate"):
        assert _positive(r[key]["wall_s"]) and _positive(r[key]["per_sample_ms"]), key
    assert _positive(r["speedup_2_workers"])
    for k in ("loop_s", "map_serial_s", "map_thread2_s"):
        assert _positive(r["map_vs_loop"][k])
    if "skipped" not in r["dask"]:
        assert r["dask"]["simulate"]["rows_identical"] and r["dask"]["no_simulate"]["rows_identical"]
