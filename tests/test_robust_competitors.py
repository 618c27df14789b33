"""The robustness study and the simulator with a competitor of the jitter comparison in the loop.

Expected values come from second methods: the frequency analysis' own loop (``sampled_loop``,
``loop_margins``) on the drawn plant, the simulator with the plant's matrices as constants, DOB-LQR's
own reference state, and the textbook identity that a PID designed for a sample of delay is the
undelayed one times ``z^-1``.
"""

from __future__ import annotations

import copy
import json
import tomllib
from dataclasses import replace

import numpy as np
import pytest

from lqrdob_casadi.analysis.robust import engine
from lqrdob_casadi.analysis.robust.study import make_job
from lqrdob_casadi.analysis.simulate import simulate
from lqrdob_casadi.loop.frequency import sampled_loop
from lqrdob_casadi.loop.margins import loop_margins
from lqrdob_casadi.model.config import parse, preset_text
from lqrdob_casadi.synthesis.pipeline import design
from lqrdob_casadi.tuning.registry import build

PAPER = tomllib.loads(preset_text("paper"))
KNOBS = {"PID": 300.0, "ADRC": 300.0}


def config(robustness, *, duration=None):
    d = copy.deepcopy(PAPER)
    d["robustness"] = robustness
    if duration is not None:
        d["scenario"]["duration"] = duration
    return parse(d, name="paper")


@pytest.fixture(scope="module")
def designed():
    cfg = config({"K": {"rel": 0.3}, "a": {"rel": 0.3}, "b": {"rel": 0.3}, "F": 0.0})
    return cfg, design(cfg)


@pytest.mark.parametrize("family", sorted(KNOBS))
def test_rho_and_margins_of_drawn_plants_are_the_frequency_analysis_of_each(designed, family):
    cfg, _ = designed
    ctrl = build(family, cfg, KNOBS[family])
    job = make_job(cfg, ctrl, simulate=False)
    draws = [cfg.robustness.draw(i) for i in range(5)]
    got = engine.loop_measures(job, draws, engine.F_peak(job))
    for k, dr in enumerate(draws):
        plant = engine.perturbed_axis(cfg, dr)
        rho = float(np.max(np.abs(np.linalg.eigvals(sampled_loop(plant, ctrl).A_cl))))
        assert got["rho"][k] == pytest.approx(rho, rel=1e-10)
        m = loop_margins(plant, ctrl)
        assert got["delay_margin_samples"][k] == pytest.approx(m.delay_margin_samples, rel=1e-8)
        assert got["peak_sensitivity_db"][k] == pytest.approx(m.peak_sensitivity_db, abs=1e-5)


def test_an_unassumed_latency_on_a_pid_is_the_pid_designed_with_that_delay():
    # A PID has no model: delayed, it is itself times z^-1, which is a buffer in front of the plant.
    cfg1 = config({"K": {"rel": 0.3}, "delay": [1], "F": 0.0})
    pid0 = build("PID", cfg1, 300.0)
    pid1 = replace(pid0, delay=1)
    job = make_job(cfg1, pid0, simulate=False)
    draws = [cfg1.robustness.draw(i) for i in range(4)]
    got = engine.loop_measures(job, draws, 0.0)
    for k, dr in enumerate(draws):
        loop = sampled_loop(engine.perturbed_axis(cfg1, dr), pid1)
        assert got["rho"][k] == pytest.approx(float(np.max(np.abs(np.linalg.eigvals(loop.A_cl)))), rel=1e-10)


def test_the_plant_as_data_loop_of_a_competitor_is_the_simulator():
    cfg = config({"K": {"rel": 0.3}, "F": [-1.0, 1.0]}, duration=3.0)
    ctrl = build("PID", cfg, 300.0)
    job = make_job(cfg, ctrl)
    dr = cfg.robustness.draw(4)
    plant = engine.perturbed_axis(cfg, dr)
    sc = replace(cfg.scenario, F=replace(cfg.scenario.F, amplitude=dr["F"]))
    ref = simulate(plant, ctrl, sc)
    got = engine.simulate_plant(job, plant, F_gain=dr["F"], delay=0)
    np.testing.assert_allclose(got.x, ref.x, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(got.u, ref.u, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(got.r, ref.r, rtol=0, atol=0)


def test_a_competitor_follows_the_reference_state_dob_lqr_carries_in_its_own_step(designed):
    # Both runs on the paper's step: DOB-LQR's xr comes from its controller state, the PID's from
    # the Setpoint in front of it; the two are the same sampled reference model. The Setpoint filters
    # in transfer-function form (scipy's lfilter), which loses about 1e-9 to the poles at 0.9997.
    cfg, d = designed
    sc = replace(cfg.scenario, duration=2.0)
    dob = simulate(cfg.axis, d.controller, sc)
    pid = simulate(cfg.axis, build("PID", cfg, 300.0), sc)
    np.testing.assert_allclose(pid.xr, dob.xr, rtol=1e-8, atol=1e-13)
    np.testing.assert_allclose(pid.r, dob.xr[:, 0], rtol=1e-8, atol=1e-13)  # the setpoint it read
    assert np.max(np.abs(pid.z - pid.z_r)) < 1e-2 * np.max(np.abs(pid.z_r))  # and it follows it


def test_cli_robust_runs_a_competitor_and_says_it_has_no_certificate(cli):
    code, out, err = cli("robust", "--controller", "pid", "--knob", "300", "--samples", "6", "--no-simulate", "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert (doc["controller"], doc["knob"]) == ("PID", 300.0)
    _, human, _ = cli("robust", "--controller", "pid", "--knob", "300", "--samples", "6", "--no-simulate")
    assert "PID carries no certificate" in human
