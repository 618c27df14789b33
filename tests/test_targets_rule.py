"""One value and one rule for the loop's targets (loop/targets.py), whatever analysed the loop.

- On one input the coupled loop's figures (loop/mimo.py, loop/common_delay.py: several inputs, each
  broken with the others closed) are the one-axis loop's (loop/margins.py, a second implementation):
  peak ``sigma_max(S)`` is peak ``|S|``, the loop-at-a-time margins are the loop's, and the delay
  margin with every input delayed together is the delay margin. So the two-axis rule is the one-axis
  rule on the 1x1 case, checked here rather than assumed.
- The rule's edges: a figure within the slack of its bound meets it, one beyond it misses; an
  unstable loop misses every target; a table's unknown key is refused by name.
- Every rule honours every target it is given: the jitter rule (``tuning.rule.evaluate``) and the
  margin rule of the competitors (``tuning.knob_default``) each miss a disk-margin target the loop
  cannot meet (before the one rule both read only the peak and the delay margin).
"""

from __future__ import annotations

import math

import pytest

from lqrdob_casadi.loop.margins import loop_margins
from lqrdob_casadi.loop.mimo import mimo_loop
from lqrdob_casadi.loop.targets import SLACK, UNSTABLE, Targets, loop_figures
from lqrdob_casadi.model.config import load_preset
from lqrdob_casadi.synthesis.pipeline import design
from lqrdob_casadi.synthesis.tiptilt_targets import coupled_figures, misses
from lqrdob_casadi.tuning.knob_default import tune_for_margins
from lqrdob_casadi.tuning.rule import evaluate

EVERY = Targets(peak_sensitivity_db=6.0, delay_margin_samples=1.0, common_delay_margin_samples=1.0, disk_alpha=0.1)


@pytest.fixture(scope="module")
def paper():
    cfg = load_preset("paper")
    return cfg, design(cfg)


def test_on_one_input_the_coupled_figures_are_the_loops_own(paper):
    cfg, d = paper
    ax, c = cfg.axis, d.controller
    one = loop_figures(loop_margins(ax, c, transfers=False))
    coupled, where = coupled_figures(mimo_loop(ax.A1, ax.B1, ax.C1[:1], *c.state_space(), c.Ts), EVERY)
    for key in ("peak_sensitivity_db", "delay_margin_samples", "disk_alpha"):
        assert coupled[key] == pytest.approx(one[key], rel=1e-6, abs=1e-9), key
    assert coupled["common_delay_margin_samples"] == pytest.approx(one["delay_margin_samples"], rel=1e-6)
    assert where["delay_margin_samples"].startswith("input 1")


def test_a_figure_within_the_slack_meets_its_bound_and_one_beyond_misses():
    t = Targets.of({"peak_sensitivity_db": 6.0, "delay_margin_samples": 1.0})
    fig = {"peak_sensitivity_db": 6.0 + SLACK / 2, "delay_margin_samples": 1.0 - SLACK / 2}
    assert t.meets(fig)
    assert t.misses({**fig, "peak_sensitivity_db": 6.0 + 1e-6}) == ["peak |S| 6 dB > 6 dB"]
    (miss,) = t.misses({**fig, "delay_margin_samples": 0.95}, where={"delay_margin_samples": "input 2"})
    assert miss == "delay margin 0.95 samples < 1 samples (input 2)"


def test_an_unstable_loop_misses_every_target_and_says_so_first():
    out = EVERY.unstable(1.024)
    assert out[0] == "unstable (spectral radius 1.024)"
    assert len(out) == 1 + len(EVERY.table()) and EVERY.misses(UNSTABLE) == out[1:]


def test_the_table_of_a_config_is_its_targets_and_nothing_else():
    t = Targets.of({"disk_alpha": 0.3})
    assert t.table() == {"disk_alpha": 0.3} and t.peak_sensitivity_db is None
    assert Targets().table() == {"peak_sensitivity_db": 6.0, "delay_margin_samples": 1.0}  # the jitter rule's
    assert EVERY.only("disk_alpha").table() == {"disk_alpha": 0.1}
    assert "disk_alpha" not in EVERY.without("disk_alpha").table() and not Targets.of({})
    with pytest.raises(ValueError, match=r"targets: unknown key\(s\) \['peak_db'\]"):
        Targets.of({"peak_db": 6.0})


def test_the_budget_names_each_input_of_several():
    t = Targets()
    assert t.u_misses((0.5,), 1.0) == ["4 u_rms = 2 V > u_max = 1 V"]
    assert t.u_misses((0.1, 0.5), 1.0) == ["input 2: 4 u_rms = 2 V > u_max = 1 V"]


def test_the_coupled_rule_reports_the_worst_input(paper):
    cfg, d = paper
    ax, c = cfg.axis, d.controller
    loop = mimo_loop(ax.A1, ax.B1, ax.C1[:1], *c.state_space(), c.Ts)
    dm = loop_figures(loop_margins(ax, c, transfers=False))["delay_margin_samples"]
    (miss,) = misses(loop, Targets.of({"delay_margin_samples": dm + 0.5}))
    assert miss.startswith("delay margin ") and miss.endswith("(input 1, the other loop closed)")


def test_the_jitter_rule_and_the_margin_rule_honour_a_disk_target():
    cfg = load_preset("paper-jitter")
    d = design(cfg)
    alpha = loop_figures(loop_margins(cfg.axis, d.controller, transfers=False))["disk_alpha"]
    tight = Targets.of({"disk_alpha": alpha + 0.05})
    judged = evaluate(cfg.axis, d.controller, cfg.scenario, tight)
    assert not judged.feasible and any(v.startswith("disk margin alpha") for v in judged.violations)
    assert evaluate(cfg.axis, d.controller, cfg.scenario, Targets.of({"disk_alpha": alpha - 0.05})).feasible
    # The competitors' margin rule: no loop has a balanced disk alpha above 2 (2 / max |S - T| with
    # S + T = 1: it reaches 2 only where the loop gain vanishes at every frequency).
    pid = tune_for_margins("pid", cfg, K=d.K, L=d.L, targets=Targets.of({"disk_alpha": 2.5}))
    assert not pid.feasible and math.isfinite(pid.knob)
