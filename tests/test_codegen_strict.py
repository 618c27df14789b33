"""The generated C under a strict firmware build, and what its header says (issue 8, defects 1, 4, 5, 6).

Every variant (double/float x limit/no limit x params/baked x delay 0/1, and a non-default prefix) is
built with gcc and clang (where installed), as C99 and as C++11, under the strict flag set.
"""

from __future__ import annotations

import itertools
import json
import re
import shutil
import subprocess

import numpy as np
import pytest
from codegen_support import CODEGEN, M4F, STRICT_C, STRICT_CXX, U_MAX, design_of, run, tool

from lqrdob_casadi.analysis.simulate import simulate
from lqrdob_casadi.ccode import CodegenOptions, generate, render
from lqrdob_casadi.ccode.vectors import read_vectors

VARIANTS = [
    dict(real=real, u_max=u_max, params=params, delay=delay, prefix="lqrdob")
    for real, u_max, params, delay in itertools.product(("double", "float"), (U_MAX, None), (False, True), (0, 1))
] + [dict(real="float", u_max=U_MAX, params=True, delay=1, prefix="tilt_x")]
# A design without a limit warns at every generate(); here that is expected (the warning has its own test).
pytestmark = pytest.mark.filterwarnings("ignore::lqrdob_casadi.ccode.generate.UnboundedOutputWarning")
COMPILERS = [("gcc", STRICT_C), ("clang", STRICT_C), ("g++", STRICT_CXX), ("clang++", STRICT_CXX)]


def _id(v):
    limit, params = "limit" if v["u_max"] else "nolimit", "params" if v["params"] else "baked"
    return f"{v['real']}-{limit}-{params}-delay{v['delay']}-{v['prefix']}"


@pytest.fixture(scope="module")
def variants(tmp_path_factory):
    root = tmp_path_factory.mktemp("variants")
    out = {}
    for v in VARIANTS:
        opts = CodegenOptions(prefix=v["prefix"], real=v["real"], params=v["params"])
        out[_id(v)] = generate(design_of(v["u_max"], v["delay"]), root / _id(v), options=opts, vectors=False)
    return out


@pytest.mark.parametrize("cc, flags", COMPILERS, ids=[c for c, _ in COMPILERS])
@pytest.mark.parametrize("variant", [_id(v) for v in VARIANTS])
def test_every_variant_builds_under_the_strict_flag_set(variants, variant, cc, flags, tmp_path):
    if shutil.which(cc) is None:
        pytest.skip(f"{cc} is not installed")
    code = variants[variant]
    for src in code.sources:
        run([cc, *flags, "-I", code.directory, "-c", code.directory / src, "-o", tmp_path / (src + ".o")])


def test_the_core_is_a_static_inlined_function_and_the_object_exports_only_the_api(variants, tmp_path):
    code = variants["float-limit-params-delay1-tilt_x"]
    assert sorted(code.files) == ["tilt_x.c", "tilt_x.h"]
    c, h = code.files["tilt_x.c"], code.files["tilt_x.h"]
    assert re.search(r"^static void tilt_x_core\(", c, re.M) and "tilt_x_core" not in h
    assert re.search(r"^#ifndef TILT_X_H\n#define TILT_X_H$", h, re.M) and h.rstrip().endswith("#endif /* TILT_X_H */")
    for meta in ("name_in", "name_out", "sparsity_in", "sparsity_out", "_work", "_n_in(", "checkout", "incref"):
        assert meta not in c + h, meta
    assert "_CASADI_NAMESPACE_CONCAT" not in c and "##" not in c
    if shutil.which("nm") and shutil.which("gcc"):
        obj = tmp_path / "tilt_x.o"
        run(["gcc", *STRICT_C, "-O2", "-I", code.directory, "-c", code.directory / "tilt_x.c", "-o", obj])
        syms = run(["nm", obj]).stdout
        exported = {ln.split()[-1] for ln in run(["nm", "--defined-only", "-g", obj]).stdout.splitlines()}
        # The API of tilt_x.h (its function and object declarations), nothing else.
        declared = set(re.findall(r"\b(tilt_x_\w+)\((?:const )?tilt_x_(?:state|params)", h))
        declared |= set(re.findall(r"^extern const tilt_x_params (tilt_x_\w+);", h, re.M))
        assert exported == declared and "tilt_x_params_default" in exported, (exported, declared)
        assert "tilt_x_core" not in syms  # called once: inlined into the step at -O2, no call left


def test_the_wrapper_has_no_unreachable_core_return_code_path(variants):
    c = variants["double-limit-baked-delay0-lqrdob"].files["lqrdob.c"]
    calls = re.findall(r"^( +)(.*)\blqrdob_core\((.*)$", c, re.M)
    assert len(calls) == 1 and calls[0][1] == "" and calls[0][2].endswith(");"), calls  # a statement, not tested


# ---- defect 1: the delay reaches the C, the vectors come from the simulator -----------------------------------


def test_design_hash_changes_with_every_number_and_switch_of_the_step():
    d0, d1, d3 = design_of(U_MAX, 0), design_of(U_MAX, 1), design_of(3.0, 0)
    base = CodegenOptions()
    hashes = {
        "base": render(d0, base).design_hash,
        "delay": render(d1, base).design_hash,
        "u_max": render(d3, base).design_hash,
        "real": render(d0, CodegenOptions(real="float")).design_hash,
        "params": render(d0, CodegenOptions(params=True)).design_hash,
        "prefix": render(d0, CodegenOptions(prefix="tilt")).design_hash,
        "input_max": render(d0, CodegenOptions(input_max=10.0)).design_hash,
        "fault_after": render(d0, CodegenOptions(fault_after=7)).design_hash,
    }
    assert len(set(hashes.values())) == len(hashes), hashes


def test_the_header_documents_the_delayed_step_and_names_u_prev():
    h = render(design_of(U_MAX, 1)).files["lqrdob.h"]
    assert "#define LQRDOB_NS 5" in h
    assert re.search(r"#define LQRDOB_S_U_PREV 4\b", h)
    assert "x_pred" in h and "u_prev" in h
    h0 = render(design_of(U_MAX, 0)).files["lqrdob.h"]
    assert "x_pred" not in h0 and "LQRDOB_S_U_PREV" not in h0


@pytest.mark.parametrize("delay", [0, 1])
def test_vectors_are_the_simulators_run_of_the_configs_scenario(delay, tmp_path):
    d = design_of(U_MAX, delay)
    code = generate(d, tmp_path)
    r, x, u = read_vectors(code.vectors)
    assert np.all(np.isfinite(u)) and np.all(np.isfinite(x))
    # A second method: the simulator's default (parametric) step, not the Function that was generated.
    sim = simulate(d.axis, d.controller, d.config.scenario)
    assert sim.delay == delay == d.controller.delay
    np.testing.assert_array_equal(r, sim.r)
    np.testing.assert_allclose(x, sim.x_meas, rtol=0, atol=1e-12)
    np.testing.assert_allclose(u, sim.u, rtol=0, atol=1e-12 * np.max(np.abs(sim.u)))
    assert np.max(np.abs(u)) == U_MAX


@tool("make")
@tool("gcc")
def test_delay_design_vectors_replay_through_the_c_step_to_1e_12(tmp_path):
    code = generate(design_of(U_MAX, 1), tmp_path / "gen")
    run(
        [
            "make",
            "-s",
            "-C",
            CODEGEN,
            f"GEN={code.directory}",
            f"OUT={tmp_path / 'build'}",
            "CC=gcc",
            "check",
            "TOL=1e-12",
        ]
    )


# ---- defect 5: no limit is said loudly -------------------------------------------------------------------------


def test_codegen_without_u_max_warns_on_stderr_and_in_the_header(tmp_path, capsys):
    from lqrdob_casadi.cli import main

    # Without --unbounded the limit is required: a usage error (exit 2) naming the key and the option.
    assert main(["codegen", "--preset", "paper", "-o", str(tmp_path / "refused"), "--no-vectors"]) == 2
    err = capsys.readouterr().err
    assert "[loop] u_max" in err and "--unbounded" in err and not (tmp_path / "refused").exists()
    assert main(["codegen", "--preset", "paper", "-o", str(tmp_path), "--no-vectors", "--unbounded"]) == 0
    err = capsys.readouterr().err
    assert "UNBOUNDED" in err and "u_max" in err
    h = (tmp_path / "lqrdob.h").read_text()
    assert "UNBOUNDED" in h and "#define LQRDOB_U_MAX" not in h
    assert main(["codegen", str(CODEGEN / "paper-2V.toml"), "-o", str(tmp_path / "b"), "--no-vectors", "--json"]) == 0
    out = capsys.readouterr()
    assert "UNBOUNDED" not in out.err and json.loads(out.out)["u_max"] == U_MAX


# ---- defect 6: names, units, fixed-width counters --------------------------------------------------------------


def test_the_header_names_the_state_indices_and_units():
    h = render(design_of(U_MAX, 0)).files["lqrdob.h"]
    defines = ("LQRDOB_X_POSITION 0", "LQRDOB_X_SPEED 1", "LQRDOB_S_E_R 0", "LQRDOB_S_SIGMA 2", "LQRDOB_S_R_PREV 3")
    for define in defines:
        assert re.search(rf"#define {define}\b", h), define
    assert re.search(r"position.*\brad\b", h) and "rad/s" in h and re.search(r"\bu\b.*\bV\b", h)
    assert "#include <stdint.h>" in h and "uint32_t n_rejected;" in h and "unsigned long" not in h
    core = render(design_of(U_MAX, 0), CodegenOptions(params=True)).files["lqrdob.h"]
    for what in ("M_r", "Phi_r_minus_I", "Gamma"):
        assert re.search(rf"{what}\[?\d*\]?; /\* .*\w{{4}}", core), what  # each constant carries a comment


@tool("arm-none-eabi-gcc")
@pytest.mark.parametrize("real", ["double", "float"])
def test_the_state_struct_has_the_same_size_on_host_and_target(real, tmp_path):
    code = generate(design_of(U_MAX, 1), tmp_path, options=CodegenOptions(real=real), vectors=False)
    probe = tmp_path / "sz.c"
    probe.write_text('#include "lqrdob.h"\nchar state_size[sizeof(lqrdob_state)];\n')
    sizes = []
    for cc, nm, flags in (("gcc", "nm", []), ("arm-none-eabi-gcc", "arm-none-eabi-nm", M4F)):
        obj = tmp_path / f"sz-{cc}.o"
        run([cc, *STRICT_C, *flags, "-I", code.directory, "-c", probe, "-o", obj])
        line = next(ln for ln in run([nm, "-S", obj]).stdout.splitlines() if "state_size" in ln)
        sizes.append(int(line.split()[1], 16))
    assert sizes[0] == sizes[1], sizes


@tool("gcc")
def test_fast_math_is_refused_because_it_removes_the_nan_check(variants, tmp_path):
    code = variants["double-limit-baked-delay0-lqrdob"]
    proc = subprocess.run(
        [
            "gcc",
            *STRICT_C,
            "-ffast-math",
            "-I",
            str(code.directory),
            "-c",
            str(code.directory / "lqrdob.c"),
            "-o",
            str(tmp_path / "x.o"),
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode != 0 and "-ffast-math" in proc.stderr


def test_generate_warns_when_the_design_has_no_limit(tmp_path):
    from lqrdob_casadi.ccode.generate import UnboundedOutputWarning

    with pytest.warns(UnboundedOutputWarning, match="UNBOUNDED"):
        generate(design_of(None, 0), tmp_path / "a", vectors=False)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", UnboundedOutputWarning)
        generate(design_of(U_MAX, 0), tmp_path / "b", vectors=False)  # a limit: no warning


def test_the_core_generator_refuses_a_step_that_needs_libm_or_sparse_slots():
    import casadi as ca

    from lqrdob_casadi.ccode.core import generate_core
    from lqrdob_casadi.errors import CodegenError

    x = ca.SX.sym("x", 2)
    with pytest.raises(CodegenError, match="libm"):
        generate_core(
            ca.Function("t_core", [x], [ca.sqrt(x[0]) + x[1]], ["x"], ["y"]), real="double", real_type="t_real"
        )
    sparse = ca.SX.sym("s", ca.Sparsity.diag(2))
    with pytest.raises(CodegenError, match="sparse"):
        generate_core(
            ca.Function("t_core", [sparse], [sparse[0, 0] * 2.0], ["s"], ["y"]), real="double", real_type="t_real"
        )


def test_a_square_and_a_double_are_written_as_products_that_give_casadis_number(tmp_path):
    # CasADi writes x*x as its inline helper casadi_sq (a call the no-libm check refuses); the core
    # writes the product instead. Compiled, it must give CasADi's own evaluation to the bit.
    import ctypes

    import casadi as ca

    from lqrdob_casadi.ccode.core import generate_core

    x = ca.SX.sym("x", 2)
    f = ca.Function("t_core", [x], [x[0] * x[0] - 2 * x[1]], ["x"], ["y"])
    src = ca.CodeGenerator("probe", {"with_header": False})
    src.add(f)
    assert "casadi_sq(a0)" in src.dump() and "(2.*a1)" in src.dump()  # what CasADi writes: both rewritten
    core = generate_core(f, real="double", real_type="t_real")
    assert "casadi_sq" not in core.body and "a0=(a0*a0);" in core.body
    assert "(2.*" not in generate_core(f, real="float", real_type="t_real").body  # no double literal in float
    c = tmp_path / "sq.c"
    c.write_text(
        "typedef double t_real;\nstruct res { t_real y; };\n"
        "void t_core(const t_real x[2], struct res *out)\n{\n" + core.body + "\n}\n"
    )
    so = tmp_path / "sq.so"
    subprocess.run(
        ["gcc", "-std=c99", "-O2", "-Wall", "-Werror", "-shared", "-fPIC", str(c), "-o", str(so)], check=True
    )
    lib = ctypes.CDLL(str(so))
    out = ctypes.c_double()
    for a, b in [(1.1, 0.3), (-3e150, 1e300), (1e-170, 0.0), (0.1, 0.01)]:
        lib.t_core((ctypes.c_double * 2)(a, b), ctypes.byref(out))
        want = float(f(ca.DM([a, b])))
        assert out.value.hex() == want.hex()


@pytest.mark.parametrize("cc", ["gcc", "clang"])
def test_fabs_fmin_fmax_are_written_as_selections_that_give_cs_numbers(tmp_path, cc):
    # CasADi's helpers for them call libm; the core writes selections with C's rules instead (NaN:
    # fmin/fmax return the other operand, fabs keeps it). Compiled under the strict flags, each must
    # equal the C library's own function, NaN and infinities included.
    import ctypes
    import math

    import casadi as ca

    from lqrdob_casadi.ccode.core import generate_core

    if shutil.which(cc) is None:
        pytest.skip(f"{cc} is not installed")
    x = ca.SX.sym("x", 2)
    outs = [ca.fabs(x[0]), ca.fmin(x[0], x[1]), ca.fmax(x[0], x[1])]
    f = ca.Function("t_core", [x], outs, ["x"], ["a", "lo", "hi"])
    core = generate_core(f, real="double", real_type="t_real")
    assert not re.search(r"\b(casadi_)?f(abs|min|max)\s*\(", core.body)
    c = tmp_path / "sel.c"
    c.write_text(
        "typedef double t_real;\nstruct res { t_real a; t_real lo; t_real hi; };\n"
        "void t_core(const t_real x[2], struct res *out);\n"
        "void t_core(const t_real x[2], struct res *out)\n{\n" + core.body + "\n}\n"
    )
    so = tmp_path / "sel.so"
    run([cc, *STRICT_C, "-shared", "-fPIC", str(c), "-o", str(so)])
    lib, libm = ctypes.CDLL(str(so)), ctypes.CDLL("libm.so.6")
    for name in ("fabs", "fmin", "fmax"):
        getattr(libm, name).restype = ctypes.c_double
    libm.fabs.argtypes = [ctypes.c_double]
    libm.fmin.argtypes = libm.fmax.argtypes = [ctypes.c_double, ctypes.c_double]
    out = (ctypes.c_double * 3)()
    values = [-2.5, -0.0, 0.0, 1e-300, 3.0, math.inf, -math.inf, math.nan]
    for a, b in itertools.product(values, repeat=2):
        lib.t_core((ctypes.c_double * 2)(a, b), out)
        want = [libm.fabs(a), libm.fmin(a, b), libm.fmax(a, b)]
        for got, w in zip(out, want):
            # The same number (a zero's sign is C's choice where both operands are zeros).
            assert (math.isnan(got) and math.isnan(w)) or got == w, (a, b, list(out), want)
        assert math.copysign(1.0, out[0]) == 1.0 or math.isnan(out[0])  # fabs(-0) is +0


def test_an_input_bound_from_which_a_step_at_rest_could_overflow_is_refused():
    from lqrdob_casadi.errors import CodegenError

    # An input is itself a number the step holds: a bound within 1e3 of FLT_MAX can never be proven safe.
    with pytest.raises(CodegenError, match="input_max = 1e\\+36 is too large for real = float"):
        render(design_of(U_MAX, 0), CodegenOptions(real="float", input_max=1e36))
    render(design_of(U_MAX, 0), CodegenOptions(real="double", input_max=1e36))  # double has the room


def test_result_copies_are_found_only_for_unchanged_copies_of_bounded_inputs_or_results():
    # A body written by hand in CasADi's form: what the wrapper may leave out of its result test.
    from lqrdob_casadi.ccode.core import copies

    body = "\n".join(
        [
            "    a0=x[1];",
            "    out->y[0]=a0;",  # a copy of a bounded input
            "    a0=(a0*a1);",
            "    out->y[1]=a0;",  # reassigned first: computed, tested
            "    out->z=a0;",  # the same value as y[1]: a copy of a result
            "    a2=s[0];",
            "    out->w=a2;",  # the state is not bounded by the input test
            "    a3=r;",
            "    a3=(-a3);",
            "    out->v=a3;",  # changed after the copy
            "    a4=r;",
            "    out->q=a4;",
        ]
    )
    assert copies(body) == (("y[0]", "x[1]"), ("z", "y[1]"), ("q", "r"))
