"""Processor in the loop: the float controller on QEMU's Cortex-M4F (codegen/pil, `make -C codegen pil`).

The independent references: the host build of the same float code (x86-64 SSE, IEEE single, no
contraction) and the Python model (CasADi, double: the u column of vectors.csv).
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
ROWS = 20000
TOOLS = ("arm-none-eabi-gcc", "arm-none-eabi-objdump", "qemu-system-arm", "make")
_missing = [t for t in TOOLS if shutil.which(t) is None]


def _pil_module():
    spec = importlib.util.spec_from_file_location("pil", REPO / "codegen" / "pil" / "pil.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["pil"] = mod
    spec.loader.exec_module(mod)
    return mod


pil = _pil_module()


def _pil(tmp: Path, generate_into) -> dict:
    """Generate a float controller into ``tmp / "gen"`` and run ``make pil`` on it: host and QEMU M4F."""
    if _missing:
        pytest.skip(
            f"not installed: {', '.join(_missing)} (apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi "
            "qemu-system-arm)"
        )
    if shutil.which(os.environ.get("CC", "cc")) is None:
        pytest.skip("no host C compiler")
    generate_into(tmp / "gen")
    figures = tmp / "pil.json"
    proc = subprocess.run(
        [
            "make",
            "-C",
            str(REPO / "codegen"),
            f"GEN={tmp / 'gen'}",
            f"OUT={tmp / 'build'}",
            f"PIL_ROWS={ROWS}",
            f"PIL_JSON={figures}",
            f"PYTHON={sys.executable}",
            "PIL_TIMEOUT=100",
            "pil",
        ],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return {"figures": json.loads(figures.read_text()), "stdout": proc.stdout, "build": tmp / "build" / "pil"}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    from lqrdob_casadi.ccode import CodegenOptions, generate
    from lqrdob_casadi.model.config import load
    from lqrdob_casadi.synthesis.pipeline import design

    # The 2 V design: the limit acts in the first seconds, so the saturated path runs on the target too.
    return _pil(
        tmp_path_factory.mktemp("pil"),
        lambda gen: generate(
            design(load(REPO / "codegen" / "paper-2V.toml")), gen, options=CodegenOptions(real="float")
        ),
    )


@pytest.fixture(scope="module")
def spectrum_run(tmp_path_factory):
    from lqrdob_casadi.ccode import CodegenOptions, generate
    from lqrdob_casadi.ccode.target import as_target
    from lqrdob_casadi.model.config import load
    from lqrdob_casadi.selection.select import choose

    config = load(REPO / "docs" / "examples" / "jitter-spectrum.toml")
    return _pil(
        tmp_path_factory.mktemp("pil-spectrum"),
        lambda gen: generate(as_target(choose(config)), gen, options=CodegenOptions(real="float")),
    )


@pytest.fixture(scope="module")
def tip_tilt_run(tmp_path_factory):
    from lqrdob_casadi.ccode import CodegenOptions, generate
    from lqrdob_casadi.model.tiptilt_config import load_preset_any
    from lqrdob_casadi.synthesis.tiptilt import design_tip_tilt

    d = design_tip_tilt(load_preset_any("tip-tilt"))
    return _pil(
        tmp_path_factory.mktemp("pil-tip-tilt"),
        lambda gen: generate(d, gen, options=CodegenOptions(real="float")),
    )


def test_the_two_axis_step_runs_on_the_target_as_on_the_host_and_as_the_model(tip_tilt_run):
    # Issue 24: one step for both axes (r[2], u[2]) in single precision on the Cortex-M4F: bit for bit the
    # host float build without contraction on both outputs of every sample, and within the float replay's
    # drift of the double-precision model (codegen/README.md: 1.5e-3 of max|u| over the whole run).
    f = tip_tilt_run["figures"]
    off = f["runs"]["m4-off"]
    assert off["bit_identical_to_host"] == ROWS and off["max_rel_err_vs_host"] == 0.0
    for name, e in f["runs"].items():
        assert e["flags_equal_to_host"] == ROWS and e["rejected"] == 0, name
        assert 0 < e["max_rel_err_vs_python"] <= 5e-3, name


def test_the_spectrum_dob_lqr_runs_on_the_target_as_on_the_host_and_as_the_model(spectrum_run):
    # Issue 20: the spectrum observer (a resonator per line, the floor's filter) in single precision on
    # the Cortex-M4F: bit for bit the host float build without contraction, and within 1e-4 of max|u|
    # of the double-precision model over the first 4 s of the vibration scenario.
    f = spectrum_run["figures"]
    off = f["runs"]["m4-off"]
    assert off["bit_identical_to_host"] == ROWS and off["max_rel_err_vs_host"] == 0.0
    for name, e in f["runs"].items():
        assert e["flags_equal_to_host"] == ROWS and e["rejected"] == 0, name
        assert 0 < e["max_rel_err_vs_python"] <= 1e-4, name


def test_target_without_contraction_is_the_host_float_build_bit_for_bit(run):
    f = run["figures"]
    assert f["rows"] == ROWS and f["reference_run"] == "host"
    off = f["runs"]["m4-off"]
    assert off["bit_identical_to_host"] == ROWS and off["max_rel_err_vs_host"] == 0.0
    for name, e in f["runs"].items():
        assert e["flags_equal_to_host"] == ROWS, name
        assert e["saturated"] > 0 and e["rejected"] == 0, name


def test_target_against_the_python_model(run):
    f = run["figures"]
    assert f["max_abs_u_py"] == pytest.approx(2.0)  # the limit is reached
    for name, e in f["runs"].items():
        # The open-loop replay integrates the float rounding of x in the observer: codegen/README.md
        # bounds the drift over the whole 40 s at 5e-3 of max|u|; this stretch is its first 4 s.
        assert 0 < e["max_rel_err_vs_python"] <= 5e-3, name


def test_contraction_changes_the_bits_not_the_accuracy(run):
    f = run["figures"]
    fast = f["runs"]["m4-fast"]
    dis = subprocess.run(
        ["arm-none-eabi-objdump", "-d", str(run["build"] / f"m4-fast-{ROWS}.elf")],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "vfma.f32" in dis  # -ffp-contract=fast did fuse on the target
    assert fast["bit_identical_to_host"] < ROWS
    assert 0 < fast["max_rel_err_vs_host"] <= 1e-4
    off = f["runs"]["m4-off"]["max_rel_err_vs_python"]
    assert abs(fast["max_rel_err_vs_python"] - off) <= 0.05 * off


def test_table_and_compare_refuse_bad_input(tmp_path):
    vec = tmp_path / "vectors.csv"
    vec.write_text("r,x1,x2,u\n1,0,0,0.5\n1,0.1,0.2,0.25\n")
    hdr = tmp_path / "lqrdob.h"
    hdr.write_text("typedef float lqrdob_real;\n")
    with pytest.raises(pil.PilError, match="3 rows asked for, the file has 2"):
        pil.write_table(vec, hdr, tmp_path / "t.c", rows=3)
    out = pil.write_table(vec, hdr, tmp_path / "t.c", rows=2).read_text()
    assert "{1.0f, 0.100000001f, 0.200000003f}," in out  # each value rounded once to float, 9 digits
    with pytest.raises(pil.PilError, match=r"no 'typedef float\|double foo_real;'"):
        pil.real_type(hdr, "foo")
    run_file = tmp_path / "run.txt"
    run_file.write_text("u 3f000000 0\n")  # one sample, no end line: the run died
    with pytest.raises(pil.PilError, match="did not finish"):
        pil.read_run(run_file)
    run_file.write_text("u 3f000000 0\nu 3e800000 0\npil: rows 2 real float\n")
    res = pil.compare(vec, {"host": run_file}, rows=2)
    assert res["runs"]["host"]["max_rel_err_vs_python"] == 0.0  # 0.5 and 0.25 are exact in float
    assert pil.main(["compare", str(vec), "nofile", "--rows", "2"]) == 2
