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
import re
import shutil
import subprocess
import sys
from argparse import Namespace
from pathlib import Path

import numpy as np
import pytest

from conftest import requires_cc, with_loop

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
def smoke_run(tmp_path_factory):
    """One smoke run through the installed ``lqrdob bench`` (``python -m benchmarks`` beneath it)."""
    if shutil.which(os.environ.get("CC", "gcc")) is None:
        pytest.skip("no C compiler: the benchmarks build C")
    lqrdob = shutil.which("lqrdob", path=str(Path(sys.executable).parent))
    if lqrdob is None:
        pytest.skip("the lqrdob script is not installed")
    tmp = tmp_path_factory.mktemp("bench")
    out = tmp / "results.json"
    proc = subprocess.run(
        [lqrdob, "bench", "--smoke", "--out", str(out), "--build", str(tmp / "build"), "--json"],
        cwd=tmp,
        env=_env(),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    res = json.loads(out.read_text())
    assert json.loads(proc.stdout) == res  # --json prints what it wrote
    return res, proc.stderr


@pytest.fixture(scope="module")
def smoke(smoke_run):
    return smoke_run[0]


def test_smoke_stderr_has_progress_and_no_raw_python_warning(smoke_run):
    err = smoke_run[1]
    # Python's own warning format: "path.py:123: SomeWarning: message" and the source line under it.
    assert not re.search(r"\.py:\d+: \w*Warning", err), err
    assert "warnings.warn" not in err, err
    done = [int(p) for p in re.findall(r"^\[bench\] (\d+) % \(", err, re.M)]
    assert done == sorted(done) and done[-1] == 100 and len(done) >= 5, err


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
    for key in (
        "toolkit_compiled",
        "toolkit_vm",
        "hand_c",
        "numpy_loop",
        "scipy_rk45",
        "scipy_dop853",
        "control_one_system",
        "control_interconnect",
    ):
        e = lp["methods"][key]
        if "skipped" in e:
            assert key.startswith("control") and "python-control" in e["skipped"]
            continue
        assert _positive(e["wall_s"]) and _positive(e["ratio_to_hand_c"]), (key, e)
        # Every method simulates the same loop: all agree with the reference to far below the signal.
        assert 0 <= e["max_state_deviation"] < 1e-8, (key, e["max_state_deviation"])
        assert (e["scaled_from_s"] is None) == (
            key in ("toolkit_compiled", "toolkit_vm", "hand_c", "toolkit_compiled_folded")
        )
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


@pytest.fixture
def design_(paper_design):
    return paper_design


def test_numpy_step_matches_casadi_step(design_):
    from benchmarks.pystep import agreement
    from lqrdob_casadi.symbolic import controller_step

    assert agreement(design_.controller, controller_step(design_.controller), n=50) <= 1e-12


def test_numpy_step_matches_casadi_step_with_delay(delayed_design):
    from benchmarks.pystep import agreement
    from lqrdob_casadi.symbolic import controller_step

    ctrl = delayed_design.controller
    assert agreement(ctrl, controller_step(ctrl), n=50) <= 1e-12


def test_numpy_step_matches_casadi_step_with_the_configs_actuator_limit(paper_design):
    # [loop] u_max reaches the benchmarks' numpy step through the design's controller.
    from benchmarks.numpy_impl import NumpyStep
    from benchmarks.pystep import agreement
    from lqrdob_casadi.symbolic import controller_step
    from lqrdob_casadi.synthesis.pipeline import design

    ctrl = design(with_loop(paper_design.config, u_max=0.05)).controller
    f, ref = controller_step(ctrl), NumpyStep(ctrl)
    assert agreement(ctrl, f, n=50) <= 1e-12
    x, s = 10 * np.ones(ctrl.nx), np.zeros(ctrl.ns)
    u, _, _, u_raw = (float(np.asarray(v).ravel()[0]) for v in f(x, 1.0, s))
    assert abs(u_raw) > 0.05 and abs(u) == 0.05  # the limit is active here
    assert float(ref(x, 1.0, s)[0]) == u


@requires_cc
def test_hand_step_matches_casadi_step(design_, tmp_path):
    """benchmarks/c/hand_step.c with design.h computes controller_step, state and output."""
    from benchmarks.design_header import design_header
    from lqrdob_casadi.symbolic import controller_step

    (tmp_path / "design.h").write_text(design_header(design_))
    lib = tmp_path / "libhand.so"
    subprocess.run(
        [
            os.environ.get("CC", "gcc"),
            "-std=c99",
            "-O2",
            "-shared",
            "-fPIC",
            "-DREAL=double",
            f"-I{tmp_path}",
            f"-I{BENCH / 'c'}",
            str(BENCH / "c" / "hand_step.c"),
            "-o",
            str(lib),
        ],
        check=True,
    )
    hand = ctypes.CDLL(str(lib))
    hand.hand_step.restype = ctypes.c_double
    hand.hand_step.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_double), ctypes.c_double]
    f = controller_step(design_.controller)
    ns = f.size1_in(2)
    assert hand.hand_state_size() == ns, (
        "the step's state changed: update benchmarks/c/hand_step.c and design_header.py"
    )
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


# --- the same-contract hand-written step is the generated step ---------------------------------------

_CONTRACT_SHIM = r"""
#include "lqrdob.h"
#include "hand_contract.h"
static lqrdob_state g;
static hand_contract_state h;
void both_init(void) { lqrdob_init(&g); hand_contract_init(&h); }
unsigned gen_step(const double *x, double r, double *u) { return lqrdob_step(&g, x, r, u); }
unsigned hc_step(const double *x, double r, double *u) { return hand_contract_step(&h, x, r, u); }
double gen_d_hat(void) { return lqrdob_d_hat(&g); }
double hc_d_hat(void) { return hand_contract_d_hat(&h); }
/* The counters and the flags: n_rejected, fault_level (the leaky bucket), flags. */
void gen_counts(unsigned *o) { o[0] = g.n_rejected; o[1] = g.fault_level; o[2] = g.flags; }
void hc_counts(unsigned *o) { o[0] = h.n_rejected; o[1] = h.fault_level; o[2] = h.flags; }
/* What the step committed: e_r, sigma, r_prev, held u, d_hat, u_raw. */
void gen_state(double *o) { int i; for (i = 0; i < 4; ++i) o[i] = g.s[i]; o[4] = g.u; o[5] = g.d_hat; o[6] = g.u_raw; }
void hc_state(double *o) { int i; for (i = 0; i < 4; ++i) o[i] = h.s[i]; o[4] = h.u; o[5] = h.d_hat; o[6] = h.u_raw; }
/* A state near the largest double: the next step overflows from plausible inputs. */
void poison(double v) { g.s[0] = v; }
/* Both steps from the same state: the observer integrates its input open-loop here (x is recorded,
   not fed back), so two independent runs would drift apart by their summed rounding. */
void sync(void)
{
    int i;
    for (i = 0; i < 4; ++i) h.s[i] = g.s[i];
    h.u = g.u; h.d_hat = g.d_hat; h.u_raw = g.u_raw;
}
"""

# codegen/README.md's table of what a sample does (the flags are lqrdob.h's, 1 2 4 16).
SATURATED, REJECTED_INPUT, REJECTED_RESULT, FAULT = 1, 2, 4, 16


@pytest.mark.skipif(shutil.which(os.environ.get("CC", "gcc")) is None, reason="no C compiler")
@pytest.mark.parametrize("u_max", [None, 5.0])
def test_contract_step_matches_generated_step(design_, u_max, tmp_path):
    """benchmarks/c/hand_contract.c and the generated lqrdob_step, C against C: the same u, state,
    flags, held output and counters on a stretch of the golden loop with NaN, Inf, implausible and
    overflowing samples, a burst that latches the fault, and random (x, r); with an actuator limit,
    the random rows saturate. The expected flags and counters follow the README's table."""
    import dataclasses

    from benchmarks.design_header import design_header
    from lqrdob_casadi.model.config import load_preset
    from lqrdob_casadi.synthesis.pipeline import design

    if u_max is not None:
        cfg = load_preset("paper")
        design_ = design(dataclasses.replace(cfg, loop=dataclasses.replace(cfg.loop, u_max=u_max)))
    from lqrdob_casadi.ccode import CodegenOptions, generate
    from lqrdob_casadi.ccode.vectors import golden_vectors
    from lqrdob_casadi.model.scenario import paper_scenario

    opts = CodegenOptions(real="double")
    fault_after = opts.fault_samples(design_.controller.Ts)
    # The default bound on each |x_i|: what the plant reaches (codegen/README.md), as the header has it.
    from lqrdob_casadi.ccode.plausible import x_bounds
    from lqrdob_casadi.ccode.target import as_target

    x_max = np.array(x_bounds(as_target(design_), opts))
    code = generate(design_, tmp_path / "gen", options=opts, vectors=False)
    (tmp_path / "design.h").write_text(design_header(design_))
    (tmp_path / "shim.c").write_text(_CONTRACT_SHIM)
    lib = tmp_path / "libboth.so"
    gen = tmp_path / "gen"
    subprocess.run(
        [
            os.environ.get("CC", "gcc"),
            "-std=c99",
            "-O2",
            "-shared",
            "-fPIC",
            "-DREAL=double",
            f"-I{gen}",
            f"-I{tmp_path}",
            f"-I{BENCH / 'c'}",
            str(tmp_path / "shim.c"),
            str(gen / "lqrdob.c"),
            str(BENCH / "c" / "hand_contract.c"),
            "-o",
            str(lib),
        ],
        check=True,
    )
    c = ctypes.CDLL(str(lib))
    dbl = ctypes.c_double
    for f in ("gen_step", "hc_step"):
        getattr(c, f).argtypes = [ctypes.POINTER(dbl), dbl, ctypes.POINTER(dbl)]
        getattr(c, f).restype = ctypes.c_uint
    for f in ("gen_d_hat", "hc_d_hat"):
        getattr(c, f).restype = dbl

    r, x, u = golden_vectors(design_, code.step, scenario=paper_scenario(duration=1.0))
    rng = np.random.default_rng(14)
    xs = np.vstack([x, rng.normal(scale=0.3, size=(500, 2))])
    rs = np.concatenate([r, rng.normal(size=500)])
    # Faults the contract handles: NaN, Inf and implausible inputs (rejected input), a state whose
    # step overflows (rejected result, restart at rest), a burst of NaN longer than fault_after
    # (FAULT latched until init); the stretch continues after each.
    xs[100, 0], rs[2000], xs[2500, 1] = np.nan, np.inf, 2e6  # 2e6 > the default bounds
    poison_at, burst, init_at = 3000, range(3500, 3500 + fault_after + 10), 3600
    xs[burst, 0] = np.nan
    c.both_init()
    ug, uh = dbl(), dbl()
    scale = float(np.max(np.abs(u)))
    # The README's leaky bucket: +8 a rejection, -1 an accepted sample, latched at 8 fault_after.
    up, down, limit = 8, 1, 8 * fault_after
    worst, flags_seen, n_rejected, level, latched = 0.0, set(), 0, 0, False
    sg, sh, cg, ch = (dbl * 7)(), (dbl * 7)(), (ctypes.c_uint * 3)(), (ctypes.c_uint * 3)()
    for k in range(len(rs)):
        if k == init_at:
            c.both_init()
            n_rejected, level, latched = 0, 0, False
        if k == poison_at:
            c.poison(dbl(1e308))
        xv = (dbl * 2)(*xs[k])
        c.sync()
        fg = c.gen_step(xv, float(rs[k]), ctypes.byref(ug))
        fh = c.hc_step(xv, float(rs[k]), ctypes.byref(uh))
        # The flags the README's table gives for this sample.
        if latched:
            want = FAULT
        elif not (np.all(np.abs(xs[k]) <= x_max) and abs(rs[k]) <= 1e6):
            want = REJECTED_INPUT
        elif k == poison_at:
            want = REJECTED_RESULT
        else:
            want = None  # accepted: 0 or SATURATED
        if want in (REJECTED_INPUT, REJECTED_RESULT):
            n_rejected, level = n_rejected + 1, min(level + up, limit)
            latched = level >= limit
            want |= FAULT if latched else 0
        elif want is None:
            level = max(level - down, 0)
        assert fg == fh, (k, fg, fh)
        assert fg == want if want is not None else fg in (0, SATURATED), (k, fg, want)
        c.gen_counts(cg)
        c.hc_counts(ch)
        assert list(cg) == list(ch) == [n_rejected, level, fg], (k, list(cg), list(ch))
        if fg & (FAULT | REJECTED_RESULT):
            assert ug.value == uh.value == 0.0, k
        flags_seen.add(fg)
        worst = max(worst, abs(ug.value - uh.value) / max(scale, abs(ug.value)))
        assert abs(c.gen_d_hat() - c.hc_d_hat()) <= 1e-12 * max(1.0, abs(c.gen_d_hat())), k
        c.gen_state(sg)
        c.hc_state(sh)
        np.testing.assert_allclose(sh[:], sg[:], rtol=1e-12, atol=1e-12 * scale, err_msg=f"sample {k}")
        if k == poison_at:
            assert list(sg) == [0.0] * 7, sg[:]  # restarted at rest
    assert worst <= 1e-12, worst
    expected = {0, REJECTED_INPUT, REJECTED_RESULT, REJECTED_INPUT | FAULT, FAULT}
    assert flags_seen == (expected if u_max is None else expected | {SATURATED}), flags_seen


def test_smoke_contract_step(smoke):
    c = smoke["c_step"]
    for real in ("double", "float"):
        e = c["variants"][f"contract_{real}"]
        assert _positive(e["ns_median"]), e
        if "skipped" not in c["callgrind"]:
            # The contract costs instructions on top of the bare step; the generated step does that work too.
            assert c["variants"][f"hand_{real}"]["instructions_per_step"] < e["instructions_per_step"]
            assert _positive(c["ratios"][real]["instructions_vs_contract"])
    assert c["float_double_precision"]["x86_64"]["contract_float"]["ok"]


def test_smoke_m4_cycles(smoke):
    m4 = smoke["c_step"]["m4_cycles"]
    if "skipped" in m4:
        assert "not installed" in m4["skipped"]
        pytest.skip(m4["skipped"])
    for mode in ("fp_contract_off", "fp_contract_fast"):
        for who in ("generated", "hand_contract"):
            common = m4[mode][who]["cases"]["common"]
            assert common["path_as_named"] and 0 < common["cycles_lo"] <= common["cycles_hi"]
        assert _positive(m4[mode]["ratio"]["common"]["lo"])
    keys = {t["key"] for t in smoke["targets"]}
    assert "m4_cycles_vs_contract" in keys


def test_smoke_robust(smoke):
    r = smoke["robust"]
    for key in ("workers_1", "workers_2", "simulate_big", "no_simulate"):
        assert _positive(r[key]["wall_s"]) and _positive(r[key]["per_sample_ms"]), key
    assert _positive(r["speedup_2_workers"])
    hand = r["hand_c"]  # the hand-written loop's bound, from the same run
    assert _positive(hand["per_plant_s"]) and hand["bound_s"] == hand["per_plant_s"] * hand["plants"] / 2
    assert r["simulate_big_over_hand_c"] == r["simulate_big"]["wall_s"] / hand["bound_s"]
    for k in ("loop_s", "map_serial_s", "map_thread2_s"):
        assert _positive(r["map_vs_loop"][k])
    if "skipped" not in r["dask"]:
        assert r["dask"]["simulate"]["rows_identical"] and r["dask"]["no_simulate"]["rows_identical"]


# --- the mirror family (benchmarks/mirror_grid.py) ------------------------------------------------------


def test_smoke_mirror_grid(smoke):
    g = smoke["mirror_grid"]
    rows = g["rows"]
    assert g["points"] == len(rows) == 3 and g["grid"] is None
    assert g["passed"] == sum(r["passed"] for r in rows)
    assert g["passed"] + sum(c["count"] for c in g["failure_classes"].values()) == g["points"]
    for key, groups in g["by"].items():
        assert sum(c["total"] for c in groups.values()) == g["points"], key
    for r in rows:
        assert _positive(r["seconds"])
        assert r["passed"] or (r["failure"] in g["failure_classes"] and r["message"])
    assert _positive(g["median_design_s"]) and _positive(g["wall_s"]) and g["workers"] == 2
    # A smoke run is no measurement of the family: its target says so instead of failing it.
    (t,) = [t for t in smoke["targets"] if t["key"] == "mirror_grid_pass_rate"]
    assert t["value"] is None and t["met"] is None


def test_failure_classes_merge_margins_and_keep_the_checks():
    from benchmarks.mirror_grid import classify

    a = classify("CertificateError", "checks fail: Phi(F=-1) < 0 (margin -7.97e-08), P1 > 0 (margin -1.2e-3); advice")
    b = classify("CertificateError", "checks fail: Phi(F=-1) < 0 (margin -2.06e-06), P1 > 0 (margin -4); other advice")
    c = classify("CertificateError", "checks fail: Phi(F=+1) < 0 (margin -7.97e-08); advice")
    assert a == "CertificateError: checks fail: Phi(F=-1) < 0, P1 > 0"
    assert b != a  # an integer margin is not blanked: -4 is no rounding error
    assert c != a and "Phi(F=+1)" in c
    d = classify("DesignInfeasibleError", "the observer LMIs (33) and (37) has no solution (status 'infeasible'); x")
    assert d == "DesignInfeasibleError: the observer LMIs (33) and (37) has no solution (status 'infeasible')"
    assert classify("ValueError", "") == "ValueError: (no message)"


def test_every_grid_point_is_a_valid_config_of_the_documented_grid():
    from benchmarks.mirror_grid import GRID, mirror, points
    from lqrdob_casadi.model.mirror import mirror_config

    pts = points()
    assert len(pts) == 5 * 3 * 2 * 3 * 4 * 2 == 720
    assert {p["f0"] for p in pts} == {20.0, 50.0, 150.0, 400.0, 1000.0}
    assert min(p["T"] for p in pts) == 0.0 and max(p["T"] for p in pts) == 5e-4
    assert {p["fs"] for p in pts} == {2e3, 5e3, 10e3, 20e3} and {p["delay"] for p in pts} == {0, 1}
    assert set(GRID) == {"f0", "zeta", "dc_gain", "T", "fs", "delay"}
    for p in pts:  # a ConfigError here would count as a design failure in the benchmark
        cfg = mirror_config(mirror(p))
        assert cfg.loop.delay == p["delay"] and cfg.axis.nx == (3 if p["T"] else 2)


# --- the jitter limit's solve (benchmarks/limit.py) -------------------------------------------------


def test_smoke_limit(smoke):
    lim = smoke["limit"]
    for name in ("paper-jitter", "jitter-gyro"):
        r = lim[name]
        assert _positive(r["wall_s"]) and r["limit_s"] == 30.0
        assert 0 < r["lower_bound"] <= r["achieved"] and r["basis"] > 0
    keys = {t["key"] for t in smoke["targets"]}
    assert {"limit_paper_jitter_s", "limit_jitter_gyro_s"} <= keys
