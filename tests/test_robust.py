"""The robustness study: draws, the loop with a plant the design did not expect, determinism, the paper's claim."""

from __future__ import annotations

import copy
import tomllib
from dataclasses import replace

import numpy as np
import pytest
from oracles import closed_loop_matrix

from lqrdob_casadi.analysis.robust import engine
from lqrdob_casadi.analysis.robust.study import make_job, read_rows, run_robust
from lqrdob_casadi.analysis.simulate import simulate
from lqrdob_casadi.model.config import parse, preset_text
from lqrdob_casadi.model.scenario import parse_scenario
from lqrdob_casadi.model.scenario.spread import sample_rng
from lqrdob_casadi.synthesis.pipeline import design

PAPER = tomllib.loads(preset_text("paper"))


def config(robustness=None, *, duration=None, delay=None, data=PAPER, targets=True):
    d = copy.deepcopy(data)
    if not targets:  # R = 0.1 as configured: the near-deadbeat gain without the margin targets
        d["lqr"].pop("targets", None)
    if robustness is not None:
        d["robustness"] = robustness
    if duration is not None:
        d["scenario"]["duration"] = duration
    if delay is not None:
        d["loop"]["delay"] = delay
    return parse(d, name="paper")


@pytest.fixture(scope="module")
def paper():
    cfg = config()
    return cfg, design(cfg)


def test_sample_draw_is_the_spawned_child_of_the_seed():
    # numpy's own SeedSequence.spawn is the independent source: child i of seed 7, made in order.
    children = np.random.SeedSequence(7).spawn(12)
    for i in (0, 5, 11):
        assert np.random.default_rng(children[i]).uniform() == sample_rng(7, i).uniform()


def test_loop_matrix_is_the_designs_closed_loop_on_the_nominal_plant(paper):
    cfg, d = paper
    for F in (-1.0, 0.0, 0.7):  # the batched Taylor ZOH against the design's scipy.linalg.expm
        M = closed_loop_matrix(cfg.axis, d.controller, F)
        np.testing.assert_allclose(
            engine.loop_matrix(cfg.axis, d.controller, F=F), M, rtol=1e-14, atol=1e-15 * np.abs(M).max()
        )


def test_loop_matrix_of_a_delay_design_is_its_closed_loop():
    cfg = config(delay=1)
    d = design(cfg)
    np.testing.assert_allclose(
        engine.loop_matrix(cfg.axis, d.controller, F=0.3), closed_loop_matrix(cfg.axis, d.controller, 0.3), atol=1e-15
    )


def test_unassumed_latency_destabilises_a_design_without_delay_margin():
    from lqrdob_casadi.loop.margins import loop_margins

    cfg = config(targets=False)
    d = design(cfg)
    # The frequency analysis gives this design less than one sample of delay margin.
    assert loop_margins(cfg.axis, d.controller).delay_margin_samples < 1.0
    spread = replace(cfg.robustness, delay=(1,), samples=20)
    job = make_job(replace(cfg, robustness=spread), d.controller, simulate=False)
    rep, _rows = run_robust(job)
    assert rep.stable_fraction == 0.0
    # Independent: the project's simulator with one sample of latency on the nominal plant, the
    # delay-0 controller unchanged, grows at the loop's spectral radius per sample.
    rho = np.abs(np.linalg.eigvals(engine.loop_matrix(cfg.axis, d.controller, delay=1))).max()
    sc = replace(parse_scenario({"duration": 0.6, "x0": [1e-6, 0.0]}, nx=2), delay=1)
    res = simulate(cfg.axis, d.controller, sc)
    x = np.abs(res.x[:, 0])
    k0, k1 = 500, 2500
    growth = (np.max(x[k1 - 50 : k1]) / np.max(x[k0 - 50 : k0])) ** (1 / (k1 - k0))
    assert rho > 1.1
    assert growth == pytest.approx(rho, rel=2e-3)


def test_plant_matrices_match_the_model_constructors():
    cfg = config({"K": {"rel": 0.3}, "a": {"rel": 0.2, "dist": "normal"}, "b": {"rel": 0.5}, "T": [1e-3, 5e-3]})
    draws = [cfg.robustness.draw(i) for i in range(5)]
    A1, B1 = engine.plant_matrices(cfg, draws)
    for k, dr in enumerate(draws):
        ax = engine.perturbed_axis(cfg, dr)
        np.testing.assert_allclose(A1[k], ax.A1, rtol=1e-15)
        np.testing.assert_allclose(B1[k], ax.B1, rtol=1e-15)
        assert ax.nx == 3 and ax.A1[2, 2] == pytest.approx(-1 / dr["T"])


def test_state_space_spread_moves_the_named_entries_only():
    data = copy.deepcopy(PAPER)
    data["axis"] = {
        "model": "state_space",
        "A1": [[0.0, 1.0], [-1151.2, -25.78]],
        "B1": [0.0, 207.0],
        "D2": [0.01, 0.01],
        "E1": [0.01, 0.01],
        "Dw": [0.01, 0.01],
    }
    cfg = config({"A1": {"rel": 0.1, "entries": [[1, 0]]}, "B1": {"rel": 0.2}}, data=data)
    assert cfg.robustness.parameter_names() == ["A1[1,0]", "B1[1,0]", "delay", "F"]
    dr = cfg.robustness.draw(3)
    ax = engine.perturbed_axis(cfg, dr)
    assert ax.A1[1, 1] == -25.78 and ax.A1[0, 1] == 1.0
    assert ax.A1[1, 0] == pytest.approx(-1151.2 * (1 + dr["A1[1,0]"]))
    np.testing.assert_allclose(engine.plant_matrices(cfg, [dr])[0][0], ax.A1)


def test_compiled_loop_with_the_plant_as_data_is_the_simulator(paper):
    cfg, d = paper
    cfg = config({"K": {"rel": 0.3}, "F": [-1.0, 1.0]}, duration=3.0)
    job = make_job(cfg, d.controller)
    dr = cfg.robustness.draw(4)
    plant = engine.perturbed_axis(cfg, dr)
    sc = replace(cfg.scenario, F=replace(cfg.scenario.F, amplitude=dr["F"]))  # sin t times the drawn gain
    ref = simulate(plant, d.controller, sc)
    got = engine.simulate_plant(job, plant, F_gain=dr["F"], delay=0)
    np.testing.assert_allclose(got.x, ref.x, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(got.u, ref.u, rtol=1e-12, atol=1e-12)


def _csv(tmp_path, name, job, **kw):
    out = tmp_path / name
    run_robust(job, out=out, **kw)
    return out.read_bytes()


def test_rows_identical_for_any_worker_count_and_chunking(paper, tmp_path):
    _, d = paper
    cfg = config({"K": {"rel": 0.3}, "b": {"rel": 0.3}, "delay": [0, 1], "F": [-1.0, 1.0]}, duration=4.0)
    job = make_job(cfg, d.controller)
    one = _csv(tmp_path, "one.csv", job, samples=7, workers=1, chunk=3)
    two = _csv(tmp_path, "two.csv", job, samples=7, workers=2, chunk=2)
    assert one == two
    fast = make_job(cfg, d.controller, simulate=False)
    assert _csv(tmp_path, "a.csv", fast, samples=500, chunk=500) == _csv(
        tmp_path, "b.csv", fast, samples=500, workers=2, chunk=37
    )


def test_rows_identical_on_a_dask_cluster(paper, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    _, d = paper
    cfg = config({"K": {"rel": 0.3}, "delay": [0, 1]}, duration=2.0)
    job = make_job(cfg, d.controller)
    local = _csv(tmp_path, "local.csv", job, samples=6, workers=1)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        remote = _csv(tmp_path, "dask.csv", job, samples=6, scheduler=cluster.scheduler_address, chunk=2)
    assert remote == local


def test_resume_completes_a_file_cut_short(paper, tmp_path):
    _, d = paper
    job = make_job(config({"K": {"rel": 0.3}}), d.controller, simulate=False)
    full = _csv(tmp_path, "full.csv", job, samples=40, chunk=7)
    cut = tmp_path / "cut.csv"
    lines = full.split(b"\n")
    (tmp_path / "full.csv.meta.json").rename(tmp_path / "cut.csv.meta.json")
    cut.write_bytes(b"\n".join(lines[:12]) + b"\n" + lines[12][:9])  # 11 rows and half of the next
    rep, _rows = run_robust(job, samples=40, out=cut, resume=True)
    assert cut.read_bytes() == full
    assert rep.evaluated == 29 and [r["sample"] for r in read_rows(cut)] == list(range(40))


def test_paper_claim_samples_in_the_certified_set_are_all_stable(paper):
    # The paper certifies A1 + D2 F E1 for every |F| <= 1: drawn F in [-1, 1], nothing else moved.
    cfg, d = paper
    cfg = config(
        {"K": {"rel": 0.0}, "a": {"rel": 0.0}, "b": {"rel": 0.0}, "F": [-1.0, 1.0], "samples": 3000, "seed": 11}
    )
    rep, rows = run_robust(make_job(cfg, d.controller, simulate=False))
    assert rep.certified_samples == 3000
    assert rep.certified_stable is True and all(r["rho"] < 1 for r in rows)


def test_margins_match_the_frequency_analysis(paper):
    from lqrdob_casadi.loop.margins import loop_margins

    cfg, d = paper
    cfg = config({"K": {"rel": 0.3}, "a": {"rel": 0.3}, "b": {"rel": 0.3}, "F": 0.0})
    job = make_job(cfg, d.controller, simulate=False)
    draws = [cfg.robustness.draw(i) for i in range(6)]
    got = engine.loop_measures(job, draws, engine.F_peak(job))
    for k, dr in enumerate(draws):
        m = loop_margins(engine.perturbed_axis(cfg, dr), d.controller)
        assert got["delay_margin_samples"][k] == pytest.approx(m.delay_margin_samples, rel=1e-9)
        assert got["peak_sensitivity_db"][k] == pytest.approx(m.peak_sensitivity_db, abs=1e-6)


def test_a_sample_of_unassumed_latency_costs_the_delay_margin_one_sample(paper):
    # z^-1 keeps |L| and turns the phase by w Ts: the margin drops by a sample, modulo a turn.
    from lqrdob_casadi.loop.margins import loop_margins

    cfg, d = paper
    cfg = config({"K": {"rel": 0.0}, "a": {"rel": 0.0}, "b": {"rel": 0.0}, "delay": [1], "F": 0.0})
    job = make_job(cfg, d.controller, simulate=False)
    got = engine.loop_measures(job, [cfg.robustness.draw(0)], 0.0)["delay_margin_samples"][0]
    m = loop_margins(cfg.axis, d.controller)
    assert len(m.crossovers) == 1
    turn = 1.0 / (m.crossover_hz * d.controller.Ts)
    assert got == pytest.approx((m.delay_margin_samples - 1.0) % turn, rel=1e-9)


def test_spec_fails_a_sample_whose_margin_is_short():
    from lqrdob_casadi.loop.margins import loop_margins

    cfg = config(
        {"K": {"rel": 0.0}, "a": {"rel": 0.0}, "b": {"rel": 0.0}, "spec": {"delay_margin_samples": 1.0}}, targets=False
    )
    d = design(cfg)
    # Without its targets the design keeps 0.56 sample of delay margin (frequency analysis): a 1-sample spec fails it.
    dm = min(loop_margins(cfg.axis, d.controller, F=F).delay_margin_samples for F in (-1.0, 1.0))
    rep, rows = run_robust(make_job(cfg, d.controller, simulate=False), samples=3)
    assert rep.stable_fraction == 1.0 and rep.spec_fraction == 0.0
    assert dm < 1.0 and rows[0]["delay_margin_samples"] == pytest.approx(dm, rel=1e-9)


def test_a_vanishing_driver_lag_leaves_the_margins_of_the_plant_without_it(paper):
    # T -> 0: the third state follows u within a sample; the loop tends to the two-state one, the
    # margins linearly in T (1.6e-3 dB of peak sensitivity at T = 1e-8 s): 1e-10 s leaves 2e-5 dB.
    from lqrdob_casadi.loop.margins import loop_margins

    cfg, d = paper
    cfg = config({"K": {"rel": 0.0}, "a": {"rel": 0.0}, "b": {"rel": 0.0}, "T": 1e-10, "F": 0.0})
    job = make_job(cfg, d.controller, simulate=False)
    got = engine.loop_measures(job, [cfg.robustness.draw(0)], 0.0)
    m = loop_margins(cfg.axis, d.controller)
    assert got["delay_margin_samples"][0] == pytest.approx(m.delay_margin_samples, abs=1e-5)
    assert got["peak_sensitivity_db"][0] == pytest.approx(m.peak_sensitivity_db, abs=1e-4)
    assert got["rho"][0] < 1


# One sample count and one lag range: two compiled loops in all (2 and 3 plant states), the latency is data.
@pytest.mark.parametrize(("spread", "n"), [({"T": 1e-3}, 100), ({"delay": [1]}, 100), ({"T": 1e-3, "delay": [1]}, 100)])
def test_simulated_lag_and_latency_follow_the_loop_matrix(paper, spread, n):
    # With r = d = w = 0 the sampled loop is z+ = M z exactly (ZOH by expm): the compiled RK4 loop
    # on the drawn plant (lag state, latency) must reproduce M^k z0 at the samples.
    _, d = paper
    cfg = config({"K": {"rel": 0.1}, "a": {"rel": 0.1}, "b": {"rel": 0.1}, "F": 0.0, **spread})
    sc = parse_scenario({"duration": n * 2e-4, "r": {"kind": "step", "amplitude": 0.0}, "x0": [1e-3, 0.0]}, nx=2)
    cfg = replace(cfg, scenario=sc)
    job = make_job(cfg, d.controller)
    dr = cfg.robustness.draw(2)
    plant = engine.perturbed_axis(cfg, dr)
    res = engine.simulate_plant(job, plant, F_gain=0.0, delay=dr["delay"])
    M = engine.loop_matrix(plant, d.controller, delay=dr["delay"])
    z = np.zeros(M.shape[0])
    z[0] = 1e-3
    xs = []
    for _ in range(res.t.size):
        xs.append(z[: plant.nx].copy())
        z = M @ z
    xs = np.array(xs)
    scale = np.abs(xs).max(axis=0)
    # RK4 runs the lag pole at h |lambda| <= 0.02 (simulate.H_LAMBDA_MAX): a few 1e-7 of error there;
    # a wrong latency or a lag wired wrong would be off by order one.
    tol = 1e-6 if "T" in spread else 1e-9
    np.testing.assert_allclose(res.x / scale, xs / scale, atol=tol)
