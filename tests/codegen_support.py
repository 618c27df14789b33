"""Shared pieces of the generated-C tests: the designs, the tools, the strict flag set.

Not a test module (no ``test_`` prefix); the ``test_codegen*`` files import it.
"""

from __future__ import annotations

import functools
import shutil
import subprocess
import tomllib
from pathlib import Path

import pytest

from lqrdob_casadi.model import config

ROOT = Path(__file__).resolve().parents[1]
CODEGEN = ROOT / "codegen"
U_MAX = 2.0  # V; the paper scenario's u peaks at 2.39 V, so the limit acts
SATURATED, REJECTED_INPUT, REJECTED_RESULT, REJECTED_PARAMS, FAULT = 1, 2, 4, 8, 16

# The strict firmware flag set of issue 8, for C; for C++ the flags C++ accepts, plus its twin of
# -Wmissing-prototypes.
STRICT = ["-Wall", "-Wextra", "-Wpedantic", "-Wconversion", "-Wdouble-promotion", "-Wshadow", "-Wcast-qual", "-Werror"]
STRICT_C = ["-std=c99", *STRICT, "-Wstrict-prototypes", "-Wmissing-prototypes", "-O2"]
STRICT_CXX = ["-x", "c++", "-std=c++11", *STRICT, "-Wmissing-declarations", "-O2"]
# The advisory MISRA C:2012 rules the generated C deviates from, as codegen/README.md documents them.
MISRA_DEVIATIONS = {"2.5"}
M4F = ["-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"]


@pytest.fixture(scope="module", autouse=True)
def fresh_sil_cache(tmp_path_factory):
    """Build the SIL libraries anew for the importing module rather than reuse a cache from an earlier run.

    A module that imports this name gets it as its own autouse fixture.
    """
    mp = pytest.MonkeyPatch()
    mp.setenv("LQRDOB_CACHE_DIR", str(tmp_path_factory.mktemp("sil-cache")))
    yield
    mp.undo()


def tool(name):
    return pytest.mark.skipif(shutil.which(name) is None, reason=f"{name} is not installed")


def run(cmd, **kw):
    """Run a command; on failure show its output (not just the exit code)."""
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)
    assert proc.returncode == 0, f"{' '.join(map(str, cmd))} exited {proc.returncode}\n{proc.stdout}{proc.stderr}"
    return proc


def config_data(*, u_max: float | None = U_MAX, delay: int = 0) -> dict:
    """codegen/paper-2V.toml with the actuator limit and the delay set as asked."""
    data = tomllib.loads((CODEGEN / "paper-2V.toml").read_text())
    loop = {"Ts": data["loop"]["Ts"]}
    if u_max is not None:
        loop["u_max"] = u_max
    if delay:
        loop["delay"] = delay
    data["loop"] = loop
    data["name"] = f"paper-{f'{u_max:g}V' if u_max else 'nolimit'}-delay{delay}"
    return data


@functools.cache
def design_of(u_max: float | None = U_MAX, delay: int = 0):
    """The paper axis designed with this limit and delay (the same LMIs as the paper preset)."""
    from lqrdob_casadi.synthesis.pipeline import design

    return design(config.parse(config_data(u_max=u_max, delay=delay)))


def generate_and_replay(design, tmp_path, tol: float = 1e-12):
    """Generate ``design``'s C (double, golden vectors) into ``tmp_path/gen``, build the replay harness
    and replay the vectors within ``tol`` of max |u|; returns ``(header text, vectors path)``.

    Skips (after the generation, whose header the caller may still check) without gcc and make.
    """
    import re
    import shutil
    import subprocess

    import pytest

    from lqrdob_casadi.ccode.generate import generate
    from lqrdob_casadi.ccode.options import CodegenOptions

    code = generate(design, tmp_path / "gen", options=CodegenOptions(real="double"), vectors=True)
    header = (code.directory / "lqrdob.h").read_text()
    if shutil.which("gcc") is None or shutil.which("make") is None:
        pytest.skip("gcc and make are needed to build the replay harness")
    build = tmp_path / "build"
    build.mkdir()
    run(["make", "-s", "-C", CODEGEN, f"GEN={code.directory}", f"OUT={build}", "CC=gcc", f"{build}/replay"])
    proc = subprocess.run([str(build / "replay"), str(code.vectors), str(tol)], capture_output=True, text=True)
    m = re.search(r"relative to max\|u\|\s+(\S+)", proc.stdout)
    assert m and proc.returncode == 0 and float(m.group(1)) <= tol, proc.stdout + proc.stderr
    return header, code.vectors


# The paper-jitter preset's observer line, which a tracking config replaces.
_BANDWIDTH_OBSERVER = 'method = "bandwidth"          # L = wo B1^+, default wo = 2 pi / (50 Ts) = 628 rad/s'


def tracking_config():
    """paper-jitter with the spectrum observer tracking its lines over +-3 %, as a user writes it
    (``line_tracking = true``, ``line_drift = 0.03``): the tracking DOB-LQR's config."""
    from lqrdob_casadi.model.config import preset_text

    text = preset_text("paper-jitter")
    assert _BANDWIDTH_OBSERVER in text  # the preset still reads as this edit expects
    tracking = 'method = "spectrum"\nline_tracking = true\nline_drift = 0.03'
    return config.parse(tomllib.loads(text.replace(_BANDWIDTH_OBSERVER, tracking)), name="tracking")


def compile_and_replay(gen, tmp_path) -> None:
    """The generated C compiles under the strict flags and replays its golden vectors to 1e-12 of max |u|."""
    import re

    run(["gcc", *STRICT_C, "-c", gen / "lqrdob.c", "-o", tmp_path / "lqrdob.o"])
    if shutil.which("make") is None:
        pytest.skip("make is needed to build the replay harness")
    build = tmp_path / "build"
    build.mkdir()
    run(["make", "-s", "-C", CODEGEN, f"GEN={gen}", f"OUT={build}", "CC=gcc", f"{build}/replay"])
    out = run([build / "replay", gen / "vectors.csv", "1e-12"]).stdout
    m = re.search(r"relative to max\|u\|\s+(\S+)", out)
    assert m and float(m.group(1)) <= 1e-12, out
