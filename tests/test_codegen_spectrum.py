"""The spectrum DOB-LQR's C at parity with the paper's step (issue 32, item 3): ``--params`` and its bank,
a bumpless ``rearm``, ``--safe-output``.

Expected values come from the Python step (``SpectrumDobLqr.step_function``, a second implementation of
the law the parametric step transcribes) and from analytic facts of the design: at rest under a constant
input disturbance ``d`` the mirror sits at ``x_eq = -(Phi - I)^-1 Gamma d`` (numpy, exact ZOH), and
there a fault-free controller outputs the ``u`` that holds it.
"""

from __future__ import annotations

import ctypes
import math
import re
import shutil

import numpy as np
import pytest
from codegen_support import (  # noqa: F401  (fresh_sil_cache: an autouse fixture, by import)
    CODEGEN,
    FAULT,
    REJECTED_INPUT,
    REJECTED_RESULT,
    SATURATED,
    STRICT_C,
    fresh_sil_cache,
    run,
)

from lqrdob_casadi._build import build_library
from lqrdob_casadi.ccode import CodegenOptions, render, sil
from lqrdob_casadi.ccode.spectrum import layout, rearm_map
from lqrdob_casadi.ccode.target import as_target
from lqrdob_casadi.ccode.vectors import read_vectors
from lqrdob_casadi.model.sampling import zoh

CONFIG = "docs/examples/jitter-spectrum.toml"
pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is needed to build the generated C")


@pytest.fixture(scope="module")
def spec():
    """The controller `lqrdob codegen` writes for the spectrum config (co-designed on its scenario)."""
    from lqrdob_casadi.model.config import load
    from lqrdob_casadi.selection.select import choose
    from lqrdob_casadi.synthesis.pipeline import design

    cfg = load(CONFIG)
    return as_target(choose(cfg, "dob-lqr", design=design(cfg)))


def test_cli_codegen_params_writes_the_bank_and_the_c_replays_the_python_step_to_1e_12(tmp_path, spec, capsys):
    import json

    from lqrdob_casadi.cli import main

    out = tmp_path / "gen"
    assert main(["codegen", CONFIG, "-o", str(out), "--params", "--safe-output", "0.25", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["params"] is True and doc["safe_output"] == 0.25
    h = (out / "lqrdob.h").read_text()
    for field in ("K1[2]", "K2;", "K[2]", "M[10]", "Dplus[8]", "u_max;"):
        assert f"lqrdob_real {field}" in h, field
    assert "lqrdob_params_bank" in h and "#define LQRDOB_U_MAX_HARD 5.0 " in h
    assert "#define LQRDOB_SAFE_OUTPUT (0.25)" in h
    for cc in ("gcc", "clang"):
        if shutil.which(cc):
            run([cc, *STRICT_C, "-c", out / "lqrdob.c", "-o", tmp_path / f"{cc}.o"])
    # The C replays the vectors (the parametric step in the simulator's loop) to 1e-12 of max |u|.
    if shutil.which("make"):
        run(["make", "-C", CODEGEN, f"GEN={out}", f"OUT={tmp_path / 'build'}", "check", "TOL=1e-12"])
    # The vectors come from the parametric step (the numbers fed as p): replayed open loop on the same
    # samples, the step with its numbers folded in gives the same u to 1e-12 of max |u| (the limit acts).
    r, x, u = read_vectors(out / "vectors.csv")
    step, s = spec.controller.step_function(), np.zeros(spec.controller.ns)
    want = np.empty_like(u)
    for k in range(u.size):
        uk, sn, _, _ = step(x[k], r[k], s)
        want[k], s = float(uk), np.array(sn).ravel()
    assert np.max(np.abs(want - u)) <= 1e-12 * np.max(np.abs(u)), np.max(np.abs(want - u))
    assert np.max(np.abs(u)) > 0


def _bank_lib(spec, real):
    code = render(spec, CodegenOptions(real=real, params=True))
    path, _ = build_library(code.files, name=f"spec_bank_{real}", cflags=("-std=c99", "-O2", "-fPIC"))
    lib = ctypes.CDLL(str(path))
    n = int(re.search(r"#define LQRDOB_NP (\d+)", code.files["lqrdob.h"]).group(1))
    rt = ctypes.c_float if real == "float" else ctypes.c_double

    class Bank(ctypes.Structure):
        _fields_ = [
            ("set", (rt * n) * 2),
            ("active", ctypes.c_uint32),
            ("seq", ctypes.c_uint32),
            ("busy", ctypes.c_uint32),
        ]

    lib.lqrdob_step_bank.restype = ctypes.c_uint32
    return lib, rt * n, Bank, rt


def _offsets(ctrl):
    out, k = {}, 0
    for name, rows, cols, _ in layout(ctrl):
        out[name], k = k, k + rows * cols
    return out


@pytest.mark.parametrize("real", ["double", "float"])
@pytest.mark.parametrize(
    "what, value, code",
    [
        ("u_max", math.inf, -3),
        ("u_max", 6.0, -3),  # above the design's 5 V
        ("u_max", math.nan, -2),
        ("u_max", -1.0, -2),
        ("K", math.inf, -1),
        ("K1", math.nan, -1),
        ("M", math.nan, -1),
        ("Dplus", -math.inf, -1),
    ],
)
def test_publish_refuses_a_bad_set_with_its_code_and_the_active_set_stays_in_force(spec, real, what, value, code):
    lib, Params, Bank, rt = _bank_lib(spec, real)
    ctrl = spec.controller
    p, off = spec.parameters(), _offsets(ctrl)
    active = p.copy()
    active[off["K"] : off["K"] + 2] *= 1.1
    active[-1] = 1.5  # a lowered limit: the next output must respect it
    bad = active.copy()
    bad[off[what]] = value
    pstep = spec.step(parametric=True)
    for x0 in ([0.01, 0.0], [1e-6, 2e-4]):  # saturated, and within the limit
        bank, st = Bank(), (ctypes.c_double * 64)()
        lib.lqrdob_params_bank_init(ctypes.byref(bank))
        assert lib.lqrdob_params_publish(ctypes.byref(bank), ctypes.byref(Params(*active))) == 0
        lib.lqrdob_init(ctypes.byref(st))
        before = (bank.active, list(bank.set[0]), list(bank.set[1]))
        assert lib.lqrdob_params_publish(ctypes.byref(bank), ctypes.byref(Params(*bad))) == code
        assert (bank.active, list(bank.set[0]), list(bank.set[1])) == before
        u = rt()
        flags = lib.lqrdob_step_bank(ctypes.byref(st), ctypes.byref(bank), (rt * 2)(*x0), rt(0.0), ctypes.byref(u))
        raw = float(pstep(x0, 0.0, np.zeros(ctrl.ns), active)[3])
        assert flags == (SATURATED if abs(raw) > 1.5 else 0)
        assert u.value == pytest.approx(min(max(raw, -1.5), 1.5), rel=1e-5 if real == "float" else 1e-13)


def _latched_at_rest(c, ctrl, axis, dist, x0):
    """From ``x0``, a sensor outage long enough to latch (u = the safe output) and for the mirror to come to
    rest under ``dist``: the plant state at the end and the output applied then."""
    Phi, Gam = zoh(axis.A1, axis.B1, ctrl.Ts)
    x, u = np.array(x0, float), 0.0
    for _ in range(round(3.0 / ctrl.Ts)):
        u, _ = c.step([math.nan, math.nan], 0.0)
        x = Phi @ x + Gam[:, 0] * (u + dist)
    assert c.state()["faulted"]
    return x, u


def test_rearm_is_bumpless_at_rest_the_first_output_is_the_held_one(spec):
    ctrl, axis = spec.controller, spec.axis
    dist = 0.5  # V, constant: the mirror comes to rest at x_eq under the safe output 0
    Phi, Gam = zoh(axis.A1, axis.B1, ctrl.Ts)
    x_eq = -np.linalg.solve(Phi - np.eye(2), Gam[:, 0] * dist)
    m_r = -np.linalg.solve(axis_ref(spec).Ar, np.asarray(axis_ref(spec).Br, float).reshape(-1))
    r_x = float(x_eq[0] / m_r[0])  # the reference at which the reference model rests at x_eq
    c = sil.CController(sil.build(spec))
    x, held = _latched_at_rest(c, ctrl, axis, dist, [0.0, 0.0])
    assert held == 0.0 and np.allclose(x, x_eq, rtol=0, atol=1e-9)
    # Before: a restart from rest (what rearm did, and init does) jumps to the 5 V limit.
    c0 = sil.CController(sil.build(spec))
    u_init = c0.step(x, r_x)[0]
    assert abs(u_init) == 5.0
    assert c.rearm(x, held) == 0 and not c.state()["faulted"]
    assert c.state()["d_hat"] == pytest.approx(dist, rel=1e-9)
    # At rest where r asks: the first output is the held one. Tolerance 1e-9 V: g and H carry 12 digits
    # (lqrdob_casadi._digits), and |g x| = 0.5 V, |Dplus| |H d| ~ 1 V, so rounding leaves ~1e-12 V.
    u1, flags = c.step(x, r_x)
    assert flags == 0 and abs(u1 - held) < 1e-9, u1
    # ... and it stays there: the next 50 ms within 1e-5 V of it (measured 1.2e-6 V; the minimum-norm
    # filter start rang to 0.027 V), the mirror within 1e-4 rad of x_eq.
    us, xs = [u1], []
    for _ in range(249):
        x = Phi @ x + Gam[:, 0] * (us[-1] + dist)
        xs.append(x[0])
        us.append(c.step(x, r_x)[0])
    assert np.max(np.abs(us)) < 1e-5 and np.max(np.abs(np.array(xs) - x_eq[0])) < 1e-4
    jump, swing = abs(u1 - held), max(map(abs, us))
    print(f"rearm jump {jump:.3g} V (restart from rest {abs(u_init - held):.3g} V); 50 ms max |u| {swing:.3g}")


def axis_ref(spec):
    return spec.config.ref


def test_rearm_with_r_elsewhere_adds_only_the_reference_models_pull(spec):
    ctrl, axis = spec.controller, spec.axis
    c = sil.CController(sil.build(spec))
    x, held = _latched_at_rest(c, ctrl, axis, 0.5, [0.0, 0.0])
    assert c.rearm(x, held) == 0
    g = rearm_map(ctrl)["g"][0]
    want = held + float(ctrl.K1[0] @ x + ctrl.K2[0, 0] * 0.0 + g @ x)  # delay 0: the header's formula
    u1, _ = c.step(x, 0.0)
    assert u1 == pytest.approx(want, abs=1e-9) and abs(u1) < 0.01


def test_rearm_refuses_an_implausible_state_and_a_nonfinite_output(spec):
    c = sil.CController(sil.build(spec, options=CodegenOptions(fault_after=2)))
    for _ in range(2):
        c.step([math.nan, 0.0], 0.0)
    assert c.state()["faulted"]
    assert c.rearm([1e3, 0.0], 0.0) == -1 and c.state()["faulted"]
    assert c.rearm([0.0, 0.0], math.nan) == -1 and c.state()["faulted"]
    assert c.rearm([0.0, 0.0], 0.0) == 0 and not c.state()["faulted"]


def test_the_safe_output_is_what_a_latch_and_an_overflow_output(spec):
    c = sil.CController(sil.build(spec, options=CodegenOptions(safe_output=-0.5, fault_after=3)))
    c.set_s(np.full(spec.controller.ns, float(np.finfo(np.float64).max) / 2))
    assert c.step([0.01, 0.0], 0.0) == (-0.5, REJECTED_RESULT)
    assert np.all(c.state()["s"] == 0)
    for _ in range(2):
        u, flags = c.step([math.nan, 0.0], 0.0)
    assert (u, flags) == (-0.5, REJECTED_INPUT | FAULT)
    assert c.step([0.0, 0.0], 0.0) == (-0.5, FAULT)
    assert "#define LQRDOB_SAFE_OUTPUT (-0.5)" in render(spec, CodegenOptions(safe_output=-0.5)).files["lqrdob.h"]
