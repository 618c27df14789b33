"""``--target host|cortex-m4f|cortex-m7`` (issue 21, item 5): the real type and the build flags.

Expected: the Arm toolchain's own output (``nm -u``, ``objdump -d``) says whether the arithmetic is in
the FPU's hardware or in library calls; the ACLE ``__ARM_FP`` macro decides the guard.
"""

from __future__ import annotations

import re
import subprocess

import pytest
from codegen_support import STRICT_C, U_MAX, design_of, run, tool

from lqrdob_casadi.ccode import CodegenOptions, generate, render
from lqrdob_casadi.errors import ConfigError


def test_the_target_chooses_the_real_type_and_refuses_double_on_an_m4f():
    assert CodegenOptions().real == "double" and CodegenOptions().target == "host"
    assert CodegenOptions(target="cortex-m4f").real == "float"
    assert CodegenOptions(target="cortex-m7").real == "double"
    assert CodegenOptions(target="cortex-m7", real="float").real == "float"  # the M7 has single precision too
    with pytest.raises(ConfigError, match=r"expected real = float .* got --real double --target cortex-m4f"):
        CodegenOptions(target="cortex-m4f", real="double")
    with pytest.raises(ConfigError, match=r"target must be one of \['host', 'cortex-m4f', 'cortex-m7'\]; got 'm4'"):
        CodegenOptions(target="m4")


def test_the_flags_file_is_written_for_a_processor_and_not_for_the_host():
    d = design_of(U_MAX, 0)
    assert sorted(render(d).files) == ["lqrdob.c", "lqrdob.h"]
    files = render(d, CodegenOptions(target="cortex-m7")).files
    assert files["lqrdob.flags"] == "-mcpu=cortex-m7 -mthumb -mfpu=fpv5-d16 -mfloat-abi=hard\n"
    assert "target cortex-m7, real = double" in files["lqrdob.h"]
    assert render(d, CodegenOptions(target="cortex-m7")).design_hash != render(d).design_hash


def test_cli_target_and_the_m4f_double_refusal(tmp_path, capsys):
    from codegen_support import CODEGEN

    from lqrdob_casadi.cli import main

    cfg = str(CODEGEN / "paper-2V.toml")
    assert main(["codegen", cfg, "-o", str(tmp_path), "--no-vectors", "--target", "cortex-m4f"]) == 0
    assert "typedef float lqrdob_real;" in (tmp_path / "lqrdob.h").read_text()
    assert (tmp_path / "lqrdob.flags").read_text().startswith("-mcpu=cortex-m4 ")
    capsys.readouterr()
    bad = ["codegen", cfg, "-o", str(tmp_path / "b"), "--no-vectors", "--target", "cortex-m4f", "--real", "double"]
    assert main(bad) == 2
    assert "--target cortex-m4f" in capsys.readouterr().err


def _objects(tmp_path, target, extra=()):
    gen = tmp_path / target
    generate(design_of(U_MAX, 0), gen, options=CodegenOptions(target=target), vectors=False)
    flags = (gen / "lqrdob.flags").read_text().split()
    obj = tmp_path / f"{target}.o"
    cmd = ["arm-none-eabi-gcc", *STRICT_C, *flags, *extra, "-I", gen, "-c", gen / "lqrdob.c", "-o", obj]
    return gen, obj, cmd


@tool("arm-none-eabi-gcc")
@pytest.mark.parametrize("target, hw", [("cortex-m4f", r"\.f32"), ("cortex-m7", r"\.f64")])
def test_each_target_builds_with_its_flags_with_the_arithmetic_in_the_fpu(tmp_path, target, hw):
    _, obj, cmd = _objects(tmp_path, target)
    run(cmd)
    undefined = run(["arm-none-eabi-nm", "-u", obj]).stdout
    assert "__aeabi_" not in undefined, undefined  # no soft-float helper at all
    dis = run(["arm-none-eabi-objdump", "-d", obj]).stdout
    assert len(re.findall(rf"\bv(mul|add|sub){hw}\b", dis)) > 10


@tool("arm-none-eabi-gcc")
@pytest.mark.parametrize(
    "target, wrong",
    [
        ("cortex-m7", ["-mfpu=fpv4-sp-d16"]),  # an M4F's FPU: double would be soft-float
        ("cortex-m4f", ["-mfloat-abi=soft"]),  # no FPU at all
    ],
)
def test_a_build_without_the_fpu_the_real_type_needs_stops_with_an_error(tmp_path, target, wrong):
    _, _, cmd = _objects(tmp_path, target, extra=wrong)
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True)
    assert proc.returncode != 0 and f"generated for {target}" in proc.stderr, proc.stderr[-2000:]


# ---- issue 32, item 7: a double build is refused on Arm without double hardware, whatever --target said -------

M4F = ["-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"]  # single precision only
M7 = ["-mcpu=cortex-m7", "-mthumb", "-mfpu=fpv5-d16", "-mfloat-abi=hard"]  # double precision


def _host_build(tmp_path, real):
    gen = tmp_path / f"host-{real}"
    generate(design_of(U_MAX, 0), gen, options=CodegenOptions(real=real), vectors=False)  # --target host
    return gen


@pytest.mark.parametrize(
    "real, defines, refused",
    [
        # ACLE's __ARM_FP for each FPU (what arm-none-eabi-gcc predefines): fpv4-sp-d16 0x6, fpv5-d16 0xE,
        # none (-mfloat-abi=soft) not defined. Defined here by hand, on the host compiler, to run the guard
        # without the Arm toolchain; the test below runs the real cross-compiler.
        ("double", ["-D__arm__", "-D__ARM_FP=6"], True),  # an M4F: double would be soft-float
        ("double", ["-D__arm__"], True),  # no FPU
        ("double", ["-D__thumb__", "-D__ARM_FP=4"], True),
        ("double", ["-D__arm__", "-D__ARM_FP=14"], False),  # an M7's fpv5-d16
        ("double", [], False),  # not Arm: no check
        ("float", ["-D__arm__"], False),  # host float: unchecked (a core without an FPU has no other choice)
        ("float", ["-D__arm__", "-D__ARM_FP=6"], False),
    ],
)
def test_the_guard_of_a_host_build_refuses_double_without_double_hardware(tmp_path, real, defines, refused):
    gen = _host_build(tmp_path, real)
    cmd = ["gcc", *STRICT_C, *defines, "-fsyntax-only", "-I", str(gen), str(gen / "lqrdob.c")]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if refused:
        assert proc.returncode != 0 and "real = double on an Arm core without a double-precision FPU" in proc.stderr
        assert "--real float" in proc.stderr and "fpv5-d16" in proc.stderr  # the two ways out, named
    else:
        assert proc.returncode == 0, proc.stderr[-2000:]


@tool("arm-none-eabi-gcc")
def test_a_host_double_build_cross_compiled_for_an_m4f_stops_and_for_an_m7_builds_in_hardware(tmp_path):
    # Issue 32: `lqrdob codegen` (default --target host, double) cross-compiled for a Cortex-M4F linked
    # 8 __aeabi_d* helpers silently. Now it stops; for the M7's double FPU it builds with .f64 arithmetic.
    gen = _host_build(tmp_path, "double")
    base = ["arm-none-eabi-gcc", *STRICT_C, "-I", gen, "-c", gen / "lqrdob.c"]
    for flags in (M4F, ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=soft"], ["-mcpu=cortex-m3", "-mthumb"]):
        proc = subprocess.run([str(c) for c in [*base, *flags, "-o", tmp_path / "x.o"]], capture_output=True, text=True)
        assert proc.returncode != 0 and "real = double on an Arm core" in proc.stderr, (flags, proc.stderr[-2000:])
    obj = tmp_path / "m7.o"
    run([*base, *M7, "-o", obj])
    assert "__aeabi_d" not in run(["arm-none-eabi-nm", "-u", obj]).stdout
    assert re.search(r"\bv(mul|add)\.f64\b", run(["arm-none-eabi-objdump", "-d", obj]).stdout)
