"""The fair competitors' rows of ``lqrdob jitter`` (issue 20 item 4) and the figures' limit (item 7).

Every new row (the resonant PID, and each family over its two knobs) must meet the tuning rule's
targets, as every row of the comparison does; a two-knob row may not leave more than its one-knob
row (the one-knob point is one of its candidates); the figures draw the limit.
"""

from __future__ import annotations

import pytest

from lqrdob_casadi._json import to_jsonable
from lqrdob_casadi.analysis.plots.jitter import JITTER_FIGURES, plot_jitter
from lqrdob_casadi.loop.targets import Targets
from lqrdob_casadi.model.config import load_preset
from lqrdob_casadi.modes import Family
from lqrdob_casadi.selection.jitter import compare_jitter
from lqrdob_casadi.tuning.registry import FAMILIES

pytestmark = pytest.mark.slow  # the module's comparison tunes every family twice (one and two knobs)


@pytest.fixture(scope="module")
def cmp():
    return compare_jitter(load_preset("paper-jitter"), duration=3.0, settle=1.0, two_knobs=True)


def test_every_new_row_meets_the_targets(cmp):
    t = Targets()
    rows = {r["name"]: r for r in map(to_jsonable, cmp.rows())}  # as lqrdob jitter --json writes them
    new = ["PID-RESONANT (tuned)", *(f"{f.label} (2 knobs)" for f in FAMILIES)]
    for name in new:
        row = rows[name]
        assert row["meets_targets"], (name, row["violations"])
        assert row["peak_sensitivity_db"] <= t.peak_sensitivity_db
        assert row["delay_margin_samples"] >= t.delay_margin_samples
        assert t.u_peak_sigmas * row["u_rms"] <= 5.0  # the preset's u_max
        assert "ratio_to_limit" in row
    for f in FAMILIES:
        two, one = rows[f"{f.label} (2 knobs)"], rows[f"{f.label} (tuned)"]
        assert two["predicted_residual_rms"] <= one["predicted_residual_rms"]
        assert two["knob2_name"] == FAMILIES[f].second.name
        assert "knob2" not in one
    # A firmware engineer's structure against the lines gets within 1.5x of the vibration-model LQG
    # of adaptive optics (1.26x measured; against the convex limit it is about 2.9x).
    aug = rows["LQG, augmented (lines settle in 0.5 s)"]
    assert rows["PID-RESONANT (2 knobs)"]["residual_rms"] < 1.5 * aug["residual_rms"]
    assert rows["PID-RESONANT (tuned)"]["family"] == Family.PID_RESONANT.value


def test_the_figures_draw_the_limit(cmp, tmp_path):
    assert cmp.limit is not None and cmp.limit.simulated_z is not None
    paths = plot_jitter(cmp, tmp_path)
    assert [p.name for p in paths] == list(JITTER_FIGURES)
    assert all(p.stat().st_size > 10_000 for p in paths)
