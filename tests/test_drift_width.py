"""The spectrum DOB-LQR searched for drifting lines against the drift limit (issue 29).

Expected values from elsewhere: the drift limit is the convex program over every stabilising
controller (``lqrdob_casadi/limits``), solved once by ``lqrdob jitter docs/examples/jitter-drift.toml
--drift --json`` and stored in ``tests/data/drift_limit.json`` (its solve takes minutes). The
controller's worst residual is predicted on the limit's own drift grid (``DRIFT_CHECK`` points
across ``+-line_drift``), so the two are compared like for like.

The fast test rebuilds the searched design at its stored weights (the search itself walks several
9-resonator co-designs, minutes on two cores); the one marked ``slow`` runs the search (every run,
CI's included: the marker only lets ``-m 'not slow'`` leave it out locally).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from lqrdob_casadi.analysis.jitter import predict_jitter, shared_input_loop
from lqrdob_casadi.limits.limit import DRIFT_CHECK
from lqrdob_casadi.loop.targets import Targets
from lqrdob_casadi.model.augmented import augmented_model
from lqrdob_casadi.model.config import load
from lqrdob_casadi.spectral.design import spectrum_dob_lqr
from lqrdob_casadi.spectral.drift import drifted
from lqrdob_casadi.spectral.search import DRIFT_RESONATORS, DRIFT_WIDTHS, search_line_settling
from lqrdob_casadi.tuning.protocol import jitter_scenario
from lqrdob_casadi.tuning.rule import evaluate

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "docs" / "examples" / "jitter-drift.toml"
DATA = json.loads((ROOT / "tests" / "data" / "drift_limit.json").read_text())
ISSUE_RATIO = 1.25  # issue 29: within 1.25x of the drift limit at its worst


@pytest.fixture(scope="module")
def case():
    cfg = load(EXAMPLE)
    sc = jitter_scenario(cfg)
    assert sc.line_drift == DATA["drift"]
    return cfg, sc


def _worst(cfg, sc, controller) -> float:
    loop = shared_input_loop(cfg.axis, controller)
    grid = np.linspace(-1.0, 1.0, DRIFT_CHECK) * sc.line_drift
    return max(predict_jitter(loop, drifted(sc, f)).residual_rms for f in grid)


def test_the_searched_drift_design_is_within_the_issue_ratio_of_the_drift_limit(case):
    cfg, sc = case
    s = DATA["searched"]
    assert s["kappa"] in DRIFT_WIDTHS
    model = augmented_model(
        cfg.axis,
        sc,
        cfg.loop.Ts,
        spread=sc.line_drift,
        damping=s["kappa"] * sc.line_drift / 2,
        points=DRIFT_RESONATORS,
    )
    c = spectrum_dob_lqr(cfg, model, s["rho"], s["scale"])
    assert evaluate(cfg.axis, c, sc, Targets()).feasible  # the rule's targets, on the nominal lines
    worst = _worst(cfg, sc, c)
    assert worst <= ISSUE_RATIO * DATA["achieved"], worst / DATA["achieved"]
    # Against the limit's lower bound (the bracket is open) the ratio is what the docs say, not more.
    assert worst / DATA["lower_bound"] == pytest.approx(s["ratio_to_lower_bound"], abs=0.01)


@pytest.mark.slow  # the search itself: several 9-resonator co-designs, minutes on two cores
def test_the_line_width_search_under_drift_reaches_the_issue_ratio(case):
    cfg, sc = case
    found, costs = search_line_settling(cfg, sc, settle=2.0, drift=sc.line_drift)
    kappa = min(costs, key=costs.__getitem__)
    assert found.model.damping == pytest.approx(kappa * sc.line_drift / 2)
    assert found.tuned.feasible
    assert _worst(cfg, sc, found.controller) <= ISSUE_RATIO * DATA["achieved"]
    assert kappa == DATA["searched"]["kappa"]
