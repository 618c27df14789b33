"""The competitors of the jitter comparison as generated C, with the DOB-LQR's contract (issue 15, item 2).

Expected values: the golden vectors are the project's simulator running the competitor's CasADi
step (a second implementation of the same law); the C replays them. The SIL checks compare the C
step with the CasADi step from the same state, and the header's documented flags.
"""

from __future__ import annotations

import json
import math
import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest
from codegen_support import (  # noqa: F401  (fresh_sil_cache: an autouse fixture, by import)
    CODEGEN,
    FAULT,
    MISRA_DEVIATIONS,
    REJECTED_INPUT,
    REJECTED_RESULT,
    SATURATED,
    STRICT_C,
    fresh_sil_cache,
    run,
    tool,
)

from lqrdob_casadi.ccode import CodegenOptions, generate, sil
from lqrdob_casadi.ccode.target import as_target
from lqrdob_casadi.errors import ConfigError
from lqrdob_casadi.model import config as cfg
from lqrdob_casadi.selection.select import choose

PRESET = Path(cfg.__file__).parent / "presets" / "paper-jitter.toml"
KNOBS = {"pid": 300.0, "pid-resonant": 300.0, "adrc": 300.0, "lqg": 1e-6}  # fixed knobs: no tuning in these tests
U_MAX = 0.05  # V: below the controls' peaks in the jitter scenario, so the limit acts

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is needed to build the generated C")


def jitter_config(*, delay: int = 0, u_max: float = U_MAX, duration: float = 2.0):
    data = tomllib.loads(PRESET.read_text())
    data["loop"].update(u_max=u_max, delay=delay)
    data["scenario"]["duration"] = duration
    data["name"] = f"jitter-{delay}"
    return cfg.parse(data)


@pytest.fixture(scope="module")
def configs():
    return {d: jitter_config(delay=d) for d in (0, 1)}


@pytest.mark.parametrize("delay", [0, 1])
@pytest.mark.parametrize("name", sorted(KNOBS))
def test_each_competitor_replays_its_simulation_to_rounding_with_the_limit_acting(configs, name, delay, tmp_path):
    if shutil.which("make") is None:
        pytest.skip("make is needed for the replay harness")
    config = configs[delay]
    target = as_target(choose(config, name, knob=KNOBS[name]))
    assert (target.controller.delay, target.controller.u_max) == (delay, U_MAX)  # the one constructor's switches
    code = generate(target, tmp_path / "gen")
    header = code.files["lqrdob.h"]
    assert f"One sample of the {target.family} controller" in header
    assert f"#define LQRDOB_U_MAX {U_MAX!r}" in header
    assert ("u_prev' = u" in header) == bool(delay)
    proc = run(
        ["make", "-s", "-C", CODEGEN, f"GEN={tmp_path / 'gen'}", f"OUT={tmp_path / 'build'}", "check", "TOL=1e-12"]
    )
    saturated = int(next(ln for ln in proc.stdout.splitlines() if "saturated samples" in ln).split()[-1])
    assert saturated > 100  # the limit acted, and the C and the simulator agree through it


@pytest.mark.parametrize("cc", ["gcc", "clang"])
@pytest.mark.parametrize("real", ["double", "float"])
@pytest.mark.parametrize("name", sorted(KNOBS))
def test_each_competitor_builds_under_the_strict_flag_set(configs, name, real, cc, tmp_path):
    if shutil.which(cc) is None:
        pytest.skip(f"{cc} is not installed")
    code = generate(
        as_target(choose(configs[1], name, knob=KNOBS[name])),
        tmp_path,
        vectors=False,
        options=CodegenOptions(real=real),
    )
    run([cc, *STRICT_C, "-c", tmp_path / "lqrdob.c", "-o", tmp_path / "lqrdob.o"])
    assert code.context["family"] == name.upper()


@pytest.fixture(scope="module")
def sils(configs):
    return {
        name: (t, sil.CController(sil.build(t)))
        for name in sorted(KNOBS)
        for t in [as_target(choose(configs[0], name, knob=KNOBS[name]))]
    }


@pytest.mark.parametrize("name", sorted(KNOBS))
def test_a_nan_sample_holds_output_and_state_and_the_next_one_is_the_casadi_step(sils, name):
    target, c = sils[name]
    step = target.step()
    c.reset()
    rng = np.random.default_rng(1)
    for _ in range(50):
        c.step(rng.normal(0, [1e-5, 1e-2]), 0.0)
    before = c.state()
    u, flags = c.step([math.nan, 0.0], 0.0)
    assert flags == REJECTED_INPUT and u == before["u"]
    np.testing.assert_array_equal(c.state()["s"], before["s"])
    x = np.array([2e-5, -3e-3])
    want = step(x, 0.0, before["s"])
    u, flags = c.step(x, 0.0)
    assert u == pytest.approx(float(want[0]), rel=1e-14, abs=1e-18)
    np.testing.assert_allclose(c.state()["s"], np.array(want[1]).ravel(), rtol=1e-14, atol=1e-18)


@pytest.mark.parametrize("name", sorted(KNOBS))
def test_an_overflowing_state_restarts_at_rest_and_the_next_sample_is_accepted(sils, name):
    target, c = sils[name]
    c.reset()
    c.set_s(np.full(target.controller.ns, 1e307))
    u, flags = c.step([1e-5, 0.0], 0.0)
    assert (u, flags) == (0.0, REJECTED_RESULT)
    assert np.all(c.state()["s"] == 0)
    x = np.array([1e-5, 0.0])
    u, flags = c.step(x, 0.0)
    assert flags in (0, SATURATED)
    assert u == pytest.approx(float(target.step()(x, 0.0, np.zeros(target.controller.ns))[0]), rel=1e-14)


@pytest.mark.parametrize("name", sorted(KNOBS))
def test_the_limit_sets_the_flag_and_a_long_outage_latches_the_fault(sils, name):
    _, c = sils[name]
    c.reset()
    # 10 mrad off: every competitor asks for more than 0.05 V, ADRC from its second sample (its ESO
    # is a one-step predictor, so its first control from rest is 0).
    out = [c.step([1e-2, 0.0], 0.0) for _ in range(2)]
    assert out[-1] == (pytest.approx(math.copysign(U_MAX, out[-1][0])), SATURATED)
    for _ in range(49):
        assert c.step([math.inf, 0.0], 0.0)[1] == REJECTED_INPUT
    assert c.step([math.inf, 0.0], 0.0) == (0.0, REJECTED_INPUT | FAULT)  # the 50th: 10 ms at 5 kHz
    assert c.step([0.0, 0.0], 0.0) == (0.0, FAULT)


def test_a_competitor_has_no_params_layout(configs):
    with pytest.raises(ConfigError, match="--params: the PID step has no parameter layout"):
        generate(as_target(choose(configs[0], "pid", knob=300.0)), "unused", options=CodegenOptions(params=True))


def test_cli_codegen_of_a_competitor_reports_it_and_refuses_bad_input(cli, tmp_path):
    out = tmp_path / "adrc"
    code, stdout, stderr = cli(
        "codegen", "--preset", "paper-jitter", "--controller", "adrc", "--knob", "250", "-o", out, "--json"
    )
    assert code == 0, stderr
    doc = json.loads(stdout)
    assert (doc["controller"], doc["knob"], doc["u_max"], doc["delay"]) == ("ADRC", 250.0, 5.0, 0)
    # A competitor's default prefix is its family: it links beside the DOB-LQR's lqrdob_* for an A/B test.
    assert doc["certified"] is None and sorted(doc["files"]) == ["adrc.c", "adrc.h", "vectors.csv"]
    assert doc["prefix"] == "adrc" and "wc (rad/s) = 250" in (out / "adrc.h").read_text()
    for args, words in [
        (["--controller", "pid", "--params", "--knob", "300"], "--params"),
        (["--controller", "pid", "--knob", "-1"], "--knob"),
        # Without a spectral scenario a competitor now takes the margin rule's knob (issue 22):
        # tests/test_first_use.py::test_a_competitor_on_the_default_preset_runs_at_the_most_aggressive_knob...
        (
            ["--controller", "pid", "--preset", "paper", "--knob", "300"],
            "--unbounded",
        ),  # no u_max
    ]:
        argv = [
            "codegen",
            *(["--preset", "paper-jitter"] if "--preset" not in args else []),
            *args,
            "-o",
            tmp_path / "x",
        ]
        code, _, stderr = cli(*argv)
        assert code == 2, (args, stderr)
        assert words in stderr and "Traceback" not in stderr


@tool("cppcheck")
def test_the_competitor_c_reads_against_misra_as_the_dob_lqr_c_does(configs, tmp_path):
    import re

    found = set()
    for name in sorted(KNOBS):
        folder = tmp_path / name
        generate(as_target(choose(configs[1], name, knob=KNOBS[name])), folder, vectors=False)
        proc = run(["cppcheck", "--addon=misra", "--std=c99", "-q", "lqrdob.c"], cwd=folder)
        found |= set(re.findall(r"\[misra-c2012-(\d+\.\d+)\]", proc.stderr))
    assert found <= MISRA_DEVIATIONS, found - MISRA_DEVIATIONS  # only the documented advisory deviations


def test_on_a_step_the_vectors_hold_the_setpoint_the_competitor_read_and_the_c_replays_them(tmp_path):
    # On the paper's step a competitor follows the reference model's output (Controller.follow): the
    # vectors' r is that setpoint, DOB-LQR's own reference position (its controller state), and the
    # C step fed it reproduces the simulation.
    from lqrdob_casadi.analysis.simulate import simulate
    from lqrdob_casadi.ccode.vectors import read_vectors
    from lqrdob_casadi.synthesis.pipeline import design

    if shutil.which("make") is None:
        pytest.skip("make is needed for the replay harness")
    data = tomllib.loads((Path(cfg.__file__).parent / "presets" / "paper.toml").read_text())
    data["scenario"]["duration"] = 2.0
    data["loop"]["u_max"] = 0.3  # V: below the 0.54 V the PID asks for in these 2 s
    config = cfg.parse(data)
    generate(as_target(choose(config, "pid", knob=300.0)), tmp_path / "gen")
    r, _, _ = read_vectors(tmp_path / "gen" / "vectors.csv")
    dob = simulate(config.axis, design(config).controller, config.scenario)
    np.testing.assert_allclose(r, dob.xr[:, 0], rtol=1e-8, atol=1e-13)
    proc = run(
        ["make", "-s", "-C", CODEGEN, f"GEN={tmp_path / 'gen'}", f"OUT={tmp_path / 'build'}", "check", "TOL=1e-12"]
    )
    assert int(next(ln for ln in proc.stdout.splitlines() if "saturated samples" in ln).split()[-1]) > 0
