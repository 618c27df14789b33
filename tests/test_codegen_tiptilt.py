"""The two-axis C step (both axes of a tip-tilt mirror in one ``<prefix>_step``), against independent values.

- its golden vectors (the CasADi step in ``analysis.simulate`` on the mirror) replayed through the C, to 1e-12;
- the strict firmware flag set with gcc and clang;
- the contract, through the SIL: NaN in one x or in r[1] holds both outputs, one channel saturates
  alone, the fault latch, re-arm, a non-finite result, recovery;
- a second method: with the identity coupling, the two-axis C equals two one-axis generated steps
  fed each axis's half.
"""

from __future__ import annotations

import functools
import json
import re
import shutil
import subprocess
import tomllib

import numpy as np
import pytest
from codegen_support import (
    CODEGEN,
    FAULT,
    REJECTED_INPUT,
    REJECTED_RESULT,
    SATURATED,
    STRICT_C,
    fresh_sil_cache,
    run,
    tool,
)

from lqrdob_casadi.ccode import CodegenOptions, generate, render
from lqrdob_casadi.ccode.vectors import read_vectors
from lqrdob_casadi.model.tiptilt_config import parse_any, tip_tilt_preset_text

__all__ = ["fresh_sil_cache"]  # the module's own SIL cache (an autouse fixture)

NU, NX = 2, 4


def _text(*, delay: int = 0, identity: bool = False) -> str:
    text = tip_tilt_preset_text("tip-tilt")
    if identity:
        text = re.sub(r"^coupling = .*$", "coupling = [[1.0, 0.0], [0.0, 1.0]]", text, count=1, flags=re.M)
        text = re.sub(r"^coupling_uncertainty = .*$", "coupling_uncertainty = 0.0", text, count=1, flags=re.M)
        assert "coupling = [[1.0, 0.0], [0.0, 1.0]]" in text and "coupling_uncertainty = 0.0" in text
    if delay:
        text = text.replace("u_max = 5.0 ", f"u_max = 5.0\ndelay = {delay} ", 1)
    return text


@functools.cache
def config_of(delay: int = 0, identity: bool = False):
    cfg = parse_any(tomllib.loads(_text(delay=delay, identity=identity)), name="tip-tilt")
    assert cfg.loop.delay == delay
    return cfg


@functools.cache
def design_of(delay: int = 0, identity: bool = False):
    from lqrdob_casadi.synthesis.tiptilt import design_tip_tilt

    return design_tip_tilt(config_of(delay, identity))


def _controller(design, **kw):
    from lqrdob_casadi.ccode.sil import CController, build

    return CController(build(design, **kw))


def _need(cc):
    if shutil.which(cc) is None:
        pytest.skip(f"{cc} is not installed")


# ---- golden vectors -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("delay", [0, 1])
def test_the_c_step_replays_its_golden_vectors_to_1e_12(delay, tmp_path):
    _need("gcc")
    d = design_of(delay)
    assert d.controller.nu == NU and d.controller.delay == delay
    code = generate(d, tmp_path)
    assert code.vectors.read_text().splitlines()[0] == "r1,r2,x1,x2,x3,x4,u1,u2"
    r, x, u = read_vectors(code.vectors)
    assert r.shape == u.shape == (len(x), NU) and x.shape[1] == NX
    assert np.all(r[:, 0] == 1.0) and r[0, 1] == 0.0 and r[-1, 1] == 1.0  # a step on axis 1, then on axis 2
    c = _controller(d)
    got, flags = np.empty_like(u), []
    for k in range(len(r)):
        got[k], f = c.step(x[k], r[k])
        flags.append(f)
    assert not any(f & ~SATURATED for f in flags)
    err = np.max(np.abs(got - u)) / np.max(np.abs(u))
    assert err <= 1e-12, err


def test_make_check_replays_a_two_axis_folder_and_fails_on_a_wrong_u2(tmp_path):
    """``make -C codegen check`` on the two-axis step: codegen/replay.c reads ``r1, r2, x1..x4, u1, u2``
    and replays the golden vectors (the CasADi step's) through the C exactly; a copy whose u2 is 1e-6
    off at one row fails, the worst error named at that row and input; one-axis vectors are refused."""
    _need("gcc")
    _need("make")
    code = generate(design_of(0), tmp_path / "gen")
    build = tmp_path / "build"
    proc = run(["make", "-s", "-C", CODEGEN, f"GEN={code.directory}", f"OUT={build}", "CC=gcc", "check", "TOL=1e-12"])
    rows = len(read_vectors(code.vectors)[0])
    assert f"replay: {rows} rows" in proc.stdout and "worst |u - u_ref|    0.000e+00" in proc.stdout, proc.stdout

    lines = code.vectors.read_text().splitlines()
    cells = lines[1000].split(",")  # data row 1000: lines[0] is the header
    cells[-1] = repr(float(cells[-1]) + 1e-6)
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join([*lines[:1000], ",".join(cells), *lines[1001:]]) + "\n")
    p = subprocess.run([str(build / "replay"), str(bad), "1e-12"], capture_output=True, text=True)
    assert p.returncode == 1 and "replay: FAIL" in p.stdout, p.stdout + p.stderr
    assert re.search(r"worst \|u - u_ref\|\s+1\.000e-06 at row 1000, u2\n", p.stdout), p.stdout
    u_max = float(re.search(r"max \|u_ref\|\s+(\S+)", p.stdout).group(1))
    rel = float(re.search(r"relative to max\|u\|\s+(\S+)", p.stdout).group(1))
    assert rel == pytest.approx(1e-6 / u_max, rel=1e-3)

    one_axis = tmp_path / "one.csv"
    one_axis.write_text("r,x1,x2,x3,x4,u\n0,0,0,0,0,0\n")
    p = subprocess.run([str(build / "replay"), str(one_axis)], capture_output=True, text=True)
    assert p.returncode == 2 and "expected the header r1,...,r2,x1,...,x4,u1,...,u2" in p.stderr, p.stderr


# ---- the strict flag set ------------------------------------------------------------------------------------


@pytest.mark.parametrize("cc", ["gcc", "clang"])
@pytest.mark.parametrize(
    "real, params, delay", [("double", False, 0), ("float", False, 0), ("double", True, 0), ("float", True, 1)]
)
def test_the_two_axis_c_builds_without_a_warning_under_the_strict_flag_set(cc, real, params, delay, tmp_path):
    _need(cc)
    code = generate(design_of(delay), tmp_path, options=CodegenOptions(real=real, params=params), vectors=False)
    h = code.files["lqrdob.h"]
    assert "#define LQRDOB_NU 2" in h
    assert "const lqrdob_real r[LQRDOB_NU], lqrdob_real u[LQRDOB_NU]);" in h
    proc = run([cc, *STRICT_C, "-I", tmp_path, "-c", tmp_path / "lqrdob.c", "-o", tmp_path / "lqrdob.o"])
    assert proc.stderr == "", proc.stderr


# ---- the contract -------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def cc0():
    _need("gcc")
    return _controller(design_of(0))


def _warm(c, n=20):
    """Some accepted samples from init: a state that is not at rest."""
    c.reset()
    rng = np.random.default_rng(3)
    for _ in range(n):
        _, f = c.step(rng.normal(0, 0.01, NX), [0.1, -0.05])
        assert f == 0
    return c.state()


@pytest.mark.parametrize("where", ["x2", "r1", "x0-inf", "r0-big"])
def test_an_implausible_x_or_r_holds_both_outputs_and_the_state(cc0, where):
    before = _warm(cc0)
    x, r = np.full(NX, 0.01), np.array([0.1, -0.05])
    if where == "x2":
        x[2] = np.nan
    elif where == "r1":
        r[1] = np.nan
    elif where == "x0-inf":
        x[0] = np.inf
    else:
        r[0] = 2e6  # beyond LQRDOB_INPUT_MAX
    u, f = cc0.step(x, r)
    after = cc0.state()
    assert f == REJECTED_INPUT and after["n_rejected"] == 1
    np.testing.assert_array_equal(u, before["u"])
    np.testing.assert_array_equal(after["s"], before["s"])
    np.testing.assert_array_equal(after["d_hat"], before["d_hat"])
    u2, f2 = cc0.step(np.full(NX, 0.01), [0.1, -0.05])  # recovery on the next plausible sample
    assert f2 == 0 and np.all(np.isfinite(u2))


@pytest.mark.parametrize("channel", [0, 1])
def test_a_huge_reference_saturates_its_channel_alone(cc0, channel):
    d = design_of(0)
    before = _warm(cc0)
    x, r = np.full(NX, 0.01), np.array([0.1, -0.05])
    r[channel] = 2e3  # K2 r alone is some 10 V on its channel, 0.5 V on the other (the 5 % coupling undone)
    u, f = cc0.step(x, r)
    assert f == SATURATED
    assert abs(u[channel]) == d.controller.u_max
    # The other channel: the Python step without any limit, from the same state.
    ref = np.asarray(d.controller.step_function(saturated=False)(x, r, before["s"])[0]).ravel()
    other = 1 - channel
    assert abs(ref[channel]) > d.controller.u_max and abs(ref[other]) < d.controller.u_max
    assert abs(u[other] - ref[other]) <= 1e-12 * max(1.0, abs(ref[other])), (u, ref)


def test_the_fault_latches_after_fault_after_rejections_and_rearm_is_bumpless(cc0):
    d = design_of(0)
    h = render(d).files["lqrdob.h"]
    n = int(re.search(r"#define LQRDOB_FAULT_AFTER (\d+)u", h).group(1))
    _warm(cc0)
    bad = np.full(NX, np.nan)
    for _ in range(n - 1):
        _, f = cc0.step(bad, [0.0, 0.0])
        assert f == REJECTED_INPUT
    assert not cc0.state()["faulted"]
    u, f = cc0.step(bad, [0.0, 0.0])
    assert f == REJECTED_INPUT | FAULT and cc0.state()["faulted"]
    np.testing.assert_array_equal(u, [0.0, 0.0])  # the safe output on both channels
    u, f = cc0.step(np.full(NX, 0.01), [0.1, -0.05])  # latched: a good sample changes nothing
    assert f == FAULT and np.all(u == 0.0)
    # Re-arm: refused on an implausible x (still latched), then bumpless from (x, u_applied).
    assert cc0.rearm([np.nan, 0, 0, 0], [0.1, -0.2]) == -1 and cc0.state()["faulted"]
    x, ua = np.array([0.01, 0.02, -0.03, 0.01]), np.array([0.1, -0.2])
    assert cc0.rearm(x, ua) == 0
    st = cc0.state()
    g, L = d.controller.bumpless_start()
    d_exp = -g @ x - ua
    assert not st["faulted"] and st["fault_level"] == 0
    np.testing.assert_array_equal(st["u"], ua)
    np.testing.assert_allclose(st["d_hat"], d_exp, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(st["s"][:NX], x, rtol=0, atol=0)
    np.testing.assert_allclose(st["s"][NX : NX + NU], d_exp - L @ x, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(st["s"][NX + NU :], [0.0, 0.0])
    _, f = cc0.step(x, [0.0, 0.0])
    assert f in (0, SATURATED)


def test_the_header_documents_the_two_input_rearm_as_the_code_does_it(cc0):
    """The header states the two-input start (Gamma^+, not the one-axis Gamma'/Gamma'Gamma), and the C does
    what it says, checked against the plant's own ZOH (scipy's matrix exponential of the coupled A, B):
    d_hat = -Gamma^+ (Phi - I) x - u_applied, e_r = x, r_prev = 0, the last safe output u_applied limited to
    u_max on each input (7 V asked of a 5 V limit)."""
    import scipy.linalg as sla

    d = design_of(0)
    h = render(d).files["lqrdob.h"]
    doc = h[h.index("/* Clears a latched fault") : h.index("int lqrdob_rearm(")]
    assert "d_hat = -Gamma^+ (Phi - I) x - u_applied" in doc and "Gamma^+ = (Gamma' Gamma)^-1 Gamma'" in doc, doc
    assert "/ Gamma'Gamma" not in doc and "u_applied[LQRDOB_NU]" in doc and "limited to u_max" in doc, doc
    A, B = np.asarray(d.plant.A1, float), np.asarray(d.plant.B1, float)
    Ts = float(re.search(r"#define LQRDOB_TS (\S+)", h).group(1))
    E = sla.expm(np.block([[A, B], [np.zeros((NU, NX + NU))]]) * Ts)
    Phi, Gamma = E[:NX, :NX], E[:NX, NX:]
    x, ua = np.array([0.02, -0.1, 0.01, 0.05]), np.array([7.0, -0.2])
    _warm(cc0)
    assert cc0.rearm(x, ua) == 0
    st = cc0.state()
    d_doc = -np.linalg.solve(Gamma.T @ Gamma, Gamma.T @ (Phi - np.eye(NX)) @ x) - ua
    np.testing.assert_allclose(st["d_hat"], d_doc, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(st["s"][:NX], x)
    np.testing.assert_array_equal(st["s"][NX + NU :], [0.0, 0.0])
    np.testing.assert_array_equal(st["u"], [5.0, -0.2])


def test_a_non_finite_result_restarts_at_rest_with_the_safe_output_on_both(cc0):
    _warm(cc0)
    s = cc0.state()["s"]
    s[NX] = 1e308  # sigma of axis 1 and e_r: sums that overflow
    s[NX + 1] = -1e308
    s[:NX] = 1e308
    cc0.set_s(s)
    u, f = cc0.step(np.full(NX, 0.01), [0.1, -0.05])
    st = cc0.state()
    assert f == REJECTED_RESULT and np.all(u == 0.0)
    np.testing.assert_array_equal(st["s"], np.zeros_like(s))
    _, f = cc0.step(np.full(NX, 0.01), [0.1, -0.05])
    assert f == 0


def test_the_params_build_steps_and_rearms_as_the_baked_one():
    _need("gcc")
    d = design_of(1)
    baked, prm = _controller(d), _controller(d, params=True)
    rng = np.random.default_rng(5)
    for _ in range(30):
        x, r = rng.normal(0, 0.02, NX), rng.normal(0, 0.5, NU)
        ub, fb = baked.step(x, r)
        up, fp = prm.step(x, r)
        assert fb == fp
        np.testing.assert_allclose(up, ub, rtol=1e-12, atol=1e-14)
    x, ua = np.array([0.01, 0.02, -0.03, 0.01]), np.array([0.1, -0.2])
    assert baked.rearm(x, ua) == prm.rearm(x, ua) == 0
    sb, sp = baked.state(), prm.state()
    np.testing.assert_allclose(sp["s"], sb["s"], rtol=1e-10, atol=1e-13)
    np.testing.assert_array_equal(sp["s"][-NU:], ua)  # u_prev = u_applied with a delay


# ---- a second method: the identity coupling is two one-axis steps ---------------------------------------------


def test_with_the_identity_coupling_the_two_axis_c_is_two_one_axis_c_steps():
    _need("gcc")
    from dataclasses import replace

    from lqrdob_casadi.analysis.simulate import simulate
    from lqrdob_casadi.model.scenario import PerInput, Sine, Step
    from lqrdob_casadi.synthesis.pipeline import design

    cfg = config_of(0, identity=True)
    two = _controller(design_of(0, identity=True))
    tip = _controller(design(cfg.tip), options=CodegenOptions(prefix="tip"))
    tilt = _controller(design(cfg.tilt), options=CodegenOptions(prefix="tilt"))
    # A plausible sequence: the two-axis loop's own run (steps on both axes, a disturbance), plus noise.
    n, Ts = 4000, cfg.loop.Ts
    ref = PerInput((Step(1.0), Step(-0.5, time=(n // 3) * Ts)))
    dist = PerInput((Sine(0.3, 2e-3 / Ts), Sine(0.2, 3e-3 / Ts, phase=np.pi / 2)))  # rad/s
    sc = replace(cfg.scenario, duration=(n - 1) * Ts, r=ref, d=dist, noise_std=())
    run_ = simulate(cfg.plant, design_of(0, identity=True).controller, sc, compiled=False)
    r = run_.r
    x = run_.x + np.random.default_rng(7).normal(0, 1e-4, run_.x.shape)
    u2, u1 = np.empty((n, NU)), np.empty((n, NU))
    for k in range(n):
        u2[k], f2 = two.step(x[k], r[k])
        u1[k, 0], fa = tip.step(x[k, :2], r[k, 0])
        u1[k, 1], fb = tilt.step(x[k, 2:], r[k, 1])
        assert f2 == (fa | fb), k  # the same rejections and saturations
    err = np.max(np.abs(u2 - u1)) / np.max(np.abs(u1))
    assert err <= 1e-9, err


# ---- the command --------------------------------------------------------------------------------------------


@tool("gcc")
def test_codegen_on_a_tip_tilt_config_writes_the_two_axis_step(tmp_path, capsys):
    from lqrdob_casadi.cli import main

    cfg = tmp_path / "tt.toml"
    cfg.write_text(_text(delay=1))
    assert main(["codegen", str(cfg), "-o", str(tmp_path / "a"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["nu"] == NU and doc["delay"] == 1 and doc["u_max"] == 5.0 and doc["certified"]
    assert doc["files"] == ["lqrdob.c", "lqrdob.h", "vectors.csv"]
    assert "#define LQRDOB_NU 2" in (tmp_path / "a" / "lqrdob.h").read_text()
    assert main(["codegen", "--preset", "tip-tilt", "-o", str(tmp_path / "b"), "--no-vectors"]) == 0
    out = capsys.readouterr().out
    assert "nu = 2" in out and len(out.splitlines()) <= 4
    assert main(["codegen", "--preset", "tip-tilt", "-o", str(tmp_path / "c"), "--controller", "pid"]) == 2
    assert "--controller pid" in capsys.readouterr().err and not (tmp_path / "c").exists()
