"""The robustness sweep's batched path: the same CSV bytes as each plant measured alone.

The reference is the per-plant path (``make_job(..., batched=False)``: each run through
``analysis.simulate.result`` and ``analysis.performance.performance``), kept for this comparison.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import tomllib
from types import SimpleNamespace

import numpy as np
import pytest

from lqrdob_casadi.analysis.performance import performance, performance_rows
from lqrdob_casadi.analysis.robust.engine import perturbed_axis
from lqrdob_casadi.analysis.robust.study import make_job, read_rows, run_robust
from lqrdob_casadi.analysis.simulate import simulate
from lqrdob_casadi.controllers.doblqr import DobLqr
from lqrdob_casadi.model.config import parse, preset_text
from lqrdob_casadi.synthesis.pipeline import design

PAPER = tomllib.loads(preset_text("paper"))


def config(robustness, duration=2.0):
    d = copy.deepcopy(PAPER)
    d["robustness"], d["scenario"]["duration"] = robustness, duration
    return parse(d, name="paper")


@pytest.fixture(scope="module")
def controller():
    return design(parse(copy.deepcopy(PAPER), name="paper")).controller


def _csv(path, cfg, controller, *, batched, **kw):
    run_robust(make_job(cfg, controller, batched=batched), out=path, **kw)
    return path.read_bytes()


def test_batched_rows_are_the_per_plant_rows_byte_for_byte(controller, tmp_path):
    # 20 plants in chunks of 8, 8 and 4: latency, gain, sign of F and the margins all move.
    cfg = config({"K": {"rel": 0.3}, "b": {"rel": 0.3}, "delay": [0, 1], "F": [-1.0, 1.0]})
    alone = _csv(tmp_path / "alone.csv", cfg, controller, batched=False, samples=20)
    batch = _csv(tmp_path / "batch.csv", cfg, controller, batched=True, samples=20)
    assert batch == alone
    rows = read_rows(tmp_path / "batch.csv")
    assert len(rows) == 20 and {r["delay"] for r in rows} == {0, 1}
    assert sum(math.isfinite(r["tracking_rms"]) for r in rows) >= 10  # most runs measured in the batch


def test_a_diverging_plant_does_not_poison_its_batch(controller, tmp_path):
    # K up to +95 % with a latency the design did not assume: some plants blow up within 2 s.
    cfg = config({"K": {"rel": 0.95}, "delay": [1]})
    batch = _csv(tmp_path / "batch.csv", cfg, controller, batched=True, samples=16, chunk=16)
    rows = read_rows(tmp_path / "batch.csv")
    diverged = [r for r in rows if math.isfinite(r["diverged_at"])]
    assert 0 < len(diverged) < len(rows)  # both kinds in the one batch
    # Only an unstable loop can grow without bound; a diverged run has no measure.
    assert all(r["rho"] > 1 and math.isnan(r["tracking_rms"]) and math.isnan(r["u_peak"]) for r in diverged)
    assert all(math.isfinite(r["u_peak"]) for r in rows if r not in diverged)
    # Each plant alone (the per-plant path, and batches of one) gives the same bytes.
    assert batch == _csv(tmp_path / "alone.csv", cfg, controller, batched=False, samples=16)
    assert batch == _csv(tmp_path / "ones.csv", cfg, controller, batched=True, samples=16, chunk=1)


def test_the_reference_model_is_one_no_plant_enters(controller):
    # The symbolic answer against a second method: two plants far apart, each simulated alone,
    # record the same reference states to the last bit (and different plant states).
    assert controller.reference_sees_no_plant()
    cfg = config({})
    slow = perturbed_axis(cfg, {"K": 0.6, "a": 0.0, "b": -0.2})
    a, b = simulate(cfg.axis, controller, cfg.scenario), simulate(slow, controller, cfg.scenario)
    assert np.array_equal(a.xr, b.xr) and not np.array_equal(a.x, b.x)


@dataclasses.dataclass(frozen=True)
class _ReadsTheObserver(DobLqr):
    """A record whose "reference" is the observer's state too, which the plant reaches."""

    def split_state(self, s):
        xr, sigma = super().split_state(s)
        return xr + np.asarray(sigma)[..., None], sigma


def test_a_reference_the_plant_enters_is_recorded_run_by_run(controller, tmp_path):
    odd = _ReadsTheObserver(**{f.name: getattr(controller, f.name) for f in dataclasses.fields(controller) if f.init})
    assert not odd.reference_sees_no_plant()
    cfg = config({"K": {"rel": 0.3}, "delay": [0, 1]})
    alone = _csv(tmp_path / "alone.csv", cfg, odd, batched=False, samples=10)
    assert _csv(tmp_path / "batch.csv", cfg, odd, batched=True, samples=10) == alone
    assert alone != _csv(tmp_path / "dob.csv", cfg, controller, batched=False, samples=10)


def _run(t, z, z_r, v, v_r, d, d_hat, u):
    x, xr = np.column_stack([z, v]), np.column_stack([z_r, v_r])
    return SimpleNamespace(t=t, z=z, z_r=z_r, x=x, xr=xr, d=d, d_hat=d_hat, u_applied=u, diverged_at=None)


def test_performance_rows_is_performance_of_each_run_with_references_that_differ():
    # Synthetic runs on one grid, the second with a reference of its own (another settling time and
    # peak speed): each row must be performance() of that run alone, to the last bit.
    t = np.arange(4001) * 1e-3
    rng = np.random.default_rng(3)
    runs = []
    for k, (wn, zeta, wr) in enumerate([(6.0, 0.5, 3.0), (9.0, 0.3, 5.0), (4.0, 0.9, 3.0)]):
        wd = wn * np.sqrt(1 - zeta**2)
        z = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
        v = np.gradient(z, t)
        z_r = 1 - (1 + wr * t) * np.exp(-wr * t)
        v_r = wr**2 * t * np.exp(-wr * t)
        d, d_hat = np.sin(t), np.sin(t) + 1e-3 * rng.normal(size=t.size)
        runs.append((z, z_r, v, v_r, d, d_hat, 0.1 * np.cos(3 * t + k)))
    stacked = [np.stack(a) for a in zip(*runs)]
    z, z_r, v, v_r, d, d_hat, u = stacked
    got = performance_rows(t, z, z_r, v, v_r, d, d_hat, u, z_final=1.0)
    for i, run in enumerate(runs):
        p = performance(_run(t, *run), z_final=1.0)
        want = {
            "settling_time": p.position.settling_time,
            "rise_time": p.position.rise_time,
            "overshoot": p.position.overshoot,
            "speed_settling_time": p.speed.settling_time,
            "speed_rise_time": p.speed.rise_time,
            "speed_overshoot": p.speed.overshoot,
            "tracking_rms": p.tracking_rms,
            "tracking_max": p.tracking_max,
            "dob_error_rms": p.dob_error_rms,
            "u_peak": p.u_peak,
            "u_rms": p.u_rms,
        }
        assert {k: repr(float(got[k][i])) for k in want} == {k: repr(float(v)) for k, v in want.items()}
    assert len({float(x) for x in got["tracking_rms"]}) == 3  # three windows, three answers
