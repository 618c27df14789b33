"""The API's ``to_json()`` is the command's ``--json`` (issue 35, item 1): the same keys, the same values.

Each test runs ``lqrdob <command> --json`` in this process (``lqrdob_casadi.cli.main``, so the code under
test is this checkout's) and the matching API call with the same arguments, and compares the two
documents key for key. Only what differs from run to run is left out of the value comparison (wall
clock times, and the output folder, which is the caller's choice) or compared to 1e-3 (the SDP
solver's certificate figures, see ``SOLVER``).
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import pytest

import lqrdob_casadi as lq
from lqrdob_casadi.cli import main

DOCS = Path(__file__).resolve().parents[1] / "docs"

# Seconds measured by the clock: a second run of the same simulation takes a different time.
TIMES = {"wall_s", "compile_s", "build_s"}


def command_json(capsys, *argv) -> dict:
    """``lqrdob ARGV --json``, run in-process, as the dict it prints."""
    capsys.readouterr()  # drop what came before
    code = main([*map(str, argv), "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    return json.loads(out)


def _close(a, b, rel: float) -> bool:
    """``a == b`` with every float compared to ``rel``, through nested dicts and lists."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_close(a[k], b[k], rel) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_close(x, y, rel) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float):
        return a == pytest.approx(b, rel=rel)
    return type(a) is type(b) and a == b


def assert_same(api: dict, cli: dict, *, skip=frozenset(), close=frozenset()) -> None:
    """The same keys, and the same value under each key not in ``skip`` (to 1e-3 under a key in ``close``)."""
    assert set(api) == set(cli), f"only in the API: {sorted(set(api) - set(cli))}; only in the command: " + str(
        sorted(set(cli) - set(api))
    )
    differ = [k for k in cli if k not in skip and not _close(api[k], cli[k], 1e-3 if k in close else 0.0)]
    assert not differ, {k: (api[k], cli[k]) for k in differ}


# The LQR LMI's certificate figures are the SDP solver's iterate: two solves of the same config in one
# process differ in the fifth digit (the gains, rounded by the design, do not).
SOLVER = {"lqr_certificate"}


@pytest.fixture(scope="module")
def paper():
    cfg = lq.load_preset("paper")
    return cfg, lq.design(cfg)


@pytest.fixture(scope="module")
def pid(paper):
    cfg, d = paper
    return lq.competitor(cfg, "pid", knob=300.0, design=d)


def test_design_to_json_is_lqrdob_design_json(capsys, paper):
    _, d = paper
    cli = command_json(capsys, "design", "--no-cross-check")  # the API designs without the cross-checks by default
    assert_same(json.loads(d.to_json()), cli, close=SOLVER)


def test_analyze_to_json_is_lqrdob_analyze_json(capsys, paper, pid):
    _, d = paper
    cli = command_json(capsys, "analyze")
    api = json.loads(lq.analyze(d).to_json())
    assert_same(api, cli)
    assert "weighting" in cli and api["figures"] == []  # the paper's [lqr] targets; no --plot, no figures
    # A competitor: the same controller chosen by the API as by --controller/--knob.
    assert_same(
        json.loads(lq.analyze(pid).to_json()), command_json(capsys, "analyze", "--controller", "pid", "--knob", 300)
    )


def test_simulate_to_json_is_lqrdob_simulate_json(capsys, paper):
    _, d = paper
    cli = command_json(capsys, "simulate", "--no-compare")
    api = json.loads(lq.simulate(d).to_json())
    assert_same(api, cli, skip=TIMES)
    assert api["figures"] == [] and api["warnings"] == list(d.warnings)


def test_codegen_to_json_is_lqrdob_codegen_json(capsys, paper, tmp_path):
    _, d = paper
    # The paper preset has no [loop] u_max: the command wants --unbounded, the API warns.
    cli = command_json(capsys, "codegen", "--unbounded", "--no-vectors", "-o", tmp_path / "cli")
    with pytest.warns(UserWarning, match="UNBOUNDED"):
        api = json.loads(lq.generate(d, tmp_path / "api", vectors=False).to_json())
    assert_same(api, cli, skip={"directory"})
    assert api["directory"] == str(tmp_path / "api")


def test_a_competitors_code_has_the_commands_prefix_and_design_hash(capsys, pid, tmp_path):
    cli = command_json(
        capsys, "codegen", "--controller", "pid", "--knob", 300, "--unbounded", "--no-vectors", "-o", tmp_path / "cli"
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the unbounded output, checked above
        code = lq.generate(pid, tmp_path / "api", vectors=False)
    assert_same(json.loads(code.to_json()), cli, skip={"directory"})
    assert cli["prefix"] == "pid" and "pid.c" in code.files and (tmp_path / "api" / "pid.c").exists()
    assert code.design_sha256 == cli["design_sha256"]


def test_tip_tilt_codegen_to_json_is_lqrdob_codegen_json(capsys, tmp_path):
    # Both axes in one step: one document for one axis or two, from either, and its margins those
    # `lqrdob analyze` reports of the coupled loop (its own analysis: sigma_max(S), each input's loop
    # with the other closed, both inputs delayed together).
    d = lq.design(lq.load_preset("tip-tilt"))
    cli = command_json(capsys, "codegen", "--preset", "tip-tilt", "--no-vectors", "-o", tmp_path / "cli")
    api = json.loads(lq.generate(d, tmp_path / "api", vectors=False).to_json())
    assert_same(api, cli, skip={"directory"})
    a = command_json(capsys, "analyze", "--preset", "tip-tilt")
    assert cli["nu"] == 2 and cli["certified"] is True and cli["spectral_radius"] < 1
    assert cli["margins"] == pytest.approx(
        {
            "stable": True,
            "peak_sensitivity_db": a["peak_sigma_sensitivity_db"],
            "delay_margin_samples": min(m["delay_margin_samples"] for m in a["loop_at_a_time"]),
            "common_delay_margin_samples": a["common_delay_margin_samples"],
        },
        rel=1e-9,
    )


def test_a_spectrum_config_reports_and_runs_the_spectrum_dob_lqr_either_way(capsys):
    # [observer] method = "spectrum": `design` reports the co-designed observer beside the paper's, and
    # `analyze` runs it; the API's design carries it, and the API's analyze runs the same controller.
    path = DOCS / "examples" / "jitter-spectrum.toml"
    d = lq.design(lq.load(path))
    cli = command_json(capsys, "design", path, "--no-cross-check")
    assert_same(json.loads(d.to_json()), cli, close=SOLVER)
    assert "spectrum" in cli
    assert_same(json.loads(lq.analyze(d).to_json()), command_json(capsys, "analyze", path))


@pytest.mark.slow  # the two-axis spectrum co-design, twice over (command and API)
def test_a_tip_tilt_spectrum_config_runs_the_same_two_axis_step_either_way(capsys, tmp_path):
    # Both axes' [observer] method = "spectrum": the commands report and run the co-designed two-axis
    # spectrum DOB-LQR; the API's design carries it and its code is of that same controller (the design
    # hash). lq.analyze takes the controller from where lq.generate does; each co-design takes ~25 s,
    # so analyze is not run a fourth time here.
    path = DOCS / "examples" / "tip-tilt-spectrum.toml"
    d = lq.design(lq.load(path))
    cli = command_json(capsys, "design", path)
    assert "spectrum" in cli
    assert_same(json.loads(d.to_json()), cli, close=SOLVER)
    cli = command_json(capsys, "codegen", path, "--no-vectors", "-o", tmp_path / "cli")
    assert_same(json.loads(lq.generate(d, tmp_path / "api", vectors=False).to_json()), cli, skip={"directory"})
