"""The two-axis analysis, simulation, comparison and CLI: against the one-axis analysis and simulator of a
decoupled mirror (second methods), and the issue's JSON contract."""

from __future__ import annotations

import dataclasses
import json
import tomllib

import numpy as np
import pytest

from lqrdob_casadi.analysis.jitter import predict_jitter, shared_input_loop
from lqrdob_casadi.analysis.simulate import simulate
from lqrdob_casadi.analysis.tiptilt import analyze_tip_tilt, meets_targets, step_cross_talk
from lqrdob_casadi.analysis.tiptilt_compare import coupling_of, critical_coupling, pair_of
from lqrdob_casadi.cli import main
from lqrdob_casadi.model.scenario import PerInput, Scenario, Step, Zero
from lqrdob_casadi.model.tiptilt_config import load_preset_any, parse_any, tip_tilt_preset_text
from lqrdob_casadi.synthesis.pipeline import design
from lqrdob_casadi.synthesis.tiptilt import design_tip_tilt
from lqrdob_casadi.synthesis.tiptilt_targets import targets_of

PRESET = tip_tilt_preset_text("tip-tilt")


@pytest.fixture(scope="module")
def decoupled():
    text = PRESET.replace("coupling = [[1.0, 0.05], [0.05, 1.0]]", "coupling = [[1.0, 0.0], [0.0, 1.0]]")
    cfg = parse_any(tomllib.loads(text.replace("coupling_uncertainty = 0.05", "coupling_uncertainty = 0.0")))
    return cfg, design_tip_tilt(cfg), design(cfg.tip)


def test_jitter_of_a_decoupled_mirror_is_the_one_axis_prediction_per_axis(decoupled):
    cfg, d, one = decoupled
    a = analyze_tip_tilt(cfg.plant, d.controller, scenario=cfg.scenario)
    ref = predict_jitter(shared_input_loop(cfg.tip.axis, one.controller), cfg.tip.scenario).residual_rms
    assert a.jitter.per_axis_rad == pytest.approx((ref, ref), rel=1e-6)
    assert a.jitter.vector_sum_rad == pytest.approx(np.sqrt(2) * ref, rel=1e-6)
    assert all(c.db_12 <= -299 and c.db_21 <= -299 for c in a.cross_axis)  # no path: the clamp


def test_each_axis_has_its_own_sensor_noise(decoupled):
    # [scenario.tilt] gives the tilt a sensor twice as noisy: each axis's jitter is its own one-axis prediction.
    cfg0 = decoupled[0]
    text = PRESET.replace("coupling = [[1.0, 0.05], [0.05, 1.0]]", "coupling = [[1.0, 0.0], [0.0, 1.0]]")
    text = text.replace("coupling_uncertainty = 0.05", "coupling_uncertainty = 0.0")
    text += "\n[scenario.tilt]\nnoise = { std = [2e-6, 1.414e-2], seed = 3 }\n"
    cfg = parse_any(tomllib.loads(text))
    assert cfg.scenario.noise_std == (1e-6, 7.07e-3, 2e-6, 1.414e-2)
    d = design_tip_tilt(cfg)
    a = analyze_tip_tilt(cfg.plant, d.controller, scenario=cfg.scenario)
    for i, one_cfg in enumerate(cfg.axes):
        one = design(one_cfg)
        ref = predict_jitter(shared_input_loop(one_cfg.axis, one.controller), one_cfg.scenario).residual_rms
        assert a.jitter.per_axis_rad[i] == pytest.approx(ref, rel=1e-6)
    assert a.jitter.per_axis_rad[1] > a.jitter.per_axis_rad[0]
    assert cfg0.scenario.noise_std == (1e-6, 7.07e-3) * 2


def test_two_axis_run_of_a_decoupled_mirror_is_the_one_axis_simulators(decoupled):
    # Second method: the one-axis design (its own step) on the tip axis alone, through the same simulator.
    cfg, d, one = decoupled
    n = 2001
    sc = Scenario(
        duration=(n - 1) * cfg.loop.Ts, r=Step(1.0), d=Zero(), w=(Zero(),), F=Zero(), noise_std=(), noise_seed=0,
        x0=(0.0, 0.0), delay=0,
    )  # fmt: skip
    mirror = dataclasses.replace(sc, r=PerInput((Step(1.0), Zero())), x0=(0.0,) * 4)
    run = simulate(cfg.plant, d.controller, mirror)
    ref = simulate(cfg.tip.axis, one.controller, sc)
    assert np.abs(run.z[:, 0] - ref.z).max() < 1e-9 * np.abs(ref.z).max()
    assert np.abs(run.z[:, 1]).max() < 1e-30  # rounding of the decoupled gains only


def test_the_coupled_two_axis_design_leaks_less_than_the_one_axis_pair():
    cfg = load_preset_any("tip-tilt")
    d = design_tip_tilt(cfg)
    two, pair = (step_cross_talk(cfg.plant, c)[0]["cross_talk"] for c in (d.controller, pair_of(cfg)))
    assert 0 < two < pair


def test_the_critical_coupling_separates_meeting_from_missing_the_targets():
    cfg = load_preset_any("tip-tilt")
    pair = pair_of(cfg)
    targets = targets_of(cfg)
    m = critical_coupling(cfg, pair, "symmetric")
    assert m is not None and 0 < m < 0.9
    assert meets_targets(cfg.plant.with_coupling(coupling_of("symmetric", 0.9 * m)), pair, targets)
    assert not meets_targets(cfg.plant.with_coupling(coupling_of("symmetric", 1.1 * m)), pair, targets)
    # Given targets: the loop-at-a-time ones alone, without the common delay, are missed later.
    fewer = targets.without("common_delay_margin_samples")
    m2 = critical_coupling(cfg, pair, "symmetric", fewer)
    assert m2 is not None and m < m2 < 0.9
    assert meets_targets(cfg.plant.with_coupling(coupling_of("symmetric", 0.99 * m2)), pair, fewer)
    assert not meets_targets(cfg.plant.with_coupling(coupling_of("symmetric", 1.01 * m2)), pair, fewer)


def test_analyze_json_gives_the_contract(capsys):
    assert main(["analyze", "--preset", "tip-tilt", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [m["input"] for m in out["loop_at_a_time"]] == [1, 2]
    for m in out["loop_at_a_time"]:
        assert set(m) == {"input", "gain_margin_db", "phase_margin_deg", "delay_margin_samples", "disk_alpha"}
        assert m["disk_alpha"] >= out["multiloop_disk_margin"]["alpha"] - 1e-12
    assert {"alpha", "gain_margin_db", "phase_margin_deg"} <= set(out["multiloop_disk_margin"])
    assert isinstance(out["multiloop_disk_margin"]["gain_margin_db"], float)
    assert isinstance(out["peak_sigma_sensitivity_db"], float)
    assert [c["frequency_hz"] for c in out["cross_axis"]] == [1.0, 10.0, 29.0, 100.0]  # as one axis: --lines
    assert set(out["cross_axis"][0]) == {"frequency_hz", "db_12", "db_21"}
    assert out["jitter"]["vector_sum_rad"] == pytest.approx(np.hypot(*out["jitter"]["per_axis_rad"]))


def test_design_json_certifies_and_one_axis_commands_refuse_a_tip_tilt_config(capsys):
    assert main(["design", "--preset", "tip-tilt", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["certified"] is True
    assert main(["jitter", "--preset", "tip-tilt"]) != 0
    assert "tip-tilt config" in capsys.readouterr().err
    assert main(["analyze", "--preset", "tip-tilt", "--controller", "pid"]) != 0
    assert "--controller pid" in capsys.readouterr().err


def test_robust_draws_the_couplings_spread(capsys):
    assert main(["robust", "--preset", "tip-tilt", "--samples", "8", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["samples"] == 8 and out["spread"] == 0.05
    assert [r["name"] for r in out["rows"]] == ["DOB-LQR (two-axis)", "two one-axis DOB-LQRs"]
    assert all(0 <= r["targets_met_fraction"] <= r["stable_fraction"] <= 1 for r in out["rows"])


def test_the_api_takes_a_tip_tilt_config_as_the_cli_does(capsys, tmp_path):
    import lqrdob_casadi as lq

    d = lq.design(lq.load_preset("tip-tilt"))
    assert d.certified and len(d.K) == 2 and len(d.K[0]) == 4
    a = lq.analyze(d)
    assert main(["analyze", "--preset", "tip-tilt", "--json"]) == 0
    assert json.loads(a.to_json()) == json.loads(capsys.readouterr().out)
    assert main(["design", "--preset", "tip-tilt", "--json"]) == 0
    assert json.loads(d.to_json()) == json.loads(capsys.readouterr().out)
    code = lq.generate(d, tmp_path, vectors=False)
    assert "LQRDOB_NU 2" in (tmp_path / "lqrdob.h").read_text() and code.controller == "DOB-LQR"


def test_analyze_compare_sets_the_two_axis_design_beside_the_one_axis_pair(capsys, tmp_path):
    assert main(["analyze", "--preset", "tip-tilt", "--compare", "--json"]) == 0
    c = json.loads(capsys.readouterr().out)["comparison"]
    assert [r["name"] for r in c["rows"]] == ["DOB-LQR (two-axis)", "two one-axis DOB-LQRs"]
    two, pair = c["rows"]
    # at the preset's 5 %: the pair meets the loop-at-a-time targets but not the delay of both inputs at once
    assert two["meets_targets"] and not pair["meets_targets"]
    assert min(m["delay_margin_samples"] for m in pair["loop_at_a_time"]) > 1 > pair["common_delay_margin_samples"]
    # the pair is blind to the coupling: its steps leak more into the other axis, its multiloop margin is smaller
    assert two["step_cross_talk"][0]["cross_talk"] < pair["step_cross_talk"][0]["cross_talk"]
    assert two["multiloop_disk_margin"]["alpha"] > pair["multiloop_disk_margin"]["alpha"]
    assert 0 < c["critical_coupling"]["symmetric"] < 0.05 and 0 < c["critical_coupling"]["rotation"] < 0.05


@pytest.mark.parametrize("delay", [0, 1])
def test_u_max_and_delay_reach_the_two_axis_run(delay):
    # [loop] u_max limits each input of the two-axis step in the run; [loop] delay holds the first control
    # back a sample (the plant moves from sample 2 on, not 1).
    text = PRESET.replace("u_max = 5.0 ", f"delay = {delay}\nu_max = 0.5 ")
    cfg = parse_any(tomllib.loads(text))
    d = design_tip_tilt(cfg)
    assert (d.controller.u_max, d.controller.delay) == (0.5, delay)
    # The slow reference model asks 0.03 V per rad at first: 100 rad asks beyond the limit.
    r = PerInput((Step(100.0), Zero()))
    sc = dataclasses.replace(cfg.scenario, duration=399 * cfg.loop.Ts, r=r, d=Zero(), noise_std=())
    assert sc.delay == delay  # the config's [loop] delay, as the one-axis scenario has it
    run = simulate(cfg.plant, d.controller, sc, compiled=False)
    assert np.max(np.abs(run.u)) == 0.5  # the limit, exactly: each input saturated on its own
    moved = np.flatnonzero(np.abs(run.x[:, 1]) > 0)[0]  # the first sample the tip's speed has moved
    assert moved == 1 + delay
