"""The CMake package (issue 21, item 6): install + find_package, and lqrdob_generate() at build time.

A small consumer project is configured, built and run against the installed controller; its program
checks the step against a number computed here by the CasADi step. lqrdob_generate() runs the real
``lqrdob`` command from the build and refuses a design whose hash is not the one given.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from codegen_support import CODEGEN, U_MAX, design_of, run

from lqrdob_casadi.ccode import CodegenOptions, generate, render
from lqrdob_casadi.symbolic import controller_step

pytestmark = [
    pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake is not installed"),
    pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed"),
]
LQRDOB = Path(sys.executable).with_name("lqrdob")

# A consumer: one step from rest, its u printed with 17 digits.
MAIN = r"""#include <stdio.h>
#include "%(p)s.h"
int main(void)
{
    %(p)s_state s;
    %(p)s_real x[%(P)s_NX] = {0.01, 0.02};
    %(p)s_real u;
    uint32_t flags;
    %(p)s_init(&s);
    flags = %(p)s_step(&s, x, (%(p)s_real)0.2, &u);
    printf("%%.17g %%u\n", (double)u, (unsigned)flags);
    return 0;
}
"""


def _consumer(tmp_path, cmake_body, p="lqrdob"):
    proj = tmp_path / "consumer"
    proj.mkdir()
    (proj / "main.c").write_text(MAIN % {"p": p, "P": p.upper()})
    (proj / "CMakeLists.txt").write_text(
        "cmake_minimum_required(VERSION 3.13)\nproject(consumer C)\n" + cmake_body + "\nadd_executable(app main.c)\n"
    )
    return proj


def _expected_u():
    d = design_of(U_MAX, 0)
    return float(controller_step(d.controller)([0.01, 0.02], 0.2, np.zeros(d.controller.ns))[0])


def test_install_and_find_package_link_a_consumer(tmp_path):
    gen = tmp_path / "gen"
    code = generate(design_of(U_MAX, 0), gen, options=CodegenOptions(prefix="tilt"), vectors=False)
    inst = tmp_path / "inst"
    build = tmp_path / "build-lib"
    run(
        [
            "cmake",
            "-S",
            CODEGEN,
            "-B",
            build,
            f"-DLQRDOB_GENERATED_DIR={gen}",
            "-DLQRDOB_PREFIX=tilt",
            "-DLQRDOB_BUILD_REPLAY=OFF",
            "-DCMAKE_C_COMPILER=gcc",
            f"-DCMAKE_INSTALL_PREFIX={inst}",
        ]
    )
    run(["cmake", "--build", build])
    run(["cmake", "--install", build])
    assert (inst / "include" / "tilt.h").exists()
    proj = _consumer(
        tmp_path,
        "find_package(tilt_controller 0.1 REQUIRED)\n"
        'if(NOT tilt_controller_DESIGN_SHA256 STREQUAL "' + code.design_hash + '")\n'
        '  message(FATAL_ERROR "wrong design hash ${tilt_controller_DESIGN_SHA256}")\nendif()\n'
        'if(NOT COMMAND lqrdob_generate)\n  message(FATAL_ERROR "no lqrdob_generate")\nendif()\n',
        p="tilt",
    )
    with open(proj / "CMakeLists.txt", "a") as fh:
        fh.write("target_link_libraries(app PRIVATE tilt::controller)\n")
    cbuild = tmp_path / "build-app"
    run(["cmake", "-S", proj, "-B", cbuild, f"-DCMAKE_PREFIX_PATH={inst}", "-DCMAKE_C_COMPILER=gcc"])
    run(["cmake", "--build", cbuild])
    u, flags = run([cbuild / "app"]).stdout.split()
    assert float(u) == pytest.approx(_expected_u(), rel=1e-14) and flags == "0"


@pytest.mark.skipif(not LQRDOB.exists(), reason="the lqrdob command is not installed beside this python")
def test_lqrdob_generate_runs_the_generator_at_build_time_and_checks_the_hash(tmp_path):
    from lqrdob_casadi.model.config import load
    from lqrdob_casadi.synthesis.pipeline import design

    config = CODEGEN / "paper-2V.toml"
    d = design(load(config))
    want = render(d).design_hash  # the Python API's hash of what the command will generate
    body = (
        f'include("{CODEGEN / "cmake" / "lqrdob_generate.cmake"}")\n'
        f'lqrdob_generate(ctl CONFIG "{config}" OUTPUT gen LQRDOB "{LQRDOB}" DESIGN_SHA256 "${{EXPECTED}}")\n'
        "target_link_libraries(app PRIVATE ctl)\n"
    )
    proj = _consumer(tmp_path, body.replace("add_executable", ""))
    # add_executable must come before target_link_libraries: move it up.
    text = (proj / "CMakeLists.txt").read_text().replace("add_executable(app main.c)\n", "")
    text = text.replace("include(", "add_executable(app main.c)\ninclude(", 1)
    (proj / "CMakeLists.txt").write_text(text)
    build = tmp_path / "build"
    run(["cmake", "-S", proj, "-B", build, f"-DEXPECTED={want}", "-DCMAKE_C_COMPILER=gcc"])
    run(["cmake", "--build", build], timeout=600)
    assert (build / "gen" / "lqrdob.c").exists() and not (build / "gen" / "vectors.csv").exists()
    u, flags = run([build / "app"]).stdout.split()
    want_u = float(controller_step(d.controller)([0.01, 0.02], 0.2, np.zeros(d.controller.ns))[0])
    assert float(u) == pytest.approx(want_u, rel=1e-14) and flags == "0"
    # Another hash: the build fails, naming both, and leaves no generated source to build from.
    bad = tmp_path / "build-bad"
    run(["cmake", "-S", proj, "-B", bad, f"-DEXPECTED={'0' * 64}", "-DCMAKE_C_COMPILER=gcc"])
    proc = subprocess.run(["cmake", "--build", str(bad)], capture_output=True, text=True, timeout=600)
    assert proc.returncode != 0
    said = " ".join((proc.stdout + proc.stderr).split())  # CMake wraps its messages
    assert f"design sha256 {want}, expected {'0' * 64}" in said
    assert not (bad / "gen" / "lqrdob.c").exists()


def test_a_competitor_and_the_dob_lqr_link_into_one_program_with_their_default_prefixes(tmp_path):
    # The A/B test of issue 21: two generated controllers in one firmware, no symbol in common.
    from lqrdob_casadi.cli import main

    cfg = str(CODEGEN / "paper-2V.toml")
    assert main(["codegen", cfg, "-o", str(tmp_path / "a"), "--no-vectors"]) == 0
    assert (
        main(["codegen", cfg, "-o", str(tmp_path / "b"), "--no-vectors", "--controller", "pid", "--knob", "300"]) == 0
    )
    assert sorted(p.name for p in (tmp_path / "b").iterdir()) == ["pid.c", "pid.h"]
    (tmp_path / "ab.c").write_text(
        '#include "lqrdob.h"\n#include "pid.h"\nint main(void)\n{\n    lqrdob_state a;\n    pid_state b;\n'
        "    double x[2] = {0.0, 0.0};\n    double ua, ub;\n    lqrdob_init(&a);\n    pid_init(&b);\n"
        "    return (int)(lqrdob_step(&a, x, 0.0, &ua) | pid_step(&b, x, 0.0, &ub));\n}\n"
    )
    exe = tmp_path / "ab"
    run(
        [
            "gcc",
            "-std=c99",
            "-Wall",
            "-Werror",
            "-I",
            tmp_path / "a",
            "-I",
            tmp_path / "b",
            tmp_path / "ab.c",
            tmp_path / "a" / "lqrdob.c",
            tmp_path / "b" / "pid.c",
            "-o",
            exe,
        ]
    )
    assert subprocess.run([str(exe)]).returncode == 0


def _configure_build_install(tmp_path, gen, *defs):
    build, inst = tmp_path / "build-x", tmp_path / "inst-x"
    run(["cmake", "-S", CODEGEN, "-B", build, f"-DLQRDOB_GENERATED_DIR={gen}", f"-DCMAKE_INSTALL_PREFIX={inst}", *defs])
    run(["cmake", "--build", build])
    run(["cmake", "--install", build])
    cache = (build / "CMakeCache.txt").read_text()
    return build, inst, cache


def test_cross_compiling_builds_and_installs_the_library_without_an_option(tmp_path):
    # Issue 32: cross-compiling the package failed at link unless -DLQRDOB_BUILD_REPLAY=OFF was given
    # (the replay harness is a host program). Bare metal is emulated with the host compiler: the system
    # Generic and a link with no C runtime (-nostdlib: no crt0, no libc, as a bare-metal toolchain
    # without the firmware's startup code), on which the harness does not link (the old default: ld
    # fails on lqrdob_replay).
    gen = tmp_path / "gen"
    generate(design_of(U_MAX, 0), gen, vectors=True)
    build, inst, cache = _configure_build_install(
        tmp_path, gen, "-DCMAKE_SYSTEM_NAME=Generic", "-DCMAKE_C_COMPILER=gcc", "-DCMAKE_EXE_LINKER_FLAGS=-nostdlib"
    )
    assert "LQRDOB_BUILD_REPLAY:BOOL=OFF" in cache
    assert not list(build.rglob("lqrdob_replay*"))
    libs = list(inst.rglob("liblqrdob_controller.a"))
    assert libs and (inst / "include" / "lqrdob.h").exists()
    assert "lqrdob_step" in run(["nm", libs[0]]).stdout
    # On the host the harness still defaults on (and its replay test with it).
    host = tmp_path / "build-host"
    run(["cmake", "-S", CODEGEN, "-B", host, f"-DLQRDOB_GENERATED_DIR={gen}", "-DCMAKE_C_COMPILER=gcc"])
    assert "LQRDOB_BUILD_REPLAY:BOOL=ON" in (host / "CMakeCache.txt").read_text()


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None, reason="arm-none-eabi-gcc is not installed")
def test_the_package_cross_compiles_for_the_m4f_with_its_flags_file(tmp_path):
    gen = tmp_path / "gen"
    generate(design_of(U_MAX, 0), gen, options=CodegenOptions(target="cortex-m4f"), vectors=True)
    flags = (gen / "lqrdob.flags").read_text().strip()
    _, inst, cache = _configure_build_install(
        tmp_path, gen, "-DCMAKE_SYSTEM_NAME=Generic", "-DCMAKE_C_COMPILER=arm-none-eabi-gcc", f"-DCMAKE_C_FLAGS={flags}"
    )
    assert "LQRDOB_BUILD_REPLAY:BOOL=OFF" in cache
    (lib,) = inst.rglob("liblqrdob_controller.a")
    assert "__aeabi_" not in run(["arm-none-eabi-nm", "-u", lib]).stdout
    assert ".f32" in run(["arm-none-eabi-objdump", "-d", lib]).stdout
