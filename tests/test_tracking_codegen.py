"""The tracking DOB-LQR's C (issue 33, item 4): generated like every other step, replayed, on the target.

Expected values come from elsewhere than the generator: the golden vectors are the project's simulator
(CasADi's evaluation of the step), the PIL run compares the Cortex-M4F under QEMU with the host build
of the same C, and the cycle bound is checked against QEMU's trace of the step on its vectors.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from codegen_support import STRICT_C, compile_and_replay, run, tracking_config
from test_pil import _pil

import lqrdob_casadi as lq
from lqrdob_casadi.errors import ConfigError

from conftest import load_script

REPO = Path(__file__).resolve().parents[1]
TOOLS = ("arm-none-eabi-gcc", "arm-none-eabi-objdump", "arm-none-eabi-nm", "qemu-system-arm")


@pytest.fixture(scope="module")
def tracking():
    """paper-jitter with the spectrum observer tracking its lines over +-3 %, as a user writes it."""
    return lq.design(tracking_config())


def test_params_is_refused_naming_the_tracking_step(tracking, tmp_path):
    # Its table has no run-time layout yet: refused before anything is written, the step named.
    with pytest.raises(ConfigError, match=r"--params: the DOB-LQR \(spectrum, tracking\) step has no parameter"):
        lq.generate(tracking, tmp_path / "gen", params=True)
    assert not (tmp_path / "gen" / "lqrdob.c").exists()


def test_the_tracking_step_builds_strict_and_replays_its_vectors_to_1e_12(tracking, tmp_path):
    lq.generate(tracking, tmp_path / "gen", real="double")
    header = (tmp_path / "gen" / "lqrdob.h").read_text()
    assert "controllers.tracking.TrackingDobLqr" in header and "LQRDOB_S_X_SCHED" in header
    # The bumpless start (ccode/spectrum.tracking_rearm_map): the header says what lqrdob_rearm does,
    # the estimator's restart among it (tests/test_c_fault_paths.py runs it).
    assert "no bumpless start for it" not in header and "lqrdob_rearm (bumpless)" in header
    assert "The frequency estimate restarts at the nominal lines" in header
    text = (tmp_path / "gen" / "lqrdob.c").read_text()
    for call in ("fabs(", "fmin(", "fmax(", "casadi_", "sqrt(", "atan"):
        assert call not in text, call  # no libm, no CasADi helper: selections and products
    compile_and_replay(tmp_path / "gen", tmp_path)  # gcc under the strict flags, then the vectors
    if shutil.which("clang"):
        run(["clang", *STRICT_C, "-c", tmp_path / "gen" / "lqrdob.c", "-o", tmp_path / "clang.o"])


def test_the_tracking_step_runs_on_the_target_bit_for_bit_as_on_the_host(tracking, tmp_path):
    res = _pil(tmp_path, lambda gen: lq.generate(tracking, gen, real="float"))
    off = res["figures"]["runs"]["m4-off"]
    rows = res["figures"]["rows"]
    assert off["bit_identical_to_host"] == rows and off["max_rel_err_vs_host"] == 0.0
    for name, e in res["figures"]["runs"].items():
        assert e["flags_equal_to_host"] == rows and e["rejected"] == 0, name
        assert 0 < e["max_rel_err_vs_python"] <= 1e-3, name  # float against the double model


@pytest.mark.skipif(any(shutil.which(t) is None for t in TOOLS), reason="arm-none-eabi tools and QEMU needed")
def test_the_tracking_steps_cycle_bound_covers_its_traced_rows(tracking, tmp_path):
    m4 = load_script(REPO / "codegen" / "m4cycles.py")
    gen = tmp_path / "gen"
    lq.generate(tracking, gen, real="float", target="cortex-m4f")
    rows = m4.trace_rows(gen, gen / "vectors.csv", 100)
    assert rows["distinct_paths"] >= 1
    assert rows["traced_hi_max"] <= rows["bound_hi"], rows
    # About ten times the fixed spectrum step (490-641 cycles, codegen/README.md): a table interpolated
    # and a frequency estimate every sample. Within a 5 kHz sample at 168 MHz (33,600 cycles) either way.
    assert 2000 < rows["bound_hi"] < 33_600, rows
