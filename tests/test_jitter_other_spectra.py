"""The searched spectrum DOB-LQR on spectra of paper-jitter's kind it was not tuned on (issue 29).

Issue 29's done-when: the spectrum DOB-LQR within 1.25x of the limit's ``achieved`` "on any other
spectrum of the same kind". ``docs/examples/jitter-lines-b.toml`` moves the lines (7, 41, 83 Hz),
``docs/examples/jitter-floor-b.toml`` raises the floor 10x.

Expected values from elsewhere: the limit is the convex program over every stabilising controller
(``lqrdob_casadi/limits``), solved by ``lqrdob jitter CONFIG --json`` (a minute or two each) and
stored in ``tests/data/other_spectra_limits.json`` with the command that made it. The fast tests
rebuild the row ``DOB-LQR (spectrum, line_settling A/B/C s)`` at its stored widths (one per line) and
weights (the search walks several co-designs) and measure it as the row is measured: the protocol's
record (12 s from rest, rms after 2 s, the config's realization), the predicted stationary residual
and the predicted record. The one marked ``slow`` runs the search itself on jitter-floor-b.

Before the search judged the record (one width for every line, weights for the stationary residual)
lines-b left 1.41x on the record: its 7 Hz line's estimate was still converging after the 2 s settle
(docs/jitter.md, "Other spectra of the same kind").
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from lqrdob_casadi.loop.targets import Targets
from lqrdob_casadi.model.augmented import augmented_model
from lqrdob_casadi.model.config import load
from lqrdob_casadi.model.scenario.spectrum import spectral_lines
from lqrdob_casadi.spectral.design import spectrum_dob_lqr
from lqrdob_casadi.spectral.search import SETTLINGS, search_line_settling
from lqrdob_casadi.tuning.protocol import jitter_scenario, simulate_record
from lqrdob_casadi.tuning.rule import evaluate

ROOT = Path(__file__).resolve().parents[1]
DATA = json.loads((ROOT / "tests" / "data" / "other_spectra_limits.json").read_text())["configs"]
ISSUE_RATIO = 1.25  # issue 29: within 1.25x of the limit's achieved
SETTLE = 2.0  # s: the protocol's record starts here (lqrdob jitter --json: "settle")


def _rebuilt(name: str):
    cfg = load(ROOT / "docs" / "examples" / f"{name}.toml")
    sc = jitter_scenario(cfg)
    s = DATA[name]["searched"]
    assert set(s["line_settling"]) <= set(SETTLINGS)
    widths = dict(zip(spectral_lines(sc), s["line_settling"], strict=True))
    model = augmented_model(cfg.axis, sc, cfg.loop.Ts, settling=SETTLINGS[0], line_settling=widths)
    return cfg, sc, spectrum_dob_lqr(cfg, model, s["rho"], s["scale"])


def _record(cfg, sc, controller) -> float:
    _, z, _ = simulate_record(cfg, controller, sc, SETTLE)
    return float(np.sqrt(np.mean(z**2)))


@pytest.fixture(scope="module", params=sorted(DATA))
def case(request):
    return request.param, *_rebuilt(request.param)


def test_the_rebuilt_design_is_the_rows_and_meets_the_targets(case):
    name, cfg, sc, c = case
    s = DATA[name]["searched"]
    tuned = evaluate(cfg.axis, c, sc, Targets(), settle=SETTLE)
    assert tuned.feasible
    assert tuned.prediction.residual_rms == pytest.approx(s["predicted_residual_rms"], rel=1e-3)
    assert tuned.prediction.record_rms == pytest.approx(s["predicted_record_rms"], rel=1e-3)
    assert _record(cfg, sc, c) == pytest.approx(s["residual_rms"], rel=1e-3)


def test_the_predicted_residual_is_within_the_issue_ratio(case):
    name, cfg, sc, c = case
    predicted = evaluate(cfg.axis, c, sc, Targets()).prediction.residual_rms
    assert predicted <= ISSUE_RATIO * DATA[name]["achieved"], predicted / DATA[name]["achieved"]


def test_the_record_is_within_the_issue_ratio(case):
    name, cfg, sc, c = case
    ratio = _record(cfg, sc, c) / DATA[name]["achieved"]
    assert ratio <= ISSUE_RATIO, ratio


@pytest.mark.slow  # the search itself: about ten co-designs, two minutes on two cores
def test_the_line_width_search_on_floor_b_reaches_the_issue_ratio():
    cfg = load(ROOT / "docs" / "examples" / "jitter-floor-b.toml")
    sc = jitter_scenario(cfg)
    found, costs = search_line_settling(cfg, sc, settle=SETTLE)
    widths = tuple(DATA["jitter-floor-b"]["searched"]["line_settling"])
    assert found.model.line_settlings == widths
    assert costs[widths] == min(costs.values())
    assert found.tuned.feasible
    assert _record(cfg, sc, found.controller) <= ISSUE_RATIO * DATA["jitter-floor-b"]["achieved"]
