"""Design for frequency-domain targets: parsing, the paper preset's targets met (checked with
python-control and by closing the loop with the delay), the smallest R, and the refusal."""

from __future__ import annotations

import dataclasses
import json
import tomllib

import control
import numpy as np
import pytest
from test_frequency import independent_loop, paper_with

from lqrdob_casadi.errors import ConfigError, DesignInfeasibleError
from lqrdob_casadi.loop.margins import loop_margins
from lqrdob_casadi.model.config import load_preset, parse, preset_text
from lqrdob_casadi.synthesis import targets
from lqrdob_casadi.synthesis.pipeline import design
from lqrdob_casadi.synthesis.targets import TargetsInfeasibleError

TARGETS = {"peak_sensitivity_db": 6.0, "delay_margin_samples": 1.0}


def with_targets(targets, *, R=0.1, delay=0):
    c = paper_with(R, delay=delay)
    return dataclasses.replace(c, lqr=dataclasses.replace(c.lqr, targets=targets))


def rho(sys) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(control.ss(sys).A))))


def peak_S_db(d) -> float:
    """Peak |S| by python-control on a dense grid, on the loop built in test_frequency."""
    P, C = independent_loop(d)
    S = control.feedback(1, -(C * P))
    w = 2 * np.pi * np.geomspace(1e-2, 0.5 / d.controller.Ts, 100_001)
    return float(20 * np.log10(np.abs(control.frequency_response(S, w).complex).max()))


def loop_with_delay(d, n: int):
    P, C = independent_loop(d)
    zinv = control.tf([1], [1, 0], dt=d.controller.Ts)
    return control.feedback(-(C * P) * zinv**n, 1)


@pytest.mark.parametrize(
    "text, key",
    [
        ("targets = { peak_sensitivity = 6.0 }", "peak_sensitivity"),
        ("targets = { peak_sensitivity_db = -1.0 }", "targets.peak_sensitivity_db"),
        ("targets = { delay_margin_samples = 'one' }", "delay_margin_samples"),
        ("targets = {}", "targets"),
        ("targets = 6.0", "targets"),
    ],
)
def test_bad_targets_are_refused_naming_the_key(text, key):
    data = tomllib.loads(
        preset_text("paper").replace("targets = { peak_sensitivity_db = 6.0, delay_margin_samples = 1.0 }", text)
    )
    with pytest.raises(ConfigError, match=key):
        parse(data)


def test_targets_with_a_given_gain_are_refused():
    data = tomllib.loads(
        preset_text("paper-printed").replace(
            "K = [-0.0596, -0.003]", "K = [-0.0596, -0.003]\ntargets = { disk_alpha = 0.5 }"
        )
    )
    with pytest.raises(ConfigError, match="method = 'sampled'"):
        parse(data)


@pytest.fixture(scope="module")
def paper():
    return design(load_preset("paper"))


def test_the_paper_preset_meets_its_targets(paper):
    assert paper.config.lqr.targets == TARGETS
    assert paper.certified
    assert peak_S_db(paper) <= 6.0
    # a delay margin of at least one sample: the loop with one more sample of delay is still stable
    assert rho(loop_with_delay(paper, 1)) < 1


def test_the_chosen_R_is_the_smallest_that_meets_them(paper):
    w = paper.weighting
    assert w.R == pytest.approx(paper.config.lqr.R[0, 0])
    assert w.R > 0.1  # the printed R = 0.1 misses the delay target (issue 11: 0.56 samples)
    assert "delay_margin_samples" in w.binding
    # 2 % less R: the binding target fails, by python-control / closing the loop
    lower = design(paper_with(w.R * 0.98))
    assert rho(loop_with_delay(lower, 1)) > 1


def test_rejection_improves_and_margins_shrink_monotonically_as_R_falls():
    # the premise of the search, on the paper's axis
    figs = []
    for R in np.geomspace(1e-2, 1e5, 8)[::-1]:
        d = design(paper_with(float(R)))
        a = loop_margins(d.axis, d.controller)
        low = a.lines([1.0, 10.0])
        figs.append(
            (
                low[0]["sensitivity_db"],
                low[1]["sensitivity_db"],
                a.peak_sensitivity_db,
                a.delay_margin_samples,
                a.disk.alpha,
            )
        )
    figs = np.array(figs)  # rows: R falling
    assert np.all(np.diff(figs[:, 0]) < 0) and np.all(np.diff(figs[:, 1]) < 0)  # |S| at 1, 10 Hz falls
    assert np.all(np.diff(figs[:, 2]) > 0)  # peak |S| rises
    assert np.all(np.diff(figs[:, 3]) < 0) and np.all(np.diff(figs[:, 4]) < 0)  # margins shrink


def test_with_delay_the_targets_apply_to_the_delayed_loop():
    d = design(with_targets(TARGETS, delay=1))
    assert d.controller.delay == 1
    assert peak_S_db(d) <= 6.0
    assert rho(loop_with_delay(d, 1)) < 1
    # The delay target binds, through the whole-sample check (|L| > 1 near Nyquist below this R):
    # 2 % less R and one more sample of delay destabilises the loop, by python-control.
    assert d.weighting.binding == ("delay_margin_samples",)
    assert rho(loop_with_delay(design(paper_with(d.weighting.R * 0.98, delay=1)), 1)) > 1


def test_unreachable_targets_are_refused_with_the_best_figures():
    with pytest.raises(TargetsInfeasibleError) as err:
        design(with_targets({"peak_sensitivity_db": 0.1}))
    assert isinstance(err.value, DesignInfeasibleError)
    # As R grows K -> 0: the best peak |S| is that of the observer alone (K = 0), by python-control.
    c = paper_with(0.1)
    k0 = design(dataclasses.replace(c, lqr=dataclasses.replace(c.lqr, method="given", K=np.zeros((1, 2)))))
    assert err.value.best["peak_sensitivity_db"] == pytest.approx(peak_S_db(k0), abs=0.01)
    assert "peak_sensitivity_db" in str(err.value) and "best reached" in str(err.value)


def test_analyze_reports_the_chosen_weighting(capsys):
    import json

    from lqrdob_casadi.cli import main

    assert main(["analyze", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["weighting"]["targets"] == TARGETS
    assert s["peak_sensitivity_db"] <= 6.0 and s["delay_margin_samples"] >= 1.0


def test_targets_that_do_not_bind_widen_the_search_and_say_so(cli):
    # A 40 dB peak is met by every stable loop of this axis: nothing stops R from falling, so the
    # search widens to its floor and the design must say the targets did not choose R.
    cfg = load_preset("paper")
    loose = dataclasses.replace(cfg, lqr=dataclasses.replace(cfg.lqr, targets={"peak_sensitivity_db": 40.0}))
    d = design(loose)
    assert d.weighting.at_bound
    assert d.weighting.rho < 10.0 ** targets.DECADES[0]  # below the first range: it widened
    assert any("do not bind" in w for w in d.warnings)
    # Second route: the frequency analysis of the designed loop, well inside the target.
    assert loop_margins(d.axis, d.controller).peak_sensitivity_db < 40.0
    _, out, _ = cli("design", "--preset", "paper", "--json")  # the preset's own targets do bind: no warning
    assert not any("do not bind" in w for w in json.loads(out)["warnings"])
