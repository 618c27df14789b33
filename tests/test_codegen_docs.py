"""codegen/README.md and the commands it quotes must not part ways (issue 8, defect 8).

Where a figure is cheap to recompute it is recomputed here with the command the README names beside
it, and compared with the README's text.
"""

from __future__ import annotations

import re
import shutil
import subprocess

import pytest
from codegen_support import CODEGEN, MISRA_DEVIATIONS, ROOT, STRICT_C, U_MAX, design_of, run, tool

from lqrdob_casadi.ccode import CodegenOptions, generate, sil

pytestmark = pytest.mark.filterwarnings("ignore::lqrdob_casadi.ccode.generate.UnboundedOutputWarning")
README = (CODEGEN / "README.md").read_text(encoding="utf-8")


def _number(text: str) -> float:
    return float(text.replace(",", ""))


@pytest.fixture(scope="module")
def replays(tmp_path_factory):
    """``make check`` on the double and the float build of paper-2V.toml, as the README runs it."""
    if shutil.which("gcc") is None or shutil.which("make") is None:
        pytest.skip("gcc and make are needed to build the replay harness")
    out = {}
    for real, tol in (("double", "1e-12"), ("float", "5e-3")):
        gen = tmp_path_factory.mktemp(f"gen-{real}")
        generate(design_of(U_MAX, 0), gen, options=CodegenOptions(real=real))
        proc = run(
            [
                "make",
                "-s",
                "-C",
                CODEGEN,
                f"GEN={gen}",
                f"OUT={tmp_path_factory.mktemp('b')}",
                "CC=gcc",
                "check",
                f"TOL={tol}",
            ]
        )
        out[real] = proc.stdout
    return out


def test_readme_replay_figures_are_what_make_check_prints(replays):
    m = re.search(
        r"replays all ([\d,]+)\s+rows: worst \|u \N{MINUS SIGN} u_ref\| = 0 \(([\d,]+) samples saturated\)", README
    )
    assert m, "the README's double replay sentence changed; update this test with it"
    rows, saturated = int(_number(m.group(1))), int(_number(m.group(2)))
    assert f"replay: {rows} rows" in replays["double"]
    assert re.search(rf"saturated samples\s+{saturated}\n", replays["double"]), replays["double"]
    assert "worst |u - u_ref|    0.000e+00" in replays["double"]
    m = re.search(r"over all [\d,]+ rows reports\s+([\d.e+-]+) of max \|u\|", README)
    assert m, "the README's float replay sentence changed"
    assert re.search(rf"relative to max\|u\|\s+{re.escape(m.group(1))}", replays["float"]), replays["float"]


@tool("gcc")
@pytest.mark.parametrize("real, size", [("float", 44), ("double", 72)])
def test_readme_state_sizes_are_the_hosts(real, size):
    row = next(ln for ln in README.splitlines() if ln.startswith("| `sizeof(lqrdob_state)`"))
    assert row.split("|")[2 if real == "float" else 4].strip() == f"{size} B"
    c = sil.CController(sil.build(design_of(U_MAX, 0), real=real))
    assert int(__import__("ctypes").CDLL(str(c.sil.library)).lqrdob_sil_sizeof_state()) == size


def test_readme_defaults_are_the_generators():
    o = CodegenOptions()
    assert o.input_max == 1e6 and "`LQRDOB_INPUT_MAX` = 1e6 by default" in README
    samples = o.fault_samples(2e-4)
    assert f"`LQRDOB_FAULT_AFTER` = {samples} samples = {samples * 2e-4 * 1e3:g} ms" in README


def _isr_example() -> str:
    blocks = re.findall(r"```c\n(.*?)```", README, re.S)
    return next(b for b in blocks if "TIMx_IRQHandler" in b)


@tool("gcc")
@pytest.mark.parametrize("u_max", [U_MAX, None], ids=["limit", "no-limit"])
def test_the_readme_isr_example_builds_with_a_limit_and_refuses_an_unbounded_build(u_max, tmp_path):
    generate(design_of(u_max, 0), tmp_path, options=CodegenOptions(real="float"), vectors=False)
    stubs = (
        '#include "lqrdob.h"\n'
        "lqrdob_real position(void); lqrdob_real speed(void); lqrdob_real reference(void);\n"
        "void pwm_set(lqrdob_real u); void report_fault(void); int sensor_ok(void);\n"
        "void control_start(void); void TIMx_IRQHandler(void);\n"
    )
    (tmp_path / "isr.c").write_text(stubs + _isr_example())
    cmd = ["gcc", *STRICT_C, "-I", tmp_path, "-c", tmp_path / "isr.c", "-o", tmp_path / "isr.o"]
    if u_max is not None:
        run(cmd)
    else:
        proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True)
        assert proc.returncode != 0 and "regenerate with [loop] u_max" in proc.stderr, proc.stderr


@tool("cppcheck")
def test_misra_reading_finds_only_the_documented_deviations():
    table = README.split("## MISRA C:2012 reading", 1)[1].split("\n## ", 1)[0]
    documented = set(re.findall(r"^\| (\d+\.\d+) \(advisory", table, re.M))
    assert documented == MISRA_DEVIATIONS
    found = set()
    for folder in sorted((ROOT / "tests" / "data" / "snapshots").glob("delay*")):
        proc = subprocess.run(
            ["cppcheck", "--addon=misra", "--std=c99", "-q", "lqrdob.c"], cwd=folder, capture_output=True, text=True
        )
        if "misra" not in proc.stderr and proc.returncode != 0:
            pytest.skip(f"cppcheck's misra addon did not run: {proc.stderr[-300:]}")
        found |= set(re.findall(r"\[misra-c2012-(\d+\.\d+)\]", proc.stderr))
    assert found <= MISRA_DEVIATIONS, found - MISRA_DEVIATIONS
    assert found, "cppcheck reported nothing at all: did the addon run?"
