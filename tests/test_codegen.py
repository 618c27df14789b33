"""The generated C controller, checked against the CasADi step it was generated from.

Every expected value comes from a second method: the CasADi Function's own evaluation
(``symbolic.controller_step``), the closed form of one sample at rest, or the toolchain (nm, size).
The controller is the paper's axis with an actuator limit of 2 V (codegen/paper-2V.toml), so the
40 s scenario saturates.
Tests that need a tool skip, naming it, when it is not installed.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tomllib
from pathlib import Path

import numpy as np
import pytest
from codegen_support import (  # noqa: F401  (fresh_sil_cache: an autouse fixture, by import)
    CODEGEN,
    M4F,
    REJECTED_INPUT,
    SATURATED,
    STRICT_C,
    U_MAX,
    fresh_sil_cache,
    run,
)

from lqrdob_casadi import __version__
from lqrdob_casadi.ccode import CodegenOptions, generate, render, sil
from lqrdob_casadi.ccode.vectors import golden_vectors, read_vectors
from lqrdob_casadi.model import config
from lqrdob_casadi.symbolic import controller_parameters, controller_step
from lqrdob_casadi.synthesis.pipeline import design

N_SAMPLES = 200_001  # 40 s at Ts = 200 us, both ends included (the simulator's grid)
LIBM = {
    "fmin",
    "fmax",
    "fabs",
    "fabsf",
    "sqrt",
    "sqrtf",
    "exp",
    "expf",
    "log",
    "pow",
    "sin",
    "sinf",
    "cos",
    "floor",
    "ceil",
    "round",
    "fmod",
    "copysign",
    "tanh",
}
HEAP_STDIO = {
    "malloc",
    "calloc",
    "realloc",
    "free",
    "printf",
    "fprintf",
    "sprintf",
    "snprintf",
    "puts",
    "putchar",
    "fopen",
    "fwrite",
}


def _tool(name):
    return pytest.mark.skipif(shutil.which(name) is None, reason=f"{name} is not installed")


needs_gcc = _tool("gcc")
needs_arm = _tool("arm-none-eabi-gcc")


def saturated_config():
    cfg = config.load(CODEGEN / "paper-2V.toml")
    assert cfg.loop.u_max == U_MAX
    # The same axis and design choices as the paper preset: only the actuator limit differs.
    preset = tomllib.loads(config.preset_text("paper"))
    mine = tomllib.loads((CODEGEN / "paper-2V.toml").read_text())
    # The presets write the sine's rad/s as `omega` now; this file may still have the old spelling
    # `frequency` (read as rad/s, with a note) until it is rewritten: the same number either way.
    d = mine.get("scenario", {}).get("d", {})
    if "frequency" in d:
        d["omega"] = d.pop("frequency")
    assert {k: v for k, v in mine.items() if k != "name"} == {
        **{k: v for k, v in preset.items() if k != "name"},
        "loop": {**preset["loop"], "u_max": U_MAX},
    }
    return cfg


@pytest.fixture(scope="module")
def des():
    return design(saturated_config())


@pytest.fixture(scope="module")
def gen(des, tmp_path_factory):
    """The four variants on disk; the double ones with their golden vectors."""
    root = tmp_path_factory.mktemp("generated")
    variants = {
        "double": ("double", False),
        "float": ("float", False),
        "double-params": ("double", True),
        "float-params": ("float", True),
    }
    return {
        key: generate(des, root / key, options=CodegenOptions(real=real, params=params), vectors=real == "double")
        for key, (real, params) in variants.items()
    }


@pytest.fixture(scope="module")
def replay(gen, tmp_path_factory):
    """Build the replay harness of each variant with codegen/Makefile (strict flags, -O2)."""
    if shutil.which("gcc") is None or shutil.which("make") is None:
        pytest.skip("gcc and make are needed to build the replay harness")
    out = {}
    for key, code in gen.items():
        build = tmp_path_factory.mktemp(f"build-{key}")
        run(["make", "-s", "-C", CODEGEN, f"GEN={code.directory}", f"OUT={build}", "CC=gcc", f"{build}/replay"])
        out[key] = build / "replay"
    return out


def replay_rel_error(binary, vectors, tol, rows=None):
    cmd = [binary, vectors, repr(tol)] + ([str(rows)] if rows else [])
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True)
    m = re.search(r"relative to max\|u\|\s+(\S+)", proc.stdout)
    assert m, proc.stdout + proc.stderr
    return proc.returncode, float(m.group(1)), proc.stdout


def objects(code, tmp_path, *, cc="gcc", flags=()):
    objs = []
    for src in code.sources:
        obj = tmp_path / (Path(src).stem + ".o")
        run([cc, *STRICT_C, *flags, "-I", code.directory, "-c", code.directory / src, "-o", obj])
        objs.append(obj)
    return objs


def nm_symbols(objs, nm="nm"):
    """``{(type, name)}`` of the objects' symbols."""
    out = set()
    for line in run([nm, *objs]).stdout.splitlines():
        parts = line.split()
        if len(parts) >= 2 and len(parts[-2]) == 1:
            out.add((parts[-2], parts[-1]))
    return out


@pytest.fixture(scope="module")
def controllers(des):
    if shutil.which("gcc") is None:
        pytest.skip("gcc is needed to build the SIL library")
    return {real: sil.build(des, options=WIDE[real]) for real in ("double", "float")}


# The random-input tests compare the arithmetic with CasADi's over |x_i| up to ~10, beyond the default
# plausibility bound (2.7 rad, 4.8 rad/s for this axis): these builds bound |x_i| at 1e3 instead.
WIDE = {real: CodegenOptions(real=real, x_max=(1e3, 1e3)) for real in ("double", "float")}


# ---- the folder and the API ---------------------------------------------------------------------------------


def test_folder_holds_header_wrapper_and_vectors_and_no_main(gen):
    code = gen["double"]
    names = sorted(p.name for p in code.directory.iterdir())
    assert names == ["lqrdob.c", "lqrdob.h", "vectors.csv"]
    for n in code.sources:
        assert not re.search(r"\bmain\s*\(", (code.directory / n).read_text())
    h = (code.directory / "lqrdob.h").read_text()
    for decl in [
        "typedef double lqrdob_real;",
        "#define LQRDOB_NX 2",
        "} lqrdob_state;",
        "void lqrdob_init(lqrdob_state *s);",
        "uint32_t lqrdob_step(lqrdob_state *s, const lqrdob_real x[LQRDOB_NX], lqrdob_real r, lqrdob_real *u);",
        "lqrdob_real lqrdob_d_hat(const lqrdob_state *s);",
        "#define LQRDOB_U_MAX 2.0",
    ]:
        assert decl in h
    assert "typedef float lqrdob_real;" in (gen["float"].directory / "lqrdob.h").read_text()
    hp = (gen["double-params"].directory / "lqrdob.h").read_text()
    assert "} lqrdob_params;" in hp and "extern const lqrdob_params lqrdob_params_default;" in hp
    assert "uint32_t lqrdob_step_params(lqrdob_state *s, const lqrdob_params *prm," in hp


def test_vectors_start_at_rest_with_u_equal_K2_r(gen, des):
    r, x, u = read_vectors(gen["double"].vectors)
    header = gen["double"].vectors.read_text().split("\n", 1)[0]
    assert header == "r,x1,x2,u"
    assert len(u) == N_SAMPLES
    # At rest (x = xr = sigma = 0) the step reduces to u = K2 r.
    assert r[0] == 1.0 and np.all(x[0] == 0) and u[0] == des.controller.K2[0, 0] * r[0]
    assert np.max(np.abs(u)) == U_MAX  # the scenario reaches the limit


def test_banner_names_version_and_design_hash_but_no_date(gen):
    code = gen["float"]
    for name, text in code.files.items():
        head = text[:600]
        assert f"lqrdob-casadi {__version__}" in head and code.design_hash in head, name
        assert not re.search(r"\b20\d\d-\d\d-\d\d\b|\d\d:\d\d:\d\d", text), name
    assert f'#define LQRDOB_DESIGN_SHA256 "{code.design_hash}"' in code.files["lqrdob.h"]
    assert code.design_hash != gen["double"].design_hash  # the real type changes the numerics


def test_two_runs_write_byte_identical_files(gen, tmp_path):
    fresh = design(saturated_config())  # a second, independent run of the design, LMIs included
    generate(fresh, tmp_path, options=CodegenOptions(real="double"))
    for p in sorted(gen["double"].directory.iterdir()):
        assert (tmp_path / p.name).read_bytes() == p.read_bytes(), p.name
    for key in ("float", "double-params", "float-params"):
        assert render(fresh, gen[key].options).files == gen[key].files, key


# ---- builds ---------------------------------------------------------------------------------------------------


@needs_gcc
@pytest.mark.parametrize("key", ["double", "float-params"])
def test_objects_use_no_heap_stdio_or_libm(gen, key, tmp_path):
    objs = objects(gen[key], tmp_path)
    undefined = {name for t, name in nm_symbols(objs) if t == "U"}
    assert not undefined, undefined  # the core is a static function of lqrdob.c: nothing outside is called
    core = gen[key].files["lqrdob.c"]
    assert not re.search(r"\b(fmin|fmax|fabs|sqrt)\w*\s*\(", core)
    assert "#include <math.h>" not in core and "alloc_mem" not in core


@needs_gcc
@pytest.mark.parametrize("key", ["double", "float-params"])
def test_no_mutable_globals_only_code_and_constants(gen, key, tmp_path):
    syms = nm_symbols(objects(gen[key], tmp_path))
    # D/d: initialised data, B/b: bss, C: common, G/g/S/s: small data. Constants are R/r, code T/t.
    mutable = {s for s in syms if s[0] in "DdBbCGgSs"}
    assert not mutable, mutable
    exported = {name for t, name in syms if t in "TR"}
    assert all(name.startswith("lqrdob_") for name in exported), exported


@needs_gcc
def test_prefix_renames_every_symbol_and_macro(des, tmp_path):
    code = generate(des, tmp_path, options=CodegenOptions(prefix="tilt", real="float", params=True), vectors=False)
    assert sorted(code.files) == ["tilt.c", "tilt.h"]
    exported = {name for t, name in nm_symbols(objects(code, tmp_path)) if t.isupper() and t != "U"}
    assert exported and all(name.startswith("tilt_") for name in exported), exported
    macros = re.findall(r"^#define (\w+)", code.files["tilt.h"], re.M)
    assert macros and all(m.startswith("TILT_") for m in macros), macros
    code_lines = [ln for ln in code.files["tilt.h"].splitlines() if not ln.lstrip().startswith(("/*", "*"))]
    assert not any("lqrdob" in ln for ln in code_lines)


# ---- the C code equals the CasADi step --------------------------------------------------------------------------


def test_replay_reproduces_the_casadi_step_over_the_40_s_vectors(gen, replay):
    rc, rel, out = replay_rel_error(replay["double"], gen["double"].vectors, 1e-12)
    assert rc == 0 and rel <= 1e-12, out
    assert f"{N_SAMPLES} rows" in out and "saturated samples    0" not in out


def test_params_build_replays_the_vectors_with_its_default_parameters(gen, replay):
    rc, rel, out = replay_rel_error(replay["double-params"], gen["double-params"].vectors, 1e-12)
    assert rc == 0 and rel <= 1e-12, out


def test_replay_exits_nonzero_over_its_threshold(gen, replay):
    rc, rel, out = replay_rel_error(replay["float"], gen["double"].vectors, 1e-9, rows=2000)
    assert rc == 1 and rel > 1e-9 and "FAIL" in out


def test_float_replay_of_the_40_s_vectors_drifts_no_more_than_the_stated_5e_3(gen, replay):
    # Open loop (x replayed from the double run, not fed back) the observer is an integrator of
    # L (Phi - I) x + L Gamma (u_f + u_l) (docs/paper-notes.md, observer implementation), so the 1-ulp rounding of
    # each double x into float is integrated without bound: measured 3.0e-3 of max |u| over 40 s.
    # The 1e-4 bar applies in the loop, where the plant closes that integrator (next test).
    rc, rel, out = replay_rel_error(replay["float"], gen["double"].vectors, 5e-3)
    assert rc == 0 and rel <= 5e-3, out
    assert rel > 1e-6, out  # it really ran in single precision


@pytest.mark.filterwarnings("ignore:the step is not a CasADi expression")  # an External step runs in the VM
def test_float_build_in_the_loop_stays_within_1e_5_of_the_double_build(gen, des):
    # Closed loop the plant gives the observer back its forgetting. Measured 1.1e-6; it was 2.4e-4
    # while the reference model was kept as xr itself, whose last increments near 0.25 rad fall
    # below half a float ulp (the deviation form e_r = xr - M_r r_prev removed that dead band).
    _, _, u_ref = read_vectors(gen["double"].vectors)
    _, _, u = golden_vectors(des, sil.compiled_step(des, real="float"))
    rel = np.max(np.abs(u - u_ref)) / np.max(np.abs(u_ref))
    assert rel <= 1e-5
    assert rel > 1e-7  # it really ran in single precision


def _random_inputs(n, seed, nx=2, scale=3.0):
    rng = np.random.default_rng(seed)
    return [
        (rng.normal(size=nx) * scale, float(rng.normal() * scale), rng.normal(size=nx + 2) * scale) for _ in range(n)
    ]


@needs_gcc
def test_sil_step_equals_the_casadi_step_on_random_inputs(des):
    f = sil.compiled_step(des, options=WIDE["double"])  # the arithmetic, beyond the plausibility bound too
    g = controller_step(des.controller)
    assert f.name_in() == g.name_in() and f.name_out() == g.name_out()
    saturated = 0
    for x, r, s in _random_inputs(300, seed=1):
        got = [np.asarray(v).ravel() for v in f(x, r, s)]
        want = [np.asarray(v).ravel() for v in g(x, r, s)]
        for a, b in zip(got, want):
            np.testing.assert_allclose(a, b, rtol=1e-15, atol=1e-15)
        saturated += abs(float(want[3][0])) > U_MAX
    assert saturated > 50  # the saturated branch was exercised


@needs_gcc
def test_float_sil_step_equals_the_casadi_step_to_single_precision(des):
    f = sil.compiled_step(des, options=WIDE["float"])
    g = controller_step(des.controller)
    c = des.controller
    gains = sum(np.abs(m).sum() for m in (c.K1, c.K2, c.K, c.L)) + 1.0
    for x, r, s in _random_inputs(300, seed=2):
        scale = gains * (1 + np.max(np.abs(np.r_[x, r, s])))  # u is a sum of terms of this size
        for a, b in zip(f(x, r, s), g(x, r, s)):
            np.testing.assert_allclose(np.asarray(a).ravel(), np.asarray(b).ravel(), rtol=0, atol=2e-7 * scale)


def _run(c, inputs):
    return [(c.step(x, r), c.state()) for x, r in inputs]


def test_two_interleaved_states_run_like_two_separate_runs(controllers):
    b = controllers["double"]
    rng = np.random.default_rng(3)
    ins_a = [(rng.normal(size=2), 1.0) for _ in range(200)]
    ins_b = [(rng.normal(size=2) * 2, -0.5) for _ in range(200)]
    alone_a, alone_b = _run(sil.CController(b), ins_a), _run(sil.CController(b), ins_b)
    ca_, cb_ = sil.CController(b), sil.CController(b)
    inter_a, inter_b = [], []
    for ia, ib in zip(ins_a, ins_b):
        inter_a.append((ca_.step(*ia), ca_.state()))
        inter_b.append((cb_.step(*ib), cb_.state()))
    for got, want in ((inter_a, alone_a), (inter_b, alone_b)):
        for (ug, sg), (uw, sw) in zip(got, want):
            assert ug == uw and np.array_equal(sg["s"], sw["s"]) and sg["d_hat"] == sw["d_hat"]


@pytest.mark.parametrize("real", ["double", "float"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("where", ["x1", "x2", "r"])
def test_nonfinite_input_holds_output_and_state_then_recovers(controllers, des, real, bad, where):
    c = sil.CController(controllers[real])
    g = controller_step(des.controller)
    x_bad, r_bad = np.array([0.1, 0.0]), 1.0
    if where == "r":
        r_bad = bad
    else:
        x_bad[int(where[1]) - 1] = bad
    # Before any valid sample the output is 0.
    assert c.step(x_bad, r_bad) == (0.0, REJECTED_INPUT)
    s = np.zeros(des.controller.ns)
    for k in range(20):
        x = np.array([0.01 * k, 0.1])
        u, flags = c.step(x, 1.0)
        s = np.asarray(g(x, 1.0, s)[1]).ravel()
    held = c.state()
    for n in range(1, 4):
        assert c.step(x_bad, r_bad) == (u, REJECTED_INPUT)
        now = c.state()
        assert np.array_equal(now["s"], held["s"]) and now["d_hat"] == held["d_hat"]
        assert now["flags"] == REJECTED_INPUT and now["n_rejected"] == held["n_rejected"] + n
    # Recovery: the next finite sample continues from the held state, as the CasADi step does.
    x = np.array([0.2, 0.1])
    u_next, flags = c.step(x, 1.0)
    want = g(x, 1.0, s)
    tol = 1e-15 if real == "double" else 1e-5
    assert flags & REJECTED_INPUT == 0 and np.isfinite(u_next)
    np.testing.assert_allclose(u_next, float(want[0]), atol=tol)
    np.testing.assert_allclose(c.state()["s"], np.asarray(want[1]).ravel(), atol=tol)


def test_saturation_limits_u_sets_the_flag_and_feeds_the_observer_the_applied_u(controllers, des):
    ctrl = des.controller
    g = controller_step(ctrl)
    f = sil.compiled_step(des, options=WIDE["double"])
    c = sil.CController(controllers["double"])
    L, LPmI, LG = ctrl.L.ravel(), (ctrl.L @ ctrl.Phi_minus_I).ravel(), float((ctrl.L @ ctrl.Gamma)[0, 0])
    seen = 0
    for x, r, s in _random_inputs(200, seed=4):
        c.reset()
        c.set_s(s)
        u, flags = c.step(x, r)
        u_raw = float(g(x, r, s)[3])
        assert abs(u) <= U_MAX
        if abs(u_raw) > U_MAX:
            seen += 1
            assert flags == SATURATED and u == np.sign(u_raw) * U_MAX
            # The observer update of the docstring, in numpy, with the applied (saturated) u.
            d_hat = s[2] + L @ x
            sigma_next = s[2] - LPmI @ x - LG * (u + d_hat)
            got = c.state()["s"][2]
            np.testing.assert_allclose(got, sigma_next, rtol=1e-12, atol=1e-12)
            assert abs(got - (s[2] - LPmI @ x - LG * (u_raw + d_hat))) > 1e-6
            np.testing.assert_array_equal(np.asarray(f(x, r, s)[1]).ravel(), np.asarray(g(x, r, s)[1]).ravel())
        else:
            assert flags == 0 and u == u_raw
    assert seen > 50


@needs_gcc
def test_params_struct_retunes_without_recompiling(des):
    c = sil.CController(sil.build(des, real="double", params=True))
    g = controller_step(des.controller, parametric=True)
    p = controller_parameters(des.controller).copy()
    p[-1] = 0.5  # u_max, the last entry of parameter_layout
    p[3:5] *= 0.8  # K
    s = np.zeros(des.controller.ns)
    for x, r, _ in _random_inputs(50, seed=5, scale=0.3):
        u, _flags = c.step(x, r, p=p)
        want = g(x, r, s, p)
        s = np.asarray(want[1]).ravel()
        assert u == float(want[0]) and abs(u) <= 0.5
        np.testing.assert_array_equal(c.state()["s"], s)


# ---- tools: valgrind, sanitizers, the cross build, CMake ---------------------------------------------------------


@_tool("valgrind")
def test_replay_runs_clean_under_valgrind(gen, replay):
    proc = run(
        [
            "valgrind",
            "-q",
            "--error-exitcode=1",
            "--leak-check=full",
            replay["double-params"],
            gen["double-params"].vectors,
            "1e-12",
            "2000",
        ]
    )
    assert "2000 rows" in proc.stdout and proc.stderr == ""


@needs_gcc
def test_replay_runs_clean_with_address_and_undefined_sanitizers(gen, tmp_path):
    code = gen["double"]
    exe = tmp_path / "replay-asan"
    cmd = [
        "gcc",
        *STRICT_C[:-1],
        "-O1",
        "-g",
        "-fsanitize=address,undefined",
        "-fno-sanitize-recover=all",
        "-I",
        code.directory,
        CODEGEN / "replay.c",
        *[code.directory / s for s in code.sources],
        "-o",
        exe,
    ]
    if subprocess.run([str(c) for c in cmd], capture_output=True).returncode != 0:
        pytest.skip("gcc cannot link with -fsanitize=address,undefined here (libasan/libubsan missing)")
    run([exe, code.vectors, "1e-12", "20000"])


@needs_arm
def test_float_build_cross_compiles_for_cortex_m4f_in_single_precision(gen, tmp_path):
    code = gen["float"]
    objs = objects(code, tmp_path, cc="arm-none-eabi-gcc", flags=M4F)
    undefined = {name for t, name in nm_symbols(objs, nm="arm-none-eabi-nm") if t == "U"}
    assert not undefined, undefined  # no __aeabi_d* (soft double), no libm, no separate core
    asm = run(["arm-none-eabi-objdump", "-d", "--no-show-raw-insn", *objs]).stdout
    assert ".f32" in asm and ".f64" not in asm and "__aeabi_d" not in asm
    sizes = run(["arm-none-eabi-size", *objs]).stdout
    print(sizes)
    text = sum(int(line.split()[0]) for line in sizes.splitlines()[1:])
    assert 0 < text < 4096


@needs_gcc
@_tool("cmake")
def test_cmake_add_subdirectory_builds_a_firmware_like_target(gen, tmp_path):
    proj = tmp_path / "fw"
    proj.mkdir()
    (proj / "main.c").write_text(
        '#include "lqrdob.h"\nint main(void) {\n    lqrdob_state s;\n    lqrdob_real x[LQRDOB_NX] = {0};\n'
        "    lqrdob_real u;\n    lqrdob_init(&s);\n    return lqrdob_step(&s, x, (lqrdob_real)1, &u);\n}\n"
    )
    (proj / "CMakeLists.txt").write_text(
        "cmake_minimum_required(VERSION 3.13)\nproject(fw C)\n"
        f'set(LQRDOB_GENERATED_DIR "{gen["float"].directory}" CACHE PATH "" FORCE)\n'
        'set(LQRDOB_WERROR ON CACHE BOOL "" FORCE)\n'
        f'add_subdirectory("{CODEGEN}" lqrdob)\n'
        "add_executable(fw main.c)\ntarget_link_libraries(fw PRIVATE lqrdob::controller)\n"
    )
    build = tmp_path / "build"
    run(["cmake", "-S", proj, "-B", build, "-DCMAKE_C_COMPILER=gcc"])
    run(["cmake", "--build", build])
    assert subprocess.run([str(build / "fw")]).returncode == 0  # at rest, r = 1: no flag
    assert not (build / "lqrdob" / "lqrdob_replay").exists()  # host tools stay out of a firmware build


# ---- the command -----------------------------------------------------------------------------------------------


def test_cli_codegen_writes_the_folder_and_rejects_a_bad_prefix(tmp_path, capsys):
    from lqrdob_casadi.cli import main

    assert (
        main(["codegen", "--preset", "paper", "-o", str(tmp_path), "--real", "float", "--no-vectors", "--unbounded"])
        == 0
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lqrdob.c", "lqrdob.h"]
    assert "No actuator limit" in (tmp_path / "lqrdob.h").read_text()  # the paper preset has no u_max
    assert main(["codegen", "-o", str(tmp_path), "--prefix", "Tilt"]) == 2
    assert "prefix must be a lower-case C identifier" in capsys.readouterr().err
